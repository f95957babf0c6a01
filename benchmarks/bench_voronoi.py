"""Benchmark: the global planner's diagram on large scenes (issue 21), new vs all-pairs construction.

Run (after installing the package into a venv)::

    python benchmarks/bench_voronoi.py                          # n = 4 ... 1000, fields and lattices
    python benchmarks/bench_voronoi.py --sizes 64 400 --repeats 9 --reference-max 100

Scenes (seeded): ``field``, trunks (2D SQs a = 0.15 m, exponent uniform in [0.1, 2.0], random
yaw) thrown at random with centres >= 0.45 m apart, one per square metre (the workspace grows
with n, so the density is constant); ``lattice``, the same trunks on a square lattice of 1 m pitch
(row by row: bisectors meet four at a point). Timed: ``build_voronoi`` (cells and sides in C++,
``_core.VoronoiSites``) and ``shortest_path`` (no cost: the graph of the cell sides in C++,
``_core.voronoi_graph``, Dijkstra) between two corners of the workspace; "py": the same with the
Python cells (``native=False``) and the numpy graph (``_graph(..., native=False)``), the code before
they moved to C++; the reference is the all-pairs construction (python/tests/voronoi_all_pairs.py,
the code before issue 21) with its own graph, run up to --reference-max SQs (it is O(n^2)).

Output per scene kind and n: thread-CPU median and p90 over the repeats [ms] (insensitive to other
processes on shared cores), the wall-clock median, pairs solved, and the log-log slope of the new
construction's median over n (the last line). Timing noise: the figures scale with the load of
shared cores; only ratios within one run mean anything.
"""
from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

import numpy as np

from sqam_tools import geometry
from sqam_tools.planner.voronoi import build_voronoi, shortest_path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python" / "tests"))
from voronoi_all_pairs import build_voronoi_all_pairs, graph_all_pairs  # noqa: E402  (the oracle, tests only)

from sqam_tools.planner import voronoi  # noqa: E402

_PY_GRAPH = functools.partial(voronoi._graph, native=False)  # the numpy graph (before the C++ one)


def scene(kind: str, n: int, seed: int = 0):
    """(shapes, poses, workspace) of n trunks, one per square metre."""
    rng = np.random.default_rng(seed * 100003 + n)
    side = float(np.sqrt(n))
    if kind == "lattice":
        cols = int(np.ceil(np.sqrt(n)))
        pts = np.array([(k % cols, k // cols) for k in range(n)], float) + 0.5
        side = float(cols)
    else:
        pts = []
        while len(pts) < n:
            p = rng.uniform(0.2, side - 0.2, 2)
            if not pts or np.min(np.linalg.norm(np.array(pts) - p, axis=1)) >= 0.45:
                pts.append(p)
        pts = np.array(pts)
    shapes = [geometry.Superquadric([0.15, 0.15], [float(rng.uniform(0.1, 2.0))]) for _ in range(n)]
    poses = [geometry.pose2(x, y, float(rng.uniform(-np.pi, np.pi))) for x, y in pts]
    return shapes, poses, [-0.5, side + 0.5, -0.5, side + 0.5]


def _time(fn, repeats: int):
    cpu, wall, out = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        out = fn()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    return 1e3 * np.array(cpu), 1e3 * np.array(wall), out


def _path(d, ws, graph=None):
    """shortest_path between two corners, optionally through another graph builder."""
    if graph is None:
        return shortest_path(d, [ws[0] + 0.1, ws[2] + 0.1], [ws[1] - 0.1, ws[3] - 0.1])
    keep = voronoi._graph
    voronoi._graph = graph
    try:
        return shortest_path(d, [ws[0] + 0.1, ws[2] + 0.1], [ws[1] - 0.1, ws[3] - 0.1])
    finally:
        voronoi._graph = keep


def _row(kind, n, repeats, ref_max):
    shapes, poses, ws = scene(kind, n)
    reps = max(2, repeats if n <= 100 else repeats // 2 if n <= 400 else max(2, repeats // 4))
    cpu, wall, d = _time(lambda: build_voronoi(shapes, poses, ws, geometry), reps)
    pcpu, _, path = _time(lambda: _path(d, ws), reps)
    py, _, _ = _time(lambda: build_voronoi(shapes, poses, ws, geometry, native=False), reps)
    ppy, _, pypath = _time(lambda: _path(d, ws, _PY_GRAPH), reps)
    row = {"n": n, "new": np.median(cpu), "new90": np.percentile(cpu, 90), "wall": np.median(wall),
           "path": np.median(pcpu), "solved": len(d.halfplanes._sites.solved), "len": path.length,
           "py": np.median(py), "pathpy": np.median(ppy), "pylen": pypath.length}
    if n <= ref_max:
        rcpu, _, r = _time(lambda: build_voronoi_all_pairs(shapes, poses, ws, geometry), max(2, reps // 2))
        rp, _, rpath = _time(lambda: _path(r, ws, graph_all_pairs), max(2, reps // 2))
        row.update(old=np.median(rcpu), old90=np.percentile(rcpu, 90), oldpath=np.median(rp), oldlen=rpath.length)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="*", type=int, default=[4, 16, 64, 100, 400, 1000])
    ap.add_argument("--kinds", nargs="*", default=["field", "lattice"])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--reference-max", type=int, default=200, help="largest n run with the all-pairs reference")
    args = ap.parse_args(argv)
    build_voronoi(*scene("field", 16), geometry)  # warm-up (imports, caches)
    print("thread-CPU ms: build_voronoi median / p90, new (Python cells; all-pairs reference); shortest_path "
          "median, new (numpy graph; all-pairs reference); pairs solved (all pairs n(n-1)/2)")
    for kind in args.kinds:
        print(f"\n{kind:<8} {'n':>5} {'new p50':>9} {'new p90':>9} {'wall p50':>9} {'py p50':>9} {'py/new':>7}"
              f" {'old p50':>9} {'old p90':>9} {'old/new':>7} {'path new':>9} {'path py':>9} {'path old':>9}"
              f" {'solved':>7} {'all':>7}")
        rows = [_row(kind, n, args.repeats, args.reference_max) for n in args.sizes]
        for r in rows:
            old = (f"{r['old']:9.1f} {r['old90']:9.1f} {r['old'] / r['new']:7.1f}" if "old" in r else f"{'-':>9} {'-':>9} {'-':>7}")
            po = f"{r['oldpath']:9.1f}" if "old" in r else f"{'-':>9}"
            lens = [r["pylen"]] + ([r["oldlen"]] if "old" in r else [])
            same = "" if all(abs(r["len"] - v) <= 1e-9 * (1 + r["len"]) for v in lens) else "  PATH LENGTHS DIFFER"
            print(f"{'':<8} {r['n']:5d} {r['new']:9.1f} {r['new90']:9.1f} {r['wall']:9.1f} {r['py']:9.1f}"
                  f" {r['py'] / r['new']:7.1f} {old} {r['path']:9.1f} {r['pathpy']:9.1f} {po}"
                  f" {r['solved']:7d} {r['n'] * (r['n'] - 1) // 2:7d}{same}")
        n = np.array([r["n"] for r in rows if r["n"] >= 16], float)
        if len(n) >= 2:
            def slope(key):
                return np.polyfit(np.log(n), np.log([r[key] for r in rows if r["n"] >= 16]), 1)[0]
            print(f"{'':<8} log-log slope (n >= 16) of build_voronoi: new {slope('new'):.2f}, py {slope('py'):.2f}; "
                  f"of shortest_path: new {slope('path'):.2f}, py {slope('pathpy'):.2f}; of both: new "
                  f"{np.polyfit(np.log(n), np.log([r['new'] + r['path'] for r in rows if r['n'] >= 16]), 1)[0]:.2f}")


if __name__ == "__main__":
    main()
