"""The timed targets of the task sequence (the phases of :mod:`sqam_tools.mission`):
minimum-jerk blends, the cosine-ramped progress of the approach and return legs, and
:func:`mission_targets`, which samples them with their analytic rates and accelerations."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model import AerialManipulator
from ..scenario import Scenario
from .options import MissionOptions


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
    from .. import timing as tm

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
