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

The package, one module per job: :mod:`.ranges` (the ranges and the draws), :mod:`.jobs` (one
run: its job, scene and row), :mod:`.rows` (runs.csv), :mod:`.campaign` (the pool or cluster,
resume, replay) and :mod:`.summary` (the safety figures, histograms and text).
"""
from __future__ import annotations

from .campaign import execute, replay, replay_command, summarize_dir, sweep
from .jobs import (GENERATED, campaign_envelope, flown_row, generated_kinds, generated_scene, job_scenario, jobs_for,
                   prepare, run_kwargs, run_one)
from .ranges import RANGE_SCHEMA, default_ranges_path, load_ranges, perturb
from .rows import (BOOL_COLUMNS, COLUMNS, INT_COLUMNS, PARAM_COLUMNS, RESULT_COLUMNS, STR_COLUMNS, TIMING_COLUMNS,
                   RowWriter, format_row, parse_row, read_rows, rows_equal)
from .summary import (BREAKDOWN_COLUMNS, PANELS, TOUCH_FRACTION, breakdown, by_family, format_summary,
                      limit_margin_fraction, plot, scene_family, summarize)

__all__ = [
    "BOOL_COLUMNS", "BREAKDOWN_COLUMNS", "COLUMNS", "GENERATED", "INT_COLUMNS", "PANELS", "PARAM_COLUMNS",
    "RANGE_SCHEMA", "RESULT_COLUMNS", "RowWriter", "STR_COLUMNS", "TIMING_COLUMNS", "TOUCH_FRACTION", "breakdown",
    "by_family", "campaign_envelope", "default_ranges_path", "execute", "flown_row", "format_row", "format_summary",
    "generated_kinds", "generated_scene", "job_scenario", "jobs_for", "limit_margin_fraction", "load_ranges",
    "parse_row", "perturb", "plot", "prepare", "read_rows", "replay", "replay_command", "rows_equal", "run_kwargs",
    "run_one", "scene_family", "summarize", "summarize_dir", "sweep",
]
