"""Batched proximity calls from Python: per-pair cost of closest_points_many / critical_proxy_many
against a loop of single calls, and against coal (the maintained successor of hpp-fcl) in the
same run (issue 16: batched Python call <= 1 us per pair at N = 1000).

    PYTHONPATH=<tree with sqam_tools> python benchmarks/bench_proximity_batch.py [--n 1000] [--rounds 5]

Workloads (N pairs each, one call): "warm tracking" = B moving at 1 m/s and yawing at 0.3 rad/s
past a fixed A, sampled at 1 kHz (the poses of bench_geometry.cpp), each pair warm-started from
the previous call's answer for the same pair (the call is repeated on the trajectory shifted by
one sample); "cold" = the same poses without warm starts. Prints the median and p90 over rounds
of the per-pair time [us] (a batched call cannot time its pairs one by one). coal rows: coal.distance on the same poses (ellipsoids: coal.Ellipsoid;
boxes / cylinders: their hulls of dense surface samples, which coal's GJK handles as convex
meshes), one Python call per pair (coal has no batched call). Nothing here is a test.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import sqam_tools as sq


def trajectory(n: int, shift: int = 0) -> np.ndarray:
    T = np.empty((n, 4, 4))
    for k in range(n):
        t = 1e-3 * (k + shift)
        T[k] = sq.pose3((0.8, -0.5 + t, 0.05), (0.0, 0.0, 0.3 * t))
    return T


def per_pair_us(fn, n: int, rounds: int) -> str:
    """Median and p90 over rounds of the per-pair time of one call over N pairs [us]."""
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) / n * 1e6)
    return f"{statistics.median(times):6.2f}/{np.percentile(times, 90):6.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=11)
    args = ap.parse_args()
    n, rounds = args.n, args.rounds
    try:
        import coal
    except ImportError:
        coal = None
    pairs = {
        "link box vs cuboid": (([0.175, 0.02, 0.02], [0.2, 0.2]), ([0.2, 0.155, 0.515], [0.1, 0.1])),
        "disc vs cylinder": (([0.1143, 0.1143, 0.01], [0.1, 1.0]), ([0.29, 0.29, 0.36], [0.1, 1.0])),
        "ellipsoid vs ellipsoid": (([0.3, 0.2, 0.1], [1.0, 1.0]), ([0.25, 0.15, 0.35], [1.0, 1.0])),
    }
    PA = sq.pose3()
    T0, T1 = trajectory(n), trajectory(n, shift=1)
    print(f"per-pair time [us], N = {n}, median / p90 over {rounds} rounds")
    print(f"{'pair':<24} {'call':<34} {'cold':>13} {'warm':>13}")
    for label, ((a1, e1), (a2, e2)) in pairs.items():
        A, B = sq.Superquadric(a1, e1), sq.Superquadric(a2, e2)
        c0 = sq.closest_points_many(A, PA, B, T0)
        p0 = sq.critical_proxy_many(A, PA, B, T0)
        rows = {
            "closest_points_many": (lambda: sq.closest_points_many(A, PA, B, T1),
                                    lambda: sq.closest_points_many(A, PA, B, T1, warm_start=c0.warm_start)),
            "closest_points (loop of N)": (lambda: [sq.closest_points(A, PA, B, T) for T in T1],
                                           lambda: [sq.closest_points(A, PA, B, T, warm_start=(c0.warm_start[0][k], c0.warm_start[1][k]))
                                                    for k, T in enumerate(T1)]),
            "critical_proxy_many": (lambda: sq.critical_proxy_many(A, PA, B, T1),
                                    lambda: sq.critical_proxy_many(A, PA, B, T1, warm_start=p0.warm_start)),
            "critical_proxy (loop of N)": (lambda: [sq.critical_proxy(A, PA, B, T) for T in T1],
                                           lambda: [sq.critical_proxy(A, PA, B, T, warm_start=p0.warm_start[k])
                                                    for k, T in enumerate(T1)]),
        }
        for name, (cold, warm) in rows.items():
            print(f"{label:<24} {name:<34} {per_pair_us(cold, n, rounds):>13} {per_pair_us(warm, n, rounds):>13}")
        if coal is not None:
            if e1 == [1.0, 1.0] and e2 == [1.0, 1.0]:
                ga, gb, kind = coal.Ellipsoid(*a1), coal.Ellipsoid(*a2), "Ellipsoid"
            else:
                def hull(sqm):
                    g1, g2 = np.meshgrid(np.linspace(-np.pi / 2, np.pi / 2, 40), np.linspace(-np.pi, np.pi, 80))
                    pts = coal.StdVec_Vec3s()  # coal's binding takes a std::vector of points
                    pts.extend(np.asarray(sqm.surface(np.array([u, v])), dtype=float) for u, v in zip(g1.ravel(), g2.ravel()))
                    return coal.Convex.convexHull(pts, False, "")
                ga, gb, kind = hull(A), hull(B), "hull of 3200 samples"
            tfa = coal.Transform3s(np.eye(3), np.zeros(3))
            tfs = [coal.Transform3s(np.asarray(T[:3, :3]), np.asarray(T[:3, 3])) for T in T1]

            def coal_loop():
                req, res = coal.DistanceRequest(), coal.DistanceResult()
                for tf in tfs:
                    res.clear()
                    coal.distance(ga, tfa, gb, tf, req, res)

            print(f"{label:<24} {'coal.distance (loop, ' + kind + ')':<34} {per_pair_us(coal_loop, n, rounds):>13} {'-':>13}")


if __name__ == "__main__":
    main()
