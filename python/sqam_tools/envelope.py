"""What the vehicle can reject, from the model: the pre-flight check of a scenario's disturbances.

The controller keeps the multirotor level (roll / pitch targets 0, eq. 22) and rejects a
horizontal force with the lateral components of its tilted rotors (MATH.md 3). How much it can
reject follows from the allocation alone: at a level attitude with heading psi the generalized
force the rotors must give is

    tau = [F u + m (1 + mass_error) g e3;  -tau_arm(theta)],   T = B^-1(phi) tau,

with u a horizontal unit direction (the rotors push along u against a disturbance along -u), F
the rejected force and tau_arm the arm's weight torque about the body origin (point masses of config ``arm:`` at the link midpoints and the end-effector). T is
affine in F, T = T0 + F t_u, so the largest F with every T_i in [T_min + m, T_max - m] is

    F_max(u) = min_i { (T_max - m - T0_i) / t_u,i  if t_u,i > 0;  (T_min + m - T0_i) / t_u,i  if t_u,i < 0 },

in closed form (no LP). ``lateral_authority`` returns the minimum over directions (a gust may come
from anywhere) and along a given one. ``preflight`` compares a disturbance envelope (wind +
gust peak with its turbulence, the plant's ``gust_turbulence``) against it at every joint
configuration the mission's arm targets visit, and says so when the envelope exceeds it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .model import AerialManipulator

#: The plant's default relative gust fluctuation (sim/plant.hpp ``gust_turbulence``).
GUST_TURBULENCE = 0.3


def arm_weight_torque(am: AerialManipulator, q, theta) -> np.ndarray:
    """World-frame torque [N m] of the arm's point masses (link midpoints, end-effector) about
    the body origin at pose q = [p; phi], joint angles theta."""
    arm = am.config["arm"]
    g = float(am.config["vehicle"]["gravity"])
    q = np.asarray(q, float)
    poses = am.body_poses(q, theta)
    pts = [poses[6][:3, 3], poses[7][:3, 3], am.eef_pose(q, theta)[:3, 3]]
    masses = [*arm["link_masses"], arm["eef_mass"]]
    tau = np.zeros(3)
    for r, mk in zip(pts, masses):
        tau += np.cross(r - q[:3], np.array([0.0, 0.0, -float(mk) * g]))
    return tau


def _force_limit(T0, t_u, lo, hi) -> float:
    f = np.inf
    for a, b in zip(T0, t_u):
        if b > 1e-12:
            f = min(f, (hi - a) / b)
        elif b < -1e-12:
            f = min(f, (lo - a) / b)
        elif not lo <= a <= hi:
            return -np.inf
    return float(f)


def lateral_authority(am: AerialManipulator, theta=(0.0, 0.0, 0.0), yaw: float = 0.0, mass_error: float = 0.0,
                      thrust_margin: float = 0.0, direction=None, n_dirs: int = 72) -> dict:
    """Largest horizontal force [N] the level vehicle rejects within [T_min + margin, T_max - margin]
    while carrying the arm's weight torque at theta (module doc). Returns min_N (worst direction),
    worst_dir_rad (world direction of the disturbance), along_N (a disturbance along `direction`, a
    world xy vector, when given), hover_thrusts_N."""
    v = am.config["vehicle"]
    lo, hi = float(v["thrust_min"]) + thrust_margin, float(v["thrust_max"]) - thrust_margin
    phi = np.array([0.0, 0.0, float(yaw)])
    q = np.r_[0.0, 0.0, 1.0, phi]
    tau_arm = arm_weight_torque(am, q, theta)
    # Generalized torque in Euler-angle coordinates: tau_phi = Q^T R^T tau_world (MATH.md 1), Q = I level.
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    w0 = np.r_[0.0, 0.0, am.mass * (1.0 + mass_error) * float(v["gravity"]), -(Rz.T @ tau_arm)]
    T0 = am.thrusts(phi, w0)

    def along(beta):  # a disturbance along beta: the rotors push along beta + pi
        t_u = am.thrusts(phi, -np.r_[np.cos(beta), np.sin(beta), 0.0, 0.0, 0.0, 0.0])
        return _force_limit(T0, t_u, lo, hi)

    betas = np.linspace(0.0, 2 * np.pi, int(n_dirs), endpoint=False)
    f = np.array([along(b) for b in betas])
    k = int(np.argmin(f))
    out = {"min_N": float(f[k]), "worst_dir_rad": float(betas[k]), "hover_thrusts_N": T0.tolist(),
           "arm_torque_Nm": tau_arm.tolist(), "along_N": None}
    if direction is not None:
        d = np.asarray(direction, float)[:2]
        if np.linalg.norm(d) > 0:
            out["along_N"] = along(float(np.arctan2(d[1], d[0])))
    return out


@dataclass
class Preflight:
    """The pre-flight verdict (``ok``: the envelope is inside what the level vehicle rejects)."""

    ok: bool
    disturbance_N: float          # worst horizontal force of the envelope (wind + gust (1 + turbulence))
    authority_N: float            # min over directions and mission arm configurations
    authority_along_N: float | None  # along the scenario's gust direction (None without a gust)
    thrust_margin_N: float
    worst_theta: list
    message: str

    def as_dict(self) -> dict:
        return asdict(self)


def preflight(am: AerialManipulator, thetas, wind=(0.0, 0.0, 0.0), gust_peak=(0.0, 0.0, 0.0),
              mass_error: float = 0.0, yaws=(0.0,), thrust_margin: float = 0.0,
              turbulence: float = GUST_TURBULENCE) -> Preflight:
    """Compare the disturbance envelope with the lateral authority at the mission's arm
    configurations `thetas` (an (n, 3) array; a few distinct ones suffice) and headings `yaws`.
    wind, gust_peak: world force vectors [N]; the gust's turbulence scales its peak by (1 + turbulence)."""
    wind, gust = np.asarray(wind, float), np.asarray(gust_peak, float)
    dist = float(np.linalg.norm(wind[:2]) + np.linalg.norm(gust[:2]) * (1.0 + turbulence))
    gdir = gust[:2] if np.linalg.norm(gust[:2]) > 0 else (wind[:2] if np.linalg.norm(wind[:2]) > 0 else None)
    worst, worst_th, along = np.inf, None, None
    th_set = np.unique(np.round(np.atleast_2d(np.asarray(thetas, float)), 2), axis=0)
    for th in th_set:
        for yaw in yaws:
            a = lateral_authority(am, th, yaw, mass_error, thrust_margin, gdir)
            if a["min_N"] < worst:
                worst, worst_th = a["min_N"], th.tolist()
            if a["along_N"] is not None:
                along = a["along_N"] if along is None else min(along, a["along_N"])
    ok = bool(dist <= worst)
    if ok:
        msg = (f"disturbance envelope {dist:.2f} N (wind + gust x {1 + turbulence:.1f}) within the level vehicle's "
               f"lateral authority {worst:.2f} N (worst direction, arm at {np.round(worst_th, 2).tolist()})")
    else:
        msg = (f"disturbance envelope {dist:.2f} N exceeds the level vehicle's lateral authority {worst:.2f} N "
               f"(worst direction, arm at {np.round(worst_th, 2).tolist()}"
               + (f"; {along:.2f} N along the gust" if along is not None else "")
               + "): it cannot be rejected level; if the rotors saturate, the controller stops and holds, "
                 "leaning into it")
    return Preflight(ok, dist, float(worst), along, float(thrust_margin), worst_th, msg)


#: What the barrier's observer-error bound covers when the scenario declares no disturbance (chosen,
#: not derived): the lumped acceleration's range [m/s^2], rate [m/s^3] and the DOB's error at reset
#: [m/s^2]. It stands for what every flight has without wind or gusts and the model does not
#: predict: the arm's reaction on the base beyond its point masses, the rotor lag, the mass error
#: times the commanded acceleration (5 % x 0.3 m/s^2), sensor noise through the observer. 0.15 m/s^2
#: is 0.5 N on the 3.5 kg vehicle; docs/controller.md "Barrier envelope" has the flights it was
#: checked on.
ENVELOPE_FLOOR = {"range": 0.15, "rate": 1.0, "initial": 0.05}

#: The plant's gust turbulence frequencies [Hz] (sim/plant.hpp): the rate bound's fluctuation term.
_GUST_FREQS_HZ = (0.7, 1.9, 4.3)


def barrier_envelope(am: AerialManipulator, plant: dict | None, floor: dict | None = None) -> dict:
    """The translational disturbance envelope of the HOCBF margin (SafetySettings
    disturbance_range_trans, disturbance_rate_trans, dob_initial_error_trans; MATH.md 11,
    docs/controller.md "Robust barrier") from a disturbance description in the plant's terms
    (the dict of _core.PlantConditions fields that mission.plant_scenario makes from a scenario's
    ``simulation:`` block, or a sweep's worst case): the one place the envelope is derived.

    With the fan gust f = P w(t) (1 + tau (three sines)/3) of the plant (sim/plant.hpp), the
    lumped acceleration a = f / m ranges over (1 + tau) P / m (range Delta) and changes at most
    at P ((1 + tau) pi / (2 t_rise) + tau 2 pi (0.7 + 1.9 + 4.3) / 3) / m (rate r: the cosine
    ramp's steepest slope plus the three sines'); the DOB starts converged on the hold force of
    the plant at rest without the wind, so its error at reset is |wind| / m (e0). Each gets
    the floor (ENVELOPE_FLOOR) added. The rotational axes are not derived (the arm's reaction and
    the inertia error; SafetySettings defaults)."""
    fl = {**ENVELOPE_FLOOR, **(floor or {})}
    p = plant or {}
    m = float(am.mass)
    P = float(p.get("gust_peak", 0.0))
    if P < 0 or not np.isfinite(P):
        raise ValueError(f"gust_peak = {P!r}: expected a finite force >= 0 [N]")
    rise = float(p.get("gust_rise", 0.5))
    tau = float(p.get("gust_turbulence", GUST_TURBULENCE))
    if not rise > 0:
        raise ValueError(f"gust_rise = {rise!r}: expected > 0 [s]")
    wind = float(np.linalg.norm(np.asarray(p.get("wind_force", [0.0, 0.0, 0.0]), float)))
    rate = P * ((1.0 + tau) * np.pi / (2.0 * rise) + tau * 2.0 * np.pi * sum(_GUST_FREQS_HZ) / 3.0) / m
    return {"disturbance_range_trans": float((1.0 + tau) * P / m + fl["range"]),
            "disturbance_rate_trans": float(rate + fl["rate"]),
            "dob_initial_error_trans": float(wind / m + fl["initial"])}


def _level_offset(sq, x0, n, h0: float, level: float) -> float:
    """Normal offset [m] from x0 (on the level set h = h0 of the obstacle's h = ln G, eq. 14,
    obstacle frame, n the unit outward normal there) to the level set h = level. h is exactly
    linear in ln(scale) along rays from the SQ's centre (G(lambda x) = lambda^(2/eps1) G(x)), so
    the level-h surface is the SQ scaled by exp(h eps1 / 2); the normal distance between two
    scaled copies at x0 is (lambda_level / lambda_0 - 1) (n . x0): exact on flat faces (boxes),
    first order in the curvature elsewhere. Positive: the level lies outward of x0."""
    e1 = float(sq.eps[0])
    return float((np.exp((level - h0) * e1 / 2.0) - 1.0) * float(n @ x0))


@dataclass
class BarrierPreflight:
    """Where the robust barrier will hold the robot off its timed targets (``barrier_preflight``)."""

    ok: bool                 # nowhere held off by more than `tolerance_m`
    blocked: bool            # somewhere squeezed from opposite sides: the vehicle cannot follow the plan
    standoff_m: float        # largest steady standoff the margin asks of any near pair along the targets
    max_shift_m: float       # largest shortfall of the targets' clearance below the standoff
    shift_at_s: float | None
    shift_pair: list | None  # [robot SQ index, obstacle index] of max_shift_m
    blocked_at_s: float | None
    blocked_pairs: list | None  # [[i, j], [i, j]] the two opposite pairs where it is blocked
    samples: int
    message: str

    def as_dict(self) -> dict:
        return asdict(self)


def barrier_preflight(am: AerialManipulator, safety: dict, t, q_t, theta_t, obstacles, stride_s: float = 0.25,
                      near_m: float = 0.3, tolerance_m: float = 0.05) -> BarrierPreflight:
    """Check the mission's timed targets (t, q_t, theta_t: (n,), (n, 6), (n, 3)) against the
    standoff that the robust HOCBF margin asks of every (robot SQ, obstacle) pair, from the model
    and the envelope `safety` (SafetySettings fields; missing ones take am.yaml's safety: section).

    At rest on a target the pair's row (eq. 21) reads alpha^2 h >= sigma with sigma =
    max(sigma_co, sum_i |(grad h A_DX,q)_i| kappa_i) (MATH.md 11; the e0 term has decayed), so the
    barrier keeps h >= h* = sigma / alpha^2: where the target's h is below h*, the vehicle stays
    off the target by the normal offset to the level h* (``_level_offset``: the SQ's scaling law,
    not a linearization of h). Evaluated every `stride_s` s on pairs whose
    bounding spheres are closer than `near_m` (the standoff stays below ~0.1 m on this vehicle),
    with the SQ kernel (``Superquadric.h`` / ``grad``) at the pair's critical proxy and kappa from
    ``_core.dob_error_gain`` (the controller's own error bound), not through the controller's
    step. The robot can give way to one side (it is shifted off the plan by the shortfall,
    ``max_shift_m``); it is ``blocked`` where two pairs with opposite
    normals (n_a . n_b < -0.5) both fall short by more than the other has to spare: there the
    rows cannot all hold at h*, they relax (soft rows, slack), and the certificate against the
    whole envelope is lost, though h >= 0 may still hold (the sweep's lab runs fly such passages
    safely). ``ok``: no shift above `tolerance_m` and not blocked."""
    from . import _core
    from .geometry import critical_proxy

    s = {f: am.config["safety"][f] for f in ("disturbance_rate_trans", "disturbance_range_trans",
                                             "disturbance_rate_rot", "disturbance_range_rot")}
    s.update({k: v for k, v in (safety or {}).items() if k in s})
    c = am.config["controller"]
    dt = 1.0 / float(c["rate_hz"])
    kap = []
    for ax, (r, D) in ((0, ("disturbance_rate_trans", "disturbance_range_trans")),
                       (3, ("disturbance_rate_rot", "disturbance_range_rot"))):
        kap.append(_core.dob_error_gain(float(c["dob_eps"][ax]), float(c["dob_a0"][ax]), float(c["dob_a1"][ax]),
                                  float(s[r]), float(s[D]), dt))
    kappa = np.r_[[kap[0]] * 3, [kap[1]] * 3]
    alpha, sigma_co = float(c["alpha_co"]), float(c["sigma_co"])
    link_l = np.asarray(am.config["arm"]["link_lengths"], float)
    robot = am.robot_superquadrics()
    r_rob = [float(np.linalg.norm(sq.a)) for sq in robot]
    r_obs = [float(np.linalg.norm(sq.a)) for sq, _ in obstacles]
    t = np.asarray(t, float)
    k_all = np.arange(0, len(t), max(1, int(round(stride_s / (t[1] - t[0])))) if len(t) > 1 else 1)
    standoff, worst = 0.0, (0.0, None, None)
    blocked = None
    for k in k_all:
        q, th = np.asarray(q_t[k], float), np.asarray(theta_t[k], float)
        poses = am.body_poses(q, th)
        Tw = np.eye(4)
        Tw[:3, :3], Tw[:3, 3] = _core.rotation_zyx(q[3:]), q[:3]
        near = []
        for i, sq in enumerate(robot):
            for j, (sq_j, pose_j) in enumerate(obstacles):
                pose_j = np.asarray(pose_j, float)
                gap = np.linalg.norm(poses[i][:3, 3] - pose_j[:3, 3]) - r_rob[i] - r_obs[j]
                if gap > near_m:  # the bounding spheres' gap is a lower bound on the distance
                    continue
                # The pair's h and its gradient at the critical proxy (eq. 13-14, 21), assembled
                # as in the controller's barrier rows (MATH.md 11), on C++ kinematics.
                pl = np.asarray(critical_proxy(sq, poses[i], sq_j, pose_j).point_local, float)
                if i < 6:
                    Tb = np.linalg.solve(Tw, poses[i])
                    frame, r_loc = "body", Tb[:3, :3] @ pl + Tb[:3, 3]
                else:
                    frame, r_loc = f"link{i - 5}", pl + np.array([link_l[i - 6] / 2, 0.0, 0.0])
                x, J, _ = am.point_jacobian(frame, r_loc, q, th)
                Rj, tj = pose_j[:3, :3], pose_j[:3, 3]
                dX = Rj.T @ (np.asarray(x) - tj)
                h, gx = float(sq_j.h(dX)), np.asarray(sq_j.grad(dX, of="h"), float)
                gn = float(np.linalg.norm(gx))
                if not gn > 0:
                    continue
                g = gx @ (Rj.T @ np.asarray(J))
                sigma = max(sigma_co, float(np.abs(g[:6]) @ kappa))
                h_req = sigma / alpha**2
                # The normal offsets to the levels h* and 0 (the surface) from the SQ's scaling
                # law: h grows faster than linearly off a box face (eps 0.1), and a first-order
                # (h* - h) / |grad h| misstates the offsets (lab's standoff: 0.064 m linearized,
                # 0.052 m exact; docs/controller.md).
                u = gx / gn
                s_req = _level_offset(sq_j, dX, u, float(h), h_req)
                standoff = max(standoff, s_req - _level_offset(sq_j, dX, u, float(h), 0.0))
                slack = -s_req  # [m]: < 0 = held off the target by that much
                n = Rj @ u
                near.append((slack, n, (i, j)))
                if -slack > worst[0]:
                    worst = (-slack, float(t[k]), [i, j])
        if blocked is None:
            for sa, na, pa in near:
                if sa >= 0:
                    continue
                for sb, nb, pb in near:
                    if pb != pa and float(na @ nb) < -0.5 and sa + sb < 0:
                        blocked = (float(t[k]), [list(pa), list(pb)])
                        break
                if blocked:
                    break
    shift, at, pair = worst
    ok = blocked is None and shift <= tolerance_m
    if blocked is not None:
        msg = (f"the robust barrier's standoff (up to {standoff:.3f} m under this disturbance envelope) cannot be kept "
               f"on both sides at t = {blocked[0]:.1f} s: robot SQ {blocked[1][0][0]} / obstacle {blocked[1][0][1]} and "
               f"robot SQ {blocked[1][1][0]} / obstacle {blocked[1][1][1]} squeeze it from opposite sides "
               "(a passage narrower than the robot plus the standoff on both sides): there the "
               + ("hard HOCBF rows can exclude each other (the step falls back to the thrust-only QP)"
                  if safety.get("barrier_hard") else "soft HOCBF rows relax")
               + " and the margin's certificate does not cover the whole envelope")
    elif shift > tolerance_m:
        msg = (f"the robust barrier will hold the robot up to {shift:.3f} m off the plan (t = {at:.1f} s, robot SQ "
               f"{pair[0]} / obstacle {pair[1]}; standoff up to {standoff:.3f} m under this disturbance envelope)")
    else:
        msg = (f"the plan keeps the robust barrier's standoff (up to {standoff:.3f} m) within {tolerance_m:.2f} m "
               f"everywhere (largest shortfall {shift:.3f} m)")
    return BarrierPreflight(bool(ok), blocked is not None, float(standoff), float(shift), at, pair,
                            None if blocked is None else blocked[0], None if blocked is None else blocked[1],
                            int(len(k_all)), msg)
