"""Benchmark: timing a planned whole-body path (TOPP-RA under the thrust limits, MATH.md 10)
beside the planner's own time for the same scene.

Run (after installing the package into a venv)::

    python benchmarks/bench_timing.py                  # lab, tree, pillars + 3 generated scenes; 20 repeats
    python benchmarks/bench_timing.py --repeats 50 --samples 400
    python benchmarks/bench_timing.py --max-stages 241 2000   # the stage cap against one stage per fine interval

What is timed: ``sqam_tools.timing.time_path`` on the plan's path resampled to ``--samples``
points (400: the issue's size; the spline then has at most one knot interval per two samples,
timing.SAMPLES_PER_KNOT), and on the plan's own path (all its samples: what ``sqam plan`` and
``sqam run`` time) = the model rows (M, C, G, B and the arm's point Jacobians at every
grid point, MATH.md 10) + TOPP-RA's reachability passes (toppra, seidel solver). Split into
"rows" and "toppra". The peer in the same run is the planner itself
(``plan(...).timing['planning_s']``, checks + global + local) on the same scene.
Output: p50 / p90 / max [ms] per scene, and the ratio of the medians (timing / planning).
Goal: timing <= 20 ms per path; plan + timing well under the paper's 0.128 s.
Timing noise: shared cores; compare the two columns of one run, quote medians.
"""
from __future__ import annotations

import argparse

import numpy as np

from sqam_tools import scenes, timing as tm
from sqam_tools.model import AerialManipulator
from sqam_tools.planner import plan
from sqam_tools.scenario import load_scenario


def _stats(x):
    x = 1e3 * np.asarray(x)
    return np.percentile(x, 50), np.percentile(x, 90), x.max()


def resampled(path: tm.WholeBodyPath, n: int, lim) -> tm.WholeBodyPath:
    """The path's spline sampled at n points and fitted again (a path of n samples)."""
    s = np.linspace(path.s[0], path.s[-1], n)
    return tm.WholeBodyPath(s, path(s), path.kind, tm.KNOT_EVERY * lim.grid_step)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=["lab", "tree", "pillars", "forest:1", "cluttered:1",
                                                          "narrow_gap:1"],
                    help="bundled names, paths, or KIND:SEED of sqam_tools.scenes")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--samples", type=int, default=400, help="path samples handed to the timing")
    ap.add_argument("--max-stages", type=int, nargs="*", default=[tm.MAX_STAGES],
                    help="timing.MAX_STAGES values to run side by side (>= the fine grid: one stage per fine interval)")
    args = ap.parse_args(argv)
    am = AerialManipulator()
    lim = tm.TimingLimits.from_config(am.config)
    print(f"{'scene':<14} {'path':<12} {'cap':>5} {'timing p50':>10} {'p90':>7} {'max':>7} {'rows p50':>9} {'toppra p50':>10}   "
          f"{'planner p50':>11} {'ratio':>6}   duration")
    for name in args.scenarios:
        if ":" in name:
            kind, seed = name.split(":")
            sc = scenes.generate(kind, int(seed))
        else:
            sc = load_scenario(name)
        plans = [plan(sc, compute_metrics=False) for _ in range(max(3, args.repeats // 4))]
        own = tm.WholeBodyPath.from_plan(plans[0], "cubic", lim)
        pl = [p.timing["planning_s"] for p in plans]
        p50 = _stats(pl)[0]
        for label, path in ((f"{args.samples} samples", resampled(own, args.samples, lim)),
                            (f"own {len(plans[0].s)}", own)):
            for cap in args.max_stages:
                tm.MAX_STAGES = cap
                tm.time_path(am, path, lim)  # warm-up (imports)
                tot, rows, solve = [], [], []
                for _ in range(args.repeats):
                    r = tm.time_path(am, path, lim)
                    tot.append(r.info["total_s"])
                    rows.append(r.info["rows_s"])
                    solve.append(r.info["toppra_s"])
                t50, t90, tmax = _stats(tot)
                print(f"{sc.name:<14} {label:<12} {cap:5d} {t50:10.2f} {t90:7.2f} {tmax:7.2f} {_stats(rows)[0]:9.2f} "
                      f"{_stats(solve)[0]:10.2f}   {p50:11.2f} {t50 / p50:6.2f}   {r.duration:.1f} s "
                      f"({r.info['grid_points']} grid points, {r.info['stages']} stages, stretch {r.info['stretch']:.3f})")

if __name__ == "__main__":
    main()
