"""Monte-Carlo safety campaigns: ``sqam sweep SCENARIO --runs N``.

Each run ``i`` draws, from its own ``numpy.random.Generator`` seeded by ``(seed0, i)``, a
perturbed copy of the scenario (obstacle positions, yaw and sizes; start and target jitter),
a model mismatch (mass, inertia), a constant wind and a fan gust (magnitude, direction, start,
duration), sensor noise (and measurement latency when the simulator has it), then plans and
flies the mission's closed loop (:func:`sqam_tools.mission.run`) and records one row:

* ``min_h`` (min over the flight of the controller's h_co, eq. 18-21), the thrust margins
  ``margin_low_N = min T - T_min`` and ``margin_high_N = T_max - max T`` (eq. 22 bounds),
  the independent min robot-obstacle distance (``closest_points`` on the logged poses);
* ``outcome``: ``flown``, ``plan_failed`` (the perturbed scene is infeasible for the planner:
  a recorded outcome with its message, not a crash), ``refused`` (only for a job with
  ``refuse_blocked``: the pre-flight check found a passage where the robust standoff cannot be
  kept on both sides under the campaign's envelope; mission.PreflightRefused), ``invalid_scene``
  or ``error``;
* the controller's barrier is sized for the campaign's worst case (the ranges' largest gust and
  wind, :func:`campaign_envelope`), the same for every run: a run's own draw is not known to it;
* the planner's status, the controller statuses seen, the step timing p50/p99/max, wall time.

The ranges come from a YAML file (``config/sweeps/<scenario>.yaml``, every range documented with
its units there); :func:`load_ranges` validates it. Runs execute on a local spawn-safe process
pool or, with ``scheduler``, on a Dask distributed cluster (tasks submitted with ``pure=False``
so nothing is served from a cache). Every finished run is appended to ``runs.csv`` at once
(flushed and fsync'ed), so an interrupted sweep loses no finished run; ``resume`` skips the run
indices already in the file (a truncated last line, from a kill mid-write, is dropped and that
run is flown again). :func:`summarize` turns the CSV into the safety figures.

``SCENARIO`` may also be ``generated`` (or ``generated:KIND[,KIND...]``): a campaign over the
seeded scene families of :mod:`sqam_tools.scenes` instead of one perturbed scene. Run ``i``
flies the scene ``scenes.generate(KINDS[i % k], seed0 + i // k)`` (``k`` families; the same
scene as ``benchmarks/generated_flights.py --seed0 seed0``'s scene ``i``), perturbed and
disturbed by the ranges (default ``config/sweeps/generated.yaml``) with the same draws as above;
the row's ``scene`` column names it.
"""
from __future__ import annotations

import copy
import csv
import io
import json
import math
import os
import shlex
import time
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from .config import read_source, read_yaml
from .scenario import config_dir, load_scenario, scenario_path

# ---------------------------------------------------------------------------------------------
# Perturbation ranges
# ---------------------------------------------------------------------------------------------

# (section, key): ("half", upper bound) -> a number w >= 0, draws U(-w, w) around the nominal;
#                 ("interval", (lo, hi)) -> [a, b] with lo <= a <= b <= hi, draws U(a, b);
#                 ("number", (lo, hi)) -> a plain setting.
RANGE_SCHEMA: dict[tuple[str, str], tuple[str, Any]] = {
    ("obstacles", "position_xy"): ("half", 1.0),
    ("obstacles", "yaw"): ("half", math.pi),
    ("obstacles", "size_rel"): ("half", 0.5),
    ("start", "position_xy"): ("half", 1.0),
    ("start", "yaw"): ("half", math.pi),
    ("target", "position_xy"): ("half", 1.0),
    ("target", "heading"): ("half", math.pi),
    ("model", "mass_error"): ("interval", (-0.5, 0.5)),
    ("model", "inertia_error"): ("interval", (-0.5, 0.5)),
    ("wind", "force"): ("interval", (0.0, 20.0)),
    ("gust", "peak"): ("interval", (0.0, 20.0)),
    ("gust", "start"): ("interval", (0.0, 1e4)),
    ("gust", "duration"): ("interval", (1e-3, 1e4)),
    ("noise", "position_std"): ("interval", (0.0, 1.0)),
    ("noise", "attitude_std"): ("interval", (0.0, 1.0)),
    ("latency", "measurement_delay"): ("interval", (0.0, 0.25)),  # the plant buffers 255 periods (1 kHz)
    ("run", "settle"): ("number", (0.0, 1e4)),
    ("run", "success_tolerance"): ("number", (0.0, 10.0)),
}


def default_ranges_path(scenario_name: str) -> Path | None:
    p = config_dir() / "sweeps" / f"{scenario_name}.yaml"
    return p if p.is_file() else None


def load_ranges(source: str | os.PathLike | dict) -> dict:
    """Validated perturbation ranges (nested dict). Errors are ValueError naming the key and value."""
    raw, label = read_source(source, "<ranges>")
    if not isinstance(raw, dict):
        raise ValueError(f"{label}: top level = {raw!r} must be a mapping of sections")
    sections = sorted({s for s, _ in RANGE_SCHEMA})
    out: dict[str, dict] = {s: {} for s in sections}
    for sec, body in raw.items():
        if sec not in sections:
            raise ValueError(f"{label}: {sec} is not a known section (known: {', '.join(sections)})")
        if not isinstance(body, dict):
            raise ValueError(f"{label}: {sec} = {body!r} must be a mapping")
        for k in body:
            if (sec, k) not in RANGE_SCHEMA:
                known = ", ".join(k2 for s2, k2 in RANGE_SCHEMA if s2 == sec)
                raise ValueError(f"{label}: {sec}.{k} is not a known key (known: {known})")
    for (sec, key), (kind, bound) in RANGE_SCHEMA.items():
        path = f"{sec}.{key}"
        if key not in (raw.get(sec) or {}):
            raise ValueError(f"{label}: {path} is missing")
        v = raw[sec][key]

        def num(x, where):
            try:  # float() of an int beyond the double range raises OverflowError
                ok = not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(float(x))
            except OverflowError:
                ok = False
            if not ok:
                raise ValueError(f"{label}: {where} = {x!r} must be a finite number")
            return float(x)

        if kind == "half":
            w = num(v, path)
            if not 0.0 <= w <= bound:
                raise ValueError(f"{label}: {path} = {v!r} must be in [0, {bound:g}]")
            out[sec][key] = w
        elif kind == "interval":
            if not isinstance(v, (list, tuple)) or len(v) != 2:
                raise ValueError(f"{label}: {path} = {v!r} must be a list [low, high]")
            a, b = num(v[0], f"{path}[0]"), num(v[1], f"{path}[1]")
            lo, hi = bound
            if not lo <= a <= b <= hi:
                raise ValueError(f"{label}: {path} = {v!r} must satisfy {lo:g} <= low <= high <= {hi:g}")
            out[sec][key] = [a, b]
        else:
            x = num(v, path)
            lo, hi = bound
            if not lo <= x <= hi:
                raise ValueError(f"{label}: {path} = {v!r} must be in [{lo:g}, {hi:g}]")
            out[sec][key] = x
    return out


# ---------------------------------------------------------------------------------------------
# One run
# ---------------------------------------------------------------------------------------------

def _supports_latency() -> bool:
    """Latency needs the plant's measurement_delay field and a scenario key that carries it."""
    import dataclasses

    from . import _core
    from .scenario import Simulation

    return ("measurement_delay" in getattr(_core.Scenario, "_fields", ())
            and "measurement_delay" in {f.name for f in dataclasses.fields(Simulation)})


def perturb(raw: dict, ranges: dict, rng: np.random.Generator) -> tuple[dict, dict]:
    """A perturbed copy of the scenario dict and the drawn parameters.

    The draws happen in a fixed order and every range is drawn even when its width is zero, so
    a run's stream never depends on the other ranges' values."""
    sc = copy.deepcopy(raw)
    r = ranges
    p: dict[str, float] = {}
    U = rng.uniform
    w_xy, w_yaw, w_size = r["obstacles"]["position_xy"], r["obstacles"]["yaw"], r["obstacles"]["size_rel"]
    shift = 0.0
    for o in sc["obstacles"]:
        dx, dy, dyaw = U(-w_xy, w_xy), U(-w_xy, w_xy), U(-w_yaw, w_yaw)
        scale = [1.0 + U(-w_size, w_size) for _ in range(3)]
        o["position"] = [float(o["position"][0]) + dx, float(o["position"][1]) + dy, float(o["position"][2])]
        o["yaw"] = float(o.get("yaw", 0.0)) + dyaw
        o["a"] = [float(a) * s for a, s in zip(o["a"], scale)]
        shift = max(shift, math.hypot(dx, dy))
    p["obstacle_max_shift_m"] = shift
    w = r["start"]["position_xy"]
    ds = [U(-w, w), U(-w, w), U(-r["start"]["yaw"], r["start"]["yaw"])]
    start = [float(v) for v in sc["start"]]
    sc["start"] = [start[0] + ds[0], start[1] + ds[1], start[2] + ds[2], *start[3:]]
    p.update(start_dx_m=ds[0], start_dy_m=ds[1], start_dpsi_rad=ds[2])
    w = r["target"]["position_xy"]
    dt = [U(-w, w), U(-w, w), U(-r["target"]["heading"], r["target"]["heading"])]
    tgt = [float(v) for v in sc["target"]]
    sc["target"] = [tgt[0] + dt[0], tgt[1] + dt[1], tgt[2] + dt[2]]
    if sc.get("ring") is not None:
        c = [float(v) for v in sc["ring"]["center"]]
        sc["ring"] = dict(sc["ring"], center=[c[0] + dt[0], c[1] + dt[1], c[2]])
    p.update(target_dx_m=dt[0], target_dy_m=dt[1], target_dheading_rad=dt[2])
    p["mass_error"] = U(*r["model"]["mass_error"])
    p["inertia_error"] = U(*r["model"]["inertia_error"])
    wind, wind_dir = U(*r["wind"]["force"]), U(0.0, 2 * math.pi)
    gust, gust_dir = U(*r["gust"]["peak"]), U(0.0, 2 * math.pi)
    gust_start, gust_dur = U(*r["gust"]["start"]), U(*r["gust"]["duration"])
    p.update(wind_N=wind, wind_dir_rad=wind_dir, gust_peak_N=gust, gust_dir_rad=gust_dir,
             gust_start_s=gust_start, gust_duration_s=gust_dur)
    p["noise_position_std"] = U(*r["noise"]["position_std"])
    p["noise_attitude_std"] = U(*r["noise"]["attitude_std"])
    p["measurement_delay_s"] = U(*r["latency"]["measurement_delay"])
    p["noise_seed"] = int(rng.integers(1, 2**62))
    sim: dict[str, Any] = {
        "mass_error": p["mass_error"], "inertia_error": p["inertia_error"],
        "wind": [wind * math.cos(wind_dir), wind * math.sin(wind_dir), 0.0],
        "noise": {"position_std": p["noise_position_std"], "attitude_std": p["noise_attitude_std"]},
    }
    if gust > 0:
        sim["gust"] = {"start": gust_start, "duration": gust_dur,
                       "peak": [gust * math.cos(gust_dir), gust * math.sin(gust_dir), 0.0]}
    if p["measurement_delay_s"] > 0:
        if not _supports_latency():
            raise ValueError(f"latency.measurement_delay = {r['latency']['measurement_delay']!r}: this simulator "
                             "has no measurement_delay field; set the range to [0, 0]")
        sim["measurement_delay"] = p["measurement_delay_s"]
    sc["simulation"] = sim
    return sc, p


PARAM_COLUMNS = ("obstacle_max_shift_m", "start_dx_m", "start_dy_m", "start_dpsi_rad", "target_dx_m", "target_dy_m",
                 "target_dheading_rad", "mass_error", "inertia_error", "wind_N", "wind_dir_rad", "gust_peak_N",
                 "gust_dir_rad", "gust_start_s", "gust_duration_s", "noise_position_std", "noise_attitude_std",
                 "measurement_delay_s", "noise_seed")
RESULT_COLUMNS = ("outcome", "message", "plan_status", "plan_reached", "success", "safe", "h_nonneg", "thrust_ok",
                  "ring_passed", "returned", "task_completed",
                  "min_h", "thrust_min_N", "thrust_max_N", "margin_low_N", "margin_high_N", "min_distance_m",
                  "plan_min_distance_m", "final_position_error_m", "max_tracking_error_m", "statuses",
                  "stopped", "hold_reason", "hold_at_s", "hold_drift_m", "held_safely", "preflight_ok",
                  "preflight_disturbance_N", "preflight_authority_N")
TIMING_COLUMNS = ("step_p50_ns", "step_p99_ns", "step_max_ns", "planning_time_s", "simulation_wall_s", "wall_s")
COLUMNS = ("run", "seed0", "scene") + PARAM_COLUMNS + RESULT_COLUMNS + TIMING_COLUMNS
BOOL_COLUMNS = {"plan_reached", "success", "safe", "h_nonneg", "thrust_ok", "ring_passed", "returned", "task_completed",
                "stopped", "held_safely", "preflight_ok"}
INT_COLUMNS = {"run", "seed0", "noise_seed"}
STR_COLUMNS = {"scene", "outcome", "message", "plan_status", "statuses", "hold_reason"}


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
    from . import scenes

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
                envelope=campaign_envelope(job["ranges"]), refuse_blocked=bool(job.get("refuse_blocked", False)))


def campaign_envelope(ranges: dict) -> dict:
    """The disturbance the controller's barrier is sized for in a campaign (plant terms, for
    sqam_tools.envelope.barrier_envelope): the largest gust peak and wind force of the ranges."""
    return {"gust_peak": float(ranges["gust"]["peak"][1]), "wind_force": [float(ranges["wind"]["force"][1]), 0.0, 0.0]}


def run_one(job: dict) -> dict:
    """Fly run ``job['index']`` of a sweep; never raises for a bad draw (the row records it).

    job: scenario (raw dict, robot path absolute), ranges (validated), seed0, index,
    duration (T_d override or None), settle, check_every."""
    from . import mission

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
            s = res.summary
            lo, hi = s["thrust_limits_N"]
            c = s["controller_step_ns"]
            row.update(
                outcome="flown", message="", plan_status=str(res.plan.info.get("status", "")),
                plan_reached=bool(s["plan_reached"]), safe=bool(s["safe"]),
                h_nonneg=bool(s["min_h"] >= 0.0), thrust_ok=bool(lo - 1e-9 <= s["thrust_min_N"] and s["thrust_max_N"] <= hi + 1e-9),
                min_h=s["min_h"], thrust_min_N=s["thrust_min_N"], thrust_max_N=s["thrust_max_N"],
                margin_low_N=s["thrust_min_N"] - lo, margin_high_N=hi - s["thrust_max_N"],
                min_distance_m=s["min_distance_m"], plan_min_distance_m=s["plan_min_distance_m"],
                final_position_error_m=s["final_position_error_m"], max_tracking_error_m=s["max_tracking_error_m"],
                statuses="|".join(s["statuses_seen"]), step_p50_ns=c["p50"], step_p99_ns=c["p99"], step_max_ns=c["max"],
                planning_time_s=s["planning_time_s"], simulation_wall_s=s["simulation_wall_s"])
            hold, pre = s.get("hold") or {}, s.get("preflight") or {}
            row.update(stopped=bool(s.get("stopped", False)), hold_reason=hold.get("reason") or "",
                       hold_at_s=hold.get("t_s"), hold_drift_m=hold.get("drift_m"), held_safely=hold.get("held_safely"),
                       preflight_ok=pre.get("ok"), preflight_disturbance_N=pre.get("disturbance_N"),
                       preflight_authority_N=pre.get("authority_N"))
            notes = []
            if row["stopped"]:
                notes.append(f"stopped and held at t = {hold['t_s']:.2f} s ({hold['reason']}), drift {hold['drift_m']:.3f} m")
            if pre and not pre.get("ok", True):
                notes.append("pre-flight: " + pre.get("message", ""))
            row["message"] = "; ".join(notes)
            for k in ("ring_passed", "returned", "task_completed"):  # the task sequence's checks, when it has them
                row[k] = None if s.get(k) is None else bool(s[k])
            if row["task_completed"] is not None:  # safe, ring passed, back at the start
                row["success"] = bool(row["task_completed"] and row["plan_reached"])
            else:
                row["success"] = bool(row["safe"] and row["plan_reached"]
                                      and s["final_position_error_m"] <= float(job["success_tolerance"]))
    row["message"] = " ".join(str(row["message"] or "").split())  # one CSV line per row
    row["wall_s"] = time.perf_counter() - t0
    return row


# ---------------------------------------------------------------------------------------------
# CSV rows
# ---------------------------------------------------------------------------------------------

def format_row(row: dict) -> list[str]:
    out = []
    for c in COLUMNS:
        v = row.get(c)
        if v is None:
            out.append("")
        elif c in BOOL_COLUMNS:
            out.append("1" if v else "0")
        elif isinstance(v, float):
            out.append(repr(float(v)))  # round-trips exactly (float(): numpy scalars repr as np.float64(...))
        else:
            out.append(str(v))
    return out


def parse_row(fields: list[str]) -> dict:
    row: dict[str, Any] = {}
    for c, v in zip(COLUMNS, fields):
        if v == "":
            row[c] = None
        elif c in BOOL_COLUMNS:
            row[c] = v == "1"
        elif c in INT_COLUMNS:
            row[c] = int(v)
        elif c in STR_COLUMNS:
            row[c] = v
        else:
            row[c] = float(v)
    return row


def read_rows(path: str | os.PathLike, repair: bool = False, strict: bool = True) -> list[dict]:
    """Rows of a sweep CSV (first row per run index). A last line without its newline is an
    unfinished write: it is ignored and, with repair=True, cut from the file. strict=False reads
    a file of an older sqam whose columns are a subset of today's (the missing ones are None);
    appending (resume) needs strict."""
    p = Path(path)
    if not p.exists():
        return []
    data = p.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data) and repair:
        with open(p, "r+b") as fh:
            fh.truncate(end)
            fh.flush()
            os.fsync(fh.fileno())
    text = data[:end].decode("utf-8", errors="replace")
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None:
        return []
    if tuple(header) != COLUMNS and (strict or not set(header) <= set(COLUMNS)):
        raise ValueError(f"{p}: header does not match this sqam version's sweep columns; use another --out"
                         + ("" if strict else f" (unknown: {sorted(set(header) - set(COLUMNS))})"))
    rows, seen = [], set()
    for fields in reader:
        if len(fields) != len(header):
            continue
        try:
            named = dict(zip(header, fields))
            row = parse_row([named.get(c, "") for c in COLUMNS])
        except ValueError:
            continue
        if row["run"] in seen:
            continue
        seen.add(row["run"])
        rows.append(row)
    return rows


class RowWriter:
    """Appends one CSV row per finished run: written, flushed and fsync'ed before returning."""

    def __init__(self, path: Path):
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.fh = open(self.path, "a", newline="", encoding="utf-8")
        self.w = csv.writer(self.fh, lineterminator="\n")
        if new:
            self.w.writerow(COLUMNS)
            self._sync()

    def _sync(self):
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def write(self, row: dict):
        self.w.writerow(format_row(row))
        self._sync()

    def close(self):
        self.fh.close()


# ---------------------------------------------------------------------------------------------
# The campaign
# ---------------------------------------------------------------------------------------------

GENERATED = "generated"


def generated_kinds(scenario) -> tuple[str, ...] | None:
    """The scene families of a ``generated[:KIND,...]`` campaign, or None for a scenario."""
    from . import scenes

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
    rng_cfg = load_ranges(ranges)
    if rng_cfg["latency"]["measurement_delay"][1] > 0 and not _supports_latency():
        raise ValueError(f"latency.measurement_delay = {rng_cfg['latency']['measurement_delay']!r}: this version's "
                         "simulator / scenario has no measurement_delay; set the range to [0, 0]")
    return raw, rng_cfg, name


def jobs_for(raw, ranges, seed0, indices, duration=None, settle=None, check_every=20, timing=None,
             safety=None) -> list[dict]:
    """One job per run index; timing: 'feasible' / 'paper' for every run (None: the scenario's);
    safety: _core.SafetySettings overrides for every run (None: defaults)."""
    return [dict(scenario=raw, ranges=ranges, seed0=int(seed0), index=int(i), duration=duration, timing=timing,
                 settle=float(ranges["run"]["settle"] if settle is None else settle),
                 success_tolerance=ranges["run"]["success_tolerance"], check_every=int(check_every),
                 safety=dict(safety) if safety else None)
            for i in indices]


def _worker_env():
    # one BLAS thread per worker process: the workers already fill the cores
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(k, "1")


def execute(jobs: list[dict], on_row: Callable[[dict], None], workers: int | None = None,
            scheduler: str | None = None) -> None:
    """Run the jobs, calling on_row(row) in this process as each finishes (any order)."""
    if not jobs:
        return
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise ValueError("--scheduler needs Dask distributed: pip install 'sqam-tools[sweep]' "
                             "(or: pip install 'dask[distributed]')") from None
        with Client(scheduler) as client:
            futures = [client.submit(run_one, j, pure=False) for j in jobs]
            try:
                for fut in as_completed(futures):
                    on_row(fut.result())
            finally:
                client.cancel(futures)
        return
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        for j in jobs:
            on_row(run_one(j))
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

    _worker_env()
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(run_one, j) for j in jobs]
        try:
            for fut in cf_completed(futures):
                on_row(fut.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def sweep(scenario, runs: int, out_dir, seed0: int = 0, ranges=None, workers: int | None = None,
          scheduler: str | None = None, resume: bool = False, duration: float | None = None,
          settle: float | None = None, check_every: int = 20, progress=None, timing: str | None = None) -> dict:
    """Run (or resume) a campaign of `runs` runs; rows go to out_dir/runs.csv; returns the summary.
    timing: 'feasible' or 'paper' for every run (None: the scenario's)."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"--runs = {runs!r} must be a positive integer")
    raw, rng_cfg, name = prepare(scenario, ranges)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "runs.csv"
    meta_path = out / "sweep.json"
    meta = {"scenario": str(scenario), "scenario_name": name, "seed0": int(seed0), "ranges": rng_cfg,
            "duration_override": duration, "settle_override": settle, "check_every": int(check_every),
            "timing_override": timing}
    if csv_path.exists() and csv_path.stat().st_size > 0:
        if not resume:
            raise ValueError(f"{csv_path} exists: pass --resume to continue that sweep, or another --out")
        if meta_path.exists():
            old = json.loads(meta_path.read_text())
            for k in ("scenario_name", "seed0", "ranges", "duration_override", "settle_override", "check_every",
                      "timing_override"):
                if old.get(k) != json.loads(json.dumps(meta[k])):
                    raise ValueError(f"--resume: {k} = {meta[k]!r} differs from the interrupted sweep's "
                                     f"{old.get(k)!r} ({meta_path})")
    meta_path.write_text(json.dumps(meta, indent=1))
    done = {r["run"] for r in read_rows(csv_path, repair=True)}
    todo = [i for i in range(runs) if i not in done]
    say = progress or (lambda m: None)
    say(f"sweep {name}: {runs} runs, {len(done)} already done, {len(todo)} to fly -> {csv_path}")
    writer = RowWriter(csv_path)
    t0, count = time.perf_counter(), [0]

    def on_row(row):
        writer.write(row)
        count[0] += 1
        k = count[0]
        if k == 1 or k % max(1, len(todo) // 20) == 0 or k == len(todo):
            el = time.perf_counter() - t0
            say(f"  {k}/{len(todo)} runs in {el:.0f} s (run {row['run']}: {row['outcome']}"
                f"{', safe' if row.get('safe') else ''}; eta {el / k * (len(todo) - k):.0f} s)")

    try:
        execute(jobs_for(raw, rng_cfg, seed0, todo, duration, settle, check_every, timing), on_row, workers, scheduler)
    finally:
        writer.close()
    rows = [r for r in read_rows(csv_path) if r["run"] < runs]
    summary = summarize(rows, replay=replay_command(scenario, seed0, ranges, duration, settle, check_every, timing),
                        expected_runs=runs)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plot(rows, out / "histograms.png", title=f"sqam sweep {name}: {len(rows)} runs")
    return summary


def summarize_dir(out_dir, runs: int | None = None) -> dict:
    """Recompute summary.json and histograms.png of a sweep directory from its runs.csv (no
    flight): after an interrupted sweep, or for a runs.csv of an older sqam."""
    out = Path(out_dir)
    meta_path = out / "sweep.json"
    if not (out / "runs.csv").exists() or not meta_path.exists():
        raise ValueError(f"--summarize: {out} holds no sweep (runs.csv and sweep.json)")
    meta = json.loads(meta_path.read_text())
    rows = read_rows(out / "runs.csv", strict=False)
    if runs is not None:
        rows = [r for r in rows if r["run"] < runs]
    rows.sort(key=lambda r: r["run"])
    cmd = replay_command(meta["scenario"], meta["seed0"], None, meta.get("duration_override"),
                         meta.get("settle_override"), meta.get("check_every", 20), meta.get("timing_override"))
    doc = summarize(rows, replay=cmd, expected_runs=runs)
    done = {r["run"] for r in rows}
    doc["complete_prefix"] = next(i for i in range(len(done) + 1) if i not in done)  # runs 0..k-1 all present
    (out / "summary.json").write_text(json.dumps(doc, indent=1))
    plot(rows, out / "histograms.png", title=f"sqam sweep {meta.get('scenario_name', '')}: {len(rows)} runs")
    return doc


def replay_command(scenario, seed0, ranges=None, duration=None, settle=None, check_every=20, timing=None) -> str:
    parts = ["sqam", "sweep", str(scenario), "--seed0", str(int(seed0))]
    if ranges is not None and not isinstance(ranges, dict):
        parts += ["--ranges", str(ranges)]
    if duration is not None:
        parts += ["--duration", repr(float(duration))]
    if settle is not None:
        parts += ["--settle", repr(float(settle))]
    if check_every != 20:
        parts += ["--check-every", str(int(check_every))]
    if timing is not None:
        parts += ["--timing", str(timing)]
    return " ".join(shlex.quote(p) for p in parts) + " --only {index}"


def replay(scenario, index: int, seed0: int = 0, ranges=None, duration=None, settle=None, check_every=20,
           timing=None) -> dict:
    """The row of run `index` of a sweep, flown alone."""
    raw, rng_cfg, _ = prepare(scenario, ranges)
    return run_one(jobs_for(raw, rng_cfg, seed0, [index], duration, settle, check_every, timing)[0])


# ---------------------------------------------------------------------------------------------
# Summary and histograms
# ---------------------------------------------------------------------------------------------

def summarize(rows: list[dict], replay: str = "sqam sweep ... --only {index}", expected_runs: int | None = None) -> dict:
    n = len(rows)
    flown = [r for r in rows if r["outcome"] == "flown"]
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    statuses: dict[str, int] = {}
    for r in flown:
        for s in (r["statuses"] or "").split("|"):
            if s:
                statuses[s] = statuses.get(s, 0) + 1
    plan_status: dict[str, int] = {}
    for r in flown:
        plan_status[r["plan_status"] or ""] = plan_status.get(r["plan_status"] or "", 0) + 1
    safe_both = [r for r in flown if r["h_nonneg"] and r["thrust_ok"]]

    def worst(col, fn=min):
        cand = [r for r in flown if r[col] is not None]
        if not cand:
            return None
        r = fn(cand, key=lambda x: x[col])
        return {"value": r[col], "run": r["run"], "seed0": r["seed0"], "noise_seed": r["noise_seed"],
                "replay": replay.format(index=r["run"])}

    def share(k, d):
        return k / d if d else None

    failed_plan = [r for r in rows if r["outcome"] != "flown"]
    margin = {r["run"]: limit_margin_fraction(r) for r in flown}
    doc = {
        "runs": n,
        "runs_requested": expected_runs,
        "outcomes": outcomes,
        "success_rate": share(sum(bool(r["success"]) for r in rows), n),
        "success_definition": "flown, plan reached and the mission's task_completed (safe: min h > 0, independent "
                              "min distance > 0, thrusts within limits; ring passed; returned to the start); for a "
                              "mission without task checks: safe and final base position error <= "
                              "run.success_tolerance",
        "share_h_nonneg_and_thrust_ok_of_flown": share(len(safe_both), len(flown)),
        "share_h_nonneg_and_thrust_ok_of_all": share(len(safe_both), n),
        "share_h_nonneg_of_flown": share(sum(bool(r["h_nonneg"]) for r in flown), len(flown)),
        "share_thrust_ok_of_flown": share(sum(bool(r["thrust_ok"]) for r in flown), len(flown)),
        "share_min_distance_positive_of_flown": share(sum(r["min_distance_m"] > 0 for r in flown), len(flown)),
        "worst": {
            "min_h": worst("min_h"),
            "margin_low_N": worst("margin_low_N"),
            "margin_high_N": worst("margin_high_N"),
            "min_distance_m": worst("min_distance_m"),
            "final_position_error_m": worst("final_position_error_m", max),
            "max_tracking_error_m": worst("max_tracking_error_m", max),
            "step_p99_ns": worst("step_p99_ns", max),
            "step_max_ns": worst("step_max_ns", max),
        },
        "limit_touched_runs": sum(m is not None and m <= TOUCH_FRACTION for m in margin.values()),
        "limit_within_10pct_runs": sum(m is not None and m < 0.1 for m in margin.values()),
        "by_scene_family": by_family(flown, rows, margin),
        "stopped_runs": sum(bool(r.get("stopped")) for r in flown),
        "stopped_held_safely_runs": sum(bool(r.get("stopped")) and bool(r.get("held_safely")) for r in flown),
        "hold_reasons": {k: sum(r.get("hold_reason") == k for r in flown)
                         for k in sorted({r.get("hold_reason") for r in flown if r.get("hold_reason")})},
        "preflight_exceeded_runs": sum(r.get("preflight_ok") is False for r in flown),
        "controller_step_ns_median_of_p50": float(np.median([r["step_p50_ns"] for r in flown])) if flown else None,
        "controller_step_ns_median_of_p99": float(np.median([r["step_p99_ns"] for r in flown])) if flown else None,
        "statuses_seen_runs": statuses,
        "plan_status_runs": plan_status,
        "not_flown": [{"run": r["run"], "outcome": r["outcome"], "message": r["message"],
                       "replay": replay.format(index=r["run"])} for r in failed_plan[:20]],
        "safe_share_by": {c: breakdown(flown, c) for c in BREAKDOWN_COLUMNS},
        "wall_s_median": float(np.median([r["wall_s"] for r in rows])) if rows else None,
        "replay": replay,
    }
    return doc


#: A run "touches" a thrust limit when its extreme thrust comes within this fraction of the range
#: T_max - T_min of T_min or T_max (0.1 % = 0.014 N on the bundled vehicle).
TOUCH_FRACTION = 1e-3


def limit_margin_fraction(r: dict) -> float | None:
    """The run's smaller thrust margin to either limit, as a fraction of the range T_max - T_min
    (None for a row without thrust figures)."""
    if any(r.get(k) is None for k in ("thrust_min_N", "thrust_max_N", "margin_low_N", "margin_high_N")):
        return None
    span = (r["thrust_max_N"] + r["margin_high_N"]) - (r["thrust_min_N"] - r["margin_low_N"])
    return min(r["margin_low_N"], r["margin_high_N"]) / span


def scene_family(r: dict) -> str:
    """The family of a row's scene: its name without the trailing ``_SEED`` of a generated scene."""
    name = r.get("scene") or ""
    head, _, tail = name.rpartition("_")
    return head if head and tail.isdigit() else name


def by_family(flown: list[dict], rows: list[dict], margin: dict[int, float | None]) -> dict:
    """Per scene family: runs, flown, h >= 0 and thrusts ok, limit touched, worst tracking error.
    margin: run -> limit_margin_fraction of the flown rows."""
    out: dict[str, dict] = {}
    for r in rows:
        d = out.setdefault(scene_family(r), {"runs": 0, "flown": 0, "h_nonneg_and_thrust_ok": 0, "limit_touched": 0,
                                             "max_tracking_error_m": None})
        d["runs"] += 1
    for r in flown:
        d = out[scene_family(r)]
        d["flown"] += 1
        d["h_nonneg_and_thrust_ok"] += bool(r["h_nonneg"] and r["thrust_ok"])
        m = margin[r["run"]]
        d["limit_touched"] += m is not None and m <= TOUCH_FRACTION
        if r["max_tracking_error_m"] is not None:
            d["max_tracking_error_m"] = max(d["max_tracking_error_m"] or 0.0, r["max_tracking_error_m"])
    return out


BREAKDOWN_COLUMNS = ("gust_peak_N", "wind_N", "mass_error", "inertia_error", "obstacle_max_shift_m",
                     "noise_position_std")


def breakdown(rows: list[dict], col: str, bins: int = 4) -> list[dict]:
    """Share of runs with h >= 0 throughout and thrusts within limits, per quantile bin of a
    drawn parameter: which disturbance drives the unsafe runs."""
    x = np.array([r[col] for r in rows if r[col] is not None], float)
    if x.size == 0:
        return []
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    out = []
    for k in range(len(edges) - 1):
        lo, hi = edges[k], edges[k + 1]
        sel = [r for r in rows if r[col] is not None and (lo <= r[col] < hi or (k == len(edges) - 2 and r[col] == hi))]
        ok = sum(bool(r["h_nonneg"] and r["thrust_ok"]) for r in sel)
        out.append({"range": [float(lo), float(hi)], "runs": len(sel), "share_safe": ok / len(sel) if sel else None})
    return out


def plot(rows: list[dict], path, title: str = "sqam sweep") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    flown = [r for r in rows if r["outcome"] == "flown"]
    panels = [("min_h", "min h_co over the flight [-]"), ("margin_low_N", "min T - T_min [N]"),
              ("margin_high_N", "T_max - max T [N]"), ("min_distance_m", "independent min distance [m]"),
              ("final_position_error_m", "final base position error [m]"), ("step_p99_ns", "controller step p99 [us]")]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, (col, label) in zip(axes.ravel(), panels):
        x = np.array([r[col] for r in flown if r[col] is not None], float)
        if col == "step_p99_ns":
            x = x / 1e3
        if x.size:
            ax.hist(x, bins=40, color="tab:blue")
        if col in ("min_h", "margin_low_N", "margin_high_N", "min_distance_m"):
            ax.axvline(0.0, color="r", ls="--", lw=1)
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
    fig.suptitle(f"{title} ({len(flown)} flown)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def format_summary(doc: dict) -> str:
    def pct(x):
        return "n/a" if x is None else f"{100 * x:.1f} %"

    lines = [f"runs {doc['runs']} (outcomes {doc['outcomes']}), success rate {pct(doc['success_rate'])}",
             f"h >= 0 throughout and thrusts within limits: {pct(doc['share_h_nonneg_and_thrust_ok_of_flown'])} of "
             f"flown runs, {pct(doc['share_h_nonneg_and_thrust_ok_of_all'])} of all runs"]
    for k, w in doc["worst"].items():
        if w is not None:
            lines.append(f"  worst {k:<24} {w['value']:.6g}  (run {w['run']}, seed0 {w['seed0']}): {w['replay']}")
    for c, bins in doc.get("safe_share_by", {}).items():
        if bins:
            lines.append(f"  h >= 0 and thrusts ok by {c}: " + ", ".join(
                f"[{b['range'][0]:.3g}, {b['range'][1]:.3g}] {pct(b['share_safe'])} of {b['runs']}" for b in bins))
    if "limit_touched_runs" in doc:
        lines.append(f"  thrust limit touched (within {100 * TOUCH_FRACTION:g} % of the range): "
                     f"{doc['limit_touched_runs']} flown runs; within 10 %: {doc['limit_within_10pct_runs']}")
    fam = doc.get("by_scene_family") or {}
    if len(fam) > 1:
        for k, d in sorted(fam.items()):
            trk = "n/a" if d["max_tracking_error_m"] is None else f"{d['max_tracking_error_m']:.3f} m"
            lines.append(f"  {k:<12} {d['flown']}/{d['runs']} flown, {d['h_nonneg_and_thrust_ok']} h >= 0 and thrusts "
                         f"ok, {d['limit_touched']} touched a limit, worst tracking {trk}")
    if doc.get("stopped_runs"):
        lines.append(f"  stopped and held: {doc['stopped_runs']} runs ({doc['stopped_held_safely_runs']} safely), "
                     f"reasons {doc['hold_reasons']}")
    if doc.get("preflight_exceeded_runs"):
        lines.append(f"  pre-flight: the disturbance envelope exceeded the lateral authority in "
                     f"{doc['preflight_exceeded_runs']} runs")
    lines.append(f"  statuses seen (runs): {doc['statuses_seen_runs']}   plan status (runs): {doc['plan_status_runs']}")
    return "\n".join(lines)


def rows_equal(a: dict, b: dict, ignore: Iterable[str] = TIMING_COLUMNS) -> bool:
    """Same row except the wall-clock columns (compared as written to the CSV)."""
    ig = set(ignore)
    fa, fb = format_row(a), format_row(b)
    return all(x == y for c, x, y in zip(COLUMNS, fa, fb) if c not in ig)
