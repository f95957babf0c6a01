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

``--profile SCENARIO``: one in-process run with the C++ validator under cProfile, split into
the C++ motion checks (``check_motion``), the goal samples' C++ checks (``is_free``), the
Python validator / goal glue and the rest of ``planner.solve`` (OMPL's own C++: sampling,
nearest neighbours, rewiring). cProfile slows the Python parts, so the glue share is an upper
bound.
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
    ap.add_argument("--profile", metavar="SCENARIO", help="profile one C++-validator run instead (see above)")
    args = ap.parse_args(argv)
    if args.profile:
        return profile(args.profile, args.iterations)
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


def profile(name: str, iterations: int):
    import cProfile
    import pstats

    from sqam_tools.baselines.rrt_star import solve

    problem = make_problem(name)
    pr = cProfile.Profile()
    pr.enable()
    r = solve(problem, 0, budget_s=None, max_iterations=iterations)
    pr.disable()
    st = pstats.Stats(pr).stats   # (file, line, name) -> (cc, nc, tottime, cumtime, callers)
    total = r.planning_time_s
    own = {"check_motion (C++ motion checks)": 0.0, "is_free (C++, goal samples)": 0.0}
    py = 0.0
    for (f, _, fn), (_, _, tt, _, _) in st.items():
        if "check_motion" in fn:
            own["check_motion (C++ motion checks)"] += tt
        elif "is_free" in fn:
            own["is_free (C++, goal samples)"] += tt
        elif fn == "solve" and f.endswith("rrt_star.py"):
            pass   # planner.solve's own C++ time lands here
        elif "rrt_star.py" in f or "plan.py" in f or "numpy" in fn or "planar_eef" in fn:
            py += tt
    print(f"RRT* on {name}, {iterations} iterations, C++ validator, under cProfile: solve {total:.2f} s, "
          f"{r.info['motion_checks']} motions, {r.info['state_checks']} states checked")
    for k, v in own.items():
        print(f"  {k:<36} {v:7.2f} s  {100 * v / total:5.1f} %")
    print(f"  {'Python glue (validator, goal, stop)':<36} {py:7.2f} s  {100 * py / total:5.1f} %")
    rest = total - sum(own.values()) - py
    print(f"  {'rest: OMPL own work + crossings':<36} {rest:7.2f} s  {100 * rest / total:5.1f} %")


if __name__ == "__main__":
    main()
