"""``run``: plan, time the targets, pre-flight check, fly the closed loop in one C++ call, check
the flight independently and summarize it (:class:`MissionResult`)."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..control import simulate_controlled
from ..model import AerialManipulator
from ..scenario import Scenario, load_scenario
from .checks import clearance_history, eef_positions
from .options import MissionOptions, mission_options
from .summary import MissionSummary, summarize_run
from .targets import MissionTargets, mission_targets

LOC_TARGET_ERROR_M = 0.5  # [m] SafetySettings.loc_target_error of the mission's flights (controller.hpp)


class PreflightRefused(ValueError):
    """mission.run(refuse_blocked=True) would not fly: the pre-flight check found a passage where
    the robust standoff cannot be kept on both sides (``report``: envelope.BarrierPreflight as a dict)."""

    def __init__(self, message: str, report: dict):
        super().__init__(message)
        self.report = report


@dataclass
class MissionResult:
    """A flown mission: the scenario, the plan, the controller's log (with the independent
    clearance check's ``clearance_t`` / ``clearance_m``), the typed summary and the timed targets."""

    scenario: Scenario
    plan: object
    log: dict
    summary: MissionSummary
    obstacles: list = field(default_factory=list)
    phases: list = field(default_factory=list)
    eef: np.ndarray | None = None       # (N, 3) logged end-effector positions (every eef_every samples)
    eef_t: np.ndarray | None = None
    options: MissionOptions | None = None
    targets: "MissionTargets | None" = None   # the timed targets flown (velocities, timing info)


def plant_scenario(sc: Scenario, seed: int = 1) -> dict:
    """The scenario's simulation block as the plant's PlantConditions fields."""
    s = sc.simulation
    out = {
        "mass_error": float(s.mass_error),
        "inertia_error": [float(s.inertia_error)] * 3,
        "wind_force": [float(v) for v in s.wind],
        "noise_position": float(s.position_noise_std),
        "noise_attitude": float(s.attitude_noise_std),
        "seed": int(seed),
    }
    if s.measurement_delay > 0:  # sensor latency (sim/plant.hpp: a ring buffer of measurements)
        out["measurement_delay"] = float(s.measurement_delay)
    if s.gust is not None:
        peak = np.asarray(s.gust.peak, float)
        mag = float(np.linalg.norm(peak))
        if mag > 0:
            out.update(gust_peak=mag, gust_direction=(peak / mag).tolist(), gust_start=float(s.gust.start),
                       gust_duration=float(s.gust.duration))
    return out


def run(scenario, settle: float = 5.0, safety: dict | None = None, seed: int = 1,
        check_every: int = 20, progress=None, use_dob: bool = True, mission: dict | MissionOptions | None = None,
        eef_every: int = 5, disturbance: dict | None = None, timing: str | None = None,
        envelope: dict | None = None, refuse_blocked: bool = False, planner: str | None = None,
        variant: str = "default", revert=()) -> MissionResult:
    """Plan and fly `scenario` (bundled name, path, dict or Scenario) through the task sequence.

    settle: hold at the end [s]. safety: _core.SafetySettings fields (e.g. {'barrier_enabled':
    False} drops the HOCBF rows). use_dob: False runs the outer loop without the disturbance
    observer. mission: MissionOptions fields. check_every / eef_every: sample strides of the
    independent collision check and of the end-effector path. disturbance: _core.PlantConditions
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
    planner: '2d', '3d' or 'auto' (sqam_tools.planner.plan; None: the scenario's ``planner``).
    variant: 'default' or 'paper' (the published method as written, :mod:`sqam_tools.variant`);
    revert: deviation keys (:data:`sqam_tools.variant.KEYS`) reverted on top of it. The variant's
    settings apply under the caller's (`safety` and `mission` keys win, an explicit `timing` wins).

    The phases, in order: :func:`_prepare_run` (plan, targets, plant, barrier settings),
    :func:`_preflight_run` (the pre-flight checks), :func:`_fly_run` (the closed loop in one C++
    call), :func:`_check_run` (the independent clearance check) and :func:`summary.summarize_run`.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    vr = _variant_run(variant, revert)
    opts = mission_options(_merged_mission(vr, mission))
    if not np.isfinite(settle) or settle < 0:
        raise ValueError(f"settle = {settle!r}: expected a finite number >= 0 [s]")
    say = progress or (lambda msg: None)
    r = _prepare_run(sc, opts, settle, safety, seed, disturbance, timing, envelope, say, vr=vr, planner=planner)
    _preflight_run(r, refuse_blocked, say)
    _fly_run(r, use_dob, say)
    _check_run(r, check_every, eef_every)
    summary = summarize_run(r, seed, use_dob, disturbance, check_every)
    log = r.log
    log["clearance_t"] = np.asarray(log["t"])[r.c_idx]
    log["clearance_m"] = r.c_dist
    return MissionResult(sc, r.plan, log, summary, r.obstacles, r.phases, r.eef, r.eef_t, opts, r.targets)


@dataclass(frozen=True)
class PreflightResult:
    """:func:`preflight`: the plan, its timed targets and the two pre-flight checks of a mission
    (``thrust``: envelope.Preflight, the disturbance envelope against the lateral authority;
    ``barrier``: envelope.BarrierPreflight, the robust standoff along the targets, None with the
    HOCBF rows off). ``flyable``: the barrier check found no blocked passage."""

    plan: object
    targets: MissionTargets
    thrust: object
    barrier: object

    @property
    def flyable(self) -> bool:
        return self.barrier is None or not self.barrier.blocked


def preflight(scenario, settle: float = 5.0, safety: dict | None = None, mission: dict | MissionOptions | None = None,
              timing: str | None = None, envelope: dict | None = None, plan=None,
              thrust: bool = True, variant: str = "default", revert=(), planner: str | None = None) -> PreflightResult:
    """The checks :func:`run` makes before it flies, without flying: plan `scenario` (or take
    `plan`, a planner.Plan of it), time the mission's targets and check them against the
    barrier's robust standoff under `envelope` (plant terms, as in :func:`run`; default: the
    scenario's ``simulation:`` block). The arguments are :func:`run`'s; ``thrust=False`` skips the
    thrust-authority check (``thrust`` is then None)."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    vr = _variant_run(variant, revert)
    r = _prepare_run(sc, mission_options(_merged_mission(vr, mission)), settle, safety, 1, None, timing, envelope,
                     lambda msg: None, plan=plan, vr=vr, planner=planner)
    _preflight_run(r, False, lambda msg: None, thrust=thrust)
    return PreflightResult(r.plan, r.targets, r.pre, r.pre_b)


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
    plant: dict                # the plant's PlantConditions fields
    safety: dict               # SafetySettings fields of the flight
    env_info: dict             # the barrier envelope (barrier_safety)
    vr: dict = None            # the variant's run options (sqam_tools.variant.run_options, + variant, reverted)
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


def _variant_run(variant: str, revert) -> dict:
    """The run options of a variant (sqam_tools.variant.run_options) with its name and reverted keys."""
    from .. import variant as variants

    out = variants.run_options(variant, revert)
    out.update(variant=variant, reverted=variants.reverted(variant, revert))
    return out


def _merged_mission(vr: dict, mission):
    """The variant's mission options under the caller's (a dict or MissionOptions)."""
    if isinstance(mission, MissionOptions) or not vr["mission"]:
        return mission
    return {**vr["mission"], **(mission or {})}


def _prepare_run(sc, opts, settle, safety, seed, disturbance, timing, envelope, say, plan=None, vr=None,
                 planner: str | None = None) -> _Run:
    """Plan the scene (unless `plan` is given), time the mission's targets, and size the barrier
    for the plant (`vr`: the variant's run options, :func:`_variant_run`; None: the default)."""
    from ..planner import plan as make_plan

    vr = vr or _variant_run("default", ())
    say(f"planning {sc.name} ..." + (f" (variant {vr['variant']}, reverted: {', '.join(vr['reverted'])})"
                                     if vr["reverted"] else ""))
    p = make_plan(sc, planner=planner, **vr["plan"]) if plan is None else plan
    am = AerialManipulator(sc.robot)
    dt = 1.0 / float(am.config["controller"]["rate_hz"])
    timing = (vr["timing"] or sc.timing) if timing is None else timing
    tg = mission_targets(p, sc, opts, dt, settle, timing, am)
    obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    # the controller's (and its pre-flight model's) view: long thin SQs as pieces (barrier_obstacles),
    # or the scene's own SQs (the paper: one row per pair of the scene)
    aspect = float(am.config["barrier"]["obstacle_max_aspect"]) if vr["barrier_pieces"] else math.inf
    ctrl_obstacles = barrier_obstacles(sc, aspect)
    plant = {**plant_scenario(sc, seed), **(disturbance or {})}
    safety = {**vr["safety"], **(safety or {})} if vr["safety"] else safety
    safety, env_info = barrier_safety(am, plant if envelope is None else envelope, safety)
    # the targets are a timed trajectory: held off it by more than this, the controller stops ('blocked')
    if not math.isfinite(am.config["safety"]["loc_target_error"]):  # am.yaml's safety: sets none
        safety.setdefault("loc_target_error", LOC_TARGET_ERROR_M)
    return _Run(sc, opts, p, am, dt, tg, obstacles, ctrl_obstacles, plant, safety, env_info, vr=vr)


def _preflight_run(r: _Run, refuse_blocked: bool, say, thrust: bool = True) -> None:
    """The pre-flight checks (thrust authority; the barrier's standoff along the targets)."""
    from ..envelope import barrier_preflight

    t, q_t, theta_t, phases = r.targets
    if thrust:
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
    # (none: eq. 22 and eq. 15 as printed, the paper's)
    ff = r.vr is None or r.vr["feedforward"]
    r.log = simulate_controlled(r.am, duration=duration, q_t=tg.q, theta_t=tg.theta, obstacles=r.ctrl_obstacles,
                                scenario=r.plant, safety=r.safety, use_dob=use_dob,
                                q_dot_t=tg.q_dot if ff else None, q_ddot_t=tg.q_ddot if ff else None,
                                theta_dot_t=tg.theta_dot if ff else None,
                                theta_ddot_t=tg.theta_ddot if ff else None, dob_warm_start=opts.dob_start == "converged",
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


def barrier_obstacles(sc: Scenario, max_aspect: float) -> list:
    """The scene's obstacles as the controller's HOCBF sees them: [(Superquadric, 4x4 pose)], each
    obstacle as :func:`sqam_tools.geometry.barrier_pieces` gives it (long thin box-like SQs as
    three pieces whose union contains the obstacle; robot file ``barrier.obstacle_max_aspect``).
    The planner, the timing and the independent checks keep the scene's own obstacles. Raises
    ValueError when the pieces exceed the controller's capacity (_core.MAX_OBSTACLES)."""
    from .. import _core
    from ..geometry import Superquadric, barrier_pieces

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


def barrier_safety(am: AerialManipulator, envelope: dict, safety: dict | None) -> tuple[dict, dict]:
    """(the SafetySettings overrides to fly with, the envelope report): the translational
    disturbance envelope derived from `envelope` (sqam_tools.envelope.barrier_envelope), each
    field unless `safety` sets it (then the caller's value stays, source 'safety')."""
    from ..envelope import barrier_envelope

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
    from ..envelope import preflight

    wind = np.asarray(plant.get("wind_force", [0.0, 0.0, 0.0]), float)
    gust = float(plant.get("gust_peak", 0.0)) * np.asarray(plant.get("gust_direction", [1.0, 0.0, 0.0]), float)
    thetas = np.asarray(theta_t, float)[:: max(1, len(theta_t) // 400)]
    return preflight(am, thetas, wind=wind, gust_peak=gust, mass_error=float(plant.get("mass_error", 0.0)),
                     yaws=np.linspace(0.0, np.pi / 3, 4))
