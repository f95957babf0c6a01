"""Benchmark: sqam's dense QP against DAQP on the controller's CBF-shaped QPs.

Run (after installing the package into a venv that also has ``daqp``)::

    python benchmarks/bench_qp.py                 # 24 and 96 collision rows, 2000 problems
    python benchmarks/bench_qp.py --problems 5000 --repeats 5 --rows 24 96

Problems (MATH.md §5-§6): 9 variables x = [qdot_d; thetaddot_d], diagonal P = blkdiag(I3, 3 I3,
Q_theta), 12 thrust rows T_min <= A x_6 + c <= T_max with a well-conditioned 6x6 A
(B^-1 M K_d-like: dominant diagonal plus coupling), and 24 or 96 collision rows: unit-ish rows
over all 9 variables with offsets such that a few are active. A sequence drifts slowly (q, h and
the collision rows change a little per 1 ms step), as in the controller.

Timing. sqam: per solve, timed in C++ around DenseQP::solve() by ``bench_qp`` (includes the
per-problem factorization/normalization of the data, the active-set loop and the KKT residuals
in Info). DAQP: its own reported ``solve_time`` (C timer, no Python overhead); for cold solves
``daqp.solve`` also reports ``setup_time`` (its factorization/normalization), shown as
"setup+solve", which is the like-for-like figure. Warm: sqam warm-starts from the previous working
set; DAQP uses ``daqp.Model.update`` + ``solve`` (its working set carries over; the update's
refactorization/normalization is not in DAQP's reported time, so a second row adds the cold
setup_time of the same problem as an estimate of it). Every solution pair is checked to agree.
The update is also timed from Python (perf_counter_ns): its wall time minus that of an update of
the vectors only (same call path, nothing to refactor) is printed as a second estimate.
Timing noise: run on an idle machine; figures are per-solve percentiles over all repeats.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import sqam_tools

try:
    import daqp
except ImportError:  # pragma: no cover
    daqp = None


def cbf_sequence(rng, n_col, K):
    """K slowly varying controller QPs: arrays P (K,9,9), q (K,9), G (K,m,9), h (K,m)."""
    m = 12 + n_col
    Pd = np.r_[np.ones(3), 3 * np.ones(3), rng.uniform(0.5, 2.0, 3)]
    A = np.diag(rng.uniform(2, 4, 6)) + 0.6 * rng.standard_normal((6, 6))
    c = rng.uniform(-0.5, 0.5, 6)
    h_thrust = np.r_[rng.uniform(1, 4, 6) - c, rng.uniform(1, 4, 6) + c]
    Gc0 = rng.standard_normal((n_col, 9)) * np.r_[np.ones(6), 0.3 * np.ones(3)]
    Gc0 /= np.linalg.norm(Gc0, axis=1, keepdims=True)
    dGc = 0.2 * rng.standard_normal((n_col, 9))
    hc0 = rng.uniform(0.05, 3.0, n_col)
    dhc = 0.5 * rng.standard_normal(n_col)
    ref0 = rng.uniform(-3, 3, 9)
    dref = rng.standard_normal(9)
    P = np.repeat(np.diag(Pd)[None], K, axis=0)
    q = np.empty((K, 9))
    G = np.empty((K, m, 9))
    h = np.empty((K, m))
    for k in range(K):
        t = 1e-3 * k  # 1 kHz
        Gc = Gc0 + t * dGc
        Gc /= np.linalg.norm(Gc, axis=1, keepdims=True)
        q[k] = -Pd * (ref0 + np.sin(2 * t) * dref)
        G[k, :6, :6] = A
        G[k, 6:12, :6] = -A
        G[k, :12, 6:] = 0.0
        G[k, 12:] = Gc
        h[k, :12] = h_thrust
        h[k, 12:] = np.maximum(hc0 + np.sin(3 * t) * dhc, 0.05)  # x = 0 stays feasible
    return P, q, G, h


def dump_sequence(path, P, q, G, h):
    """The layout qp_timing.cpp reads: int64 K, n, m; per problem diag(P), q, G (row-major), h."""
    K, m, n = G.shape
    with open(path, "wb") as f:
        np.array([K, n, m], dtype="<i8").tofile(f)
        for k in range(K):
            for a in (np.diag(P[k]), q[k], G[k].ravel(), h[k]):
                np.asarray(a, dtype="<f8").tofile(f)
    print(f"wrote {path} ({K} problems, n = {n}, m = {m})")


def daqp_cold(P, q, G, h):
    K, m = h.shape
    blower = np.full(m, -1e30)
    sense = np.zeros(m, dtype=np.int32)
    solve_t, total_t, X, iters = np.empty(K), np.empty(K), np.empty((K, P.shape[1])), np.empty(K, int)
    for k in range(K):
        x, _, flag, info = daqp.solve(P[k], q[k], G[k], h[k], blower, sense)
        assert flag == 1, f"DAQP exitflag {flag} on problem {k}"
        solve_t[k] = info["solve_time"] * 1e9
        total_t[k] = (info["solve_time"] + info["setup_time"]) * 1e9
        X[k], iters[k] = x, info["iterations"]
    return solve_t, total_t, X, iters


def daqp_warm(P, q, G, h):
    K, m = h.shape
    blower = np.full(m, -1e30)
    sense = np.zeros(m, dtype=np.int32)
    d = daqp.Model()
    d.setup(P[0], q[0], G[0], h[0], blower, sense)
    solve_t, upd_t, X, iters = np.empty(K), np.zeros(K), np.empty((K, P.shape[1])), np.empty(K, int)
    for k in range(K):
        if k:
            # Only what changed is passed (P is the same along a sequence, as in the controller),
            # so DAQP refactors no more than it has to.
            H = None if np.array_equal(P[k], P[k - 1]) else P[k]
            t0 = time.perf_counter_ns()
            if H is None:
                d.update(f=q[k], A=G[k], bupper=h[k])
            else:
                d.update(H=H, f=q[k], A=G[k], bupper=h[k])
            upd_t[k] = time.perf_counter_ns() - t0
        x, _, flag, info = d.solve()
        assert flag == 1, f"DAQP exitflag {flag} on problem {k}"
        solve_t[k] = info["solve_time"] * 1e9
        X[k], iters[k] = x, info["iterations"]
    return solve_t, upd_t, X, iters


def daqp_vector_update(P, q, G, h):
    """Wall time of Model.update with the vectors only (f, bupper): the Python call and
    conversion overhead of an update, with no refactorization to do. Subtracted from the full
    update's wall time it estimates DAQP's untimed refactorization (A changed)."""
    K, m = h.shape
    d = daqp.Model()
    d.setup(P[0], q[0], G[0], h[0], np.full(m, -1e30), np.zeros(m, dtype=np.int32))
    t = np.zeros(K)
    for k in range(1, K):
        t0 = time.perf_counter_ns()
        d.update(f=q[k], bupper=h[k])
        t[k] = time.perf_counter_ns() - t0
    return t


def stats(ns):
    ns = np.asarray(ns, dtype=float).ravel()
    return np.median(ns), np.percentile(ns, 90), np.percentile(ns, 99), ns.max()


def row(name, ns, iters=None):
    med, p90, p99, mx = stats(ns)
    it = f"{np.mean(iters):6.2f}" if iters is not None else "     -"
    print(f"  {name:<34s} {med / 1e3:8.2f} {p90 / 1e3:8.2f} {p99 / 1e3:8.2f} {mx / 1e3:8.2f}   {it}")
    return med, p99


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=2000, help="problems per sequence (1 ms apart)")
    ap.add_argument("--repeats", type=int, default=5, help="passes over the sequence")
    ap.add_argument("--rows", type=int, nargs="+", default=[24, 96], help="collision rows")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dump", metavar="DIR", help="write the sequences to DIR/qp_seq_<m>.bin for "
                    "benchmarks/qp_timing.cpp (C++ A/B timing of two builds) and exit")
    args = ap.parse_args()
    if args.dump:
        rng = np.random.default_rng(args.seed)
        for n_col in args.rows:
            dump_sequence(f"{args.dump}/qp_seq_{12 + n_col}.bin", *cbf_sequence(rng, n_col, args.problems))
        return
    if daqp is None:
        raise SystemExit("daqp is not installed: pip install daqp")
    rng = np.random.default_rng(args.seed)
    print(f"sqam {sqam_tools.__version__}, daqp; {args.problems} problems x {args.repeats} repeats; "
          "times in microseconds per solve")
    for n_col in args.rows:
        P, q, G, h = cbf_sequence(rng, n_col, args.problems)
        print(f"\n9 variables, 12 thrust + {n_col} collision rows (m = {12 + n_col})")
        print(f"  {'solver':<34s} {'median':>8s} {'p90':>8s} {'p99':>8s} {'max':>8s}   iters")
        setup_ns = None
        for warm in (False, True):
            ns, X, status, it = sqam_tools.bench_qp(P, q, G, h, repeats=args.repeats, warm=warm)
            assert np.all(status == int(sqam_tools.Status.solved)), "sqam did not solve every problem"
            label = "warm" if warm else "cold"
            ours = row(f"sqam {label} (C++ timer)", ns, it)
            if warm:
                d_ns, d_upd, d_vec, dX, d_it = [], [], [], None, None
                for _ in range(args.repeats):
                    t, tu, dX, d_it = daqp_warm(P, q, G, h)
                    d_ns.append(t)
                    d_upd.append(tu[1:])
                    d_vec.append(daqp_vector_update(P, q, G, h)[1:])
                ref = row("daqp warm solve_time", np.array(d_ns), d_it)
                # DAQP does not time Model.update (its refactorization / normalization); the
                # setup_time of the cold solve of the same problem stands in for it, and the
                # update's wall time minus that of a vectors-only update measures it.
                est = row("daqp warm solve + setup (estimate)", np.array(d_ns) + setup_ns[None, :])
                upd = np.median(np.array(d_upd)) - np.median(np.array(d_vec))
                print(f"  daqp update(A) wall - update(f, b) wall: median {upd / 1e3:.2f} us "
                      f"(full update {np.median(np.array(d_upd)) / 1e3:.2f}, vectors only "
                      f"{np.median(np.array(d_vec)) / 1e3:.2f}; Python-timed)")
                print(f"  ratio sqam warm / (daqp solve_time + that update estimate): median "
                      f"{ours[0] / (ref[0] + upd):.2f}")
            else:
                d_ns, d_tot = [], []
                for _ in range(args.repeats):
                    t, tt, dX, d_it = daqp_cold(P, q, G, h)
                    d_ns.append(t)
                    d_tot.append(tt)
                ref = row("daqp cold solve_time", np.array(d_ns), d_it)
                tot = row("daqp cold setup+solve", np.array(d_tot))
                setup_ns = np.median(np.array(d_tot) - np.array(d_ns), axis=0)
            err = np.abs(X - dX).max() / (1 + np.abs(dX).max())
            print(f"  max |x_sqam - x_daqp| / (1 + |x|) = {err:.1e}")
            assert err < 1e-8, "solutions disagree"
            print(f"  ratio sqam/daqp solve_time: median {ours[0] / ref[0]:.2f}, p99 {ours[1] / ref[1]:.2f}")
            if not warm:
                print(f"  ratio sqam/daqp setup+solve: median {ours[0] / tot[0]:.2f}, p99 {ours[1] / tot[1]:.2f}")
            else:
                print(f"  ratio sqam/daqp solve+setup estimate: median {ours[0] / est[0]:.2f}, p99 {ours[1] / est[1]:.2f}")


if __name__ == "__main__":
    main()
