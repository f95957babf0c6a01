"""sqam_tools.solve_qp against DAQP and quadprog (through qpsolvers), KKT certificates,
infeasibility, warm start, soft rows and input validation.

Case count: SQAM_QP_CASES (default 3000 per randomized test; the file runs in about 10 s, well under a
minute on 2 cores). When a reference disagrees, the KKT residuals decide who is right.
"""
from __future__ import annotations

import os

import numpy as np
import pytest
import qpsolvers
from hypothesis import given, settings
from hypothesis import strategies as st

import sqam_tools
from sqam_tools import Status, solve_qp

CASES = int(os.environ.get("SQAM_QP_CASES", "3000"))
REFERENCES = ("daqp", "quadprog")


# ----------------------------------------------------------------------------- generators
def controller_qp(rng, n_col):
    """Outer-loop QP of the controller (MATH.md §6): 9 vars, diagonal P, 12 thrust rows
    T_min <= A x_6 + c <= T_max with a well-conditioned 6x6 A, n_col collision rows."""
    P = np.diag(np.r_[np.ones(3), 3 * np.ones(3), rng.uniform(0.5, 2.0, 3)])
    q = -np.diag(P) * rng.uniform(-3, 3, 9)
    A = np.diag(rng.uniform(2, 4, 6)) + 0.6 * rng.standard_normal((6, 6))
    c = rng.uniform(-0.5, 0.5, 6)
    G = np.zeros((12 + n_col, 9))
    G[:6, :6] = A
    G[6:12, :6] = -A
    h = np.r_[rng.uniform(1, 4, 6) - c, rng.uniform(1, 4, 6) + c]
    Gc = rng.standard_normal((n_col, 9)) * np.r_[np.ones(6), 0.3 * np.ones(3)]
    Gc /= np.linalg.norm(Gc, axis=1, keepdims=True)
    Gc *= rng.uniform(0.5, 2.0, (n_col, 1))
    G[12:] = Gc
    return P, q, G, np.r_[h, rng.uniform(0.05, 3.0, n_col)]


def general_qp(rng, n, m, diagonal=False, cond=1e3):
    """Random strictly convex QP whose rows pass near a feasible point x_f."""
    if diagonal:
        P = np.diag(10.0 ** rng.uniform(-1.5, 1.5, n))
    else:
        Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        P = Q @ np.diag(cond ** np.linspace(0, 1, n)) @ Q.T
        P = 0.5 * (P + P.T)
    xf = rng.uniform(-1, 1, n)
    q = 5 * rng.standard_normal(n)
    G = rng.standard_normal((m, n)) * 10.0 ** rng.uniform(-1, 1, (m, 1))
    h = G @ xf + np.abs(G).sum(axis=1) * rng.uniform(0, 0.3, m)
    return P, q, G, h


def kkt(P, q, G, h, x, y, z=None, lb=None, ub=None):
    """Scaled KKT residuals (stationarity, primal, dual, complementarity) of a hard QP."""
    g = P @ x + q + G.T @ y
    if z is not None:
        g = g + z
    scale = 1 + np.abs(q).max() + np.abs(P @ x).max() + (np.abs(y)[:, None] * np.abs(G)).max(initial=0)
    gn = np.maximum(np.linalg.norm(G, axis=1), 1e-300)
    r = (G @ x - h) / gn
    out = [np.abs(g).max() / scale, max(0.0, r.max(initial=0)), max(0.0, -(y * gn).min(initial=0)) / scale,
           np.abs(y * gn * np.minimum(r, 0)).max(initial=0) / scale]
    if lb is not None:
        out[1] = max(out[1], (lb - x).max(), (x - ub).max())
    return np.array(out)


def reference(P, q, G, h, solver, lb=None, ub=None):
    kw = {"primal_tol": 1e-12, "dual_tol": 1e-14} if solver == "daqp" else {}
    prob = qpsolvers.Problem(P, q, G, h, lb=lb, ub=ub)
    sol = qpsolvers.solve_problem(prob, solver=solver, **kw)
    return sol


def assert_agrees(P, q, G, h, res, solver, lb=None, ub=None, tol=1e-8):
    sol = reference(P, q, G, h, solver, lb, ub)
    assert sol.found and sol.x is not None, f"{solver} failed on a feasible problem"
    scale = 1 + np.abs(sol.x).max()
    err = np.abs(res.x - sol.x).max() / scale
    if err <= tol:
        return True
    # Disagreement: KKT residuals decide. Ours must be a certified optimum; the unique optimum
    # of a strictly convex QP then shows the reference is the one that is off.
    ours = kkt(P, q, G, h, res.x, res.y, res.z if lb is not None else None, lb, ub)
    zref = None
    if lb is not None and sol.z_box is not None:
        zref = sol.z_box
    theirs = kkt(P, q, G, h, sol.x, sol.z, zref, lb, ub)
    assert ours.max() <= 1e-9 and theirs.max() > ours.max(), (
        f"{solver} disagrees by {err:.2e}: our KKT {ours}, {solver} KKT {theirs}")
    return False


# ----------------------------------------------------------------------------- agreement
@pytest.mark.parametrize("n_col", [24, 96])
def test_controller_qps_match_references(n_col):
    rng = np.random.default_rng(1000 + n_col)
    disagreements = {s: 0 for s in REFERENCES}
    for _ in range(CASES // 4):
        P, q, G, h = controller_qp(rng, n_col)
        res = solve_qp(P, q, G, h)
        assert res.status == Status.solved
        assert kkt(P, q, G, h, res.x, res.y).max() <= 1e-9
        for s in REFERENCES:
            disagreements[s] += not assert_agrees(P, q, G, h, res, s)
    assert all(v <= CASES // 100 for v in disagreements.values()), disagreements


def test_general_qps_match_references():
    rng = np.random.default_rng(7)
    for c in range(CASES // 2):
        n = int(rng.integers(1, 17))
        m = int(rng.integers(0, 3 * n + 1)) if c % 2 else int(rng.integers(0, 120))
        P, q, G, h = general_qp(rng, n, m, diagonal=c % 4 == 0, cond=10 ** rng.uniform(0, 4))
        lb = ub = None
        if c % 3 == 0:
            lb = np.where(rng.random(n) < 0.2, -np.inf, -rng.uniform(0.5, 2, n))
            ub = np.where(rng.random(n) < 0.2, np.inf, rng.uniform(0.5, 2, n))
            # keep the rows feasible inside the box: h >= G x at x = 0 plus margin
            h = np.maximum(h, np.abs(G).sum(axis=1) * 0.05)
        res = solve_qp(P, q, G if m else None, h if m else None, lb=lb, ub=ub)
        assert res.status == Status.solved, (c, str(res.status))
        Gm, hm = (G, h) if m else (np.zeros((0, n)), np.zeros(0))
        assert kkt(P, q, Gm, hm, res.x, res.y, res.z if lb is not None else None, lb, ub).max() <= 1e-8
        for s in REFERENCES:
            if m == 0 and lb is None:
                continue  # unconstrained: nothing for the references to add
            assert_agrees(P, q, Gm if m else None, hm if m else None, res, s, lb, ub)


def test_degenerate_rows_match_references():
    """Duplicate, scaled, zero and combined rows; vertex degeneracy."""
    rng = np.random.default_rng(11)
    for c in range(CASES // 4):
        n = int(rng.integers(2, 12))
        P, q, G, h = general_qp(rng, n, int(rng.integers(1, 2 * n)), diagonal=c % 2 == 0)
        extra_G, extra_h = [], []
        for _ in range(int(rng.integers(1, 2 * n))):
            i = int(rng.integers(0, len(h)))
            kind = int(rng.integers(0, 4))
            if kind == 0:
                extra_G.append(G[i]); extra_h.append(h[i])
            elif kind == 1:
                a = 10 ** rng.uniform(-2, 2)
                extra_G.append(a * G[i]); extra_h.append(a * h[i])
            elif kind == 2:
                extra_G.append(np.zeros(n)); extra_h.append(rng.uniform(0, 1))
            else:
                j = int(rng.integers(0, len(h)))
                a, b = rng.uniform(0.1, 2, 2)
                extra_G.append(a * G[i] + b * G[j]); extra_h.append(a * h[i] + b * h[j])
        G = np.vstack([G, extra_G]); h = np.r_[h, extra_h]
        if c % 3 == 0:  # every row through one point, cost pulling into the cone
            x0 = rng.uniform(-1, 1, n)
            h = G @ x0
            q = -P @ x0 - 10 * G.T @ rng.uniform(0, 1, len(h))
        res = solve_qp(P, q, G, h)
        assert res.status == Status.solved
        assert kkt(P, q, G, h, res.x, res.y).max() <= 1e-7
        for s in REFERENCES:
            if s == "quadprog":
                continue  # quadprog rejects dependent active sets ("constraints are inconsistent")
            sol = reference(P, q, G, h, s)
            if sol.found:
                err = np.abs(res.x - sol.x).max() / (1 + np.abs(sol.x).max())
                if err > 1e-7:
                    theirs = kkt(P, q, G, h, sol.x, sol.z)
                    assert theirs.max() > kkt(P, q, G, h, res.x, res.y).max()


# ----------------------------------------------------------------------------- infeasibility
def test_infeasible_problems_detected_like_references():
    rng = np.random.default_rng(3)
    for _ in range(CASES // 4):
        n = int(rng.integers(1, 10))
        m = int(rng.integers(1, 3 * n + 1))
        P, q, G, h = general_qp(rng, n, m, diagonal=bool(rng.integers(0, 2)))
        k = int(rng.integers(1, min(m, n + 1) + 1))
        c = rng.uniform(0.1, 2.0, k)
        gsum, hsum = c @ G[:k], c @ h[:k]
        if np.linalg.norm(gsum) < 1e-6:
            continue
        a = rng.uniform(0.5, 2.0)
        # Farkas: sum c_i g_i + (1/a)(-a gsum) = 0 with right-hand side < 0.
        G = np.vstack([G, -a * gsum])
        h = np.r_[h, -a * hsum - rng.uniform(1e-3, 1.0) * (1 + abs(a * hsum))]
        res = solve_qp(P, q, G, h)
        assert res.status == Status.infeasible
        assert np.all(np.isfinite(res.x))
        sol = reference(P, q, G, h, "daqp")
        assert not sol.found


def test_conflicting_bounds_and_zero_rows():
    P, q = np.eye(3), np.ones(3)
    res = solve_qp(P, q, lb=np.array([0, 1, 0.0]), ub=np.array([1, 0.5, 1.0]))
    assert str(res.status) == "infeasible"
    res = solve_qp(P, q, np.zeros((1, 3)), np.array([-1e-3]))
    assert res.status == Status.infeasible
    res = solve_qp(P, q, np.zeros((1, 3)), np.array([0.0]))
    assert res.status == Status.solved and np.allclose(res.x, -1)


# ----------------------------------------------------------------------------- warm start
def test_warm_start_equals_cold_on_slowly_varying_sequences():
    rng = np.random.default_rng(5)
    fewer = total = 0
    for _ in range(max(5, CASES // 50)):
        P, q, G, h = controller_qp(rng, int(rng.integers(24, 97)))
        dq, dh = 0.05 * rng.standard_normal(q.shape), 0.02 * rng.standard_normal(h.shape)
        prev = None
        for k in range(30):
            qk, hk = q + 0.01 * k * dq, h + 0.01 * k * dh
            cold = solve_qp(P, qk, G, hk)
            warm = solve_qp(P, qk, G, hk, warm_start=prev)
            assert cold.status == warm.status == Status.solved
            np.testing.assert_allclose(warm.x, cold.x, rtol=0, atol=1e-9 * (1 + np.abs(cold.x).max()))
            fewer += warm.info.iterations <= cold.info.iterations
            total += 1
            prev = warm
    assert fewer >= 0.9 * total


def test_warm_start_forms_and_bench_helper_agree():
    rng = np.random.default_rng(6)
    P, q, G, h = controller_qp(rng, 48)
    cold = solve_qp(P, q, G, h)
    for ws in (cold, (cold.active_set, cold.active_relaxed), cold.active_set, np.array([0, 5, 40])):
        r = solve_qp(P, q, G, h, warm_start=ws)
        np.testing.assert_allclose(r.x, cold.x, atol=1e-10)
    K = 20
    Ps = np.repeat(P[None], K, axis=0)
    qs = q[None] + 0.01 * rng.standard_normal((K, 9))
    Gs = np.repeat(G[None], K, axis=0)
    hs = np.repeat(h[None], K, axis=0)
    for warm in (False, True):
        ns, X, status, iters = sqam_tools.bench_qp(Ps, qs, Gs, hs, repeats=3, warm=warm)
        assert ns.shape == (3, K) and np.all(ns > 0) and X.shape == (K, 9)
        assert np.all(status == int(Status.solved))
        for k in range(K):
            np.testing.assert_allclose(X[k], solve_qp(P, qs[k], G, h).x, atol=1e-10)


# ----------------------------------------------------------------------------- soft rows
def test_soft_rows_exact_when_feasible():
    rng = np.random.default_rng(8)
    for _ in range(CASES // 10):
        P, q, G, h = controller_qp(rng, 48)
        hard = solve_qp(P, q, G, h)
        soft = np.r_[np.zeros(12, bool), np.ones(48, bool)]
        rho = 2 * hard.y.max() + 1
        for r2 in (0.0, 10.0):
            res = solve_qp(P, q, G, h, soft=soft, rho_linear=rho, rho_quadratic=r2)
            assert res.status == Status.solved
            assert res.info.max_slack == 0.0 and np.all(res.slack == 0)
            np.testing.assert_allclose(res.x, hard.x, atol=1e-9 * (1 + np.abs(hard.x).max()))


def explicit_slack_qp(P, q, G, h, soft, r1, r2):
    """The soft QP (penalty r1 s + 1/2 r2 s^2 on the soft rows) as a plain QP in (x, s):
    G x - s <= h on soft rows, -s <= 0; returns (P, q, G, h) of the augmented problem."""
    n, m = q.size, h.size
    idx = np.flatnonzero(soft)
    ns = idx.size
    Pa = np.zeros((n + ns, n + ns)); Pa[:n, :n] = P; Pa[n:, n:] = np.diag(r2[idx])
    qa = np.r_[q, r1[idx]]
    Ga = np.zeros((m + ns, n + ns)); Ga[:m, :n] = G
    Ga[idx, n + np.arange(ns)] = -1.0
    Ga[m + np.arange(ns), n + np.arange(ns)] = -1.0
    return Pa, qa, Ga, np.r_[h, np.zeros(ns)]


def test_soft_rows_match_explicit_slack_qp():
    """Relaxed solutions equal the QP with explicit slack variables (solved by quadprog)."""
    rng = np.random.default_rng(9)
    relaxed = 0
    for _ in range(CASES // 5):
        n, m = int(rng.integers(1, 7)), int(rng.integers(1, 10))
        P, q, G, h = general_qp(rng, n, m, diagonal=bool(rng.integers(0, 2)))
        q *= 0.1
        soft = rng.random(m) < 0.6
        h = np.where(soft, h - rng.uniform(0, 3, m) * (rng.random(m) < 0.5), np.abs(h) + 0.1)
        r1 = rng.uniform(0, 20, m) * (rng.random(m) > 0.1)
        r2 = rng.uniform(0.1, 10, m)
        res = solve_qp(P, q, G, h, soft=soft, rho_linear=r1, rho_quadratic=r2)
        idx = np.flatnonzero(soft)
        ns = idx.size
        ref = qpsolvers.solve_qp(*explicit_slack_qp(P, q, G, h, soft, r1, r2), solver="quadprog")
        assert ref is not None
        sc = 1 + np.abs(ref[:n]).max()
        np.testing.assert_allclose(res.x, ref[:n], atol=1e-7 * sc)
        np.testing.assert_allclose(res.slack[idx], ref[n:], atol=1e-7 * (sc + np.abs(ref[n:]).max(initial=0)))
        if ns and ref[n:].max() > 1e-6 * sc:
            assert res.status == Status.solved_relaxed
            relaxed += 1
        # Multipliers of relaxed rows sit at rho1 + rho2 s.
        s = res.slack[idx]
        on = s > 1e-9
        np.testing.assert_allclose(res.y[idx][on], r1[idx][on] + r2[idx][on] * s[on], rtol=1e-7, atol=1e-7)
    assert relaxed > CASES // 50


def _explicit_slack_daqp(P, q, G, h, soft, r1, r2):
    """The soft QP with explicit slack variables, solved by DAQP at tight tolerances."""
    import daqp

    m, ns = h.size, int(np.count_nonzero(soft))
    Pa, qa, Ga, ha = explicit_slack_qp(P, q, G, h, soft, r1, r2)
    x, _, flag, _ = daqp.solve(Pa, qa, Ga, ha, np.full(m + ns, -1e30), np.zeros(m + ns, dtype=np.int32),
                               primal_tol=1e-12, dual_tol=1e-14)
    return x, flag


def test_hard_rows_hold_next_to_heavily_relaxed_rows():
    """Extreme scaling as in the controller fuzz case (test_fuzz_controller.py): thrust rows with
    |g| ~ 25 and |h| ~ 50-300, barrier rows pushed up to 5e3 past their bound with rho1 = 1e4,
    rho2 = 1e5. The working-set point is then formed from terms ~1e9 times larger than x; without
    iterative refinement the hard rows were violated by up to 2e-6 (as a distance; primal_tol
    1e-10) in 70 % of these cases. Now: hard rows to primal_tol, x equal to DAQP's explicit-slack
    solution to 1e-10. (With an ill-conditioned thrust map, cond ~1e5, the relaxed optimum can lie
    at |x| ~ 1e8, where both solvers report the problem infeasible: not generated here.)"""
    rng = np.random.default_rng(41)
    compared = 0
    for _ in range(max(50, CASES // 10)):
        n_col = int(rng.integers(4, 17))
        P = np.diag(np.r_[np.ones(3), 3 * np.ones(3), 4 * np.ones(3)])
        q = rng.uniform(-1, 1, 9)
        while True:  # a thrust map as well-conditioned as the controller's (B^-1 M K_d)
            A = 10 * (np.diag(rng.uniform(1, 2.5, 6)) + 0.5 * rng.standard_normal((6, 6)))
            if np.linalg.cond(A) < 100:
                break
        T0 = rng.uniform(-150, 150, 6)
        G = np.zeros((12 + n_col, 9))
        G[:6, :6] = A
        G[6:12, :6] = -A
        Gc = rng.standard_normal((n_col, 9)) * np.r_[np.ones(6), 0.05 * np.ones(3)]
        G[12:] = Gc / np.linalg.norm(Gc, axis=1, keepdims=True)
        h = np.r_[15 - T0, T0 - 1, -10 ** rng.uniform(0, 3.7, n_col)]
        soft = np.r_[np.zeros(12, bool), np.ones(n_col, bool)]
        r1, r2 = np.where(soft, 1e4, 0.0), np.where(soft, 1e5, 0.0)
        res = solve_qp(P, q, G, h, soft=soft, rho_linear=r1, rho_quadratic=r2)
        # Usually relaxed; solved when every barrier row can hold with multipliers below rho1.
        assert res.status in (Status.solved_relaxed, Status.solved)
        viol = (G[:12] @ res.x - h[:12]) / np.linalg.norm(G[:12], axis=1)
        assert viol.max() <= 1e-10, viol.max()
        assert res.info.primal_residual <= 1e-10 * np.linalg.norm(G[:12], axis=1).max()
        xr, flag = _explicit_slack_daqp(P, q, G, h, soft, r1, r2)
        if flag != 1:
            continue
        compared += 1
        np.testing.assert_allclose(res.x, xr[:9], rtol=0, atol=1e-10 * (1 + np.abs(xr[:9]).max()))
    assert compared > 40


def test_hard_rows_stay_hard_when_soft_rows_conflict():
    rng = np.random.default_rng(10)
    P, q, G, h = controller_qp(rng, 24)
    G[20] = 0.0
    G[20, 0] = -1.0
    h[20] = -1e3  # x_0 >= 1000: impossible with the thrust box
    soft = np.r_[np.zeros(12, bool), np.ones(24, bool)]
    res = solve_qp(P, q, G, h, soft=soft, rho_linear=1e6)
    assert str(res.status) == "solved_relaxed"
    assert res.slack[20] > 900 and res.info.max_slack == res.slack[20]
    assert np.all(G[:12] @ res.x <= h[:12] + 1e-9)
    res_hard = solve_qp(P, q, G, h)
    assert res_hard.status == Status.infeasible


# ----------------------------------------------------------------------------- properties
@settings(max_examples=max(50, CASES // 10), deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 16), m=st.integers(0, 60), diag=st.booleans())
def test_kkt_property(seed, n, m, diag):
    rng = np.random.default_rng(seed)
    P, q, G, h = general_qp(rng, n, m, diagonal=diag)
    res = solve_qp(P, q, G if m else None, h if m else None)
    assert res.status == Status.solved
    assert res.info.primal_residual <= 1e-9 * (1 + np.abs(h).max(initial=0))
    Gm, hm = (G, h) if m else (np.zeros((0, n)), np.zeros(0))
    assert kkt(P, q, Gm, hm, res.x, res.y).max() <= 1e-8
    assert res.info.active_set == len(res.active_set) <= n


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(P=np.eye(3), q=np.ones(4)), r"q must have shape \(3,\), got \(4,\)"),
        (dict(P=np.ones((3, 2)), q=np.ones(3)), r"P must have shape \(n, n\), got \(3, 2\)"),
        (dict(P=np.eye(3), q=np.ones(3), G=np.ones((2, 4)), h=np.ones(2)), r"G must have shape \(m, 3\), got \(2, 4\)"),
        (dict(P=np.eye(3), q=np.ones(3), G=np.ones((2, 3)), h=np.ones(3)), r"h must have shape \(2,\), got \(3,\)"),
        (dict(P=np.eye(3), q=np.ones(3), G=np.ones((2, 3))), r"G and h must be given together"),
        (dict(P=np.eye(17), q=np.ones(17)), r"n = 17 variables; this solver supports 1 <= n <= 16"),
        (dict(P=np.eye(2), q=np.ones(2), G=np.ones((257, 2)), h=np.ones(257)), r"m = 257 rows"),
        (dict(P=np.eye(2), q=np.array([1.0, np.nan])), r"q has a non-finite entry nan at flat index 1"),
        (dict(P=np.eye(2), q=np.ones(2), G=np.array([[1.0, np.inf]]), h=np.ones(1)), r"G has a non-finite entry inf"),
        (dict(P=np.diag([1.0, -1.0]), q=np.ones(2)), r"P is not positive definite"),
        (dict(P=np.array([[1.0, 2.0], [2.0, 1.0]]), q=np.ones(2)), r"P is not positive definite"),
        (dict(P=np.array([[2.0, 1.0], [0.0, 2.0]]), q=np.ones(2)), r"P must be symmetric; P\[1, 0\] = 0"),
        (dict(P=np.eye(2), q=np.ones(2), lb=np.ones(3)), r"lb must have shape \(2,\), got \(3,\)"),
        (dict(P=np.eye(2), q=np.ones(2), ub=np.array([np.nan, 1.0])), r"ub has a non-finite entry nan"),
        (dict(P=np.eye(2), q=np.ones(2), G=np.ones((2, 2)), h=np.ones(2), soft=[True]), r"soft must be a boolean array of shape \(2,\)"),
        (dict(P=np.eye(2), q=np.ones(2), G=np.ones((2, 2)), h=np.ones(2), soft=[True, False], rho_linear=-1.0),
         r"rho_linear must be finite and >= 0, got -1"),
        (dict(P=np.eye(2), q=np.ones(2), G=np.ones((2, 2)), h=np.ones(2), warm_start=np.array([5])),
         r"warm_start row 5 is out of range \[0, 2\)"),
        (dict(P=np.eye(2), q=np.ones(2), max_iterations=0), r"max_iterations must be >= 1, got 0"),
    ],
)
def test_invalid_input_raises_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        solve_qp(**kwargs)


def test_status_strings_and_info_fields():
    res = solve_qp(np.eye(2), np.array([-1.0, -1.0]), np.array([[1.0, 1.0]]), np.array([1.0]))
    assert str(res.status) == "solved"
    np.testing.assert_allclose(res.x, [0.5, 0.5], atol=1e-14)
    np.testing.assert_allclose(res.y, [0.5], atol=1e-14)
    info = res.info
    assert info.iterations >= 1 and info.active_set == 1 and info.solve_time_ns > 0
    assert info.primal_residual <= 1e-15 and info.dual_residual <= 1e-15
    assert info.objective == pytest.approx(0.5 * 0.5 - 1.0)
    assert "iterations" in repr(info)
    limited = solve_qp(*controller_qp(np.random.default_rng(0), 96), max_iterations=1)
    assert str(limited.status) in ("iteration_limit", "solved")
    assert np.all(np.isfinite(limited.x))


def test_equalities_as_opposite_row_pairs_and_fixed_bounds():
    """Equalities are given as g x <= h, -g x <= -h (or lb == ub); the dependent pair goes
    through the degenerate-row path. Compared with DAQP's native equality rows."""
    rng = np.random.default_rng(12)
    for c in range(CASES // 10):
        n = int(rng.integers(2, 12))
        P, q, G, h = general_qp(rng, n, int(rng.integers(0, 2 * n)), diagonal=c % 2 == 0)
        me = int(rng.integers(1, n))
        A = rng.standard_normal((me, n))
        b = A @ rng.uniform(-0.1, 0.1, n)
        h = np.maximum(h, np.abs(G).sum(axis=1) * 0.2)  # x near 0 satisfies the inequalities
        Gs, hs = np.vstack([G, A, -A]), np.r_[h, b, -b]
        res = solve_qp(P, q, Gs, hs)
        assert res.status == Status.solved
        np.testing.assert_allclose(A @ res.x, b, atol=1e-9 * (1 + np.abs(b).max()))
        sol = qpsolvers.solve_problem(qpsolvers.Problem(P, q, G if len(h) else None, h if len(h) else None, A, b),
                                      solver="daqp", primal_tol=1e-12, dual_tol=1e-14)
        assert sol.found
        np.testing.assert_allclose(res.x, sol.x, atol=1e-8 * (1 + np.abs(sol.x).max()))
        # The same through lb == ub on one variable.
        j = int(rng.integers(0, n))
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        lb[j] = ub[j] = 0.3
        res_b = solve_qp(P, q, lb=lb, ub=ub)
        assert res_b.status == Status.solved and abs(res_b.x[j] - 0.3) <= 1e-12
        ref = qpsolvers.solve_qp(P, q, A=np.eye(n)[j:j + 1], b=np.array([0.3]), solver="quadprog")
        np.testing.assert_allclose(res_b.x, ref, atol=1e-9 * (1 + np.abs(ref).max()))
