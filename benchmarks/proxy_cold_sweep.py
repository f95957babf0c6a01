"""Cold-start critical proxy vs an independent global search, over seeded random SQ pairs.

Run (after `bash scripts/setup_env.sh`):

    .venv/bin/python benchmarks/proxy_cold_sweep.py --pairs 2000 --dim 3 --seed 1

For every pair, `critical_proxy(A, B)` is called cold and its h compared with the global minimum
of h_B over A's surface found independently: a dense grid of A's surface points from eq. 3 by
homogeneity (python/tests/sq_cases.py, no library code), h_B on them by the numpy reference, and
a local refinement (the C++ proxy warm-started from the best sampled grid minima; each refined
value is a real surface point, re-evaluated by the reference). A miss is a cold h above that
minimum by more than `--tol * (1 + |h|)`. Prints the miss rate by exponent range (max over both
shapes' exponents) and by overlap (reference minimum h < 0), the worst misses, and the cold
start's iteration counts (median / p99 / max).

A campaign, not a test: python/tests/test_geometry.py and cpp/tests/test_proximity.cpp hold the
seeded tests (a few hundred pairs each).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import sqam_tools as cpp
import sqam_tools.reference as ref

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python" / "tests"))
from sq_cases import (  # noqa: E402  (the independent samplers live with the tests)
    direct_F,
    homogeneous,
    random_pose,
    random_rotation,
    surface_samples_2d,
    surface_samples_3d,
    to_world,
    unit_directions,
)

BINS = ((0.1, 1.0), (1.0, 1.8), (1.8, 2.0))


def random_case(rng, dim, eps_max):
    """Two SQs (eps uniform in [0.1, eps_max], an end value with probability 1/4 each component)
    and poses with centre distance 0-1.6 x the sum of the largest semi-axes (overlapping and apart)."""

    def shape():
        a = np.exp(rng.uniform(np.log(0.05), np.log(2.0), dim))
        eps = [float(rng.choice([0.1, eps_max])) if rng.random() < 0.25 else float(rng.uniform(0.1, eps_max)) for _ in range(dim - 1)]
        return a, eps

    (a1, e1), (a2, e2) = shape(), shape()
    TA = random_pose(rng, dim, scale=0.5)
    u = unit_directions(rng, 1, dim)[0]
    TB = homogeneous(random_rotation(rng, dim), TA[:dim, dim] + u * rng.uniform(0.0, 1.6) * (a1.max() + a2.max()))
    return (a1, e1, TA), (a2, e2, TB)


def global_min(A, B, n_refine=8):
    """(h, point) of the independent search: dense samples, then refinement from the best grid minima."""
    (a1, e1, TA), (a2, e2, TB) = A, B
    dim = a1.size
    if dim == 2:
        p, _ = surface_samples_2d(a1, e1, 4000)
        grid = p.reshape(-1, 1, 2)
    else:
        p, _ = surface_samples_3d(a1, e1, 90, 180)
        grid = p.reshape(90, 180, 3)
    rb = ref.Superquadric(a2, e2)
    w = to_world(TA, p)
    hb = rb.h(w, TB)
    best = int(np.argmin(hb))
    h_best, x_best = float(hb[best]), w[best]
    # discrete local minima of the grid (longitude wraps), best first
    H = hb.reshape(grid.shape[:-1])
    mins = np.ones(H.shape, bool)
    for ax in range(H.ndim):
        for sh in (-1, 1):
            nb = np.roll(H, sh, axis=ax)
            if ax == 0 and dim == 3:  # latitude does not wrap
                if sh == 1:
                    nb[0] = np.inf
                else:
                    nb[-1] = np.inf
            mins &= H <= nb
    idx = np.flatnonzero(mins.ravel())
    idx = idx[np.argsort(hb[idx])][:n_refine]
    ca, cb = cpp.Superquadric(a1, e1), cpp.Superquadric(a2, e2)
    for k in idx:
        px = cpp.critical_proxy(ca, TA, cb, TB, warm_start=p[k])
        # a real surface point of A (eq. 3 directly) with h_B by the reference
        if abs(float(direct_F(a1, e1, px.point_local[None])[0])) > 1e-9:
            continue
        hv = float(rb.h(px.point[None], TB)[0])
        if hv < h_best:
            h_best, x_best = hv, px.point
    return h_best, x_best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=2000)
    ap.add_argument("--dim", type=int, default=3, choices=(2, 3))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tol", type=float, default=1e-6, help="relative tolerance on h [-]")
    ap.add_argument("--show", type=int, default=5, help="worst misses to print")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    counts = {}  # (bin, overlap) -> [pairs, misses]
    misses, its = [], []
    for i in range(args.pairs):
        A, B = random_case(rng, args.dim, (1.0, 1.8, 2.0)[i % 3])  # a third of the pairs per range
        (a1, e1, TA), (a2, e2, TB) = A, B
        px = cpp.critical_proxy(cpp.Superquadric(a1, e1), TA, cpp.Superquadric(a2, e2), TB)
        its.append(px.iterations)
        h_ref, x_ref = global_min(A, B)
        emax = max(e1 + e2)
        b = next(k for k, (lo, hi) in enumerate(BINS) if emax <= hi)
        key = (b, h_ref < 0)
        c = counts.setdefault(key, [0, 0])
        c[0] += 1
        gap = px.h - h_ref
        if gap > args.tol * (1 + abs(h_ref)):
            c[1] += 1
            far = np.linalg.norm(px.point - x_ref) / max(a1.max(), a2.max())
            misses.append((gap, i, px.h, h_ref, str(px.status), e1, e2, far))
    print(f"sqam {cpp.__version__}: cold critical proxy vs dense search + refinement, {args.dim}D, "
          f"{args.pairs} pairs, seed {args.seed}, tol {args.tol:g}")
    print(f"{'max eps':<12} {'overlap':<8} {'pairs':>6} {'misses':>7} {'rate':>7}")
    tot = [0, 0]
    for b, (lo, hi) in enumerate(BINS):
        for ov in (False, True):
            n, m = counts.get((b, ov), [0, 0])
            tot[0] += n
            tot[1] += m
            rate = f"{100.0 * m / n:6.2f}%" if n else "     -"
            print(f"({lo:g}, {hi:g}]{'':<{12 - len(f'({lo:g}, {hi:g}]')}} {'yes' if ov else 'no':<8} {n:>6} {m:>7} {rate:>7}")
    print(f"{'all':<21} {tot[0]:>6} {tot[1]:>7} {100.0 * tot[1] / max(tot[0], 1):6.2f}%")
    its = np.array(its)
    print(f"cold iterations (all starts): median {np.median(its):.0f}, p99 {np.percentile(its, 99):.0f}, max {its.max()}")
    far = sum(m[-1] > 0.05 for m in misses)
    print(f"misses whose point is > 0.05 L from the reference minimiser (another basin): {far} of {len(misses)}")
    for gap, i, h, hr, st, e1, e2, fr in sorted(misses, reverse=True)[: args.show]:
        print(f"  pair {i}: h {h:.4f} vs {hr:.4f} (gap {gap:.3g}, {st}, {fr:.2f} L away), eps A {np.round(e1, 3).tolist()}, "
              f"B {np.round(e2, 3).tolist()}")


if __name__ == "__main__":
    main()
