"""Benchmark: whole-body planning time per bundled scenario, C++ kernels vs numpy kernels.

Run (after installing the package into a venv)::

    python benchmarks/bench_planner.py                    # lab, tree, pillars; 30 / 3 repeats
    python benchmarks/bench_planner.py --repeats 50 --numpy-repeats 5 --scenarios lab

What is timed: ``sqam_tools.planner.plan(scenario, local_planner=..., compute_metrics=False)``'s own
wall-clock ``timing["planning_s"]`` = the validity checks (start collision, target inside an
obstacle, reachability) + the global planner (SQ-proxy Voronoi cells, boundary graph, Dijkstra,
via points) + the local planner (eq. 10a-b integration and settling). Loading the YAML files and
the metrics are outside the timer. The robot and scenario files are parsed once per run.

Peer in the same run: the same planner with the local planner's potential, derivatives and
integration loop in numpy (``sqam_tools.reference.planner`` through the tests' parity adapter
``parity.run_local_numpy`` passed as ``local_planner``); its proximity queries use
``sqam_tools.reference.closest_points`` (printed as "proximity"). The global planner is the same
Python code in both columns.

Output: wall-clock p50 / p90 / max per scenario and backend (ms), the global / local split,
the thread-CPU p50 (insensitive to other processes on shared cores) and the numpy / C++ ratio
of the wall-clock medians. The goal is a C++ median <= 13 ms per scenario.
Timing noise: run on an idle machine (the figures scale with the load of shared cores).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from sqam_tools.planner import plan
from sqam_tools.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python" / "tests"))
from parity import run_local_numpy  # noqa: E402  (the numpy planner stays out of the product)

LOCAL = {"cpp": None, "numpy": run_local_numpy}


def _stats(x):
    x = 1e3 * np.asarray(x)
    return np.percentile(x, 50), np.percentile(x, 90), x.max()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=["lab", "tree", "pillars"])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--numpy-repeats", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"{'scenario':<9} {'backend':<6} {'p50 ms':>8} {'p90 ms':>8} {'max ms':>8}   {'global p50':>10} {'local p50':>10} {'cpu p50':>8}  notes")
    for name in args.scenarios:
        sc = load_scenario(name)
        plan(sc, compute_metrics=False)  # warm-up (imports, caches)
        rows = {}
        for backend, reps in (("cpp", args.repeats), ("numpy", args.numpy_repeats)):
            tot, glob, loc, cpu, note = [], [], [], [], ""
            for _ in range(reps):
                p = plan(sc, local_planner=LOCAL[backend], compute_metrics=False)
                tot.append(p.timing["planning_s"])
                glob.append(p.timing["global_s"])
                loc.append(p.timing["local_s"])
                cpu.append(p.timing["planning_cpu_s"])
                note = f"status {p.info['status']}, {p.info['samples']} samples"
                if "proximity" in p.info:
                    note += f", proximity {p.info['proximity']}"
            rows[backend] = np.median(tot)
            a, b, c = _stats(tot)
            print(f"{name:<9} {backend:<6} {a:8.2f} {b:8.2f} {c:8.2f}   {1e3 * np.median(glob):10.2f} {1e3 * np.median(loc):10.2f} {1e3 * np.median(cpu):8.2f}  {note}")
        print(f"{name:<9} ratio numpy / cpp (medians): {rows['numpy'] / rows['cpp']:.1f}x")
    print(f"(finished {time.strftime('%H:%M:%S')})")


if __name__ == "__main__":
    main()
