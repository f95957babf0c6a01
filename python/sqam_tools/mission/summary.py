"""The typed mission summary (:class:`MissionSummary`): the outcome, the flight's figures and the
checks of one run, built once by :func:`summarize_run` and read by the CLI, the sweep, the
replay and the exports; ``to_dict()`` is summary.json.

A summary is also a read-only mapping over summary.json's keys (``summary["min_h"]``,
``summary.get("hold")``, ``dict(summary)``): the value of a key is its JSON form (the nested
reports as dicts, tuples as lists), so code written against summary.json reads a live summary
the same way. Typed code reads the attributes (``summary.hold.reason``).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control import ROBOT_SQ_NAMES
from ..envelope import BarrierPreflight, Preflight
from .checks import GovernorReport, HoldReport, governor_report, hold_report, lost_control_at, ring_crossings

if TYPE_CHECKING:
    from ..model import AerialManipulator
    from .targets import MissionTargets

#: Wall-clock fields of the summary (differ between two otherwise identical runs).
TIMING_FIELDS = ("controller_step_ns", "simulation_wall_s", "planning_time_s", "check_wall_s", "approach_timing_s")

THRUST_TOLERANCE_N = 1e-9  # [N] a thrust this far past a limit still counts as within it (rounding)


def thrusts_within(limits, thrust_min: float, thrust_max: float) -> bool:
    """The flight's extreme thrusts inside the vehicle's limits (eq. 22 bounds, THRUST_TOLERANCE_N)."""
    lo, hi = limits
    return bool(thrust_min >= lo - THRUST_TOLERANCE_N and thrust_max <= hi + THRUST_TOLERANCE_N)


@dataclass(frozen=True)
class StepTimes:
    """Percentiles of the controller's step time over the flight [ns] (the log's ``timing_ns``)."""

    p50: float
    p90: float
    p99: float
    max: float

    @classmethod
    def of(cls, x) -> StepTimes:
        x = np.asarray(x, float)
        return cls(float(np.percentile(x, 50)), float(np.percentile(x, 90)), float(np.percentile(x, 99)),
                   float(np.max(x)))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ClosestApproach:
    """Where the independent check found the minimum robot-obstacle distance. The names are None
    when that minimum is a culled pair's lower bound (no pair solved there); all None without samples."""

    t: float | None          # [s]
    robot_sq: str | None     # a ROBOT_SQ_NAMES entry
    obstacle: str | None     # the scenario's obstacle name

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class MissionSummary(Mapping):
    """One flown mission, summarized (summary.json; field order is the file's key order).

    The nested dicts (``ablation``, ``barrier_envelope``, ``phases``, ``mission_options``, ...)
    are the run's own objects: read them, do not change them."""

    scenario: str                     # the scenario's name
    seed: int                         # the plant's noise seed
    ablation: dict                    # {'hocbf': HOCBF rows on, 'dob': disturbance observer on}
    disturbance_overrides: dict       # _core.PlantConditions fields that overrode the scenario's
    barrier_envelope: dict            # the HOCBF margin's disturbance envelope and where each field came from
    min_h: float                      # [-] min over the flight of the controller's h_co (eq. 18-21)
    thrust_min_N: float               # [N] smallest rotor thrust flown
    thrust_max_N: float               # [N] largest rotor thrust flown
    thrust_limits_N: tuple            # [N] (T_min, T_max) of the vehicle (eq. 22)
    min_distance_m: float             # [m] independent min robot-obstacle distance (closest_points; inf: no sample)
    min_distance_where: ClosestApproach
    min_distance_check: str           # how min_distance_m was checked
    ring_passed: bool | None          # the end-effector path crossed the ring's disc inside its radius (None: no ring)
    ring_min_radial_m: float | None   # [m] closest disc crossing from the ring's centre
    ring_radius_m: float | None       # [m]
    returned: bool                    # final base position within return_tolerance_m of the start hover point
    return_error_m: float             # [m] final base position error to the start hover point
    return_tolerance_m: float         # [m]
    max_tracking_error_m: float       # [m] max |p - p_t| (the targets as flown, at the governor's time)
    rms_tracking_error_m: float       # [m]
    final_position_error_m: float     # [m] |p - p_t| at the last sample
    governor: GovernorReport
    control_lost_at_s: float | None   # [s] first loss of control (checks.lost_control_at), None: never
    stopped: bool                     # the supervisor stopped and held (hold)
    hold: HoldReport
    preflight: Preflight              # thrust authority against the plant's disturbances (envelope.preflight)
    preflight_barrier: BarrierPreflight | None  # the barrier's standoff along the targets (None: HOCBF off)
    statuses_seen: tuple              # controller Status names logged (sorted)
    fallback_steps: int               # steps whose full QP failed (iteration_limit / infeasible: thrust-only QP or hover)
    variant: str                      # 'default' or 'paper' (sqam_tools.variant)
    reverted: tuple                   # deviation keys reverted (sqam_tools.variant.KEYS; all of them: 'paper')
    phases: list                      # [{'name', 't0', 't1'}] of the timed mission [s]
    controller_step_ns: StepTimes     # [ns]
    simulated_s: float                # [s] flight duration
    simulation_wall_s: float          # [s] wall time of the closed loop
    check_wall_s: float               # [s] wall time of the independent checks
    planning_time_s: float            # [s] wall time of the planner
    plan_min_distance_m: float        # [m] the plan's own min clearance
    plan_reached: bool                # the plan reached the target
    mission_options: dict             # MissionOptions as flown (tuples as lists)
    timing: str                       # 'feasible' or 'paper' (mission_targets)
    mission_duration_s: float         # [s] the timed mission (without the governor's waits)
    leg_durations_s: dict             # [s] per phase
    approach_timing_s: float | None   # [s] wall time of the approach's TOPP-RA timing (None: 'paper')
    plan_peak_base_speed_mps: float   # [m/s] of the timed targets
    plan_peak_yaw_rate_radps: float   # [rad/s]
    plan_peak_joint_speed_radps: float  # [rad/s]
    plan_thrust_margin_N: float       # [N] min margin of the timed targets' model thrusts to either limit
    flight_peak_base_speed_mps: float  # [m/s] flown
    flight_peak_yaw_rate_radps: float  # [rad/s]
    flight_peak_joint_speed_radps: float  # [rad/s]
    flight_thrust_margin_N: float     # [N] min margin of the flown thrusts to either limit
    safe: bool                        # finite, control kept, min_h > 0, min_distance_m > 0, thrusts within limits
    task_completed: bool              # safe, not stopped, returned, and the ring passed (when there is one)

    # -- derived figures (not in summary.json) -------------------------------------------------
    @property
    def thrust_margin_low_N(self) -> float:
        """[N] min T - T_min over the flight (< 0: the lower limit was crossed)."""
        return self.thrust_min_N - self.thrust_limits_N[0]

    @property
    def thrust_margin_high_N(self) -> float:
        """[N] T_max - max T over the flight (< 0: the upper limit was crossed)."""
        return self.thrust_limits_N[1] - self.thrust_max_N

    @property
    def thrusts_within_limits(self) -> bool:
        return thrusts_within(self.thrust_limits_N, self.thrust_min_N, self.thrust_max_N)

    @property
    def h_nonneg(self) -> bool:
        """h_co >= 0 throughout the flight."""
        return bool(self.min_h >= 0.0)

    # -- summary.json ----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """summary.json: every field in order, the nested reports as plain dicts (JSON types)."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}

    def __getitem__(self, key: str) -> Any:
        if key not in _FIELD_NAMES:
            raise KeyError(key)
        return _plain(getattr(self, key))

    def __iter__(self):
        return iter(_FIELD_NAMES)

    def __len__(self) -> int:
        return len(_FIELD_NAMES)


_FIELD_NAMES = tuple(f.name for f in fields(MissionSummary))


def _plain(v):
    """A field's summary.json form."""
    if hasattr(v, "to_dict"):
        return v.to_dict()
    if hasattr(v, "as_dict"):
        return v.as_dict()
    if isinstance(v, tuple):
        return list(v)
    return v


def summarize_run(r, seed: int, use_dob: bool, disturbance, check_every: int) -> MissionSummary:
    """The mission summary of a finished flight (`r`: the run's flight._Run, flown and checked)."""
    from .. import _core

    sc, log, opts, safety, p, dt = r.sc, r.log, r.opts, r.safety, r.plan, r.dt
    c_idx, c_dist, c_pair = r.c_idx, r.c_dist, r.c_pair
    worst = int(np.argmin(c_dist)) if len(c_dist) else -1
    solved_pair = worst >= 0 and c_pair[worst, 0] >= 0  # else the minimum is a culled pair's lower bound
    q = np.asarray(log["q"])
    T = np.asarray(log["T"])
    q_t = np.asarray(log["q_t"])  # the targets as flown (at the governor's time)
    track = np.linalg.norm(q[:, :3] - q_t[:, :3], axis=1)
    st_log = np.asarray(log["status"]).astype(int)
    statuses = sorted({str(_core.Status(int(v))) for v in np.unique(st_log)})
    failed = np.isin(st_log, [int(_core.Status.iteration_limit), int(_core.Status.infeasible)])
    vehicle = r.am.config["vehicle"]
    limits = (float(vehicle["thrust_min"]), float(vehicle["thrust_max"]))
    home = q_t[-1, :3]
    ret_err = float(np.linalg.norm(q[-1, :3] - home))
    ring = None
    if sc.ring is not None:
        ring = ring_crossings(r.eef, sc.ring.center, sc.ring.radius, sc.ring.axis_yaw)
    ring_passed = bool(ring["passed"]) if ring is not None else None
    finite = bool(np.all(np.isfinite(q)) and np.all(np.isfinite(T)))
    hold = hold_report(log, c_idx, c_dist, stall_s=opts.governor_stall_s if opts.governor else 0.0)
    lost_at = lost_control_at(log, q, track, hold)
    min_h, min_distance = float(np.min(log["h_min"])), float(c_dist[worst]) if worst >= 0 else float("inf")
    thrust_min, thrust_max = float(T.min()), float(T.max())
    returned = bool(finite and ret_err <= opts.return_tolerance_m)
    safe = bool(finite and lost_at is None and min_h > 0 and min_distance > 0
                and thrusts_within(limits, thrust_min, thrust_max))
    return MissionSummary(
        scenario=sc.name,
        seed=int(seed),
        ablation={"hocbf": bool((safety or {}).get("barrier_enabled", True)), "dob": bool(use_dob)},
        disturbance_overrides=dict(disturbance or {}),
        barrier_envelope=r.env_info,
        min_h=min_h,
        thrust_min_N=thrust_min,
        thrust_max_N=thrust_max,
        thrust_limits_N=limits,
        min_distance_m=min_distance,
        min_distance_where=ClosestApproach(float(log["t"][c_idx[worst]]) if worst >= 0 else None,
                                           ROBOT_SQ_NAMES[c_pair[worst, 0]] if solved_pair else None,
                                           sc.obstacles[c_pair[worst, 1]].name if solved_pair else None),
        min_distance_check="closest_points between the 8 logged robot SQ poses and every obstacle SQ, "
                           f"every {check_every} control periods",
        ring_passed=ring_passed,
        ring_min_radial_m=ring["min_radial_m"] if ring is not None else None,
        ring_radius_m=float(sc.ring.radius) if sc.ring is not None else None,
        returned=returned,
        return_error_m=ret_err,
        return_tolerance_m=float(opts.return_tolerance_m),
        max_tracking_error_m=float(track.max()),
        rms_tracking_error_m=float(np.sqrt(np.mean(track ** 2))),
        final_position_error_m=float(track[-1]),
        governor=governor_report(log, r.targets, opts),
        control_lost_at_s=lost_at,
        stopped=hold.stopped,
        hold=hold,
        preflight=r.pre,
        preflight_barrier=r.pre_b,
        statuses_seen=tuple(statuses),
        fallback_steps=int(np.count_nonzero(failed)),
        variant=str((r.vr or {}).get("variant", "default")),
        reverted=tuple((r.vr or {}).get("reverted", ())),
        phases=r.phases,
        controller_step_ns=StepTimes.of(np.asarray(log["timing_ns"])[:, -1]),
        simulated_s=float(len(log["t"]) * dt),
        simulation_wall_s=float(r.sim_wall),
        check_wall_s=float(r.check_wall),
        planning_time_s=float(p.metrics["planning_time_s"]),
        plan_min_distance_m=float(p.metrics["min_distance_m"]),
        plan_reached=bool(p.metrics["reached"]),
        mission_options={k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()},
        **timing_summary(r.am, r.targets, log),
        safe=safe,
        task_completed=bool(safe and not hold.stopped and returned and ring_passed is not False),
    )


def timing_summary(am: AerialManipulator, tg: MissionTargets, log: dict, stride_s: float = 0.02) -> dict:
    """Summary fields of the timing (issue 13 item 6): the mission duration and timing used, the
    peaks of the timed plan (base speed, yaw rate, joint speed) and of the flight, the min thrust
    margin to either vehicle limit of the timed plan (its thrusts from the model rows of
    sqam_tools.timing, sampled every `stride_s` s) and of the flight."""
    from .. import timing as tm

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


def summary_without_timing(summary: Mapping) -> dict:
    """The summary (a MissionSummary or its summary.json dict) minus its wall-clock fields
    (TIMING_FIELDS): equal for equal runs."""
    return {k: v for k, v in summary.items() if k not in TIMING_FIELDS}
