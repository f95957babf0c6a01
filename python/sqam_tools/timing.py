"""Timing of the planned whole-body path under the vehicle's limits (MATH.md 10).

The planner gives a geometric path z_sys(s), s in [0, 1]; eq. 11 lifts it to the whole-body path
xi(s) = [q(s); theta(s)] = [x, y, h_t, 0, 0, psi; theta1, 0, theta3] (the 3D planner's samples
carry their own height h(s) and theta2(s): ``Plan.whole_body``). A timing s(t) makes it a
trajectory, xi_dot = xi' s_dot and xi_ddot = xi' s_ddot + xi'' s_dot^2. Two timings:

* ``paper``: eq. 11's s = t / T_d between two cosine speed ramps (:class:`RampedProgress`),
  on the plan's samples joined linearly (``Plan.targets``, exactly as the paper flies them);
* ``feasible`` (default): the fastest rest-to-rest s(t) along a cubic spline through the same
  samples within the limits of the robot file's ``timing:`` section (:class:`TimingLimits`),
  found by TOPP-RA (reachability analysis, the ``toppra`` package) on a uniform s grid:

  - base speed |(x_dot, y_dot)| <= v, vertical speed, yaw rate, joint speeds: bounds on
    x = s_dot^2 at every grid point;
  - base acceleration |(x_ddot, y_ddot)| <= a (an inscribed octagon: four rows n . p_ddot
    within +-a cos(pi/8)), vertical, yaw and joint accelerations: rows linear in (u, x),
    u = s_ddot;
  - the rotor thrusts T = B^-1(phi) tau(u, x) within [T_min + m, T_max - m], tau the
    generalized base force of eq. 1-2 **with the arm's reaction on the base**: the base rows of
    the coupled model, M q_ddot + C q_dot + G + w_arm, w_arm = the force and moment the arm's
    three point masses (link midpoints, end-effector; the simulator plant's arm model) need,
    from the model's point Jacobians (:func:`base_force_rows`). tau is linear in (u, x):
    tau = A u + B x + c, A = M q' + w_arm(xi', 0), B = M q'' + C(q, q') q' + w_arm(xi'', xi'),
    c = G + w_arm(0, 0): the a, b, c of MATH.md 10 after B^-1(phi). The margin m (``thrust_margin``)
    is kept for what the plan does not know: disturbances and the tracking corrections.

  The rows hold at every point of a fine grid (KNOT_EVERY points per spline knot interval):
  TOPP-RA's stages (at most MAX_STAGES, so its per-stage cost stays bounded on long paths) span
  several fine points each, and since u is constant on a stage and x linear, every fine point's
  row is an exact linear row of the stage's (u, x) (:func:`_stage_rows`; one fine interval per
  stage is TOPP-RA's interpolation discretization). Between fine points the path's shape
  changes, so the limits are met to the fine grid's resolution and then verified. :func:`check` samples a timed
  trajectory and reports every limit's worst value (the tests recompute the thrusts with the
  numpy reference simulator instead).

The timed s(t) is piecewise constant in s_ddot (TOPP-RA's output on its grid), so
:meth:`TimedProgress.progress` returns s, s_dot and s_ddot exactly at any t, and the target
velocities and accelerations follow analytically from the spline's derivatives.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

TIMINGS = ("feasible", "paper")
_WEIGHTS = np.r_[np.ones(3), np.full(6, 0.3)]  # ANGLE_SCALE on the 6 angle coordinates (roll, pitch, yaw, joints)


@dataclass(frozen=True)
class TimingLimits:
    """The ``timing:`` section of the robot file, SI units (see config/am.yaml)."""

    base_speed_max: float            # [m/s]
    base_acceleration_max: float     # [m/s^2]
    vertical_speed_max: float        # [m/s]
    vertical_acceleration_max: float  # [m/s^2]
    yaw_rate_max: float              # [rad/s]
    yaw_acceleration_max: float      # [rad/s^2]
    joint_speed_max: tuple           # [rad/s] x 3
    joint_acceleration_max: tuple    # [rad/s^2] x 3
    thrust_margin: float             # m [N]
    grid_step: float                 # [m] of weighted arc length
    thrust_min: float                # T_min [N] (vehicle)
    thrust_max: float                # T_max [N] (vehicle)
    near_clearance: float = 0.0      # [m] the base speed is capped to near_speed_max where the robot is closer
    near_speed_max: float = math.inf  # [m/s]   to the scene than this (time_path's clearance; 0: no cap)

    @classmethod
    def from_config(cls, cfg: dict, **overrides) -> "TimingLimits":
        """From a validated config (load_config); overrides are validated by the same rules."""
        from .config import load_config

        if overrides:
            import copy

            cfg = copy.deepcopy(cfg)
            for k, v in overrides.items():
                if k not in cfg["timing"]:
                    raise ValueError(f"timing: unknown limit {k!r} (known: {', '.join(cfg['timing'])})")
                cfg["timing"][k] = list(v) if isinstance(v, (tuple, np.ndarray)) else v
            cfg = load_config(cfg)
        t, v = cfg["timing"], cfg["vehicle"]
        return cls(float(t["base_speed_max"]), float(t["base_acceleration_max"]), float(t["vertical_speed_max"]),
                   float(t["vertical_acceleration_max"]), float(t["yaw_rate_max"]), float(t["yaw_acceleration_max"]),
                   tuple(float(x) for x in t["joint_speed_max"]), tuple(float(x) for x in t["joint_acceleration_max"]),
                   float(t["thrust_margin"]), float(t["grid_step"]), float(v["thrust_min"]), float(v["thrust_max"]),
                   float(t.get("near_clearance", 0.0)), float(t.get("near_speed_max", math.inf)))

    @property
    def thrust_bounds(self) -> tuple[float, float]:
        return self.thrust_min + self.thrust_margin, self.thrust_max - self.thrust_margin


# -- the whole-body path ---------------------------------------------------------------------

#: Angles count ANGLE_SCALE metres per radian in the path's arc length (about the arm's half
#: reach; chosen), so one parameter measures base travel, yaw and joint motion together.
ANGLE_SCALE = 0.3      # [m/rad]
KNOT_EVERY = 3         # grid steps per spline knot interval
TIGHTEN = 0.02         # relative tightening of the rows handed to TOPP-RA (discretization allowance)
SAMPLES_PER_KNOT = 2   # path samples per spline knot interval at least (WholeBodyPath)
MAX_GRID = 2000        # fine grid points at most (longer paths get a coarser grid)
MAX_STAGES = 241       # TOPP-RA stages at most: a longer fine grid puts several fine points in one stage


class WholeBodyPath:
    """xi(s) = [q (6); theta (3)], s in [0, 1].

    kind 'linear': the plan's samples joined linearly over the plan's own s (Plan.targets: what
    the paper's timing flies). kind 'cubic' (the feasible timing): a least-squares cubic spline
    over the weighted arc length of the samples (metres of base travel plus ANGLE_SCALE per
    radian), normalized to [0, 1], with uniform knots every `knot_step` metres and both ends
    pinned (weights). The plan's own s is not used there: the local planner can advance s by
    1e-11 while the state moves centimetres (its step halvings), so xi(s) would have unbounded
    derivatives; arc length bounds |dxi/ds|. Knots no denser than the timing grid (a knot every
    KNOT_EVERY grid steps) keep xi'' from changing between grid points faster than the grid
    resolves, and filter the samples' ripple. ``deviation`` is the largest distance of the
    spline from the samples (base position [m], angles [rad])."""

    def __init__(self, s, xi, kind: str = "cubic", knot_step: float = 0.045):
        self.kind = kind
        xi = np.asarray(xi, float)
        if kind == "linear":
            self.s, self.xi = np.asarray(s, float), xi
            self.length = float(np.linalg.norm(np.diff(xi * _WEIGHTS, axis=0), axis=1).sum())
            self.deviation = {"position_m": 0.0, "angle_rad": 0.0}
            return
        if kind != "cubic":
            raise ValueError(f"WholeBodyPath: kind = {kind!r} must be 'cubic' or 'linear'")
        if not (math.isfinite(knot_step) and knot_step > 0):
            raise ValueError(f"WholeBodyPath: knot_step = {knot_step!r} must be > 0 [m]")
        from scipy.interpolate import make_lsq_spline

        y = xi * _WEIGHTS
        step = np.linalg.norm(np.diff(y, axis=0), axis=1)
        keep = np.r_[True, step > 1e-9]
        y = y[keep]
        sig = np.r_[0.0, np.cumsum(step[keep[1:]])]
        self.length = float(sig[-1])        # weighted arc length [m]
        if len(y) < 4 or self.length <= 1e-9:
            raise ValueError(f"WholeBodyPath: a path of {len(y)} distinct samples ({self.length:.3g} m) cannot be timed")
        u = sig / self.length
        weights = np.ones(len(u))
        weights[[0, -1]] = 1e3               # pin both ends (the start pose and the pose at the ring)
        # at most one knot interval per SAMPLES_PER_KNOT samples: a least-squares spline with about
        # one sample per interval interpolates and rings (|xi'| 50x the path's length at the ends)
        n_int = max(1, min(int(round(self.length / knot_step)), (len(y) - 1) // SAMPLES_PER_KNOT))
        while True:
            inner = np.linspace(0.0, 1.0, n_int + 1)[1:-1]
            t = np.r_[np.zeros(4), inner, np.ones(4)]
            try:
                self._spline = make_lsq_spline(u, y, t, k=3, w=weights)
                break
            except (np.linalg.LinAlgError, ValueError):  # a knot interval without samples
                if n_int == 1:
                    raise
                n_int = max(1, n_int // 2)
        # a clamped B-spline's end values are its first and last coefficients: set them to the
        # end samples, so the path starts and ends exactly where the plan does
        self._spline.c[0], self._spline.c[-1] = y[0], y[-1]
        self.knot_intervals = n_int
        self.s = u
        self.xi = xi[keep]
        err = self(u) - self.xi
        self.deviation = {"position_m": float(np.linalg.norm(err[:, :3], axis=1).max()),
                          "angle_rad": float(np.abs(err[:, 3:]).max())}

    @classmethod
    def from_plan(cls, plan, kind: str = "cubic", limits: "TimingLimits | None" = None) -> "WholeBodyPath":
        """The plan's whole-body samples (``Plan.whole_body``: eq. 11's lift of z_sys at the
        altitude with theta2 = 0 for a planar plan, the planned height and theta2 for a 3D one);
        the knots every KNOT_EVERY x limits.grid_step."""
        xi = np.asarray(plan.whole_body(), float)
        if kind == "linear" or limits is None:
            return cls(plan.s, xi, kind)
        return cls(plan.s, xi, kind, KNOT_EVERY * limits.grid_step)

    def __call__(self, s, order: int = 0) -> np.ndarray:
        """xi (order 0), xi' (1) or xi'' (2) at s (clipped to [0, 1]), shape (len(s), 9)."""
        s = np.clip(np.atleast_1d(np.asarray(s, float)), self.s[0], self.s[-1])
        if self.kind == "cubic":
            return self._spline(s, order) / _WEIGHTS
        if order == 0:
            return np.stack([np.interp(s, self.s, self.xi[:, c]) for c in range(9)], axis=-1)
        if order == 1:
            k = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
            return (self.xi[k + 1] - self.xi[k]) / (self.s[k + 1] - self.s[k])[:, None]
        return np.zeros((len(s), 9))  # piecewise linear: xi'' is zero between the samples


# -- timings s(t) ----------------------------------------------------------------------------

class RampedProgress:
    """eq. 11's s = t / T_d between two cosine speed ramps of `ramp` s (the leg lasts T_d + ramp;
    sqam_tools.mission.ramped_progress is its s)."""

    def __init__(self, T_d: float, ramp: float):
        if ramp > T_d:
            raise ValueError(f"mission.ramp_s = {ramp!r} must not exceed the leg's T_d = {T_d!r}")
        self.T_d, self.ramp = float(T_d), float(ramp)
        self.duration = self.T_d + self.ramp

    def progress(self, tau):
        """(s, s_dot, s_ddot) at times tau in [0, duration] (clipped)."""
        tau = np.clip(np.asarray(tau, float), 0.0, self.duration)
        T, r, Td = self.duration, self.ramp, self.T_d
        if r <= 0.0:
            return tau / Td, np.full_like(tau, 1.0 / Td), np.zeros_like(tau)

        def up(x):  # integral of the ramp from 0 to x, x in [0, r]
            return 0.5 * x - r / (2.0 * np.pi) * np.sin(np.pi * x / r)

        lo, hi = tau < r, tau > T - r
        x_lo, x_hi = np.minimum(tau, r), np.clip(T - tau, 0.0, r)
        s = np.where(lo, up(x_lo), np.where(hi, Td - up(x_hi), 0.5 * r + (tau - r)))
        sd = np.where(lo, 0.5 * (1 - np.cos(np.pi * x_lo / r)), np.where(hi, 0.5 * (1 - np.cos(np.pi * x_hi / r)), 1.0))
        sdd = np.where(lo, 0.5 * np.pi / r * np.sin(np.pi * x_lo / r),
                       np.where(hi, -0.5 * np.pi / r * np.sin(np.pi * x_hi / r), 0.0))
        return np.clip(s / Td, 0.0, 1.0), sd / Td, sdd / Td


class TimedProgress:
    """s(t) from TOPP-RA's grid solution: s_i and s_dot_i at the grid points, constant s_ddot
    u_i = (s_dot_{i+1}^2 - s_dot_i^2) / (2 (s_{i+1} - s_i)) on each segment."""

    def __init__(self, s_grid, sd_grid):
        self.s = np.asarray(s_grid, float)
        self.sd = np.maximum(np.asarray(sd_grid, float), 0.0)
        ds = np.diff(self.s)
        self.u = (self.sd[1:] ** 2 - self.sd[:-1] ** 2) / (2.0 * ds)
        self.dt = 2.0 * ds / (self.sd[1:] + self.sd[:-1])
        self.t = np.r_[0.0, np.cumsum(self.dt)]
        self.duration = float(self.t[-1])

    def progress(self, tau):
        tau = np.clip(np.asarray(tau, float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.t, tau, side="right") - 1, 0, len(self.u) - 1)
        r = tau - self.t[k]
        sd = np.maximum(self.sd[k] + self.u[k] * r, 0.0)
        s = np.minimum(self.s[k] + self.sd[k] * r + 0.5 * self.u[k] * r * r, self.s[k + 1])
        return s, sd, self.u[k].copy()


class Reversed:
    """The time reversal of a progress: sigma(tau) = s(T - tau), from s = 1 back to 0. The thrusts
    of a reversed trajectory equal the forward ones (q_ddot and the quadratic Coriolis terms are
    unchanged by t -> T - t), so the reversed TOPP-RA timing meets the same limits."""

    def __init__(self, prog):
        self.inner = prog
        self.duration = prog.duration

    def progress(self, tau):
        s, sd, sdd = self.inner.progress(self.duration - np.asarray(tau, float))
        return s, -sd, sdd


def sample(path: WholeBodyPath, prog, tau):
    """(xi, xi_dot, xi_ddot), each (len(tau), 9), of a path under a progress at times tau."""
    s, sd, sdd = prog.progress(np.atleast_1d(np.asarray(tau, float)))
    d1, d2 = path(s, 1), path(s, 2)
    return path(s, 0), d1 * sd[:, None], d1 * sdd[:, None] + d2 * (sd * sd)[:, None]


# -- the model rows ----------------------------------------------------------------------------

def base_force_rows(am, xi, d1, d2):
    """Generalized base force of the coupled model along a path, tau = A u + B x + c (MATH.md 10).

    xi, d1, d2: (n, 9) path points and their first and second s-derivatives. Returns A, B, c,
    each (n, 6), with tau = M q_ddot + C(q, q_dot) q_dot + G + w_arm for xi_dot = d1 s_dot,
    xi_ddot = d1 u + d2 x (x = s_dot^2), w_arm the arm point masses' reaction on the base (the
    plant's arm model). One C++ call (``path_force_rows``, kinematics.hpp, where the algebra is
    written out)."""
    return am.core.path_rows(np.asarray(xi, float), np.asarray(d1, float), np.asarray(d2, float), "force")


def thrust_rows(am, xi, d1, d2):
    """(a, b, c), each (n, 6): the rotor thrusts T = a u + b x + c along the path (MATH.md 10):
    base_force_rows through B(phi)^-1, in one C++ call (``path_thrust_rows``)."""
    return am.core.path_rows(np.asarray(xi, float), np.asarray(d1, float), np.asarray(d2, float), "thrust")


def thrusts_along(am, xi, xi_dot, xi_ddot):
    """Rotor thrusts [N], (n, 6), of sampled states: B^-1(phi) (M q_ddot + C q_dot + G + w_arm).
    (thrust_rows with d1 = xi_dot, d2 = xi_ddot gives T = b + c at u = 0, x = 1.)"""
    _, b, c = thrust_rows(am, xi, xi_dot, xi_ddot)
    return b + c


# -- TOPP-RA -------------------------------------------------------------------------------------

_OCTAGON = np.array([[math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)] for k in range(4)])  # 4 rows, +- bounds


def limit_rows(am, path: WholeBodyPath, s, lim: TimingLimits, clearance=None):
    """The linear rows v = a u + b x + c with lo <= v <= hi and the bound x <= x_max at the path
    parameters s (MATH.md 10). Rows: 6 thrusts, 4 octagon rows of the horizontal acceleration,
    vertical, yaw and 3 joint accelerations. Returns a, b, c (n, 15), lo, hi (15,), x_max (n,),
    and the rows' names."""
    xi, d1, d2 = path(s, 0), path(s, 1), path(s, 2)
    aT, bT, cT = thrust_rows(am, xi, d1, d2)
    n = len(s)
    pick = [2, 5, 6, 7, 8]   # vertical, yaw, joints
    a = np.hstack([aT, d1[:, :2] @ _OCTAGON.T, d1[:, pick]])
    b = np.hstack([bT, d2[:, :2] @ _OCTAGON.T, d2[:, pick]])
    c = np.hstack([cT, np.zeros((n, 4 + len(pick)))])
    t_lo, t_hi = lim.thrust_bounds
    r = lim.base_acceleration_max * math.cos(math.pi / 8)  # octagon inscribed in the circle of radius a
    ja = np.asarray(lim.joint_acceleration_max)
    hi = np.r_[np.full(6, t_hi), np.full(4, r), lim.vertical_acceleration_max, lim.yaw_acceleration_max, ja]
    lo = np.r_[np.full(6, t_lo), -hi[6:]]
    # velocity limits: |dv/ds| s_dot <= v_max  <=>  x <= v_max^2 / |dv/ds|^2
    tiny = 1e-12
    v_base = np.full(n, lim.base_speed_max)
    if clearance is not None and lim.near_clearance > 0:  # the cap near the scene (TimingLimits.near_*)
        v_base = np.where(np.asarray(clearance(s), float) < lim.near_clearance,
                          min(lim.base_speed_max, lim.near_speed_max), v_base)
    speeds = [(np.hypot(d1[:, 0], d1[:, 1]), v_base), (np.abs(d1[:, 2]), lim.vertical_speed_max),
              (np.abs(d1[:, 5]), lim.yaw_rate_max)]
    speeds += [(np.abs(d1[:, 6 + j]), lim.joint_speed_max[j]) for j in range(3)]
    x_max = np.full(n, np.inf)
    for rate, vmax in speeds:
        x_max = np.minimum(x_max, vmax * vmax / np.maximum(rate * rate, tiny))
    names = [f"thrust_{i}" for i in range(6)] + [f"base_acceleration_{k * 45}deg" for k in range(4)] + \
        ["vertical_acceleration", "yaw_acceleration", "joint_acceleration_0", "joint_acceleration_1", "joint_acceleration_2"]
    return a, b, c, lo, hi, x_max, names


def _stage_rows(a, b, c, lo, hi, x_max, s_fine, stage):
    """The rows of TOPP-RA's stages when stage i spans the fine grid points
    stage[i] .. stage[i + 1] of s_fine (at most `sub` intervals): on a stage, u is constant and
    x = s_dot^2 grows linearly, x(s) = x_i + 2 (s - s_i) u, so a row at a fine point s_f of the
    stage, a(s_f) u + b(s_f) x(s_f) + c(s_f), is the exact row
    (a(s_f) + 2 (s_f - s_i) b(s_f)) u + b(s_f) x_i + c(s_f) of the stage's own (u, x_i) (one
    interval per stage: toppra's interpolation discretization). The speed bounds at the fine
    points after s_i become the rows (2 (s_f - s_i) u + x_i) / x_max(s_f) <= 1.
    Returns a, b, c (N + 1, m (sub + 1) + sub), F, g (identical at every stage), xbound (N + 1, 2)."""
    m = a.shape[1]
    sub = int(np.diff(stage).max())
    nxt = np.r_[stage[1:], stage[-1]]
    f = np.minimum(stage[:, None] + np.arange(sub + 1)[None], nxt[:, None])     # (N + 1, sub + 1)
    delta = (s_fine[f] - s_fine[f[:, :1]])[..., None]                           # s_f - s_i
    n_st = len(stage)
    a_st = (a[f] + 2.0 * delta * b[f]).reshape(n_st, -1)
    b_st = b[f].reshape(n_st, -1)
    c_st = c[f].reshape(n_st, -1)
    inner = f[:, 1:]
    inv = np.where(np.isfinite(x_max[inner]), 1.0 / x_max[inner], 0.0)          # (N + 1, sub)
    a_st = np.hstack([a_st, 2.0 * delta[:, 1:, 0] * inv])
    b_st = np.hstack([b_st, inv])
    c_st = np.hstack([c_st, np.zeros_like(inv)])
    M = m * (sub + 1)
    F = np.zeros((2 * M + sub, M + sub))
    F[:M, :M] = np.eye(M)
    F[M:2 * M, :M] = -np.eye(M)
    F[2 * M:, M:] = np.eye(sub)
    g = np.r_[np.tile(hi, sub + 1), -np.tile(lo, sub + 1), np.ones(sub)]
    xbound = np.column_stack([np.zeros(n_st), x_max[stage]])
    return a_st, b_st, c_st, F, g, xbound


def _toppra_constraint(a, b, c, F, g, xbound):
    """One toppra LinearConstraint holding every stage's rows (from _stage_rows; the
    discretization is already in them, so toppra takes them as collocation rows)."""
    import toppra.constraint as tc

    class Rows(tc.LinearConstraint):
        def __init__(self):
            super().__init__()
            self.identical = True
            self.discretization_type = tc.DiscretizationType.Collocation
            self.n_extra_vars = 0

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return a, b, c, F, g, None, xbound  # (a, b, c, F, g, ubound, xbound)

    return Rows()


@dataclass
class TimingResult:
    """A timed path: the TOPP-RA progress, the path, and what bounded it."""

    path: WholeBodyPath
    progress: TimedProgress
    limits: TimingLimits
    info: dict

    @property
    def duration(self) -> float:
        return self.progress.duration


def path_clearance(am, path: WholeBodyPath, obstacles, exact_below: float | None = None):
    """s -> the robot's smallest distance [m] to the obstacles ([(Superquadric, 4x4 pose)]) at the
    path's points (AerialManipulator.clearance): the clearance TimingLimits.near_* caps the speed
    by. Only whether it is below near_clearance matters, so pairs whose bounding spheres are farther
    apart than `exact_below` (default: the robot file's near_clearance) are not solved (their lower
    bound is returned, which is >= exact_below)."""
    if exact_below is None:
        exact_below = TimingLimits.from_config(am.config).near_clearance

    def f(s):
        xi = path(np.asarray(s, float), 0)
        return am.clearance(xi[:, :6], xi[:, 6:], obstacles, exact_below)[0]

    return f


def time_path(am, path: WholeBodyPath, lim: TimingLimits, grid_points: int | None = None,
              check_factor: int = 3, clearance=None) -> TimingResult:
    """The fastest rest-to-rest timing of `path` within `lim`: TOPP-RA keeping every row on a
    uniform fine grid of about path.length / lim.grid_step points (KNOT_EVERY per knot interval,
    at most MAX_GRID; or `grid_points`) in at most MAX_STAGES stages, then a check of every row
    at `check_factor` - 1 points between each pair of fine points, and, where a row is exceeded
    there (the fine grid's discretization
    error), the whole timing slowed uniformly by the factor that restores it (t -> lambda t
    divides the rates by lambda and the dynamic part of every row by lambda^2; info['stretch']).
    Raises ValueError when no timing is feasible (e.g. a thrust bound that even hovering
    violates), naming the row and where."""
    import toppra.algorithm as ta_algo

    t0 = time.perf_counter()
    # the fine grid holds every knot of the spline (xi'' is linear between knots, so the rows'
    # extremes sit at knots or are resolved between them), KNOT_EVERY steps per knot interval;
    # TOPP-RA's stages span `sub` fine intervals each (at most MAX_STAGES stages) and keep every
    # fine point's rows exactly (_stage_rows)
    n_int = getattr(path, "knot_intervals", None) or max(1, math.ceil(path.length / (KNOT_EVERY * lim.grid_step)))
    n_f = int(grid_points or min(MAX_GRID, KNOT_EVERY * n_int + 1))
    fine = np.linspace(path.s[0], path.s[-1], n_f)
    sub = max(1, math.ceil((n_f - 1) / (MAX_STAGES - 1)))
    stage = np.r_[np.arange(0, n_f - 1, sub), n_f - 1]
    grid = fine[stage]
    a, b, c, lo, hi, x_max, names = limit_rows(am, path, fine, lim, clearance)
    # at rest (x = u = 0) every row must already hold: the hover thrusts with the arm's weight
    bad = np.nonzero((c < lo - 1e-12) | (c > hi + 1e-12))
    if len(bad[0]):
        k, j = int(bad[0][0]), int(bad[1][0])
        raise ValueError(f"timing: {names[j]} = {c[k, j]:.4g} at rest at s = {fine[k]:.4f} lies outside "
                         f"[{lo[j]:.4g}, {hi[j]:.4g}] (timing.thrust_margin = {lim.thrust_margin!r} too large "
                         f"for the hover thrusts with the arm's weight?)")
    # TOPP-RA gets the limits tightened by TIGHTEN (the rows between the fine points differ from
    # those at them by about that); the check below restores the exact limits where needed
    lo_t, hi_t, x_max_t = _tightened(lo, hi, x_max, TIGHTEN)
    rows = _stage_rows(a, b, c, lo_t, hi_t, x_max_t, fine, stage)
    t_rows = time.perf_counter()
    inst = ta_algo.TOPPRA([_toppra_constraint(*rows)], _PathAdapter(path), gridpoints=grid, solver_wrapper="seidel")
    sdd, sd, _ = inst.compute_parameterization(0.0, 0.0)
    t_solve = time.perf_counter()
    if sd is None or not np.all(np.isfinite(sd)):
        raise ValueError(f"timing: TOPP-RA found no feasible timing ({inst.problem_data.return_code})")
    between = (fine[:-1, None] + np.diff(fine)[:, None] * (np.arange(1, check_factor) / check_factor)[None]).ravel()
    stretch = _stretch_needed(am, path, TimedProgress(grid, sd), lim, between, TIGHTEN, clearance)
    prog = TimedProgress(grid, sd / stretch)
    t_end = time.perf_counter()
    info = {"grid_points": int(n_f), "stages": len(stage), "rows_s": t_rows - t0, "toppra_s": t_solve - t_rows, "check_s": t_end - t_solve,
            "total_s": t_end - t0, "duration_s": prog.duration, "stretch": float(stretch),
            "path_length_m": path.length, "path_deviation": path.deviation}
    return TimingResult(path, prog, lim, info)


def _tightened(lo, hi, x_max, tighten: float):
    """The limits tightened by the relative `tighten`: the 6 thrust rows by that share of their
    range from both ends, the symmetric rows (and the speeds, x_max = v^2 / |v'|^2) by that share
    of their bound."""
    room = hi - lo
    thrust = np.arange(len(lo)) < 6
    return (np.where(thrust, lo + tighten * room, lo * (1.0 - tighten)),
            np.where(thrust, hi - tighten * room, hi * (1.0 - tighten)), x_max * (1.0 - tighten) ** 2)


def _stretch_needed(am, path, prog, lim: TimingLimits, s, tighten: float = 0.0, clearance=None) -> float:
    """The smallest lambda >= 1 such that the timing slowed by lambda keeps every row, tightened
    by `tighten` as for TOPP-RA, at the path parameters s (time_path: `check_factor` - 1 points
    evenly between each pair of fine grid points, whose own rows TOPP-RA keeps exactly; the
    tightening then covers the rows' variation between those points)."""
    a, b, c, lo, hi, x_max, _ = limit_rows(am, path, s, lim, clearance)
    lo, hi, x_max = _tightened(lo, hi, x_max, tighten)
    k = np.clip(np.searchsorted(prog.s, s, side="right") - 1, 0, len(prog.u) - 1)
    x = np.interp(s, prog.s, prog.sd ** 2)  # x = s_dot^2 is linear in s on a constant-u segment
    u = prog.u[k]
    lam2 = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        lam2 = max(lam2, float(np.nanmax(np.where(x_max > 0, x / x_max, 1.0))))
        dyn = a * u[:, None] + b * x[:, None]   # the part that scales with 1 / lambda^2
        room = np.where(dyn > 0, hi - c, c - lo)
        ratio = np.where(np.abs(dyn) > 1e-12, np.abs(dyn) / np.maximum(room, 1e-12), 0.0)
    lam2 = max(lam2, float(ratio.max()))
    return math.sqrt(lam2) * (1.0 + 1e-9) if lam2 > 1.0 else 1.0


class _PathAdapter:
    """Not used by the constraint (it carries its own rows); TOPP-RA only needs the interval."""

    def __init__(self, path):
        self.path = path
        self.dof = 9
        self.path_interval = np.array([path.s[0], path.s[-1]])

    def __call__(self, s, order=0):
        return self.path(s, order)


# -- the independent-of-toppra check ---------------------------------------------------------------

def check(am, xi, xi_dot, xi_ddot, lim: TimingLimits) -> dict:
    """Worst value of every limit over sampled states (n, 9) each: peak base speed and
    acceleration, vertical, yaw and joint rates and accelerations, min / max thrust (the product's
    model rows, thrusts_along) and the min thrust margin to the *vehicle's* limits."""
    T = thrusts_along(am, xi, xi_dot, xi_ddot)
    return {
        "base_speed": float(np.hypot(xi_dot[:, 0], xi_dot[:, 1]).max()),
        "base_acceleration": float(np.hypot(xi_ddot[:, 0], xi_ddot[:, 1]).max()),
        "vertical_speed": float(np.abs(xi_dot[:, 2]).max()),
        "vertical_acceleration": float(np.abs(xi_ddot[:, 2]).max()),
        "yaw_rate": float(np.abs(xi_dot[:, 5]).max()),
        "yaw_acceleration": float(np.abs(xi_ddot[:, 5]).max()),
        "joint_speed": np.abs(xi_dot[:, 6:]).max(axis=0).tolist(),
        "joint_acceleration": np.abs(xi_ddot[:, 6:]).max(axis=0).tolist(),
        "thrust_min": float(T.min()),
        "thrust_max": float(T.max()),
        "thrust_margin": float(min(T.min() - lim.thrust_min, lim.thrust_max - T.max())),
    }


# -- the approach leg of a plan, for `sqam plan` -----------------------------------------------------

def plan_timing(plan, mode: str | None = None, am=None, ramp: float = 2.0, samples: int = 400) -> dict:
    """The approach leg of `plan` timed by `mode` ('feasible' or 'paper'; None: the scenario's):
    duration, the timing's own wall time, and `samples` profiles over t (base speed, yaw rate,
    joint speeds, thrusts) plus their :func:`check` figures. ramp: the paper timing's ramps [s]
    (MissionOptions.ramp_s)."""
    from .model import AerialManipulator

    mode = plan.scenario.timing if mode is None else mode
    if mode not in TIMINGS:
        raise ValueError(f"timing = {mode!r} must be one of {', '.join(TIMINGS)}")
    am = am or AerialManipulator(plan.scenario.robot)
    lim = TimingLimits.from_config(am.config)
    t0 = time.perf_counter()
    if mode == "paper":
        path, prog, info = WholeBodyPath.from_plan(plan, "linear"), RampedProgress(plan.duration, ramp), {}
    else:
        res = time_path(am, WholeBodyPath.from_plan(plan, "cubic", lim), lim)
        path, prog, info = res.path, res.progress, res.info
    wall = info.get("total_s", time.perf_counter() - t0)  # the timing itself (not the first toppra import)
    t = np.linspace(0.0, prog.duration, samples)
    xi, xd, xdd = sample(path, prog, t)
    T = thrusts_along(am, xi, xd, xdd)
    return {"timing": mode, "duration_s": float(prog.duration), "timing_wall_s": float(wall), "info": info,
            "t": t, "base_speed": np.hypot(xd[:, 0], xd[:, 1]), "yaw_rate": xd[:, 5], "joint_speed": xd[:, [6, 8]],
            "thrusts": T, "check": check(am, xi, xd, xdd, lim), "limits": lim}
