"""Benchmark: 3D whole-body planning time on the bundled 3D scenes, the Python local planner
against the C++ one, and the planar planner's time.

Run (after installing the package into a venv)::

    python benchmarks/bench_planner3d.py                       # window, hurdle, beam; lab, tree, pillars; 10 repeats
    python benchmarks/bench_planner3d.py --repeats 30 --scenarios window
    python benchmarks/bench_planner3d.py --no-python           # the C++ local planner only

What is timed: ``sqam_tools.planner.plan(scenario, planner=..., compute_metrics=False)``'s own
``timing`` (checks + global route + local planner; YAML loading and metrics outside): thread CPU
(``planning_cpu_s``) p50 / p90 / max, wall clock p50 / p90, and the split into the global part
(layers, routes, column and reach checks) and the local part (the 3D eq. 10 integration).

Before / after in the same run: on the 3D scenes each repeat plans once with the Python local
planner (``planner.whole_body.PythonWholeBody``, the reference; ``plan(local_planner_3d=...)``)
and once with the C++ one (``CppWholeBody``, the default), interleaved so both see the same load;
the route side is the same code in both. The planar planner (``planner="2d"``) on the prismatic
bundled scenes (lab, tree, pillars) is the 2D path's time, with the 3D planner on them for
comparison. The goals (issue 19): 3D planning <= 50 ms on the bundled 3D scenes; the 2D path
<= 13 ms. Timing noise: thread CPU time too grows with the machine's load (shared cores and
caches); compare rows of one run, on an idle machine for absolute figures.
"""
from __future__ import annotations

import argparse

import numpy as np

from sqam_tools.planner import plan
from sqam_tools.planner.whole_body import PythonWholeBody
from sqam_tools.scenario import load_scenario

SCENES_3D = ("window", "hurdle", "beam")
SCENES_2D = ("lab", "tree", "pillars")
#: local planners of the 3D rows: name -> plan()'s local_planner_3d (None: the default, C++)
LOCAL_3D = {"python": PythonWholeBody, "cpp": None}


def _ms(v, q):
    return 1e3 * float(np.percentile(np.asarray(v, float), q))


def _row(name, planner, local, t):
    return (f"{name:<9} {planner:<3} {local:<7} | {_ms(t['cpu'], 50):8.1f} {_ms(t['cpu'], 90):8.1f} "
            f"{_ms(t['cpu'], 100):8.1f} | {_ms(t['wall'], 50):8.1f} {_ms(t['wall'], 90):8.1f} | "
            f"{_ms(t['global'], 50):7.1f} {_ms(t['local'], 50):7.1f}")


def _time(sc, runs, repeats):
    """runs: label -> plan() keyword arguments; planned in turn every repeat (after one warm-up
    each), so that the runs share the machine's conditions. Returns label -> timing lists."""
    out = {k: {"cpu": [], "wall": [], "global": [], "local": []} for k in runs}
    for kw in runs.values():
        plan(sc, compute_metrics=False, **kw)  # warm-up (imports, caches)
    for _ in range(repeats):
        for k, kw in runs.items():
            t = plan(sc, compute_metrics=False, **kw).timing
            for key, src in (("cpu", "planning_cpu_s"), ("wall", "planning_s"), ("global", "global_s"),
                             ("local", "local_s")):
                out[k][key].append(t[src])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--scenarios", nargs="*", default=None, help="default: the 3D and the prismatic bundled scenes")
    ap.add_argument("--no-python", action="store_true", help="3D rows with the C++ local planner only")
    args = ap.parse_args(argv)
    names = args.scenarios or [*SCENES_3D, *SCENES_2D]
    locals3d = {k: v for k, v in LOCAL_3D.items() if not (args.no_python and k == "python")}
    print(f"{'scenario':<9} {'dim':<3} {'local':<7} | {'cpu p50':>8} {'p90':>8} {'max':>8} | {'wall p50':>8} "
          f"{'p90':>8} | {'global':>7} {'local':>7} [ms; global / local: p50 wall]")
    for name in names:
        sc = load_scenario(name)
        runs = {}
        if name not in SCENES_3D:
            runs["2d"] = {"planner": "2d"}
        runs.update({f"3d/{k}": {"planner": "3d", "local_planner_3d": v} for k, v in locals3d.items()})
        res = _time(sc, runs, args.repeats)
        for k, t in res.items():
            planner, _, local = k.partition("/")
            print(_row(name, planner, local or "cpp", t))
        if "3d/python" in res and "3d/cpp" in res:
            py, cpp = (np.median(res[k]["cpu"]) for k in ("3d/python", "3d/cpp"))
            print(f"{'':<9} 3d  python / cpp: cpu p50 x{py / cpp:.2f} ({1e3 * py:.1f} -> {1e3 * cpp:.1f} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
