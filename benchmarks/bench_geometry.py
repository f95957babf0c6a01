"""Geometry benchmark: SQ kernel evaluation and warm-started proximity updates, C++ vs numpy.

The C++ timing loops are in the optional module ``sqam_tools._bench`` (benchmarks/bench_module.cpp),
which the wheel does not ship: install the package with it once,

    .venv/bin/python -m pip install -q --no-deps . -C cmake.define.SQAM_BUILD_BENCHMARKS=ON
    .venv/bin/python benchmarks/bench_geometry.py            # full run (~1 min)
    .venv/bin/python benchmarks/bench_geometry.py --quick    # smoke run

Prints median / p90 / p99 / max per operation for the C++ core (timed inside C++, so Python
call overhead is excluded) and for the numpy reference (`sqam_tools.reference`) in the same
run, and their ratio. Goals (issue #2): F + grad F + hess F <= 60 ns per evaluation;
a warm-started 3D critical-proxy or closest-point update <= 1 us per pair.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import sqam_tools as sq
from sqam_tools import reference as ref

try:
    from sqam_tools import _bench
except ImportError as e:  # the wheel's default build has no benchmark module
    raise SystemExit("bench_geometry.py needs sqam_tools._bench: reinstall with "
                     "`pip install . -C cmake.define.SQAM_BUILD_BENCHMARKS=ON` (docs/benchmark.md)") from e


def stats(ns: np.ndarray) -> dict:
    ns = np.asarray(ns, dtype=float)
    return {
        "median": float(np.median(ns)),
        "p90": float(np.percentile(ns, 90)),
        "p99": float(np.percentile(ns, 99)),
        "max": float(np.max(ns)),
    }


def row(name: str, s: dict, unit: str = "ns") -> str:
    return f"{name:<46} {s['median']:>10.1f} {s['p90']:>10.1f} {s['p99']:>10.1f} {s['max']:>11.1f} {unit}"


def trajectory(n: int, start, velocity, dt=1e-3, yaw_rate=0.3) -> np.ndarray:
    """Obstacle poses seen from a robot SQ moving at `velocity` [m/s], sampled at 1 kHz."""
    T = np.empty((n, 4, 4))
    for k in range(n):
        t = k * dt
        T[k] = sq.pose3(np.asarray(start) + np.asarray(velocity) * t, (0.0, 0.0, yaw_rate * t))
    return T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples (smoke run)")
    args = ap.parse_args()
    rng = np.random.default_rng(7)
    n_pts = 20_000 if args.quick else 200_000
    n_traj = 500 if args.quick else 5_000

    print(f"sqam {sq.__version__}: geometry benchmark ({'quick' if args.quick else 'full'})")
    print(f"{'operation':<46} {'median':>10} {'p90':>10} {'p99':>10} {'max':>11}")

    # ---- kernel: F + grad F + hess F ----------------------------------------------------
    shapes = {"box eps=(0.1,0.1)": ([0.2, 0.155, 0.515], [0.1, 0.1]),
              "cylinder eps=(0.1,1)": ([0.29, 0.29, 0.36], [0.1, 1.0]),
              "ellipsoid eps=(1,1)": ([0.3, 0.2, 0.1], [1.0, 1.0]),
              "generic eps=(0.7,1.3)": ([0.3, 0.2, 0.1], [0.7, 1.3])}  # log path (non-integer 2/eps)
    for label, (a, e) in shapes.items():
        cpp = sq.Superquadric(a, e)
        pts = rng.uniform(-2, 2, (n_pts, 3)) * np.asarray(a)
        ns, _ = _bench.eval3(cpp, pts, 256)
        s_cpp = stats(ns)
        rs = ref.Superquadric(a, e)
        samples = []
        for chunk in np.array_split(pts[: n_pts // 4], 20):
            t0 = time.perf_counter_ns()
            rs.F(chunk)
            rs.grad(chunk)
            rs.hess(chunk)
            samples.append((time.perf_counter_ns() - t0) / len(chunk))
        s_np = stats(samples)
        print(row(f"F+dF+d2F C++     [{label}]", s_cpp, "ns/eval"))
        print(row(f"F+dF+d2F numpy   [{label}] (vectorized)", s_np, "ns/eval"))
        print(f"{'':<46} ratio numpy/C++ (median): {s_np['median'] / s_cpp['median']:.1f}x")

    # ---- warm-started proximity tracking (1 kHz, 1 m/s relative motion) --------------------
    pairs = {
        "link box vs cuboid": (([0.175, 0.02, 0.02], [0.2, 0.2]), ([0.2, 0.155, 0.515], [0.1, 0.1])),
        "propeller disc vs cylinder": (([0.1143, 0.1143, 0.01], [0.1, 1.0]), ([0.29, 0.29, 0.36], [0.1, 1.0])),
    }
    for label, ((a1, e1), (a2, e2)) in pairs.items():
        A, B = sq.Superquadric(a1, e1), sq.Superquadric(a2, e2)
        RA, RB = ref.Superquadric(a1, e1), ref.Superquadric(a2, e2)
        pa = sq.pose3()
        traj = trajectory(n_traj, (0.8, -0.5, 0.05), (0.0, 1.0, 0.0))
        ns1, _ = _bench.proxy_tracking3(A, pa, B, traj, 1)
        print(row(f"proxy 1-iteration update C++ [{label}]", stats(ns1)) + "  (the controller's per-period update)")
        ns, its = _bench.proxy_tracking3(A, pa, B, traj)
        print(row(f"critical proxy warm C++  [{label}]", stats(ns)) + f"  (median {np.median(its):.0f} it, converged)")
        m = min(200, n_traj)
        prev = ref.critical_proxy(RA, pa, RB, traj[0])
        samples = []
        for k in range(1, m):
            t0 = time.perf_counter_ns()
            prev = ref.critical_proxy(RA, pa, RB, traj[k], warm_start=prev.warm_start)
            samples.append(time.perf_counter_ns() - t0)
        s_np = stats(samples)
        print(row(f"critical proxy warm numpy[{label}]", s_np))
        print(f"{'':<46} ratio numpy/C++ (median): {s_np['median'] / stats(ns)['median']:.0f}x")
        ns, its = _bench.closest_tracking3(A, pa, B, traj)
        print(row(f"closest points warm C++  [{label}]", stats(ns)) + f"  (median {np.median(its):.0f} it)")
        prev = ref.closest_points(RA, pa, RB, traj[0])
        samples = []
        for k in range(1, m):
            t0 = time.perf_counter_ns()
            prev = ref.closest_points(RA, pa, RB, traj[k], warm_start=prev.warm_start)
            samples.append(time.perf_counter_ns() - t0)
        s_np2 = stats(samples)
        print(row(f"closest points warm numpy[{label}]", s_np2))
        print(f"{'':<46} ratio numpy/C++ (median): {s_np2['median'] / stats(ns)['median']:.0f}x")


if __name__ == "__main__":
    main()
