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

#: The plant's default relative gust fluctuation (simulator.hpp ``gust_turbulence``).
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
               + "): the controller cannot reject it level and will stop and hold, leaning into it")
    return Preflight(ok, dist, float(worst), along, float(thrust_margin), worst_th, msg)
