"""The safety-critical controller (paper sec. 5, eq. 15, 18, 21, 22) backed by the C++ core.

``Controller(config, obstacles=[(Superquadric, pose4x4), ...], safety={...})`` wraps
``sqam_tools._core.ControllerCore``: ``reset(...)`` then ``step(q, q_dot, theta, theta_dot, q_t,
theta_t)`` returns a dict with the six thrusts, the arm command and the internal references, and
``info`` (status, h_min and its pair, rows, slack, QP iterations, per-phase timing in ns).
Invalid inputs do not raise: the status says ``invalid_input`` and the thrusts are the safe
command (controller.hpp). ``safety`` holds the :class:`_core.SafetySettings` fields (pair
skipping, slack penalties, proxy iterations, disturbance bound); Table 2 gains come from the
config's ``controller:`` section.

``simulate_controlled(...)`` runs plant + controller in one C++ call and returns numpy logs.
The numpy + qpsolvers reference of one step is :mod:`sqam_tools.reference.control`.
"""
from __future__ import annotations

import numpy as np

from . import _core
from .geometry import Superquadric
from .model import AerialManipulator, _sample, plant_at_rest

ROBOT_SQ_NAMES = ("prop0", "prop1", "prop2", "prop3", "prop4", "prop5", "link1", "link2")


def safety_settings(d: dict | None = None) -> "_core.SafetySettings":
    """A _core.SafetySettings from a dict of its fields (unknown keys are errors)."""
    s = _core.SafetySettings()
    for k, v in (d or {}).items():
        if k not in _core.SafetySettings._fields:
            raise ValueError(f"safety: unknown key {k!r} (expected one of {', '.join(_core.SafetySettings._fields)})")
        setattr(s, k, v)
    s.validate()
    return s


def _obstacle_list(obstacles):
    out = []
    for k, item in enumerate(obstacles or ()):
        sq, pose = item
        if not isinstance(sq, Superquadric) or sq.dim != 3:
            raise TypeError(f"obstacles[{k}]: expected a 3D sqam_tools.Superquadric")
        out.append((sq.core, np.asarray(pose, float)))
    return out


class Controller:
    """Outer-loop QP + DOB inner loop; one object holds all state (C++ ControllerCore)."""

    def __init__(self, config=None, obstacles=(), safety: dict | None = None):
        self.am = config if isinstance(config, AerialManipulator) else AerialManipulator(config)
        # the config's safety: section (C++ defaults where it is silent), then the caller's fields
        self.safety = safety_settings({**self.am.config["safety"], **(safety or {})})
        self._core = _core.ControllerCore(self.am.settings, self.safety)
        self.set_obstacles(obstacles)

    @property
    def core(self) -> "_core.ControllerCore":
        """The bound C++ controller (``_core.ControllerCore``), for the C++ drivers that run it
        (``_core.run_safety_loop``, the benchmarks' timing loops)."""
        return self._core

    @property
    def num_obstacles(self) -> int:
        """Obstacle slots set on the controller (the barrier pieces, ``set_obstacles``)."""
        return self._core.num_obstacles

    @property
    def dt(self) -> float:
        return self._core.dt

    @property
    def dob_enabled(self) -> bool:
        return self._core.dob_enabled

    @dob_enabled.setter
    def dob_enabled(self, on: bool) -> None:
        self._core.dob_enabled = bool(on)

    def set_obstacles(self, obstacles) -> None:
        self.obstacles = list(obstacles or ())
        self._core.set_obstacles(_obstacle_list(self.obstacles))

    def reset(self, q, q_dot=None, theta=None, theta_dot=None, tau_hold=None) -> None:
        """References at the state (q_d = q, theta_d = theta, theta_dot_d = 0); DOB at rest or
        converged on tau_hold."""
        z6, z3 = np.zeros(6), np.zeros(3)
        self._core.reset(np.asarray(q, float), z6 if q_dot is None else q_dot, z3 if theta is None else theta,
                         z3 if theta_dot is None else theta_dot, None if tau_hold is None else np.asarray(tau_hold, float))

    def set_references(self, q_d, theta_d, theta_dot_d) -> None:
        self._core.set_references(q_d, theta_d, theta_dot_d)

    def step(self, q, q_dot, theta, theta_dot, q_t, theta_t, obstacle_poses=None, *, q_dot_t=None, q_ddot_t=None,
             theta_dot_t=None, theta_ddot_t=None) -> dict:
        """One control step; see controller.hpp. q_dot_t, q_ddot_t, theta_dot_t, theta_ddot_t: the
        target's rates and accelerations (feed-forward; None = zero). Returns thrust, theta_d,
        theta_dot_d, theta_ddot_d, q_d, q_dot_d, tau, d_hat and info (a dict; info['status'] is a
        _core.Status, info['mode'] / info['hold_reason'] the supervisor's, info['error_bound'] the
        margin's per-axis bound)."""
        return self._core.step(q, q_dot, theta, theta_dot, q_t, theta_t, obstacle_poses, q_dot_t, q_ddot_t,
                               theta_dot_t, theta_ddot_t)

    @property
    def mode(self) -> str:
        """Supervisor mode: 'track' or 'hold' (latched; controller.hpp)."""
        return self._core.mode

    @property
    def hold_reason(self) -> str:
        return self._core.hold_reason

    def request_hold(self) -> None:
        self._core.request_hold()

    def resume(self) -> None:
        self._core.resume()

    def pair(self, robot_sq: int, obstacle: int) -> dict:
        """HOCBF terms of pair (robot SQ, obstacle) from the last step (h, h_dot, A_dx, ...)."""
        return self._core.pair(robot_sq, obstacle)

    def qp(self) -> dict:
        """The QP of the last step (P_diag, q, G, h, soft, rho_linear, rho_quadratic, row_pair)."""
        return self._core.qp()

    def safe_thrust(self, phi) -> np.ndarray:
        return self._core.safe_thrust(phi)


def simulate_controlled(config=None, *, duration, q_t, theta_t=None, obstacles=(), q0=None, theta0=None,
                        scenario=None, safety=None, use_dob=True, dob_warm_start=True, controller=None,
                        appear_times=None, q_dot_t=None, q_ddot_t=None, theta_dot_t=None, theta_ddot_t=None,
                        governor=None) -> dict:
    """Run the full controller on the plant for `duration` s at controller.rate_hz.

    q_t / theta_t: targets (eq. 11) as (6,)/(3,), (n, 6)/(n, 3) or callables t -> array, sampled at
    t_k = k dt. q_dot_t, q_ddot_t / theta_dot_t, theta_ddot_t: the targets' rates and accelerations
    (feed-forward, ControlInput) in the same forms; None = zero (eq. 22 as printed). obstacles: [(Superquadric, 4x4 pose), ...] (static). The plant starts at rest at
    q0 (default q_t[0]) with theta0 (default theta_t[0]) and its hover thrusts; the DOB starts
    converged on that hold force (dob_warm_start). scenario: dict of _core.PlantConditions fields (wind,
    gust_*, mass_error, noise, and the faults measurement_delay, dropout_start/_duration,
    rotor_fault_index/_time/_efficiency, servo_stuck_index/_time; sim/plant.hpp).
    safety: dict of _core.SafetySettings fields. appear_times: one time [s] per obstacle before
    which the controller does not see it (an obstacle appearing mid-flight; inf = never), or None.
    governor: None (target k at step k, `duration` s) or (error_full [m], error_stop [m], extra_s
    [s]): the targets' time governor (sim/closed_loop.hpp): the targets are read at a governed
    time that slows down while the measured position is more than error_full from its target
    and stops at error_stop, so that a vehicle pushed off (a gust) or held off (the barrier) is
    waited for; the flight then lasts until the governed time has reached the last target, at
    most extra_s longer. The logs then have that many rows, ``target_time`` is the governed time
    [s] and q_t / theta_t / q_dot_t are the targets as flown (interpolated at it).
    Returns numpy logs: t, q, q_dot, theta, theta_dot, theta_d, q_d, q_dot_d, T_cmd, T, h_min,
    h_pair, slack, status, error, rows (barrier rows, active rows, QP iterations), tracking
    (reference_limited, thrust_limits_active, outside_envelope per step), timing_ns
    (proxies, assembly, QP, inner loop, total), mode (supervisor mode 0 track / 1 hold and the
    HoldReason code per step), error_bound (the margin's per-axis bound), worst_status.
    """
    ctrl = controller or Controller(config, obstacles, safety)
    am = ctrl.am
    dt = ctrl.dt
    n = int(round(duration / dt))
    if n < 1:
        raise ValueError(f"duration = {duration!r} must cover at least one control period ({dt} s)")
    t = np.arange(n) * dt
    Q = _sample(q_t, t, 6, "q_t")
    q0 = Q[0].copy() if q0 is None else np.asarray(q0, float)
    Th = _sample(theta_t, t, 3, "theta_t")
    if Th is None:
        Th = np.tile(np.zeros(3) if theta0 is None else np.asarray(theta0, float), (n, 1))
    theta0 = Th[0].copy() if theta0 is None else np.asarray(theta0, float)
    plant, T_hold = plant_at_rest(am, scenario, q0, theta0)
    ctrl.dob_enabled = bool(use_dob)
    ctrl.reset(q0, np.zeros(6), theta0, np.zeros(3), am.allocation(q0[3:]) @ T_hold if dob_warm_start else None)
    appear = None
    if appear_times is not None:
        appear = np.asarray(appear_times, float).reshape(-1)
        if appear.shape != (ctrl.num_obstacles,):
            raise ValueError(f"appear_times: expected {ctrl.num_obstacles} times (one per obstacle), "
                             f"got {appear.size}")
    ff = [_sample(v, t, w, name) for v, w, name in ((q_dot_t, 6, "q_dot_t"), (q_ddot_t, 6, "q_ddot_t"),
                                                    (theta_dot_t, 3, "theta_dot_t"), (theta_ddot_t, 3, "theta_ddot_t"))]
    gov = None
    if governor is not None:
        e_full, e_stop, extra = (float(v) for v in governor)
        if not (np.isfinite(extra) and extra >= 0):
            raise ValueError(f"governor extra_s = {extra!r}: expected a finite time >= 0 [s]")
        gov = (e_full, e_stop, int(n + round(extra / dt)))
    log = _core.run_safety_loop(plant, ctrl.core, Q, np.ascontiguousarray(Th), appear, *ff, governor=gov)
    if gov is None:
        log["q_t"], log["theta_t"] = Q, Th
        for k, v in (("q_dot_t", ff[0]), ("theta_dot_t", ff[2])):
            if v is not None:
                log[k] = v
        return log
    steps = int(log.pop("steps"))
    for k, v in list(log.items()):
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == gov[2]:
            log[k] = v[:steps]
    tau = log.pop("target_index")
    log["target_time"] = tau * dt
    log["q_t"], log["theta_t"] = _at_index(Q, tau), _at_index(Th, tau)
    for k, v in (("q_dot_t", ff[0]), ("theta_dot_t", ff[2])):
        if v is not None:  # the path's rates at tau (not scaled by the clock's rate)
            log[k] = _at_index(v, tau)
    return log


def _at_index(a, tau):
    """Rows of `a` at fractional indices `tau`, blended linearly as sim/closed_loop.cpp does."""
    i0 = np.floor(tau).astype(int)
    i1 = np.minimum(i0 + 1, len(a) - 1)
    f = (tau - i0)[:, None]
    return np.where(f > 0, (1.0 - f) * a[i0] + f * a[i1], a[i0])


def collision_depth(config, log: dict, obstacles, every: int = 10, robot_sqs=range(8)) -> dict:
    """Independent collision check of a logged run: closest_points between the eight robot SQs at
    the logged (q, theta) and each obstacle, every `every` samples. Returns min distance [m]
    (negative = penetration depth), and the sample / pair where it occurs. robot_sqs: which
    robot SQs to check (0..5 propellers, 6, 7 arm links)."""
    from .geometry import closest_points

    am = config if isinstance(config, AerialManipulator) else AerialManipulator(config)
    robot = am.robot_superquadrics()
    best = (np.inf, -1, -1, -1)
    for k in range(0, log["q"].shape[0], every):
        poses = am.body_poses(log["q"][k], log["theta"][k])
        for i in robot_sqs:
            for j, (sq, pose) in enumerate(obstacles):
                r = closest_points(robot[i], poses[i], sq, pose)
                if r.distance < best[0]:
                    best = (r.distance, k, i, j)
    return {"min_distance": best[0], "sample": best[1], "robot_sq": best[2], "obstacle": best[3]}
