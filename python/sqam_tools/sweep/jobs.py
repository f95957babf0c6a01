"""One run of a sweep: the campaign's scenario and ranges (:func:`prepare`), one job per run
index (:func:`jobs_for`), its perturbed scene and draws (:func:`job_scenario`) and the flight
that becomes its runs.csv row (:func:`run_one`, read from the run's MissionSummary)."""
from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from ..config import read_yaml
from ..scenario import config_dir, load_scenario, scenario_path
from .ranges import default_ranges_path, load_ranges, perturb
from .rows import COLUMNS

GENERATED = "generated"


def generated_kinds(scenario) -> tuple[str, ...] | None:
    """The scene families of a ``generated[:KIND,...]`` campaign, or None for a scenario."""
    from .. import scenes

    name = str(scenario)
    if name != GENERATED and not name.startswith(GENERATED + ":"):
        return None
    kinds = tuple(k for k in name[len(GENERATED) + 1:].split(",") if k) or scenes.KINDS
    for k in kinds:
        if k not in scenes.KINDS:
            raise ValueError(f"scenario = {name!r}: {k!r} is not a scene family (known: {', '.join(scenes.KINDS)})")
    return kinds


def prepare(scenario: str | os.PathLike, ranges: str | os.PathLike | dict | None = None) -> tuple[dict, dict, str]:
    """(raw scenario dict with an absolute robot path, validated ranges, scenario label).

    For ``generated[:KIND,...]`` the raw dict is ``{"generated": [KIND, ...]}``: each job builds
    its own scene (:func:`job_scenario`)."""
    kinds = generated_kinds(scenario)
    if kinds is not None:
        raw, name = {GENERATED: list(kinds)}, GENERATED
    else:
        sc = load_scenario(scenario)  # validates the nominal scenario first
        raw = read_yaml(scenario_path(scenario))
        raw["robot"] = str(sc.robot)
        name = sc.name
    if ranges is None:
        ranges = default_ranges_path(name)
        if ranges is None:
            raise ValueError(f"no perturbation ranges for scenario {name!r}: pass --ranges FILE "
                             f"(see {config_dir() / 'sweeps' / 'lab.yaml'})")
    return raw, load_ranges(ranges), name


def jobs_for(raw, ranges, seed0, indices, duration=None, settle=None, check_every=20, timing=None,
             safety=None, variant: str = "default") -> list[dict]:
    """One job per run index; timing: 'feasible' / 'paper' for every run (None: the scenario's);
    safety: _core.SafetySettings overrides for every run (None: defaults); variant: 'default' or
    'paper' (sqam_tools.variant) for every run."""
    from ..variant import reverted

    reverted(variant)  # validated before any run
    return [dict(scenario=raw, ranges=ranges, seed0=int(seed0), index=int(i), duration=duration, timing=timing,
                 settle=float(ranges["run"]["settle"] if settle is None else settle),
                 check_every=int(check_every),
                 safety=dict(safety) if safety else None, variant=variant)
            for i in indices]


def job_scenario(job: dict) -> tuple[dict, dict]:
    """The perturbed scenario dict of run ``job['index']`` (with the job's T_d and timing
    overrides) and its drawn parameters: Generator(seed0, index)'s draws.

    A ``generated`` campaign's run builds its scene first (:func:`generated_scene`); a family
    that yields no valid scene for that seed raises ValueError (the row: ``invalid_scene``)."""
    base = job["scenario"]
    if GENERATED in base:
        base = generated_scene(base[GENERATED], int(job["seed0"]), int(job["index"]))
    raw, params = perturb(base, job["ranges"], np.random.default_rng([int(job["seed0"]), int(job["index"])]))
    params["scene"] = str(raw.get("name", ""))
    if job.get("duration") is not None:
        raw["duration"] = float(job["duration"])
    if job.get("timing") is not None:
        raw["timing"] = job["timing"]
    return raw, params


def generated_scene(kinds, seed0: int, index: int) -> dict:
    """Scene ``index`` of a generated campaign: family ``kinds[index % len(kinds)]``, seed
    ``seed0 + index // len(kinds)`` (as benchmarks/generated_flights.py numbers its scenes)."""
    from .. import scenes

    kind = kinds[index % len(kinds)]
    seed = int(seed0) + index // len(kinds)
    try:
        return scenes.generate_dict(kind, seed)
    except RuntimeError as exc:  # no valid draw of that family for the seed
        raise ValueError(str(exc)) from None


def run_kwargs(job: dict, params: dict) -> dict:
    """mission.run's keyword arguments (besides the scenario) for a job and its draws."""
    return dict(settle=float(job["settle"]), seed=params["noise_seed"], progress=None,
                check_every=int(job.get("check_every", 20)), safety=job.get("safety"),
                envelope=campaign_envelope(job["ranges"]), refuse_blocked=bool(job.get("refuse_blocked", False)),
                variant=job.get("variant", "default"))


def campaign_envelope(ranges: dict) -> dict:
    """The disturbance the controller's barrier is sized for in a campaign (plant terms, for
    sqam_tools.envelope.barrier_envelope): the largest gust peak and wind force of the ranges."""
    return {"gust_peak": float(ranges["gust"]["peak"][1]), "wind_force": [float(ranges["wind"]["force"][1]), 0.0, 0.0]}


def run_one(job: dict) -> dict:
    """Fly run ``job['index']`` of a sweep; never raises for a bad draw (the row records it).

    job: scenario (raw dict, robot path absolute), ranges (validated), seed0, index,
    duration (T_d override or None), settle, check_every."""
    from .. import mission

    t0 = time.perf_counter()
    seed0, index = int(job["seed0"]), int(job["index"])
    row: dict[str, Any] = {c: None for c in COLUMNS}
    row.update(run=index, seed0=seed0)
    try:
        raw, params = job_scenario(job)
        row.update(**params)
        sc = load_scenario(raw)
    except ValueError as exc:
        row.update(outcome="invalid_scene", message=str(exc), success=False)
    else:
        try:
            res = mission.run(sc, **run_kwargs(job, params))
        except mission.PreflightRefused as exc:
            row.update(outcome="refused", message=str(exc), success=False)
        except ValueError as exc:  # the planner's infeasibility reports (target unreachable, no path, ...)
            row.update(outcome="plan_failed", message=str(exc), success=False)
        except Exception as exc:  # noqa: BLE001 -- recorded, the campaign goes on
            row.update(outcome="error", message=f"{type(exc).__name__}: {exc}", success=False)
        else:
            row.update(flown_row(res))
    row["message"] = " ".join(str(row["message"] or "").split())  # one CSV line per row
    row["wall_s"] = time.perf_counter() - t0
    return row


def flown_row(res) -> dict:
    """The result columns of a flown run (a mission.MissionResult), read from its MissionSummary."""
    s = res.summary
    c, hold, pre = s.controller_step_ns, s.hold, s.preflight
    notes = []
    if s.stopped:
        notes.append(f"stopped and held at t = {hold.t_s:.2f} s ({hold.reason}), drift {hold.drift_m:.3f} m")
    if not pre.ok:
        notes.append("pre-flight: " + pre.message)
    return dict(
        outcome="flown", message="; ".join(notes), plan_status=str(res.plan.info.get("status", "")),
        plan_reached=s.plan_reached, safe=s.safe, h_nonneg=s.h_nonneg, thrust_ok=s.thrusts_within_limits,
        # the task sequence's checks; success: safe, ring passed (when there is one), back at the start
        ring_passed=s.ring_passed, returned=s.returned, task_completed=s.task_completed,
        success=bool(s.task_completed and s.plan_reached),
        min_h=s.min_h, thrust_min_N=s.thrust_min_N, thrust_max_N=s.thrust_max_N,
        margin_low_N=s.thrust_margin_low_N, margin_high_N=s.thrust_margin_high_N,
        min_distance_m=s.min_distance_m, plan_min_distance_m=s.plan_min_distance_m,
        final_position_error_m=s.final_position_error_m, max_tracking_error_m=s.max_tracking_error_m,
        statuses="|".join(s.statuses_seen), stopped=s.stopped, hold_reason=hold.reason or "", hold_at_s=hold.t_s,
        hold_drift_m=hold.drift_m, held_safely=hold.held_safely, preflight_ok=pre.ok,
        preflight_disturbance_N=pre.disturbance_N, preflight_authority_N=pre.authority_N,
        step_p50_ns=c.p50, step_p99_ns=c.p99, step_max_ns=c.max, planning_time_s=s.planning_time_s,
        simulation_wall_s=s.simulation_wall_s)
