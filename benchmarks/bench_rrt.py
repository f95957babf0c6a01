"""Benchmark: RRT* (OMPL's geometric.RRTstar) with the C++ motion validator vs OMPL's discrete
motion validator calling a Python state-validity callback, on the bundled scenarios.

Run (after installing the package into a venv with the ``ompl`` wheel)::

    python benchmarks/bench_rrt.py                                 # tree, pillars, lab; 3 seeds; 3000 iterations
    python benchmarks/bench_rrt.py --scenarios tree --seeds 5 --iterations 5000

What is timed: ``sqam_tools.baselines.rrt_star.run_rrt_star(problem, seed, budget_s=None,
max_iterations=N, motion_validator=V)``'s own wall clock of ``planner.solve`` (each run in a
fresh spawned process, so OMPL's seed takes effect), plus its process CPU time. Both validators
check the same states of every motion (the C++ walk reproduces OMPL's segment count and
interpolation, tested in python/tests/test_baselines.py), so with the same seed and iteration
budget they grow the same tree: the script checks that the final path costs agree.

Peer in the same run: ``motion_validator="ompl"`` (OMPL's DiscreteMotionValidator, one Python
call into the C++ ``is_free`` per checked state) against ``"cpp"`` (one Python call into the
C++ ``check_motion`` per motion).

Output per scenario and validator: medians over seeds of iterations/s (wall and CPU), time to
the first solution, time until the best cost is within 10 % / 1 % of the cost after N
iterations, states checked per motion; and the ompl / cpp ratio of the medians.
Timing noise: the figures scale with the load of shared cores; compare the ratios of one run.
"""
from __future__ import annotations

import argparse

import numpy as np

from sqam_tools.baselines.common import make_problem
from sqam_tools.baselines.rrt_star import run_rrt_star


def _med(runs, key):
    v = [r[key] for r in runs if r.get(key) is not None]
    return float(np.median(v)) if v else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=["tree", "pillars", "lab"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=3000)
    args = ap.parse_args(argv)
    cols = ("it/s", "cpu it/s", "first [s]", "10 % [s]", "1 % [s]", "checks/motion")
    print(f"RRT*, {args.iterations} iterations, seeds 0..{args.seeds - 1}: medians over seeds")
    print(f"{'scenario':<9} {'validator':<9} " + " ".join(f"{c:>13}" for c in cols) + "   same paths")
    for name in args.scenarios:
        problem = make_problem(name)
        rows, costs = {}, {}
        for v in ("ompl", "cpp"):
            runs = []
            for seed in range(args.seeds):
                r = run_rrt_star(problem, seed, budget_s=None, max_iterations=args.iterations, motion_validator=v)
                i = dict(r.info)
                i["cpu_it_s"] = i["iterations"] / i["solve_cpu_s"] if i["solve_cpu_s"] > 0 else None
                i["checks_per_motion"] = (i["state_checks"] / i["motion_checks"]) if i.get("motion_checks") else None
                runs.append(i)
            rows[v] = {"it/s": _med(runs, "iterations_per_s"), "cpu it/s": _med(runs, "cpu_it_s"),
                       "first [s]": _med(runs, "time_to_first_s"), "10 % [s]": _med(runs, "time_to_within_10pct_s"),
                       "1 % [s]": _med(runs, "time_to_within_1pct_s"), "checks/motion": _med(runs, "checks_per_motion")}
            costs[v] = [i.get("final_cost") for i in runs]
        same = "yes" if np.allclose(np.array(costs["ompl"], float), np.array(costs["cpp"], float), rtol=1e-9,
                                    equal_nan=True) else f"NO {costs}"
        for v in ("ompl", "cpp"):
            print(f"{name:<9} {v:<9} " + " ".join(f"{rows[v][c]:>13.4g}" for c in cols) + (f"   {same}" if v == "cpp" else ""))
        ratio = {c: rows["ompl"][c] / rows["cpp"][c] for c in cols[2:5]}
        print(f"{name:<9} {'ratio':<9} it/s cpp/ompl {rows['cpp']['it/s'] / rows['ompl']['it/s']:.2f}x, "
              f"cpu it/s {rows['cpp']['cpu it/s'] / rows['ompl']['cpu it/s']:.2f}x; time ompl/cpp: "
              + ", ".join(f"{c} {x:.2f}x" for c, x in ratio.items()))


if __name__ == "__main__":
    main()
