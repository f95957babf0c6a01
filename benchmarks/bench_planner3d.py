"""Benchmark: 3D whole-body planning time on the bundled 3D scenes, against the planar planner.

Run (after installing the package into a venv)::

    python benchmarks/bench_planner3d.py                       # window, hurdle, beam; lab, tree, pillars; 10 repeats
    python benchmarks/bench_planner3d.py --repeats 30 --scenarios window

What is timed: ``sqam_tools.planner.plan(scenario, planner=..., compute_metrics=False)``'s own
``timing`` (checks + global route + local planner; YAML loading and metrics outside), wall clock
and thread CPU (insensitive to other processes on shared cores), p50 / p99 / max per scenario.

Peer in the same run: the planar planner (``planner="2d"``) on the prismatic bundled scenes
(lab, tree, pillars), and on the 3D scenes the 3D planner's split (global: layers, routes,
column and reach checks; local: the 3D eq. 10 integration). The goals (issue 19): 3D planning
<= 50 ms on the bundled 3D scenes; the 2D path unchanged (<= 13 ms).
Timing noise: run on an idle machine (the wall-clock figures scale with the load).
"""
from __future__ import annotations

import argparse

import numpy as np

from sqam_tools.planner import plan
from sqam_tools.scenario import load_scenario

SCENES_3D = ("window", "hurdle", "beam")
SCENES_2D = ("lab", "tree", "pillars")


def _stats(v):
    v = 1e3 * np.asarray(v, float)
    return f"{np.percentile(v, 50):8.1f} {np.percentile(v, 99):8.1f} {v.max():8.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--scenarios", nargs="*", default=None, help="default: the 3D and the prismatic bundled scenes")
    args = ap.parse_args(argv)
    names = args.scenarios or [*SCENES_3D, *SCENES_2D]
    print(f"{'scenario':<9} {'planner':<7} {'wall p50':>8} {'p99':>8} {'max':>8} | {'cpu p50':>8} {'p99':>8} {'max':>8} "
          f"| {'global':>7} {'local':>7} [ms, p50 wall]")
    for name in names:
        sc = load_scenario(name)
        for which in (("3d",) if name in SCENES_3D else ("2d", "3d")):
            plan(sc, planner=which, compute_metrics=False)  # warm-up (imports, caches)
            wall, cpu, glob, loc = [], [], [], []
            for _ in range(args.repeats):
                t = plan(sc, planner=which, compute_metrics=False).timing
                wall.append(t["planning_s"])
                cpu.append(t["planning_cpu_s"])
                glob.append(t["global_s"])
                loc.append(t["local_s"])
            print(f"{name:<9} {which:<7} {_stats(wall)} | {_stats(cpu)} | {1e3 * np.median(glob):7.1f} "
                  f"{1e3 * np.median(loc):7.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
