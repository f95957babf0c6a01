"""Benchmark: planning time against the number of SQs (issue 21), split into global and local parts.

Run (after installing the package into a venv)::

    python benchmarks/bench_planner_scaling.py                       # n = 4 ... 1000, lattices and fields
    python benchmarks/bench_planner_scaling.py --sizes 64 400 --kinds lattice --repeats 3

Scenes: python/tests/large_scenes.py (0.15 m trunks, a 1.5 m lattice or a random field of the
same density; the start and the target 5.4 m apart near the middle, so the path is the same
length for every n). Timed: ``sqam_tools.planner.plan(scene, compute_metrics=False)`` and its
``Plan.timing`` parts, wall clock [ms], median over the repeats: ``checks`` (start, target, reach;
the planner's construction), ``global`` (Voronoi diagram + graph search with the body cost + via
points, every route attempt) and its part ``voronoi`` (``build_voronoi``),
``local`` (the C++ local planner's runs, every route attempt) and their sum ``plan``. The
named peer in the same run: the local planner's ``run()`` on the winning route alone, with the
spatial index (``grid``) and visiting every obstacle (``all``, ``spatial_index = False``, the same
result to the bit), and the obstacles the grid visits per proxy update (``visited``, at the
end). ``min d`` and ``ok``: ``sqam_tools.metrics`` of one plan (polygon distances, independent of
the planner). ``us/eval``: run() with the grid per potential evaluation (the cost of a step
independent of how many steps and halvings the route needs). Last lines: the log-log slopes
over n >= 16. Timing noise: the figures scale with
the load of shared cores; only ratios within one run mean anything.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import sqam_tools as st
from sqam_tools import _core, metrics
from sqam_tools.planner import plan
from sqam_tools.planner.flight_level import planar_obstacles
from sqam_tools.planner.kinematics import PlanarKinematics
from sqam_tools.planner.local import local_settings
from sqam_tools.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python" / "tests"))
from large_scenes import scene  # noqa: E402  (the seeded scenes, a test helper)

PARTS = ("checks_s", "global_s", "voronoi_s", "local_s", "planning_s")


def _local_runs(sc, p, am, repeats):
    """Median wall time [ms] of run() on the plan's route with and without the grid; visited obstacles."""
    po = planar_obstacles(sc, am)
    pl = _core.PlanarPlanner(am.core, local_settings(am.config, margin=p.info["margin_m"]), po.shapes, po.poses)
    out = {}
    for on in (True, False):
        pl.spatial_index = on
        t = []
        for _ in range(repeats):
            pl.reset()
            t0 = time.perf_counter()
            info = pl.run(sc.start, p.u_via, p.s_via)[3]
            t.append(time.perf_counter() - t0)
        out["grid" if on else "all"] = 1e3 * float(np.median(t))
        if on:
            out["visited"] = pl.visited_obstacles
            out["per_eval"] = 1e3 * out["grid"] / max(1, info["evaluations"])  # [us]
    return out


def _row(kind, n, repeats):
    sc = load_scenario(scene(kind, n))
    am = st.AerialManipulator(str(sc.robot))
    times = {k: [] for k in PARTS}
    p = None
    for _ in range(repeats):
        p = plan(sc, compute_metrics=False)
        for k in PARTS:
            times[k].append(p.timing[k])
    row = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
    row["search"] = row["global_s"] - row["voronoi_s"]
    geom = PlanarKinematics.from_config(am.config)
    m = metrics.compute(p.s, p.eef, lambda su: geom.sq_poses_many(p.z_at(su)), p.body_shapes, p.obstacle_poses,
                        p.obstacle_shapes, sc.target, p.timing["planning_s"], sc.duration)
    row.update(n=n, ok=bool(m["reached"]) and m["min_distance_m"] > 0.0, dmin=float(m["min_distance_m"]),
               steps=int(p.info["steps"]), tries=int(p.info["route_tries"]), **_local_runs(sc, p, am, repeats))
    return row


def _slope(rows, key):
    n = np.array([r["n"] for r in rows if r["n"] >= 16], float)
    t = np.array([r[key] for r in rows if r["n"] >= 16])
    return float(np.polyfit(np.log(n), np.log(t), 1)[0]) if len(n) >= 2 else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="*", type=int, default=[4, 16, 25, 64, 100, 400, 1000])
    ap.add_argument("--kinds", nargs="*", default=["lattice", "field"])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    plan(load_scenario(scene("lattice", 16)), compute_metrics=False)  # warm-up (imports, caches)
    print("wall ms, median over the repeats: plan = checks + global + local (Plan.timing); run() of the "
          "winning route with the grid / every obstacle; visited = obstacles per proxy update (grid)")
    for kind in args.kinds:
        print(f"\n{kind:<8} {'n':>5} {'plan':>8} {'checks':>8} {'global':>8} {'voronoi':>8} {'local':>8} {'run grid':>9}"
              f" {'run all':>8} {'us/eval':>7} {'visited':>7} {'steps':>6} {'tries':>5} {'min d':>7} {'ok':>3}")
        rows = []
        for n in args.sizes:
            r = _row(kind, n, args.repeats)
            rows.append(r)
            print(f"{'':<8} {n:5d} {r['planning_s']:8.1f} {r['checks_s']:8.1f} {r['global_s']:8.1f} {r['voronoi_s']:8.1f} {r['local_s']:8.1f}"
                  f" {r['grid']:9.1f} {r['all']:8.1f} {r['per_eval']:7.2f} {r['visited']:7d} {r['steps']:6d} {r['tries']:5d}"
                  f" {r['dmin']:7.4f} {'yes' if r['ok'] else 'NO':>3}", flush=True)
        print(f"{'':<8} log-log slope (n >= 16): plan {_slope(rows, 'planning_s'):.2f}, checks {_slope(rows, 'checks_s'):.2f}, "
              f"global {_slope(rows, 'global_s'):.2f} (voronoi {_slope(rows, 'voronoi_s'):.2f}, the rest {_slope(rows, 'search'):.2f}), local {_slope(rows, 'local_s'):.2f}, "
              f"run grid {_slope(rows, 'grid'):.2f}, run all {_slope(rows, 'all'):.2f}, us/eval {_slope(rows, 'per_eval'):.2f}")


if __name__ == "__main__":
    main()
