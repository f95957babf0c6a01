"""The mission end to end: plan, fly the safety-critical closed loop, check it, show it.

``run(scenario)`` plans the whole-body path (sec. 3), builds the targets of the paper's
object-picking experiment (sec. 6) around it, flies them with the C++ ``Controller::step`` on
the simulator plant with the scenario's model mismatch, wind, fan gust and noise (sec. 5) in ONE
call (``simulate_controlled``), then checks the flight independently and returns the logs and a
summary. ``sqam run`` is its CLI; ``sqam_tools.run`` is the same function.

Task sequence (sec. 6: "takes off and deploys the robot arm to its fully extended configuration,
... follows the generated trajectory, guides the end-effector through the ring affixed to the
target, ascends to grasp it, and returns to the initial position"), as phases of the log:

==========  ==========================================================================================
takeoff     vertical rise from ``start_drop`` m below h_t to h_t at the plan's start (x, y, psi), the
            arm stowed (theta = ``stowed``: link 2 folded back under the body in the horizontal
            plane, inside the propeller footprint). There is no ground model: the plant starts
            hovering at rest at the low point (chosen).
deploy      arm from the stowed pose to the plan's start joint angles (theta = 0 on the bundled
            scenarios), vehicle holding.
approach    the plan's q_t(t), theta_t(t) (eq. 11) with s(t) = t / T_d between two cosine speed
            ramps of ``ramp_s`` s (the target speed rises from and falls to zero; the middle is
            eq. 11's s = t / T_d exactly, so the phase lasts T_d + ramp_s).
insert      the end-effector pushed ``insert_depth`` m along the ring axis past the plan's end, so
            the end-effector passes through the ring's disc (the plan ends with it at the centre).
ascend      vertical rise of ``grasp_rise`` m with the end-effector in the ring (grasp).
withdraw    back out by ``insert_depth`` along the axis, keeping the raised altitude.
return      the plan reversed (s from 1 to 0, same ramps; the plan is collision-free, so is its
            reverse), the grasp rise blended out over the leg: it ends at the start hover pose.
hold        hold the start hover pose for ``settle`` s.
==========  ==========================================================================================

Every blend between phases is a minimum-jerk polynomial (10 x^3 - 15 x^4 + 6 x^5) or the cosine
ramp, so targets and their first two derivatives are continuous: the controller is not kicked.

Checks: ``min_distance_m`` by ``closest_points`` between the eight robot SQs at the logged true
(q, theta) and every obstacle SQ; ``ring_passed``: the logged end-effector path crosses the
ring's disc plane inside its radius (segment-plane intersection, :func:`ring_crossings`);
``returned``: the final position is within ``return_tolerance_m`` of the start hover point.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from .control import ROBOT_SQ_NAMES, simulate_controlled
from .model import AerialManipulator
from .scenario import Scenario, load_scenario

LOST_ERROR_M = 1.0   # [m] position error beyond which the flight counts as out of control (chosen)
LOST_TILT_RAD = 1.0  # [rad] |roll| or |pitch| beyond which it does (chosen; ~57 deg)
LOC_TARGET_ERROR_M = 0.5  # [m] SafetySettings.loc_target_error of the mission's flights (controller.hpp)
HOLD_RADIUS_M = 0.5  # [m] a stop counts as held safely when the vehicle stays this close to where it stopped (issue 13)

#: HoldReason codes of the controller's log (controller.hpp), by value.
HOLD_REASONS = ("none", "thrust_saturation", "tracking_error", "tilt", "requested", "blocked")

#: Wall-clock fields of the summary (differ between two otherwise identical runs).
TIMING_FIELDS = ("controller_step_ns", "simulation_wall_s", "planning_time_s", "check_wall_s", "approach_timing_s")


class PreflightRefused(ValueError):
    """mission.run(refuse_blocked=True) would not fly: the pre-flight check found a passage where
    the robust standoff cannot be kept on both sides (``report``: envelope.BarrierPreflight as a dict)."""

    def __init__(self, message: str, report: dict):
        super().__init__(message)
        self.report = report


@dataclass
class MissionOptions:
    """The task sequence's free parameters (the paper gives none of them; all chosen)."""

    start_drop: float = 0.5        # [m] take-off starts this far below h_t
    takeoff_s: float = 5.0         # [s] take-off rise
    stowed: tuple = (0.0, 0.0, 2.4)  # [rad] arm pose during take-off (link 2 folded back, 137.5 deg)
    deploy_s: float = 3.0          # [s] stowed -> plan start joint angles
    ramp_s: float = 2.0            # [s] cosine speed ramps at both ends of the approach / return legs
    insert_depth: float = 0.04     # [m] end-effector travel past the ring centre along its axis
    insert_s: float = 2.0          # [s] insert and withdraw durations
    grasp_rise: float = 0.03       # [m] ascent with the end-effector in the ring (< ring radius 0.06)
    ascend_s: float = 2.0          # [s]
    return_s: float | None = None  # [s] T_d of the return leg (None: the scenario's T_d)
    return_tolerance_m: float = 0.10  # [m] 'returned': final position error below this
    # Time governor of the targets (controlled_loop.hpp): their clock slows while the vehicle is
    # more than governor_full_m from its target and stops at governor_stop_m, so a gust or the
    # barrier makes the mission wait instead of leaving the vehicle behind a target that runs on
    # (which then asks for the plan's lateral and yaw motion at the wrong place along the path).
    governor: bool = True
    governor_full_m: float = 0.05  # [m] full rate at or below (the 5 cm tracking bar of issue 13)
    governor_stop_m: float = 0.25  # [m] stopped at or above (half the supervisor's loc_target_error)
    governor_extra_s: float = 60.0  # [s] the flight may last this much longer than the timed mission

    def validate(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "stowed":
                a = np.asarray(v, float)
                if a.shape != (3,) or not np.all(np.isfinite(a)):
                    raise ValueError(f"mission.stowed = {v!r}: expected 3 finite joint angles [rad]")
                continue
            if v is None and f.name == "return_s":
                continue
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"mission.{f.name} = {v!r}: expected a finite number >= 0")
        for name in ("takeoff_s", "deploy_s", "insert_s", "ascend_s", "return_tolerance_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"mission.{name} = {getattr(self, name)!r}: must be > 0")
        if self.return_s is not None and self.return_s <= 0:
            raise ValueError(f"mission.return_s = {self.return_s!r}: must be > 0")
        if not isinstance(self.governor, bool):
            raise ValueError(f"mission.governor = {self.governor!r}: expected true or false")
        if not self.governor_stop_m > self.governor_full_m:
            raise ValueError(f"mission.governor_stop_m = {self.governor_stop_m!r}: must be > governor_full_m "
                             f"({self.governor_full_m!r})")


def mission_options(d: dict | MissionOptions | None) -> MissionOptions:
    if isinstance(d, MissionOptions):
        o = d
    else:
        known = {f.name for f in fields(MissionOptions)}
        for k in (d or {}):
            if k not in known:
                raise ValueError(f"mission: unknown option {k!r} (expected one of {', '.join(sorted(known))})")
        o = MissionOptions(**(d or {}))
    o.validate()
    return o


@dataclass
class MissionResult:
    scenario: Scenario
    plan: object
    log: dict
    summary: dict
    obstacles: list = field(default_factory=list)
    phases: list = field(default_factory=list)
    eef: np.ndarray | None = None       # (N, 3) logged end-effector positions (every eef_every samples)
    eef_t: np.ndarray | None = None
    options: MissionOptions | None = None
    targets: "MissionTargets | None" = None   # the timed targets flown (velocities, timing info)


def plant_scenario(sc: Scenario, seed: int = 1) -> dict:
    """The scenario's simulation block as the plant's Scenario fields."""
    s = sc.simulation
    out = {
        "mass_error": float(s.mass_error),
        "inertia_error": [float(s.inertia_error)] * 3,
        "wind_force": [float(v) for v in s.wind],
        "noise_position": float(s.position_noise_std),
        "noise_attitude": float(s.attitude_noise_std),
        "seed": int(seed),
    }
    if s.measurement_delay > 0:  # sensor latency (simulator.hpp: a ring buffer of measurements)
        out["measurement_delay"] = float(s.measurement_delay)
    if s.gust is not None:
        peak = np.asarray(s.gust.peak, float)
        mag = float(np.linalg.norm(peak))
        if mag > 0:
            out.update(gust_peak=mag, gust_direction=(peak / mag).tolist(), gust_start=float(s.gust.start),
                       gust_duration=float(s.gust.duration))
    return out


def _percentiles(x) -> dict:
    x = np.asarray(x, float)
    return {"p50": float(np.percentile(x, 50)), "p90": float(np.percentile(x, 90)),
            "p99": float(np.percentile(x, 99)), "max": float(np.max(x))}


# -- targets -----------------------------------------------------------------------------------

def min_jerk(x):
    """Minimum-jerk blend 10 x^3 - 15 x^4 + 6 x^5 on [0, 1] (clipped): zero rate and acceleration at both ends."""
    x = np.clip(np.asarray(x, float), 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def ramped_progress(tau, T_d: float, ramp: float):
    """Path parameter s(tau) of a leg lasting T_d + ramp: ds/dtau rises from 0 to 1 / T_d as
    (1 - cos(pi tau / ramp)) / 2 over `ramp` s, stays at 1 / T_d (eq. 11's s = t / T_d) and falls
    back symmetrically; s goes from 0 to 1, C2 in tau."""
    tau = np.asarray(tau, float)
    T = T_d + ramp
    if ramp <= 0.0:
        return np.clip(tau / T_d, 0.0, 1.0)
    if ramp > T_d:
        raise ValueError(f"mission.ramp_s = {ramp!r} must not exceed the leg's T_d = {T_d!r}")

    def up(x):  # integral of the ramp from 0 to x, x in [0, ramp]
        return 0.5 * x - ramp / (2.0 * np.pi) * np.sin(np.pi * x / ramp)

    tc = np.clip(tau, 0.0, T)
    s = np.where(tc < ramp, up(np.minimum(tc, ramp)),
                 np.where(tc <= T - ramp, 0.5 * ramp + (tc - ramp), T_d - up(np.clip(T - tc, 0.0, ramp))))
    return np.clip(s / T_d, 0.0, 1.0)


def _insert_direction(sc: Scenario, plan) -> np.ndarray:
    """Unit horizontal direction the end-effector passes the ring in: the ring axis, signed along
    the plan's final end-effector heading (the plan's heading without a ring)."""
    h = float(plan.eef[-1, 2])
    if sc.ring is None:
        return np.array([np.cos(h), np.sin(h), 0.0])
    a = float(sc.ring.axis_yaw)
    d = np.array([np.cos(a), np.sin(a), 0.0])
    return d if np.cos(h - a) >= 0.0 else -d


@dataclass
class MissionTargets:
    """Sampled targets of the task sequence at t_k = k dt, with their velocities and
    accelerations from the timing (analytic: the legs' blends and the path's derivatives times
    s_dot, s_ddot; sqam_tools.timing), the phases and how the path was timed."""

    t: np.ndarray            # (n,) [s]
    q: np.ndarray            # (n, 6) q_t
    theta: np.ndarray        # (n, 3) theta_t
    q_dot: np.ndarray        # (n, 6)
    theta_dot: np.ndarray    # (n, 3)
    q_ddot: np.ndarray       # (n, 6)
    theta_ddot: np.ndarray   # (n, 3)
    phases: list             # [{'name', 't0', 't1'}]
    timing: str              # 'feasible' or 'paper'
    info: dict               # the approach's timing (TOPP-RA time, duration), leg durations

    def __iter__(self):  # t, q_t, theta_t, phases = mission_targets(...) as before
        return iter((self.t, self.q, self.theta, self.phases))

    @property
    def xi(self):
        return np.c_[self.q, self.theta], np.c_[self.q_dot, self.theta_dot], np.c_[self.q_ddot, self.theta_ddot]


def _blend(xi0, dxi, T):
    """Minimum-jerk blend xi0 -> xi0 + dxi over T s, with its rate and acceleration (analytic)."""
    xi0, dxi = np.asarray(xi0, float), np.asarray(dxi, float)

    def f(tau):
        x = np.clip(np.asarray(tau, float) / T, 0.0, 1.0)[:, None]
        w = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
        w1 = 30.0 * x * x * (1.0 - x) ** 2 / T
        w2 = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (T * T)
        return xi0 + w * dxi, w1 * dxi, w2 * dxi

    return f


def _blend_duration(dxi, T, lim) -> float:
    """The shortest duration >= T of a minimum-jerk blend of dxi within the timing limits (peak
    rate 1.875 d / T, peak acceleration 10 / sqrt(3) d / T^2 for a displacement d)."""
    d = np.abs(np.asarray(dxi, float))
    pairs = [(float(np.hypot(d[0], d[1])), lim.base_speed_max, lim.base_acceleration_max),
             (float(d[2]), lim.vertical_speed_max, lim.vertical_acceleration_max),
             (float(d[5]), lim.yaw_rate_max, lim.yaw_acceleration_max)]
    pairs += [(float(d[6 + j]), lim.joint_speed_max[j], lim.joint_acceleration_max[j]) for j in range(3)]
    out = float(T)
    for dist, v, a in pairs:
        out = max(out, 1.875 * dist / v, math.sqrt(10.0 / math.sqrt(3.0) * dist / a))
    return out


def mission_targets(plan, sc: Scenario, opts: MissionOptions, dt: float, settle: float, timing: str = "paper",
                    am: AerialManipulator | None = None) -> MissionTargets:
    """Targets of the task sequence (see the module doc) as :class:`MissionTargets`.

    timing 'paper': the approach is eq. 11's s = t / T_d between cosine ramps on the plan's
    samples joined linearly (Plan.targets), the other legs last what `opts` says. 'feasible':
    the approach is the TOPP-RA timing of the spline through the plan's samples within the robot
    file's ``timing:`` limits (sqam_tools.timing), the return its time reversal, and every other
    leg is stretched (never shortened) until its blend keeps the same limits; `am` is the model
    (default: the scenario's robot)."""
    from . import timing as tm

    if timing not in tm.TIMINGS:
        raise ValueError(f"timing = {timing!r} must be one of {', '.join(tm.TIMINGS)}")
    am = am or AerialManipulator(sc.robot)
    T_d = float(plan.duration)
    T_r = float(opts.return_s if opts.return_s is not None else T_d)
    info: dict = {"timing": timing}
    if timing == "paper":
        path = tm.WholeBodyPath.from_plan(plan, "linear")
        go, back = tm.RampedProgress(T_d, opts.ramp_s), tm.Reversed(tm.RampedProgress(T_r, opts.ramp_s))
        lim = None
    else:
        lim = tm.TimingLimits.from_config(am.config)
        path = tm.WholeBodyPath.from_plan(plan, "cubic", lim)
        obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
        res = tm.time_path(am, path, lim, clearance=tm.path_clearance(am, path, obstacles) if obstacles else None)
        go, back = res.progress, tm.Reversed(res.progress)
        info.update({f"approach_{k}": v for k, v in res.info.items()})
    xi_start, xi_end = path(0.0)[0], path(1.0)[0]
    stowed = np.asarray(opts.stowed, float)
    d_ins = np.r_[_insert_direction(sc, plan) * opts.insert_depth, np.zeros(6)]
    rise = np.r_[0.0, 0.0, opts.grasp_rise, np.zeros(6)]
    drop = np.r_[0.0, 0.0, -opts.start_drop, np.zeros(6)]
    xi_low = xi_start + drop
    xi_low[6:] = stowed
    xi_deployed = xi_start.copy()
    xi_stowed = xi_start.copy()
    xi_stowed[6:] = stowed

    def dur(dxi, T):
        return float(T) if lim is None else _blend_duration(dxi, T, lim)

    def along(prog):
        return lambda tau: tm.sample(path, prog, tau)

    T_back = back.duration

    def ret(tau):
        xi, xd, xdd = tm.sample(path, back, tau)
        x = np.clip(np.asarray(tau, float) / T_back, 0.0, 1.0)
        xi[:, 2] += opts.grasp_rise * (1.0 - min_jerk(x))   # the grasp rise blended out over the leg
        xd[:, 2] -= opts.grasp_rise * 30.0 * x * x * (1.0 - x) ** 2 / T_back
        xdd[:, 2] -= opts.grasp_rise * 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / T_back ** 2
        return xi, xd, xdd

    def hold(xi):
        return lambda tau: (np.tile(xi, (len(tau), 1)), np.zeros((len(tau), 9)), np.zeros((len(tau), 9)))

    blends = [("takeoff", xi_low, xi_stowed - xi_low, opts.takeoff_s),
              ("deploy", xi_stowed, xi_deployed - xi_stowed, opts.deploy_s),
              ("insert", xi_end, d_ins, opts.insert_s),
              ("ascend", xi_end + d_ins, rise, opts.ascend_s),
              ("withdraw", xi_end + d_ins + rise, -d_ins, opts.insert_s)]
    legs_b = {name: (dur(dx, T), _blend(x0, dx, dur(dx, T))) for name, x0, dx, T in blends}
    legs = [("takeoff", *legs_b["takeoff"]), ("deploy", *legs_b["deploy"]),
            ("approach", go.duration, along(go)), ("insert", *legs_b["insert"]), ("ascend", *legs_b["ascend"]),
            ("withdraw", *legs_b["withdraw"]), ("return", T_back, ret),
            ("hold", max(float(settle), dt), hold(xi_start))]
    info["leg_durations_s"] = {name: float(d) for name, d, _ in legs}
    total = sum(d for _, d, _ in legs)
    n = int(round(total / dt))
    t = np.arange(n) * dt
    X, Xd, Xdd = np.empty((n, 9)), np.empty((n, 9)), np.empty((n, 9))
    phases = []
    t0 = 0.0
    for k, (name, d, f) in enumerate(legs):
        t1 = t0 + d
        sel = (t >= t0 - 1e-9) & ((t < t1 - 1e-9) | (k == len(legs) - 1))
        if sel.any():
            X[sel], Xd[sel], Xdd[sel] = f(t[sel] - t0)
        phases.append({"name": name, "t0": float(t0), "t1": float(min(t1, n * dt))})
        t0 = t1
    return MissionTargets(t, X[:, :6], X[:, 6:], Xd[:, :6], Xd[:, 6:], Xdd[:, :6], Xdd[:, 6:], phases, timing, info)


# -- checks ------------------------------------------------------------------------------------

def ring_crossings(points, center, radius, axis_yaw) -> dict:
    """Where a polyline crosses the ring's disc (plane through `center` normal to the horizontal
    axis at `axis_yaw`): each segment whose endpoints lie on opposite sides of the plane is cut at
    the plane (linear interpolation) and the cut's distance from the centre is compared with the
    radius. Returns passed (some cut inside the radius), the cuts' radial distances and sample
    indices, and the closest approach of any cut."""
    P = np.asarray(points, float)
    c = np.asarray(center, float)
    n = np.array([np.cos(axis_yaw), np.sin(axis_yaw), 0.0])
    s = (P - c) @ n
    k = np.nonzero(np.sign(s[:-1]) * np.sign(s[1:]) < 0)[0]
    if len(k) == 0:
        return {"passed": False, "crossings": 0, "radial_m": [], "index": [], "min_radial_m": float("inf")}
    w = s[k] / (s[k] - s[k + 1])
    cut = P[k] + w[:, None] * (P[k + 1] - P[k])
    r = np.linalg.norm(cut - c, axis=1)
    return {"passed": bool(np.any(r < radius)), "crossings": int(len(k)), "radial_m": r.tolist(),
            "index": k.tolist(), "min_radial_m": float(r.min())}


def eef_positions(am: AerialManipulator, q, theta, every: int = 1) -> np.ndarray:
    """(N, 3) end-effector positions at the logged (q, theta), every `every` samples."""
    return np.array([am.eef_pose(q[k], theta[k])[:3, 3] for k in range(0, len(q), every)])


# -- the run -----------------------------------------------------------------------------------

def run(scenario, settle: float = 5.0, safety: dict | None = None, seed: int = 1,
        check_every: int = 20, progress=None, use_dob: bool = True, mission: dict | MissionOptions | None = None,
        eef_every: int = 5, disturbance: dict | None = None, timing: str | None = None,
        envelope: dict | None = None, refuse_blocked: bool = False) -> MissionResult:
    """Plan and fly `scenario` (bundled name, path, dict or Scenario) through the task sequence.

    settle: hold at the end [s]. safety: _core.SafetySettings fields (e.g. {'barrier_enabled':
    False} drops the HOCBF rows). use_dob: False runs the outer loop without the disturbance
    observer. mission: MissionOptions fields. check_every / eef_every: sample strides of the
    independent collision check and of the end-effector path. disturbance: _core.Scenario
    fields that override the scenario's (e.g. {'gust_start': 38.0} moves the fan gust).
    timing: 'feasible' or 'paper' (default: the scenario's ``timing``, itself 'feasible' by
    default; :func:`mission_targets`). envelope: the disturbance the barrier is sized for, in the
    plant's terms (gust_peak, gust_rise, gust_turbulence, wind_force; a sweep passes its ranges'
    worst case); default: the flown plant's (the scenario's ``simulation:`` block with the
    `disturbance` overrides). The HOCBF margin's translational envelope comes from it
    (:func:`sqam_tools.envelope.barrier_envelope`) unless `safety` sets those fields itself.
    refuse_blocked: raise :class:`PreflightRefused` instead of flying when the pre-flight check
    (:func:`sqam_tools.envelope.barrier_preflight`) finds a passage where the robust standoff
    cannot be kept on both sides under this envelope (default False: fly with the warning; the
    soft rows relax there, the governor and the supervisor handle a vehicle held off its plan).

    The phases, in order: :func:`_prepare_run` (plan, targets, plant, barrier settings),
    :func:`_preflight_run` (the pre-flight checks), :func:`_fly_run` (the closed loop in one C++
    call), :func:`_check_run` (the independent clearance check) and :func:`_summarize_run`.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    opts = mission_options(mission)
    if not np.isfinite(settle) or settle < 0:
        raise ValueError(f"settle = {settle!r}: expected a finite number >= 0 [s]")
    say = progress or (lambda msg: None)
    r = _prepare_run(sc, opts, settle, safety, seed, disturbance, timing, envelope, say)
    _preflight_run(r, refuse_blocked, say)
    _fly_run(r, use_dob, say)
    _check_run(r, check_every, eef_every)
    summary = _summarize_run(r, seed, use_dob, disturbance, check_every)
    log = r.log
    log["clearance_t"] = np.asarray(log["t"])[r.c_idx]
    log["clearance_m"] = r.c_dist
    return MissionResult(sc, r.plan, log, summary, r.obstacles, r.phases, r.eef, r.eef_t, opts, r.targets)


@dataclass
class _Run:
    """What the phases of :func:`run` hand each other (filled in as they go)."""
    sc: Scenario
    opts: MissionOptions
    plan: object
    am: AerialManipulator
    dt: float
    targets: MissionTargets
    obstacles: list            # the scene's obstacles [(Superquadric, 4x4)]: planner, timing, checks
    ctrl_obstacles: list       # the controller's view (barrier_obstacles)
    plant: dict                # the plant's Scenario fields
    safety: dict               # SafetySettings fields of the flight
    env_info: dict             # the barrier envelope (barrier_safety)
    pre: object = None         # envelope.Preflight
    pre_b: object = None       # envelope.BarrierPreflight, None without the HOCBF rows
    log: dict | None = None
    sim_wall: float = 0.0
    c_idx: np.ndarray | None = None
    c_dist: np.ndarray | None = None
    c_pair: np.ndarray | None = None
    eef: np.ndarray | None = None
    eef_t: np.ndarray | None = None
    check_wall: float = 0.0

    @property
    def phases(self):
        return self.targets.phases


def _prepare_run(sc, opts, settle, safety, seed, disturbance, timing, envelope, say) -> _Run:
    """Plan the scene, time the mission's targets, and size the barrier for the plant."""
    from .planner import plan as make_plan

    say(f"planning {sc.name} ...")
    p = make_plan(sc)
    am = AerialManipulator(sc.robot)
    dt = 1.0 / float(am.config["controller"]["rate_hz"])
    timing = sc.timing if timing is None else timing
    tg = mission_targets(p, sc, opts, dt, settle, timing, am)
    obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    # the controller's (and its pre-flight model's) view: long thin SQs as pieces (barrier_obstacles)
    ctrl_obstacles = barrier_obstacles(sc, float(am.config["barrier"]["obstacle_max_aspect"]))
    plant = {**plant_scenario(sc, seed), **(disturbance or {})}
    safety, env_info = barrier_safety(am, plant if envelope is None else envelope, safety)
    # the targets are a timed trajectory: held off it by more than this, the controller stops ('blocked')
    if not math.isfinite(am.config["safety"]["loc_target_error"]):  # am.yaml's safety: sets none
        safety.setdefault("loc_target_error", LOC_TARGET_ERROR_M)
    return _Run(sc, opts, p, am, dt, tg, obstacles, ctrl_obstacles, plant, safety, env_info)


def _preflight_run(r: _Run, refuse_blocked: bool, say) -> None:
    """The pre-flight checks (thrust authority; the barrier's standoff along the targets)."""
    from .envelope import barrier_preflight

    t, q_t, theta_t, phases = r.targets
    r.pre = preflight_check(r.am, r.sc, theta_t, r.plant)
    say(("pre-flight: " if r.pre.ok else "PRE-FLIGHT WARNING: ") + r.pre.message)
    r.pre_b = barrier_preflight(r.am, r.safety, t, q_t, theta_t, r.ctrl_obstacles) \
        if r.safety.get("barrier_enabled", True) else None
    if r.pre_b is not None:
        say(("pre-flight: " if r.pre_b.ok else "PRE-FLIGHT WARNING: ") + r.pre_b.message)
        if r.pre_b.blocked and refuse_blocked:
            raise PreflightRefused(f"{r.sc.name}: refused before flight: {r.pre_b.message}", r.pre_b.as_dict())
    say("phases: " + ", ".join(f"{ph['name']} {ph['t0']:.0f}-{ph['t1']:.0f} s" for ph in phases))


def _fly_run(r: _Run, use_dob: bool, say) -> None:
    """The closed loop (controller + plant) over the timed targets, in one C++ call."""
    tg, opts, dt = r.targets, r.opts, r.dt
    duration = len(tg.t) * dt
    say(f"flying {duration:.0f} s of closed loop at {1 / dt:.0f} Hz in one C++ call ...")
    t0 = time.perf_counter()
    # feed-forward (issue 13 item 3): the targets' analytic rates and accelerations from the timing
    r.log = simulate_controlled(r.am, duration=duration, q_t=tg.q, theta_t=tg.theta, obstacles=r.ctrl_obstacles,
                                scenario=r.plant, safety=r.safety, use_dob=use_dob,
                                q_dot_t=tg.q_dot, q_ddot_t=tg.q_ddot, theta_dot_t=tg.theta_dot,
                                theta_ddot_t=tg.theta_ddot,
                                governor=(opts.governor_full_m, opts.governor_stop_m, opts.governor_extra_s)
                                if opts.governor else None)
    r.sim_wall = time.perf_counter() - t0
    say(f"  {duration:.0f} s simulated in {r.sim_wall:.2f} s; checking the flight independently ...")


def _check_run(r: _Run, check_every: int, eef_every: int) -> None:
    """The independent check of the flight: clearance of the logged poses, end-effector path."""
    t1 = time.perf_counter()
    r.c_idx, r.c_dist, r.c_pair = clearance_history(r.am, r.log, r.obstacles, every=check_every)
    q, theta = np.asarray(r.log["q"]), np.asarray(r.log["theta"])
    r.eef = eef_positions(r.am, q, theta, eef_every)
    r.eef_t = np.asarray(r.log["t"])[::eef_every]
    r.check_wall = time.perf_counter() - t1


def _lost_control_at(log: dict, q, track, hold: dict):
    """Loss of control (chosen bounds): position error above LOST_ERROR_M or roll / pitch above
    LOST_TILT_RAD; the first time it happens, or None. After the controller stopped and held
    (supervisor), the error is taken against the held pose, not the mission's targets."""
    err_eff = track.copy()
    if hold["stopped"]:
        k0 = hold["index"]
        err_eff[k0:] = np.linalg.norm(q[k0:, :3] - np.asarray(hold["position"]), axis=1)
    lost = (err_eff > LOST_ERROR_M) | np.any(np.abs(q[:, 3:5]) > LOST_TILT_RAD, axis=1) | ~np.isfinite(track)
    return float(log["t"][int(np.argmax(lost))]) if lost.any() else None


def _summarize_run(r: _Run, seed: int, use_dob: bool, disturbance, check_every: int) -> dict:
    """The mission summary (module doc: the outcome, the flight's figures, the checks)."""
    from . import _core

    sc, log, opts, safety, p, dt = r.sc, r.log, r.opts, r.safety, r.plan, r.dt
    c_idx, c_dist, c_pair = r.c_idx, r.c_dist, r.c_pair
    worst = int(np.argmin(c_dist)) if len(c_dist) else -1
    solved_pair = worst >= 0 and c_pair[worst, 0] >= 0  # else the minimum is a culled pair's lower bound
    q = np.asarray(log["q"])
    T = np.asarray(log["T"])
    q_t = np.asarray(log["q_t"])  # the targets as flown (at the governor's time)
    track = np.linalg.norm(q[:, :3] - q_t[:, :3], axis=1)
    statuses = sorted({str(_core.Status(int(v))) for v in np.unique(np.asarray(log["status"]))})
    vehicle = r.am.config["vehicle"]
    home = q_t[-1, :3]
    ret_err = float(np.linalg.norm(q[-1, :3] - home))
    ring = None
    if sc.ring is not None:
        ring = ring_crossings(r.eef, sc.ring.center, sc.ring.radius, sc.ring.axis_yaw)
    finite = bool(np.all(np.isfinite(q)) and np.all(np.isfinite(T)))
    hold = hold_report(log, c_idx, c_dist)
    lost_at = _lost_control_at(log, q, track, hold)
    summary = {
        "scenario": sc.name,
        "seed": int(seed),
        "ablation": {"hocbf": bool((safety or {}).get("barrier_enabled", True)), "dob": bool(use_dob)},
        "disturbance_overrides": dict(disturbance or {}),
        "barrier_envelope": r.env_info,
        "min_h": float(np.min(log["h_min"])),
        "thrust_min_N": float(T.min()),
        "thrust_max_N": float(T.max()),
        "thrust_limits_N": [float(vehicle["thrust_min"]), float(vehicle["thrust_max"])],
        "min_distance_m": float(c_dist[worst]) if worst >= 0 else float("inf"),
        "min_distance_where": {"t": float(log["t"][c_idx[worst]]) if worst >= 0 else None,
                               "robot_sq": ROBOT_SQ_NAMES[c_pair[worst, 0]] if solved_pair else None,
                               "obstacle": sc.obstacles[c_pair[worst, 1]].name if solved_pair else None},
        "min_distance_check": "closest_points between the 8 logged robot SQ poses and every obstacle SQ, "
                              f"every {check_every} control periods",
        "ring_passed": bool(ring["passed"]) if ring is not None else None,
        "ring_min_radial_m": ring["min_radial_m"] if ring is not None else None,
        "ring_radius_m": float(sc.ring.radius) if sc.ring is not None else None,
        "returned": bool(finite and ret_err <= opts.return_tolerance_m),
        "return_error_m": ret_err,
        "return_tolerance_m": float(opts.return_tolerance_m),
        "max_tracking_error_m": float(track.max()),
        "rms_tracking_error_m": float(np.sqrt(np.mean(track ** 2))),
        "final_position_error_m": float(track[-1]),
        "governor": governor_report(log, r.targets, opts),
        "control_lost_at_s": lost_at,
        "stopped": hold["stopped"],
        "hold": {k: v for k, v in hold.items() if k != "index"},
        "preflight": r.pre.as_dict(),
        "preflight_barrier": r.pre_b.as_dict() if r.pre_b is not None else None,
        "statuses_seen": statuses,
        "phases": r.phases,
        "controller_step_ns": _percentiles(np.asarray(log["timing_ns"])[:, -1]),
        "simulated_s": float(len(log["t"]) * dt),
        "simulation_wall_s": float(r.sim_wall),
        "check_wall_s": float(r.check_wall),
        "planning_time_s": float(p.metrics["planning_time_s"]),
        "plan_min_distance_m": float(p.metrics["min_distance_m"]),
        "plan_reached": bool(p.metrics["reached"]),
        "mission_options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()},
        **timing_summary(r.am, r.targets, log),
    }
    summary["safe"] = bool(finite and lost_at is None and summary["min_h"] > 0 and summary["min_distance_m"] > 0
                           and summary["thrust_min_N"] >= vehicle["thrust_min"] - 1e-9
                           and summary["thrust_max_N"] <= vehicle["thrust_max"] + 1e-9)
    summary["task_completed"] = bool(summary["safe"] and not hold["stopped"] and summary["returned"]
                                     and summary["ring_passed"] is not False)
    return summary


def barrier_obstacles(sc: Scenario, max_aspect: float) -> list:
    """The scene's obstacles as the controller's HOCBF sees them: [(Superquadric, 4x4 pose)], each
    obstacle as :func:`sqam_tools.geometry.barrier_pieces` gives it (long thin box-like SQs as
    three pieces whose union contains the obstacle; robot file ``barrier.obstacle_max_aspect``).
    The planner, the timing and the independent checks keep the scene's own obstacles. Raises
    ValueError when the pieces exceed the controller's capacity (_core.MAX_OBSTACLES)."""
    from . import _core
    from .geometry import Superquadric, barrier_pieces

    out = []
    for o in sc.obstacles:
        T = o.pose3()
        for a, c in barrier_pieces(o.a, o.eps, max_aspect):
            P = T.copy()
            P[:3, 3] = T[:3, :3] @ c + T[:3, 3]
            out.append((Superquadric(a, o.eps), P))
    cap = int(_core.MAX_OBSTACLES)
    if len(out) > cap:
        raise ValueError(f"{sc.name}: {len(sc.obstacles)} obstacles give {len(out)} barrier SQs with "
                         f"barrier.obstacle_max_aspect = {max_aspect!r}, more than the controller's {cap}")
    return out


def timing_summary(am: AerialManipulator, tg: MissionTargets, log: dict, stride_s: float = 0.02) -> dict:
    """Summary fields of the timing (issue 13 item 6): the mission duration and timing used, the
    peaks of the timed plan (base speed, yaw rate, joint speed) and of the flight, the min thrust
    margin to either vehicle limit of the timed plan (its thrusts from the model rows of
    sqam_tools.timing, sampled every `stride_s` s) and of the flight."""
    from . import timing as tm

    v = am.config["vehicle"]
    lo, hi = float(v["thrust_min"]), float(v["thrust_max"])
    dt = float(tg.t[1] - tg.t[0]) if len(tg.t) > 1 else 1.0
    k = np.arange(0, len(tg.t), max(1, int(round(stride_s / dt))))
    xi, xd, xdd = (x[k] for x in tg.xi)
    T_plan = tm.thrusts_along(am, xi, xd, xdd)
    T = np.asarray(log["T"])
    qd, thd = np.asarray(log["q_dot"]), np.asarray(log["theta_dot"])
    return {
        "timing": tg.timing,
        "mission_duration_s": float(len(tg.t) * dt),
        "leg_durations_s": tg.info["leg_durations_s"],
        "approach_timing_s": tg.info.get("approach_total_s"),
        "plan_peak_base_speed_mps": float(np.hypot(tg.q_dot[:, 0], tg.q_dot[:, 1]).max()),
        "plan_peak_yaw_rate_radps": float(np.abs(tg.q_dot[:, 5]).max()),
        "plan_peak_joint_speed_radps": float(np.abs(tg.theta_dot).max()),
        "plan_thrust_margin_N": float(min(T_plan.min() - lo, hi - T_plan.max())),
        "flight_peak_base_speed_mps": float(np.hypot(qd[:, 0], qd[:, 1]).max()),
        "flight_peak_yaw_rate_radps": float(np.abs(qd[:, 5]).max()),
        "flight_peak_joint_speed_radps": float(np.abs(thd).max()),
        "flight_thrust_margin_N": float(min(T.min() - lo, hi - T.max())),
    }


def governor_report(log: dict, tg: MissionTargets, opts: MissionOptions) -> dict:
    """How much the targets' time governor held the mission back: the flight's extra duration,
    the largest lag of the governed time behind the clock, the time it spent stopped and whether
    the timed mission was finished (the governed time reached its last target)."""
    if "target_time" not in log:
        return {"enabled": False}
    t, tau = np.asarray(log["t"]), np.asarray(log["target_time"])
    dt = float(tg.t[1] - tg.t[0]) if len(tg.t) > 1 else 1.0
    rate = np.diff(tau, append=tau[-1] + dt) / dt
    return {"enabled": True, "error_full_m": float(opts.governor_full_m), "error_stop_m": float(opts.governor_stop_m),
            "extra_s": float(len(t) * dt - len(tg.t) * dt), "max_lag_s": float(np.max(t - tau)),
            "stopped_s": float(np.sum(rate < 1e-9) * dt), "slowed_s": float(np.sum(rate < 1.0 - 1e-9) * dt),
            "finished": bool(tau[-1] >= tg.t[-1] - 1e-9)}


def barrier_safety(am: AerialManipulator, envelope: dict, safety: dict | None) -> tuple[dict, dict]:
    """(the SafetySettings overrides to fly with, the envelope report): the translational
    disturbance envelope derived from `envelope` (sqam_tools.envelope.barrier_envelope), each
    field unless `safety` sets it (then the caller's value stays, source 'safety')."""
    from .envelope import barrier_envelope

    derived = barrier_envelope(am, envelope)
    out = dict(safety or {})
    info = {}
    for k, v in derived.items():
        if k in out:
            info[k] = {"value": float(out[k]), "source": "safety"}
        else:
            out[k] = v
            info[k] = {"value": v, "source": "envelope"}
    info["gust_peak_N"] = float(envelope.get("gust_peak", 0.0))
    info["wind_N"] = float(np.linalg.norm(np.asarray(envelope.get("wind_force", [0.0, 0.0, 0.0]), float)))
    return out, info


def preflight_check(am: AerialManipulator, sc: Scenario, theta_t, plant: dict):
    """The scenario's disturbances (the plant's wind, gust peak and mass error) against the level
    vehicle's lateral authority at the mission's arm targets (sqam_tools.envelope)."""
    from .envelope import preflight

    wind = np.asarray(plant.get("wind_force", [0.0, 0.0, 0.0]), float)
    gust = float(plant.get("gust_peak", 0.0)) * np.asarray(plant.get("gust_direction", [1.0, 0.0, 0.0]), float)
    thetas = np.asarray(theta_t, float)[:: max(1, len(theta_t) // 400)]
    return preflight(am, thetas, wind=wind, gust_peak=gust, mass_error=float(plant.get("mass_error", 0.0)),
                     yaws=np.linspace(0.0, np.pi / 3, 4))


def hold_report(log: dict, clear_idx=None, clear_dist=None, radius: float = HOLD_RADIUS_M) -> dict:
    """The supervisor's stop in a logged flight (controller log 'mode'): when and why it stopped,
    where (the held position), the largest distance from it afterwards, the independent minimum
    clearance afterwards (when given) and whether it held safely (drift <= radius, clearance > 0)."""
    mode = np.asarray(log.get("mode", np.zeros((len(log["t"]), 2), np.int32)))
    held = np.nonzero(mode[:, 0] == 1)[0]
    if len(held) == 0:
        return {"stopped": False, "index": None, "t_s": None, "reason": None, "position": None, "drift_m": None,
                "min_distance_after_m": None, "held_safely": None}
    k = int(held[0])
    q = np.asarray(log["q"])
    pos = q[k, :3]
    drift = float(np.max(np.linalg.norm(q[k:, :3] - pos, axis=1)))
    dmin = None
    if clear_idx is not None and len(clear_idx):
        after = np.asarray(clear_idx) >= k
        dmin = float(np.min(np.asarray(clear_dist)[after])) if after.any() else None
    code = int(mode[k, 1])
    return {"stopped": True, "index": k, "t_s": float(log["t"][k]),
            "reason": HOLD_REASONS[code] if 0 <= code < len(HOLD_REASONS) else str(code),
            "position": pos.tolist(), "drift_m": drift, "min_distance_after_m": dmin,
            "held_safely": bool(drift <= radius and (dmin is None or dmin > 0.0))}


def summary_without_timing(summary: dict) -> dict:
    """The summary minus its wall-clock fields (TIMING_FIELDS): equal for equal runs."""
    return {k: v for k, v in summary.items() if k not in TIMING_FIELDS}


def clearance_history(am: AerialManipulator, log: dict, obstacles, every: int = 20, exact_below: float = 0.5):
    """Min robot-obstacle distance [m] at every `every`-th logged sample (AerialManipulator.clearance
    at the logged (q, theta): exact where <= exact_below, a lower bound above; pair -1 when a culled
    pair's bound is the value). Returns (sample indices, distances, (robot SQ, obstacle) of each)."""
    idx = np.arange(0, len(log["q"]), every)
    dist, pair = am.clearance(np.asarray(log["q"])[idx], np.asarray(log["theta"])[idx], obstacles, exact_below)
    return idx, dist, pair


# -- outputs -----------------------------------------------------------------------------------

def save(result: MissionResult, out_dir, every: int = 10, animate: bool = False, progress=None) -> dict:
    """trajectory.npz, summary.json, the Fig. 7 / Fig. 8 figures (and mission.gif) in out_dir."""
    say = progress or (lambda msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    am = AerialManipulator(result.scenario.robot)
    log = result.log
    idx = np.arange(0, len(log["t"]), every)
    poses = np.array([am.body_poses(log["q"][k], log["theta"][k]) for k in idx])
    robot = am.robot_superquadrics()
    ph = result.phases
    extra = {}
    if result.eef is not None:
        extra.update(eef=result.eef, eef_t=result.eef_t)
    if "clearance_m" in log:
        extra.update(clearance_t=log["clearance_t"], clearance_m=log["clearance_m"])
    if "q_dot_t" in log:  # the timed targets' rates (analytic, sqam_tools.timing)
        extra.update(q_dot_t=np.asarray(log["q_dot_t"]), theta_dot_t=np.asarray(log["theta_dot_t"]))
    s = result.summary
    for k in ("timing", "mission_duration_s", "plan_thrust_margin_N", "flight_thrust_margin_N", "max_tracking_error_m",
              "plan_peak_base_speed_mps", "plan_peak_yaw_rate_radps", "plan_peak_joint_speed_radps"):
        if k in s:
            extra[k] = np.asarray(s[k])
    if result.scenario.ring is not None:
        r = result.scenario.ring
        extra.update(ring_center=np.asarray(r.center, float), ring_radius=float(r.radius),
                     ring_axis_yaw=float(r.axis_yaw))
    np.savez_compressed(
        out / "trajectory.npz",
        t=np.asarray(log["t"]), q=np.asarray(log["q"]), theta=np.asarray(log["theta"]), T=np.asarray(log["T"]),
        h_min=np.asarray(log["h_min"]), q_t=np.asarray(log["q_t"]), theta_t=np.asarray(log["theta_t"]),
        status=np.asarray(log["status"]),
        body_poses_t=np.asarray(log["t"])[idx], body_poses=poses,
        body_shapes=np.array([[*s.a, *s.eps] for s in robot]),
        obstacle_poses=result.scenario.obstacle_poses3(), obstacle_shapes=result.scenario.obstacle_shapes3(),
        phase_names=np.array([p["name"] for p in ph]), phase_t0=np.array([p["t0"] for p in ph]),
        phase_t1=np.array([p["t1"] for p in ph]), **extra,
    )
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2))
    files = {"npz": str(out / "trajectory.npz"), "json": str(out / "summary.json"),
             "histories": str(out / "histories.png"), "top_view": str(out / "top_view.png")}
    plot_histories(result, out / "histories.png")
    plot_top_view(result, out / "top_view.png")
    if animate:
        say("rendering the animation ...")
        files["animation"] = str(animate_mission(result, out / "mission.gif"))
    return files


def _phase_bands(ax, phases):
    colours = {"takeoff": "0.93", "deploy": "0.88", "insert": "#fde0c5", "ascend": "#fcc89b", "withdraw": "#fde0c5",
               "hold": "0.93"}
    for p in phases:
        if p["name"] in colours:
            ax.axvspan(p["t0"], p["t1"], color=colours[p["name"]], lw=0, zorder=0)


def _label_phases(ax, phases):
    for p in phases:
        ax.text(0.5 * (p["t0"] + p["t1"]), 1.02, p["name"], transform=ax.get_xaxis_transform(), fontsize=6,
                ha="center", va="bottom", rotation=90 if p["t1"] - p["t0"] < 6 else 0)


def plot_histories(result: MissionResult, path) -> None:
    """Fig. 7: displacement, Euler angles, joint angles (with targets), min h_co, thrusts; the
    phases shaded (grey: take-off, deploy, hold; orange: insert, ascend, withdraw)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = result.log
    t, q, qt = np.asarray(log["t"]), np.asarray(log["q"]), np.asarray(log["q_t"])
    th, tht = np.asarray(log["theta"]), np.asarray(log["theta_t"])
    fig, ax = plt.subplots(5, 1, figsize=(9, 12.5), sharex=True)
    for k, c in zip(range(3), "rgb"):
        ax[0].plot(t, q[:, k] - q[0, k], c, label=f"dq{k + 1}")
        ax[0].plot(t, qt[:, k] - q[0, k], c + "--", lw=0.8)
        ax[1].plot(t, q[:, 3 + k], c, label=("roll", "pitch", "yaw")[k])
        ax[1].plot(t, qt[:, 3 + k], c + "--", lw=0.8)
        ax[2].plot(t, th[:, k], c, label=f"theta{k + 1}")
        ax[2].plot(t, tht[:, k], c + "--", lw=0.8)
    ax[0].set_ylabel("displacement from t0 [m]")
    ax[1].set_ylabel("Euler angles [rad]")
    ax[2].set_ylabel("joint angles [rad]")
    ax[3].semilogy(t, np.maximum(np.asarray(log["h_min"]), 1e-6), "k")
    ax[3].set_ylabel("min h_co (log)")
    T = np.asarray(log["T"])
    ax[4].plot(t, T, lw=0.8)
    lim = result.summary["thrust_limits_N"]
    for v in lim:
        ax[4].axhline(v, color="r", ls="--", lw=0.8)
    ax[4].set_ylabel("thrusts [N]")
    ax[4].set_xlabel("t [s]  (dashed: targets / limits)")
    for a in ax:
        _phase_bands(a, result.phases)
    _label_phases(ax[0], result.phases)
    for a in ax[:3]:
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{result.scenario.name}: closed-loop histories")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _draw_obstacles_top(ax, sc):
    from matplotlib.patches import Polygon

    from .metrics import boundary

    for o, shape, T in zip(sc.obstacles, sc.obstacle_shapes2(), sc.obstacle_poses2()):
        b = boundary(shape, 200) @ T[:2, :2].T + T[:2, 2]
        ax.add_patch(Polygon(b, closed=True, facecolor="0.35", edgecolor="k"))
        ax.text(T[0, 2], T[1, 2], o.name, fontsize=6, ha="center", color="w")


def plot_top_view(result: MissionResult, path) -> None:
    """Fig. 8: multirotor and end-effector trajectories over the obstacles (top view), the ring."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    sc = result.scenario
    log = result.log
    q = np.asarray(log["q"])
    t = np.asarray(log["t"])
    t_back = next((p["t0"] for p in result.phases if p["name"] == "withdraw"), t[-1])
    fig, ax = plt.subplots(figsize=(7, 7))
    _draw_obstacles_top(ax, sc)
    go = t <= t_back
    ax.plot(q[go, 0], q[go, 1], "b", lw=2, label="multirotor (take-off to grasp)")
    ax.plot(q[~go, 0], q[~go, 1], "b:", lw=1.2, label="multirotor (return)")
    if result.eef is not None:
        e, et = result.eef, result.eef_t
        ax.plot(e[et <= t_back, 0], e[et <= t_back, 1], "c", lw=1.5, label="end-effector")
        ax.plot(e[et > t_back, 0], e[et > t_back, 1], "c:", lw=1.0, label="end-effector (return)")
    ax.plot(result.plan.eef[:, 0], result.plan.eef[:, 1], "m--", lw=1, label="planned end-effector")
    if sc.ring is not None:
        r = sc.ring
        ax.add_patch(Circle(r.center[:2], r.radius, fill=False, edgecolor="r", lw=1.5, label="ring (radius)"))
        n = np.array([-np.sin(r.axis_yaw), np.cos(r.axis_yaw)]) * r.radius
        ax.plot([r.center[0] - n[0], r.center[0] + n[0]], [r.center[1] - n[1], r.center[1] + n[1]], "r", lw=3)
    ax.plot(*sc.target[:2], "r*", ms=10, label="target")
    ax.set_aspect("equal")
    ax.set_xlim(sc.workspace[0], sc.workspace[1])
    ax.set_ylim(sc.workspace[2], sc.workspace[3])
    ax.legend(fontsize=7, loc="lower left")
    s = result.summary
    ax.set_title(f"{sc.name}: top view  (ring passed: {s['ring_passed']}, returned: {s['returned']}, "
                 f"{s['return_error_m'] * 100:.1f} cm)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def sq_surface_points(a, eps, n_eta: int = 9, n_omega: int = 16) -> np.ndarray:
    """Points on a 3D SQ surface (eq. 1 parametrization with signed powers), (n_eta * n_omega, 3)."""
    def spow(x, e):
        return np.sign(x) * np.abs(x) ** e

    eta = np.linspace(-np.pi / 2, np.pi / 2, n_eta)
    om = np.linspace(-np.pi, np.pi, n_omega, endpoint=False)
    E, O = np.meshgrid(eta, om, indexing="ij")
    x = a[0] * spow(np.cos(E), eps[0]) * spow(np.cos(O), eps[1])
    y = a[1] * spow(np.cos(E), eps[0]) * spow(np.sin(O), eps[1])
    z = a[2] * spow(np.sin(E), eps[0])
    return np.c_[x.ravel(), y.ravel(), z.ravel()]


def _outline(points2):
    """Convex outline of projected points (an SQ with eps <= 2 is convex, so is its projection)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return points2[ConvexHull(points2).vertices]
    except (QhullError, ValueError):
        return points2


def animate_mission(result: MissionResult, path, max_frames: int = 120, fps: int = 10) -> Path:
    """GIF of the flight: top view (x, y) and side view (x, z) of the robot SQs (convex outlines
    of their projected surfaces) and the obstacles, `max_frames` frames evenly spaced in time.
    Rendered with matplotlib (Agg): the static scene is drawn once and each frame redraws only
    the robot, its trail and the title over it (blitting); pillow writes the GIF."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon
    from PIL import Image

    sc = result.scenario
    am = AerialManipulator(sc.robot)
    log = result.log
    t, q, th = np.asarray(log["t"]), np.asarray(log["q"]), np.asarray(log["theta"])
    frames = np.unique(np.linspace(0, len(t) - 1, max(2, int(max_frames))).astype(int))
    robot = [sq_surface_points(s.a, s.eps) for s in am.robot_superquadrics()]
    fig, (ax_t, ax_s) = plt.subplots(1, 2, figsize=(11, 5.2), dpi=70)
    for o in sc.obstacles:
        P = sq_surface_points(o.a, o.eps, 13, 32) @ o.pose3()[:3, :3].T + o.pose3()[:3, 3]
        ax_t.add_patch(Polygon(_outline(P[:, :2]), closed=True, facecolor="0.45", edgecolor="k"))
        ax_s.add_patch(Polygon(_outline(P[:, [0, 2]]), closed=True, facecolor="0.45", edgecolor="k", alpha=0.6))
    if sc.ring is not None:
        r = sc.ring
        ang = np.linspace(0, 2 * np.pi, 60)
        u = np.array([-np.sin(r.axis_yaw), np.cos(r.axis_yaw), 0.0])
        ring = r.center + r.radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * np.array([0, 0, 1.0]))
        ax_t.plot(ring[:, 0], ring[:, 1], "r", lw=2)
        ax_s.plot(ring[:, 0], ring[:, 2], "r", lw=2)
    ws = sc.workspace
    ax_t.set_xlim(ws[0], ws[1])
    ax_t.set_ylim(ws[2], ws[3])
    ax_s.set_xlim(ws[0], ws[1])
    ax_s.set_ylim(0.0, max(1.6, sc.altitude + 0.6))
    for a, lab in ((ax_t, ("x [m]", "y [m]")), (ax_s, ("x [m]", "z [m]"))):
        a.set_aspect("equal")
        a.set_xlabel(lab[0])
        a.set_ylabel(lab[1])
    ax_t.set_title("top view")
    ax_s.set_title("side view")
    fig.suptitle(f"{sc.name}: t = 000.0 s  withdraw", color="w")  # reserves the title's space
    fig.tight_layout()
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    colours = ["tab:blue"] * 6 + ["tab:orange", "tab:green"]
    kw = dict(closed=True, ec="k", lw=0.4, alpha=0.8, animated=True)
    patches_t = [ax_t.add_patch(Polygon(np.zeros((3, 2)), fc=c, **kw)) for c in colours]
    patches_s = [ax_s.add_patch(Polygon(np.zeros((3, 2)), fc=c, **kw)) for c in colours]
    trail_t, = ax_t.plot([], [], "b-", lw=0.8, animated=True)
    trail_s, = ax_s.plot([], [], "b-", lw=0.8, animated=True)
    title = fig.text(0.5, 0.97, "", ha="center", va="top", fontsize=12, animated=True)

    def phase_at(tk):
        for p in result.phases:
            if p["t0"] <= tk < p["t1"]:
                return p["name"]
        return result.phases[-1]["name"] if result.phases else ""

    images = []
    for k in frames:
        fig.canvas.restore_region(background)
        poses = am.body_poses(q[k], th[k])
        for i, (pts, pt, ps) in enumerate(zip(robot, patches_t, patches_s)):
            W = pts @ poses[i][:3, :3].T + poses[i][:3, 3]
            pt.set_xy(_outline(W[:, :2]))
            ps.set_xy(_outline(W[:, [0, 2]]))
            ax_t.draw_artist(pt)
            ax_s.draw_artist(ps)
        trail_t.set_data(q[: k + 1: 20, 0], q[: k + 1: 20, 1])
        trail_s.set_data(q[: k + 1: 20, 0], q[: k + 1: 20, 2])
        ax_t.draw_artist(trail_t)
        ax_s.draw_artist(trail_s)
        title.set_text(f"{sc.name}: t = {t[k]:5.1f} s   {phase_at(t[k])}")
        fig.draw_artist(title)
        rgba = np.asarray(fig.canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3].copy()).quantize(colors=64, method=Image.Quantize.MEDIANCUT))
    plt.close(fig)
    images[0].save(str(path), save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return Path(path)


# -- ablations ---------------------------------------------------------------------------------

#: Ablation name -> run() keyword arguments. 'hocbf': no HOCBF rows in the QP (eq. 21 dropped;
#: the proxies are still evaluated, so h_min is still logged); 'dob': no disturbance observer
#: (eq. 15's d^ stays 0: the outer loop alone against wind, gust and model mismatch).
ABLATIONS = {"none": {}, "hocbf": {"safety": {"barrier_enabled": False}}, "dob": {"use_dob": False}}

ABLATION_FIELDS = ("min_h", "min_distance_m", "max_tracking_error_m", "rms_tracking_error_m", "thrust_min_N",
                   "thrust_max_N", "ring_passed", "returned", "return_error_m", "control_lost_at_s", "safe",
                   "statuses_seen", "min_distance_where")


def ablate(scenario, which=("hocbf", "dob"), base: MissionResult | None = None, settle: float = 5.0,
           seed: int = 1, progress=None, mission: dict | MissionOptions | None = None,
           disturbance: dict | None = None, check_every: int = 20, timing: str | None = None) -> dict:
    """The same mission (same seed: the same gust, wind, mismatch and noise) with the HOCBF rows
    off and / or the DOB off, beside the full controller. base: a finished full run to reuse
    (its disturbance overrides and timing are reused too). timing: as in :func:`run`.
    Returns {'table': {variant: ABLATION_FIELDS}, 'results': {variant: MissionResult}}."""
    say = progress or (lambda msg: None)
    for w in which:
        if w not in ABLATIONS or w == "none":
            raise ValueError(f"ablate: unknown ablation {w!r} (expected hocbf, dob)")
    results = {}
    if base is None:
        say("ablation: full controller ...")
        base = run(scenario, settle=settle, seed=seed, progress=progress, mission=mission, disturbance=disturbance,
                   check_every=check_every, timing=timing)
    else:
        disturbance = base.summary.get("disturbance_overrides") or None
        seed = base.summary["seed"]
        timing = base.summary.get("timing", timing)
    results["full"] = base
    for w in which:
        say(f"ablation: {w} off ...")
        results[f"{w}_off"] = run(base.scenario, settle=settle, seed=seed, progress=progress,
                                  mission=mission if mission is not None else base.options, disturbance=disturbance,
                                  check_every=check_every, timing=timing, **ABLATIONS[w])
    table = {k: {f: r.summary[f] for f in ABLATION_FIELDS} for k, r in results.items()}
    return {"table": table, "results": results}


def save_ablation(ab: dict, out_dir) -> dict:
    """ablation.json (the table) and ablation.png (clearance, tracking error, thrust envelope)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = ab["results"]
    base = res["full"]
    doc = {"scenario": base.scenario.name, "seed": base.summary["seed"],
           "disturbances": {**plant_scenario(base.scenario, base.summary["seed"]),
                            **(base.summary.get("disturbance_overrides") or {})},
           "variants": {"full": "HOCBF rows + DOB (the proposed controller)",
                        "hocbf_off": "SafetySettings.barrier_enabled = false: no HOCBF rows",
                        "dob_off": "Controller.dob_enabled = false: no disturbance observer"},
           "table": ab["table"]}
    (out / "ablation.json").write_text(json.dumps(doc, indent=2))
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    styles = {"full": "k", "hocbf_off": "tab:red", "dob_off": "tab:blue"}
    for name, r in res.items():
        log = r.log
        t = np.asarray(log["t"])
        c = styles.get(name, None)
        ax[0].plot(log["clearance_t"], np.minimum(log["clearance_m"], 0.5), color=c, lw=1, label=name)
        ax[1].semilogy(t, np.maximum(np.asarray(log["h_min"]), 1e-4), color=c, lw=0.8)
        err = np.linalg.norm(np.asarray(log["q"])[:, :3] - np.asarray(log["q_t"])[:, :3], axis=1)
        ax[2].semilogy(t, np.maximum(err, 1e-4), color=c, lw=0.8)
        T = np.asarray(log["T"])
        ax[3].fill_between(t[::10], T[::10].min(axis=1), T[::10].max(axis=1), color=c, alpha=0.25, lw=0)
    ax[0].axhline(0.0, color="r", lw=0.8)
    ax[0].set_ylabel("min distance [m]\n(independent check)")
    ax[1].set_ylabel("min h_co (log)")
    ax[2].set_ylabel("|p - p_t| [m] (log)")
    for v in base.summary["thrust_limits_N"]:
        ax[3].axhline(v, color="r", ls="--", lw=0.8)
    ax[3].set_ylabel("thrust range [N]")
    ax[3].set_xlabel("t [s]")
    dist = doc["disturbances"]
    for a in ax:
        _phase_bands(a, base.phases)
        if dist.get("gust_peak", 0.0) > 0.0:
            g0, g1 = dist["gust_start"], dist["gust_start"] + dist["gust_duration"]
            a.axvspan(g0, g1, color="tab:cyan", alpha=0.15, lw=0)
    ax[0].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{base.scenario.name}: ablations under the same gust (cyan band)")
    fig.tight_layout()
    fig.savefig(out / "ablation.png", dpi=100)
    plt.close(fig)
    return {"ablation_json": str(out / "ablation.json"), "ablation_png": str(out / "ablation.png")}
