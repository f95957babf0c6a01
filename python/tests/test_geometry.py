"""Superquadric geometry: the C++ core (sqam_tools) against the numpy reference
(sqam_tools.reference) and against independent geometry (finite differences, eq. 3 evaluated
with plain powers, brute-force dense sampling of both boundaries).

Case counts scale with SQAM_TEST_CASES (conftest.py); seeds are fixed per test.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

import sqam_tools as cpp
import sqam_tools.reference as ref
from sq_cases import (
    check,
    direct_F,
    homogeneous,
    independent_surface,
    local_points,
    random_eps,
    random_pose,
    random_rotation,
    random_shape,
    record,
    signed_permutation,
    surface_samples,
    to_local,
    to_world,
    unit_directions,
)

RTOL = 1e-12  # C++ vs numpy on the kernels (same formulas; rounding only)
IMPLS = {"cpp": cpp, "ref": ref}


def pair(a, eps):
    return cpp.Superquadric(a, eps), ref.Superquadric(a, eps)


# ============================================================================ kernels: C++ vs numpy
def rel(diff, scale):
    """diff / scale, with 0/0 = 0 and x/0 = inf (G underflows to 0 at the centre of flat SQs)."""
    diff, scale = np.asarray(diff, dtype=float), np.asarray(scale, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), np.where(diff == 0, 0.0, np.inf))


def compare_eval(name, sc, sr, x, pose=None):
    """Compare h, G, F, grad/hess (of h, F, G) at rows x; tolerances relative to each quantity."""
    hc, Gc, Fc, gc, Hc = sc.eval(x, 2, pose)
    hn, Gn, Fn, gn, Hn = sr.eval(x, 2, pose)
    scale = 1.0 + np.abs(hn)  # h's rounding grows with |h|; G and F inherit it
    check(f"{name}: h", np.max(np.abs(hc - hn) / scale), RTOL)
    check(f"{name}: G (relative)", np.max(rel(np.abs(Gc - Gn), Gn * scale)), RTOL)
    check(f"{name}: F", np.max(rel(np.abs(Fc - Fn), np.maximum(Gn, 1.0) * scale)), RTOL)
    check(f"{name}: grad h (normwise)", np.max(rel(np.linalg.norm(gc - gn, axis=1), np.linalg.norm(gn, axis=1))), RTOL)
    dH = np.max(np.abs(Hc - Hn), axis=(1, 2))
    check(f"{name}: hess h (normwise)", np.max(rel(dH, np.max(np.abs(Hn), axis=(1, 2)))), RTOL)
    for of in ("F", "G", "h"):
        sc_of = scale if of != "h" else 1.0
        gc2, gn2 = sc.grad(x, pose, of=of), sr.grad(x, pose, of=of)
        check(f"{name}: grad(of={of})", np.max(rel(np.linalg.norm(gc2 - gn2, axis=1), np.linalg.norm(gn2, axis=1) * sc_of)), RTOL)
        Hc2, Hn2 = sc.hess(x, pose, of=of), sr.hess(x, pose, of=of)
        dH2 = np.max(np.abs(Hc2 - Hn2), axis=(1, 2))
        # G (H + g g^T) cancels (exactly 0 for eps = 2 away from the axes): scale by its terms
        Hs = np.max(np.abs(Hn), axis=(1, 2)) + np.sum(gn * gn, axis=1)
        Hs = Hs * (Gn * sc_of if of != "h" else 1.0)
        check(f"{name}: hess(of={of})", np.max(rel(dH2, Hs)), RTOL)
    for fn in ("F", "G", "h"):
        assert np.array_equal(getattr(sc, fn)(x, pose), (Fc, Gc, hc)[("F", "G", "h").index(fn)])
    assert np.all(np.isfinite(hc)) and np.all(np.isfinite(gc)) and np.all(np.isfinite(Hc))


@pytest.mark.parametrize("dim", [2, 3])
def test_kernels_match_reference_unposed(dim, rng, cases):
    """Thousands of points (generic, near-surface, near-axis / on-axis, far, centre) per run."""
    for _ in range(2 * cases):
        a, eps = random_shape(rng, dim)
        sc, sr = pair(a, eps)
        compare_eval(f"{dim}D unposed", sc, sr, local_points(rng, a, eps, 36))


@pytest.mark.parametrize("dim", [2, 3])
def test_kernels_match_reference_posed(dim, rng, cases):
    """World-frame evaluation. Generic rotations with generic / near-surface / far points; the
    near-axis points use exact signed-permutation rotations (a generic rotation perturbs a
    coordinate of 1e-9 a by rounding, and for eps > 1 the Hessian is unbounded there, so the two
    implementations would legitimately differ)."""
    for _ in range(cases):
        a, eps = random_shape(rng, dim)
        sc, sr = pair(a, eps)
        x = local_points(rng, a, eps, 36)
        n_generic = 2 * max(1, 36 // 6)
        far_and_centre = x[n_generic + 2 * 6 :]
        T = random_pose(rng, dim, scale=float(np.max(a)))
        compare_eval(f"{dim}D posed", sc, sr, to_world(T, np.vstack([x[:n_generic], far_and_centre])), T)
        P = homogeneous(signed_permutation(rng, dim), rng.uniform(-2, 2, dim) * np.max(a))
        compare_eval(f"{dim}D posed (exact rotation, near-axis)", sc, sr, to_world(P, x), P)


def test_kernels_single_point_shapes():
    for mod in (cpp, ref):
        sq = mod.Superquadric([1.0, 2.0], 0.5)
        h, G, F, g, H = sq.eval([0.3, 0.4])
        assert np.shape(h) == () and g.shape == (2,) and H.shape == (2, 2)
        assert sq.eval([[0.3, 0.4]])[3].shape == (1, 2)
        h, G, F, g, H = sq.eval([0.3, 0.4], order=0)
        assert g is None and H is None
        sq3 = mod.Superquadric([1.0, 2.0, 3.0], [0.5, 1.5])
        assert sq3.hess(np.ones((5, 3))).shape == (5, 3, 3)
        assert sq3.F(np.zeros((0, 3))).shape == (0,)


@pytest.mark.parametrize("dim", [2, 3])
def test_kernels_match_eq3_directly(dim, rng, cases):
    """Both implementations against F of eq. 3 evaluated with plain powers (moderate points)."""
    worst = 0.0
    for _ in range(cases):
        a, eps = random_shape(rng, dim)
        x = a * rng.uniform(-1.5, 1.5, (20, dim))
        Fd = direct_F(a, eps, x)
        for mod in (cpp, ref):
            F = mod.Superquadric(a, eps).F(x)
            worst = max(worst, np.max(np.abs(F - Fd) / (1 + np.abs(Fd))))
    check(f"{dim}D F vs eq. 3 with plain powers", worst, 1e-12)


# ========================================================================= surface maps: C++ vs numpy
def special_gammas(rng, dim, n):
    base = [0.0, np.pi / 2, -np.pi / 2, np.pi, -np.pi, 1e-12, -1e-12, np.pi / 2 - 1e-12]
    if dim == 2:
        g = np.concatenate([base, rng.uniform(-np.pi, np.pi, n)])
        return g
    g1 = np.concatenate([rng.choice(base[:3] + base[5:], size=len(base)), rng.uniform(-np.pi / 2, np.pi / 2, n)])
    g2 = np.concatenate([base, rng.uniform(-np.pi, np.pi, n)])
    return np.stack([g1, g2], axis=-1)


def close_rows(name, c, n, scale, tol=RTOL):
    check(name, np.max(np.abs(np.asarray(c) - np.asarray(n))) / scale, tol)


@pytest.mark.parametrize("dim", [2, 3])
def test_surface_maps_match_reference(dim, rng, cases):
    for _ in range(cases):
        a, eps = random_shape(rng, dim)
        sc, sr = pair(a, eps)
        L = float(np.max(a))
        g = special_gammas(rng, dim, 30)
        close_rows(f"{dim}D surface", sc.surface(g), sr.surface(g), L)
        Jc, Jn = sc.surface_jacobian(g), sr.surface_jacobian(g)
        assert Jc.shape == Jn.shape == ((g.shape[0], 2) if dim == 2 else (g.shape[0], 3, 2))
        Js = np.maximum(np.max(np.abs(Jn).reshape(len(g), -1), axis=1), L)
        check(f"{dim}D surface_jacobian", np.max(np.abs(Jc - Jn).reshape(len(g), -1).max(axis=1) / Js), RTOL)
        p = sr.surface(g)
        gc, gn = sc.gamma_of(p), sr.gamma_of(p)
        check(f"{dim}D gamma_of (on eq. 4 points)", np.max(np.abs(gc - gn)), 1e-12)
        x = local_points(rng, a, eps, 24)
        d = x[np.linalg.norm(x, axis=1) > 0]
        d = np.vstack([d, np.eye(dim), -np.eye(dim) * 1e6])
        close_rows(f"{dim}D surface_radial", sc.surface_radial(d), sr.surface_radial(d), L)
        close_rows(f"{dim}D normal", sc.normal(x), sr.normal(x), 1.0)
        T = random_pose(rng, dim, scale=L)
        close_rows(f"{dim}D surface (posed)", sc.surface(g, T), sr.surface(g, T), L + np.max(np.abs(T)))
        close_rows(f"{dim}D surface_radial (posed)", sc.surface_radial(d, T), sr.surface_radial(d, T), L + np.max(np.abs(T)))
        xw = to_world(T, a * rng.uniform(-3, 3, (10, dim)))
        close_rows(f"{dim}D normal (posed)", sc.normal(xw, T), sr.normal(xw, T), 1.0)
        P = homogeneous(signed_permutation(rng, dim), rng.uniform(-2, 2, dim) * L)  # exact: axis points too
        close_rows(f"{dim}D normal (posed, exact rotation)", sc.normal(to_world(P, p), P), sr.normal(to_world(P, p), P), 1.0)
        # single-row forms
        assert np.allclose(sc.surface(g[1]), sr.surface(g[1]), rtol=0, atol=1e-12 * L)
        assert np.shape(sc.gamma_of(p[1])) == np.shape(sr.gamma_of(p[1]))


@pytest.mark.parametrize("dim", [2, 3])
def test_gamma_of_inverts_surface(dim, rng, cases):
    worst = 0.0
    for _ in range(cases):
        a, eps = random_shape(rng, dim)
        for mod in (cpp, ref):
            sq = mod.Superquadric(a, eps)
            p = sq.surface(special_gammas(rng, dim, 30))
            worst = max(worst, np.max(np.abs(sq.surface(sq.gamma_of(p)) - p)) / np.max(a))
    check(f"{dim}D surface(gamma_of(p)) - p", worst, 1e-9)


def test_surface_is_eq4_with_a2_erratum():
    for mod in (cpp, ref):
        sq = mod.Superquadric([1.0, 2.0, 3.0], [0.5, 1.5])
        g1, g2 = 0.3, np.pi / 2
        expected = [0.0, 2.0 * np.cos(g1) ** 0.5, 3.0 * np.sin(g1) ** 0.5]  # row 2 uses a2, not a1
        assert np.allclose(sq.surface([g1, g2]), expected, atol=1e-7)  # cos(pi/2)^1.5 ~ 1e-24
        g = [g1, 1.0]
        assert np.allclose(
            sq.surface(g), [np.cos(g1) ** 0.5 * np.cos(1.0) ** 1.5, 2 * np.cos(g1) ** 0.5 * np.sin(1.0) ** 1.5, 3 * np.sin(g1) ** 0.5]
        )
        sq2 = mod.Superquadric([1.0, 2.0], 0.5)
        assert np.allclose(sq2.surface(np.pi / 2), [0.0, 2.0], atol=1e-7)  # cos(pi/2)^0.5 ~ 8e-9


# ============================================================================= finite differences
def generic_points(rng, a, n):
    """Points away from the coordinate planes (|x_k| >= 0.2 a_k), where h is smooth."""
    return a * rng.uniform(0.2, 2.5, (n, a.size)) * rng.choice([-1.0, 1.0], (n, a.size))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("impl", ["cpp", "ref"])
def test_derivatives_match_central_differences(dim, impl, rng, cases):
    mod = IMPLS[impl]
    worst_g = worst_H = worst_gF = 0.0
    for _ in range(cases):
        a, eps = random_shape(rng, dim)
        sq = mod.Superquadric(a, eps)
        x = generic_points(rng, a, 8)
        h, G, F, g, H = sq.eval(x)
        gF, HF = sq.grad(x, of="F"), sq.hess(x, of="F")
        step = 1e-6 * np.linalg.norm(x, axis=1)
        for k in range(dim):
            e = np.zeros(dim)
            e[k] = 1.0
            xp, xm = x + step[:, None] * e, x - step[:, None] * e
            hp, Gp, _, gp, _ = sq.eval(xp, 1)  # difference G, not F: F = G - 1 loses digits inside
            hm, Gm, _, gm, _ = sq.eval(xm, 1)
            gs = np.max(np.abs(g), axis=1) + 1.0 / np.linalg.norm(x, axis=1)
            worst_g = max(worst_g, np.max(np.abs((hp - hm) / (2 * step) - g[:, k]) / gs))
            Hs = np.max(np.abs(H), axis=(1, 2)) + gs / np.linalg.norm(x, axis=1)
            worst_H = max(worst_H, np.max(np.abs((gp - gm) / (2 * step[:, None]) - H[:, :, k]).max(axis=1) / Hs))
            gFs = np.max(np.abs(gF), axis=1) + G / np.linalg.norm(x, axis=1)
            worst_gF = max(worst_gF, np.max(np.abs((Gp - Gm) / (2 * step) - gF[:, k]) / gFs))
            gFp, gFm = sq.grad(xp, of="F"), sq.grad(xm, of="F")
            HFs = np.max(np.abs(HF), axis=(1, 2)) + gFs / np.linalg.norm(x, axis=1)
            worst_H = max(worst_H, np.max(np.abs((gFp - gFm) / (2 * step[:, None]) - HF[:, :, k]).max(axis=1) / HFs))
        # posed: world-frame derivatives
        T = random_pose(rng, dim)
        xw = to_world(T, x[:3])
        gw, Hw = sq.grad(xw, T, of="h"), sq.hess(xw, T, of="h")
        for k in range(dim):
            e = np.zeros(dim)
            e[k] = 1e-6 * np.linalg.norm(x[:3], axis=1).max()
            fd = (sq.h(xw + e, T) - sq.h(xw - e, T)) / (2 * e[k])
            worst_g = max(worst_g, np.max(np.abs(fd - gw[:, k])) / (np.max(np.abs(gw)) + 1.0 / np.min(np.linalg.norm(x[:3], axis=1))))
            fdH = (sq.grad(xw + e, T, of="h") - sq.grad(xw - e, T, of="h")) / (2 * e[k])
            worst_H = max(worst_H, np.max(np.abs(fdH - Hw[:, :, k])) / (np.max(np.abs(Hw)) + np.max(np.abs(gw))))
    check(f"{dim}D {impl}: grad h vs central differences", worst_g, 1e-5)
    check(f"{dim}D {impl}: grad F vs central differences", worst_gF, 1e-5)
    check(f"{dim}D {impl}: hess vs central differences", worst_H, 1e-4)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("impl", ["cpp", "ref"])
def test_surface_jacobian_matches_central_differences(dim, impl, rng, cases):
    mod = IMPLS[impl]
    worst = 0.0
    for _ in range(cases):
        a, eps = random_shape(rng, dim)
        sq = mod.Superquadric(a, eps)
        # away from multiples of pi/2, where d(cos^eps)/dgamma is unbounded for eps < 1
        q = rng.integers(-2, 2, (10, dim - 1)) + rng.uniform(0.1, 0.9, (10, dim - 1))
        g = (q * np.pi / 2)[:, 0] if dim == 2 else np.stack([q[:, 0] * np.pi / 2 / 2, q[:, 1] * np.pi / 2], -1)
        J = sq.surface_jacobian(g)
        hstep = 1e-6
        if dim == 2:
            fd = (sq.surface(g + hstep) - sq.surface(g - hstep)) / (2 * hstep)
            worst = max(worst, np.max(np.abs(fd - J)) / (np.max(np.abs(J)) + np.max(a)))
        else:
            for k in range(2):
                e = np.zeros(2)
                e[k] = hstep
                fd = (sq.surface(g + e) - sq.surface(g - e)) / (2 * hstep)
                worst = max(worst, np.max(np.abs(fd - J[:, :, k])) / (np.max(np.abs(J)) + np.max(a)))
    check(f"{dim}D {impl}: surface_jacobian vs central differences", worst, 1e-6)


# ==================================================================== surface points and normals
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("impl", ["cpp", "ref"])
def test_surface_points_on_surface_and_normals_outward(dim, impl, rng, cases):
    mod = IMPLS[impl]
    worst_F = worst_unit = 0.0
    for _ in range(cases):
        a, eps = random_shape(rng, dim)
        sq = mod.Superquadric(a, eps)
        p_eq4 = sq.surface(special_gammas(rng, dim, 40))
        d = np.vstack([unit_directions(rng, 40, dim) * 10.0 ** rng.uniform(-3, 3, (40, 1)), np.eye(dim), -np.eye(dim)])
        p_rad = sq.surface_radial(d)
        for p in (p_eq4, p_rad):
            worst_F = max(worst_F, np.max(np.abs(sq.F(p))))
            n = sq.normal(p)
            worst_unit = max(worst_unit, np.max(np.abs(np.linalg.norm(n, axis=1) - 1.0)))
            # F is convex, so F(p + s n) >= F(p) + s grad F . n > F(p) for an outward n. (The
            # reverse step need not decrease F: for eps near 2 the curvature is unbounded at the
            # vertices and a finite step along -n can increase F.)
            step = 1e-6 * np.max(a)
            assert np.all(sq.F(p + step * n) > sq.F(p)), "normal not outward"
        # radial points lie along their directions
        cosang = np.sum(p_rad * d, axis=1) / (np.linalg.norm(p_rad, axis=1) * np.linalg.norm(d, axis=1))
        assert np.all(cosang > 1 - 1e-12)
        # posed: surface points in world satisfy the posed F; normals are rotated
        T = random_pose(rng, dim)
        pw = sq.surface_radial(d, T)
        worst_F = max(worst_F, np.max(np.abs(sq.F(pw, T))))
        nw = sq.normal(pw, T)
        # generic directions only: on the axes (last 2 dim rows) the normal for eps > 1 is
        # sensitive to the rounding of the pose round trip (|x|^(2/eps - 1) with 2/eps near 1)
        assert np.allclose(nw[:40], sq.normal(p_rad[:40]) @ T[:dim, :dim].T, atol=1e-9)
        assert np.all(sq.F(pw + 1e-6 * np.max(a) * nw, T) > sq.F(pw, T))
    check(f"{dim}D {impl}: |F| at surface points", worst_F, 1e-10)
    check(f"{dim}D {impl}: | |normal| - 1 |", worst_unit, 1e-12)


# ===================================================================== proximity: brute force
#: "smooth" pairs keep every exponent <= 1.8; "full" spans the supported range [0.1, 2]. Near
#: eps = 2 the shapes have (near-)vertices with unbounded curvature, where the proximity solvers
#: are known to stall (the xfail tests below); the strict tests cover what works.
EPS_MAX_OF = {"smooth": 1.8, "full": 2.0}


def random_pair(rng, dim, shapes="full"):
    """Two random SQs and poses whose centre distance makes about a third of the pairs overlap."""
    a1, e1 = random_shape(rng, dim, eps_max=EPS_MAX_OF[shapes])
    a2, e2 = random_shape(rng, dim, eps_max=EPS_MAX_OF[shapes])
    TA = random_pose(rng, dim, scale=0.5)
    u = unit_directions(rng, 1, dim)[0]
    TB = homogeneous(random_rotation(rng, dim), TA[:dim, dim] + u * rng.uniform(0.3, 1.6) * (a1.max() + a2.max()))
    return (a1, e1, TA), (a2, e2, TB)


class Brute:
    """Dense boundary samples of both bodies (independent of the library) and derived facts."""

    def __init__(self, A, B, density):
        (a1, e1, TA), (a2, e2, TB) = A, B
        sa, self.res_a = surface_samples(a1, e1, density)
        sb, self.res_b = surface_samples(a2, e2, density)
        self.wa, self.wb = to_world(TA, sa), to_world(TB, sb)
        self.dmin = float(cKDTree(self.wb).query(self.wa)[0].min())
        self.a_in_b = direct_F(a2, e2, to_local(TB, self.wa)) < 0  # samples of A's surface inside B
        self.b_in_a = direct_F(a1, e1, to_local(TA, self.wb)) < 0
        self.overlap = bool(self.a_in_b.any() or self.b_in_a.any())
        self.res = self.res_a + self.res_b
        self.disjoint = (not self.overlap) and self.dmin > self.res  # clearly apart at this resolution
        # h_B over A's samples in log space (deep inside a flat B, G underflows in plain powers)
        self.hb_on_a = ref.Superquadric(a2, e2).h(self.wa, TB)


def pair_objects(A, B):
    (a1, e1, TA), (a2, e2, TB) = A, B
    return (cpp.Superquadric(a1, e1), TA, cpp.Superquadric(a2, e2), TB), (ref.Superquadric(a1, e1), TA, ref.Superquadric(a2, e2), TB)


DENSITY = {2: 4, 3: 2}


def n_pairs(dim, cases):
    return 2 * cases if dim == 2 else max(10, cases // 3)


@pytest.mark.parametrize("dim", [2, 3])
def test_closest_points_classification_and_consistency(dim, rng, cases):
    """Disjoint vs intersecting against dense sampling; reported points on their surfaces;
    |point_b - point_a| = distance; C++ vs numpy reference; cold and warm starts."""
    counts = {"disjoint": 0, "intersecting": 0, "ambiguous": 0}
    for i in range(n_pairs(dim, cases)):
        A, B = random_pair(rng, dim)
        (ca, TA, cb, TB), (ra, _, rb, _) = pair_objects(A, B)
        L = max(A[0].max(), B[0].max())
        bf = Brute(A, B, DENSITY[dim])
        res = cpp.closest_points(ca, TA, cb, TB)
        st = str(res.status)
        ctx = f"pair {i}: A={A[0]}, eps {A[1]}; B={B[0]}, eps {B[1]}; status {st}, distance {res.distance}"
        if bf.overlap:
            counts["intersecting"] += 1
            assert st == "intersecting", "missed an overlap seen by the samples: " + ctx
            assert res.penetration > 0 and res.distance == -res.penetration
        elif bf.disjoint:
            counts["disjoint"] += 1
            assert st != "intersecting", "reported an overlap, but no sample lies in the other body: " + ctx
        else:
            counts["ambiguous"] += 1
        if st != "intersecting":
            assert res.distance >= 0
            check(f"{dim}D closest: |F_A(point_a)|", abs(float(ca.F(res.point_a, TA))), 1e-9, ctx)
            check(f"{dim}D closest: |F_B(point_b)|", abs(float(cb.F(res.point_b, TB))), 1e-9, ctx)
            check(f"{dim}D closest: | |pb - pa| - distance |", abs(np.linalg.norm(res.point_b - res.point_a) - res.distance) / L, 1e-12, ctx)
            if res.distance > 1e-9 * L:
                assert np.allclose(res.normal, (res.point_b - res.point_a) / res.distance, atol=1e-9)
            # never below the truth (points on the surfaces) and never far above the samples
            check(f"{dim}D closest: brute - distance (<= resolution)", (bf.dmin - res.distance) / bf.res, 1.0, ctx)
        # C++ vs numpy reference on a subset (the pure-Python solver loops are slow)
        if i % (2 if dim == 2 else 4) == 0:
            rr = ref.closest_points(ra, TA, rb, TB)
            # an iteration_limit run (see the xfail below) zig-zags and is rounding-sensitive:
            # compare the converged answers tightly, the others only for the record
            if st == "iteration_limit" or rr.status == "iteration_limit":
                record(f"{dim}D closest: C++ vs ref distance / L (iteration_limit)", abs(rr.distance - res.distance) / L, np.inf)
            elif st == "intersecting" and max(A[1] + B[1]) > 1.8:
                # the penetration comes from the two critical proxies, which near eps -> 2
                # vertices / edges converge slowly (see the xfails) and so are rounding-sensitive
                assert rr.status == st, ctx
                check(f"{dim}D closest: C++ vs ref penetration / L (eps > 1.8)", abs(rr.distance - res.distance) / L, 1e-6, ctx)
            elif st == "intersecting":
                # the penetration comes from the two critical proxies, certified (C++) to 1e-8 L
                assert rr.status == st, ctx
                check(f"{dim}D closest: C++ vs ref penetration / L", abs(rr.distance - res.distance) / L, 1e-8, ctx)
            else:
                assert rr.status == st, ctx
                check(f"{dim}D closest: C++ vs ref distance / L", abs(rr.distance - res.distance) / L, 1e-9, ctx)
            if st == rr.status == "solved":
                check(f"{dim}D closest: C++ vs ref points / L", max(np.abs(rr.point_a - res.point_a).max(), np.abs(rr.point_b - res.point_b).max()) / L, 1e-6, ctx)
        # warm start: B moved slightly; warm and cold answers agree
        dT = homogeneous(np.eye(dim), rng.normal(size=dim) * 1e-3 * L)
        B2 = (B[0], B[1], dT @ B[2])
        cold = cpp.closest_points(ca, TA, cb, B2[2])
        warm = cpp.closest_points(ca, TA, cb, B2[2], warm_start=res.warm_start)
        assert str(warm.status) == str(cold.status) or "iteration_limit" in (str(warm.status), str(cold.status)), ctx
        if str(cold.status) == str(warm.status) == "solved":
            check(f"{dim}D closest: warm vs cold distance / L", abs(warm.distance - cold.distance) / L, 1e-9, ctx)
            # certified independently of the C++ support function: the numpy one at its direction
            lb = support_bound(ra, TA, rb, B2[2], np.asarray(warm.certificate))
            if warm.distance > 1e-8 * L:  # beyond the touching band (see the full-range test)
                check(f"{dim}D closest: warm distance - numpy support bound / L", (warm.distance - lb) / L, 1e-9, ctx)
            if i % 4 == 0:
                rw = ref.closest_points(ra, TA, rb, B2[2], warm_start=res.warm_start)
                if rw.status == "iteration_limit":
                    # the numpy port has no certified fallback: at eps -> 2 edges its Newton solve stops
                    # above the minimum (seen: pair 8, +1.9e-6 m, while the C++ distance is 1.3e-10 m
                    # above the numpy support bound), so only a converged answer is compared
                    record(f"{dim}D closest: C++ vs ref warm distance / L (ref iteration_limit)", abs(rw.distance - warm.distance) / L, np.inf)
                else:
                    check(f"{dim}D closest: C++ vs ref warm distance / L", abs(rw.distance - warm.distance) / L, 1e-9, ctx)
    assert counts["disjoint"] > 0.2 * sum(counts.values()) and counts["intersecting"] > 0.1 * sum(counts.values()), counts
    assert counts["ambiguous"] <= 0.25 * sum(counts.values()), counts  # within the sampling resolution


CLOSEST_3D_REASON = (
    "C++ bug, partly fixed: in 3D, closest_points still stops at iteration_limit above the minimum for "
    "a few pairs with an exponent at or near 2 (edges with unbounded curvature; about 1 pair in 10 of "
    "the full-range random set, gaps up to 0.13 L); the safeguard steps fixed every 2D pair and every "
    "3D pair with eps <= 1.8 of the random sets"
)


def closest_points_optimality(dim, rng, cases, only_solved, shapes="full"):
    worst = 0.0
    failures = []
    for i in range(n_pairs(dim, cases)):
        A, B = random_pair(rng, dim, shapes)
        (ca, TA, cb, TB), _ = pair_objects(A, B)
        bf = Brute(A, B, DENSITY[dim])
        if not bf.disjoint:
            continue
        res = cpp.closest_points(ca, TA, cb, TB)
        if only_solved and str(res.status) != "solved":
            continue
        L = max(A[0].max(), B[0].max())
        gap = (res.distance - bf.dmin) / L  # > 0: worse than the best pair of samples
        worst = max(worst, gap)
        if gap > 1e-9:
            failures.append((i, str(res.status), res.distance, bf.dmin, list(A[1]), list(B[1])))
    record(f"{dim}D closest ({'solved only' if only_solved else 'all'}, {shapes}): distance - brute", worst, 1e-9)
    assert not failures, f"{len(failures)} pairs above the brute-force minimum, e.g. {failures[:3]}"


@pytest.mark.parametrize("dim", [2, 3])
def test_closest_points_solved_is_global_minimum(dim, rng, cases):
    """Every pair certified 'solved' is at most the best sampled distance (no local minimum)."""
    closest_points_optimality(dim, rng, cases, only_solved=True)


#: The xfail(strict) tests below use a fixed number of cases, independent of SQAM_TEST_CASES, so
#: that their (known) failure is deterministic.
XFAIL_CASES = 100


@pytest.mark.parametrize(
    "dim, shapes",
    [
        (2, "smooth"),
        (2, "full"),
        (3, "smooth"),
        (3, "full"),  # was a strict xfail (CLOSEST_3D_REASON) before the certified GJK fallback
    ],
)
def test_closest_points_all_pairs_reach_global_minimum(dim, shapes, rng):
    closest_points_optimality(dim, rng, XFAIL_CASES, only_solved=False, shapes=shapes)


def critical_proxy_checks(dim, rng, cases, minimum=None, shapes="full"):
    """minimum=None: consistency, C++ vs reference, warm starts. minimum='solved' / 'all': the
    proxy is the minimum of h_B over A's surface (vs dense samples) and h >= 0 certifies
    separation, for results with status solved / for every result."""
    failures = []
    n_checked = 0
    for i in range(n_pairs(dim, cases)):
        A, B = random_pair(rng, dim, shapes)
        (ca, TA, cb, TB), (ra, _, rb, _) = pair_objects(A, B)
        px = cpp.critical_proxy(ca, TA, cb, TB)
        ctx = f"pair {i}: A={A[0]}, eps {A[1]}; B={B[0]}, eps {B[1]}; h {px.h}, status {px.status}"
        if minimum is None:
            # consistency: the proxy is on A's surface, h is h_B there, frames agree
            check(f"{dim}D proxy: |F_A(point)|", abs(float(ca.F(px.point, TA))), 1e-9, ctx)
            assert abs(float(cb.h(px.point, TB)) - px.h) <= 1e-9 * (1 + abs(px.h)), ctx
            assert np.allclose(to_world(TA, px.point_local[None])[0], px.point, atol=1e-12 * (1 + np.abs(px.point).max()))
            assert np.allclose(to_world(TB, px.point_in_b[None])[0], px.point, atol=1e-12 * (1 + np.abs(px.point).max()))
            # gamma is gamma_of(point_local) (eq. 4 is too ill-conditioned near eps = 0.1 corners
            # to round-trip to 1e-7 through surface(gamma))
            assert np.allclose(np.atleast_1d(ca.gamma_of(px.point_local)), px.gamma, rtol=0, atol=1e-12)
            if i % (2 if dim == 2 else 4) == 0:
                pr = ref.critical_proxy(ra, TA, rb, TB)
                if "iteration_limit" in (str(px.status), pr.status):  # zig-zag runs: rounding-sensitive
                    record(f"{dim}D proxy: C++ vs ref h (iteration_limit)", abs(pr.h - px.h) / (1 + abs(px.h)), np.inf)
                else:
                    assert pr.status == str(px.status), ctx
                    check(f"{dim}D proxy: C++ vs ref h", abs(pr.h - px.h) / (1 + abs(px.h)), 1e-9, ctx)
            T2 = homogeneous(np.eye(dim), rng.normal(size=dim) * 1e-3 * A[0].max()) @ TA
            cold = cpp.critical_proxy(ca, T2, cb, TB)
            warm = cpp.critical_proxy(ca, T2, cb, TB, warm_start=px.warm_start)
            gap = (warm.h - cold.h) / (1 + abs(cold.h))
            if "iteration_limit" in (str(warm.status), str(cold.status)) or max(A[1] + B[1]) > 1.8:
                record(f"{dim}D proxy: warm h - cold h (eps > 1.8 or iteration_limit)", gap, np.inf)  # see xfails
            else:
                check(f"{dim}D proxy: warm h - cold h", gap, 1e-9, ctx)
            continue
        if minimum == "solved" and str(px.status) != "solved":
            continue
        n_checked += 1
        bf = Brute(A, B, DENSITY[dim])
        gap = px.h - float(bf.hb_on_a.min())  # > 0: a sample of A's surface is deeper in B
        record(f"{dim}D proxy ({minimum}, {shapes}): h - min over samples of h_B", gap, 1e-9)
        if gap > 1e-9 * (1 + abs(px.h)):
            failures.append(("above brute-force min", gap, ctx))
        # h >= 0 => no sample of A's surface in B, and no interior sample of A in B unless B lies
        # wholly inside A (which the proxy criterion cannot see, MATH.md 5)
        if px.h >= 0:
            if bf.a_in_b.any():
                failures.append(("h >= 0 but a sample of A's surface is inside B", px.h, ctx))
            if not bool(bf.b_in_a.all()):
                s = rng.uniform(0.05, 1.0, (bf.wa.shape[0], 1))
                interior = TA[:dim, dim] + s * (bf.wa - TA[:dim, dim])
                if (direct_F(B[0], B[1], to_local(TB, interior)) < 0).any():
                    failures.append(("h >= 0 but an interior sample of A is inside B", px.h, ctx))
    assert not failures, f"{len(failures)} of {n_checked} fail, e.g. {failures[:3]}"


@pytest.mark.parametrize("dim", [2, 3])
def test_critical_proxy_consistency_reference_and_warm_start(dim, rng, cases):
    critical_proxy_checks(dim, rng, cases)


KINK_REASON = (
    "C++ bug, partly fixed: over the full exponent range the 3D critical proxy still misses the minimum "
    "for some pairs: near (near-)vertices / edges of eps -> 2 shapes (stops at iteration_limit, or "
    "'solved' when no trial step descends across a 3D edge), and at local minima (about 1 pair "
    "in 8 of the full-range random set, 1 in 250 with eps <= 1.8). 2D passes since the capped "
    "(Levenberg-Marquardt) and expanded steps of the geospeed work."
)


@pytest.mark.parametrize("dim", [2, 3])
def test_critical_proxy_solved_is_minimum_and_certifies_separation(dim, rng, cases):
    """Smooth shapes (eps <= 1.8): a 'solved' proxy is the minimum and h >= 0 certifies separation."""
    critical_proxy_checks(dim, rng, cases, minimum="solved", shapes="smooth")


@pytest.mark.parametrize("dim", [2, 3])  # 3D was a strict xfail (KINK_REASON) before the certified fallback
def test_critical_proxy_full_range_is_minimum(dim, rng):
    """Every result, eps over the whole supported range [0.1, 2]."""
    critical_proxy_checks(dim, rng, 3 * XFAIL_CASES if dim == 2 else XFAIL_CASES, minimum="all", shapes="full")


# ============================================================================ invalid input
@pytest.fixture(params=["cpp", "ref"])
def mod(request):
    return IMPLS[request.param]


@pytest.mark.parametrize(
    "a, eps, match",
    [
        ([1.0, -1.0, 1.0], [1.0, 1.0], r"Superquadric3: a\[1\] = -1 is invalid \(invalid_semi_axis\)"),
        ([0.0, 1.0], 1.0, r"Superquadric2: a\[0\] = 0 is invalid \(invalid_semi_axis\)"),
        ([1.0, np.nan, 1.0], [1.0, 1.0], r"a\[1\] = nan is invalid \(invalid_semi_axis\)"),
        ([1.0, np.inf], 1.0, r"a\[1\] = inf is invalid"),
        ([1.0, 1.0], 0.09, r"Superquadric2: eps = 0.09 is invalid \(invalid_exponent\); supported range is \[0.1, 2\]"),
        ([1.0, 1.0], 2.01, r"eps = 2.01 is invalid"),
        ([1.0, 1.0], np.nan, r"eps = nan is invalid"),
        ([1.0, 1.0, 1.0], [1.0, 3.0], r"Superquadric3: eps\[1\] = 3 is invalid \(invalid_exponent\)"),
        ([1.0, 1.0, 1.0], [0.0, 1.0], r"eps\[0\] = 0 is invalid"),
        ([1.0, 1.0], [1.0, 1.0], r"a has 2 entries and eps has 2"),
        ([1.0], 1.0, r"a has 1 entries"),
    ],
)
def test_invalid_shapes_raise(mod, a, eps, match):
    with pytest.raises(ValueError, match=match):
        mod.Superquadric(a, eps)


def test_invalid_points_and_poses_raise(mod):
    sq2, sq3 = mod.Superquadric([1.0, 2.0], 0.5), mod.Superquadric([1.0, 2.0, 3.0], [0.5, 1.5])
    bad_points = [
        ([np.nan, 0.0], r"points: entry 0 is not finite"),
        ([[0.0, 0.0], [0.0, np.inf]], r"points: entry 3 is not finite"),
        ([1.0, 0.0, 0.0], r"points: expected shape \(2,\) or \(N, 2\)"),
        (np.zeros((2, 2, 2)), r"expected shape"),
        (np.zeros((3, 3)), r"expected shape"),
        (1.0, r"expected shape"),
    ]
    for pts, match in bad_points:
        for fn in (sq2.F, sq2.G, sq2.h, sq2.grad, sq2.hess, sq2.normal, sq2.gamma_of, sq2.eval):
            with pytest.raises(ValueError, match=match):
                fn(pts)
    with pytest.raises(ValueError, match=r"directions: entry 0 is not finite"):
        sq2.surface_radial([np.nan, 1.0])
    with pytest.raises(ValueError, match=r"zero direction"):
        sq3.surface_radial([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"gamma: entry 0 is not finite"):
        sq3.surface([np.nan, 0.0])
    with pytest.raises(ValueError, match=r"gamma: expected shape \(2,\)"):
        sq3.surface([0.1])
    with pytest.raises(ValueError, match=r"gamma: entry 0 is not finite"):
        sq2.surface_jacobian(np.inf)
    with pytest.raises(ValueError, match=r"of: expected 'F', 'G' or 'h'"):
        sq2.grad([1.0, 0.0], of="x")
    with pytest.raises(ValueError, match=r"order must be 0, 1 or 2"):
        sq2.eval([1.0, 0.0], order=3)
    with pytest.raises(TypeError, match=r"expected an array of floats"):
        sq2.F(["a", "b"])
    bad_poses = [
        (np.diag([2.0, 2.0, 1.0]), r"pose(_[ab])?: pose.R \(orthonormality error\) = 3 is invalid \(invalid_pose\)"),
        (np.diag([1.0, -1.0, 1.0]), r"pose(_[ab])?: pose.R \(determinant\) = -1 is invalid \(invalid_pose\)"),
        (np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), r"orthonormality error"),
        (np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0]]), r"last row of a 3x3 homogeneous pose must be \[0, 0, 1\]"),
        (np.full((3, 3), np.nan), r"pose(_[ab])?: pose contains NaN or Inf"),
        (np.eye(4), r"pose(_[ab])?: expected a 3x3 homogeneous pose, got shape \(4, 4\)"),
        (np.eye(2), r"expected a 3x3 homogeneous pose"),
    ]
    for T, match in bad_poses:
        for call in (
            lambda: sq2.F([1.0, 0.0], pose=T),
            lambda: sq2.grad([1.0, 0.0], pose=T),
            lambda: sq2.normal([1.0, 0.0], pose=T),
            lambda: sq2.surface(0.3, pose=T),
            lambda: sq2.surface_radial([1.0, 0.0], pose=T),
            lambda: mod.closest_points(sq2, T, sq2, mod.pose2(3.0)),
            lambda: mod.critical_proxy(sq2, mod.pose2(3.0), sq2, T),
        ):
            with pytest.raises(ValueError, match=match):
                call()
    T3 = mod.pose3((0, 0, 0), (0.1, 0.2, 0.3))
    T3[3, 0] = 0.5
    with pytest.raises(ValueError, match=r"last row of a 4x4 homogeneous pose must be \[0, 0, 0, 1\]"):
        sq3.F([1.0, 0.0, 0.0], pose=T3)
    with pytest.raises(ValueError, match=r"NaN or Inf"):
        sq3.F([1.0, 0.0, 0.0], pose=mod.pose3((0, 0, 0), (np.nan, 0, 0)))
    with pytest.raises(ValueError, match=r"expected a 4x4 homogeneous pose"):
        sq3.F([1.0, 0.0, 0.0], pose=np.eye(3))


def test_invalid_proximity_arguments_raise(mod):
    sq2, sq3 = mod.Superquadric([1.0, 2.0], 0.5), mod.Superquadric([1.0, 2.0, 3.0], [0.5, 1.5])
    far = mod.pose2(5.0)
    with pytest.raises(ValueError, match=r"sq_a is 2D but sq_b is 3D"):
        mod.closest_points(sq2, None, sq3, None)
    with pytest.raises(ValueError, match=r"sq_a is 3D but sq_b is 2D"):
        mod.critical_proxy(sq3, None, sq2, None)
    with pytest.raises(TypeError, match=r"sq_a: expected"):
        mod.closest_points(3, None, sq2, None)
    for fn in (mod.closest_points, mod.critical_proxy):
        with pytest.raises(ValueError, match=r"max_iterations must be >= 0"):
            fn(sq2, None, sq2, far, max_iterations=-1)
        for tol in (0.0, -1.0, np.nan):
            with pytest.raises(ValueError, match=r"tolerance must be > 0"):
                fn(sq2, None, sq2, far, tolerance=tol)
    with pytest.raises(ValueError, match=r"warm_start\[0\]: entry 0 is not finite"):
        mod.closest_points(sq2, None, sq2, far, warm_start=(np.array([np.nan, 0.0]), np.array([1.0, 0.0])))
    with pytest.raises(ValueError, match=r"warm_start\[1\]: expected shape \(2,\)"):
        mod.closest_points(sq2, None, sq2, far, warm_start=(np.array([1.0, 0.0]), np.array([1.0, 0.0, 0.0])))
    with pytest.raises(ValueError, match=r"warm_start: expected a pair"):
        mod.closest_points(sq2, None, sq2, far, warm_start=5)
    with pytest.raises(ValueError, match=r"warm_start: entry 1 is not finite"):
        mod.critical_proxy(sq2, None, sq2, far, warm_start=np.array([1.0, np.inf]))
    with pytest.raises(ValueError, match=r"warm_start: expected shape"):
        mod.critical_proxy(sq2, None, sq2, far, warm_start=np.zeros(3))
    # a zero warm start means a cold start (documented), not an error
    assert str(mod.critical_proxy(sq2, None, sq2, far, warm_start=np.zeros(2)).status) == "solved"
    assert str(mod.closest_points(sq2, None, sq2, far, warm_start=(np.zeros(2), np.zeros(2))).status) == "solved"


def test_results_have_the_documented_attributes():
    for mod in (cpp, ref):
        sq = mod.Superquadric([1.0, 0.5], 0.7)
        r = mod.closest_points(sq, mod.pose2(), sq, mod.pose2(3.0, 0.2, 0.4))
        for name in ("distance", "point_a", "point_b", "normal", "penetration", "status", "iterations", "warm_start"):
            assert hasattr(r, name), name
        assert str(r.status) in ("solved", "iteration_limit", "intersecting")
        p = mod.critical_proxy(sq, mod.pose2(), sq, mod.pose2(3.0, 0.2, 0.4))
        for name in ("h", "point", "point_local", "point_in_b", "gamma", "status", "iterations", "decrement", "warm_start"):
            assert hasattr(p, name), name
        r = mod.closest_points(sq, mod.pose2(), sq, mod.pose2(0.3))
        assert str(r.status) == "intersecting" and r.penetration > 0
    assert isinstance(ref.closest_points(ref.Superquadric([1, 1], 1), None, ref.Superquadric([1, 1], 1), ref.pose2(3)).status, str)
    assert np.allclose(cpp.pose3((1, 2, 3), (0.1, 0.2, 0.3)), ref.pose3((1, 2, 3), (0.1, 0.2, 0.3)))
    assert np.allclose(cpp.pose2(1, 2, 0.3), ref.pose2(1, 2, 0.3))


# ====================================================================== hypothesis: garbage in
hyp = pytest.importorskip("hypothesis")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(min_value=-1e300, max_value=1e300, allow_nan=False, allow_infinity=False)


def outcome(fn):
    """('ok', value) or (exception type name,). Anything but ValueError / TypeError fails."""
    try:
        return ("ok", fn())
    except (ValueError, TypeError) as e:
        return (type(e).__name__,)


@given(
    a=st.lists(any_float, min_size=0, max_size=4),
    eps=st.one_of(any_float, st.lists(any_float, min_size=0, max_size=3)),
    pts=st.one_of(
        st.lists(any_float, min_size=0, max_size=4),
        st.lists(st.lists(any_float, min_size=2, max_size=3), min_size=1, max_size=3),
        any_float,
    ),
)
def test_garbage_never_crashes_and_both_agree_on_rejection(a, eps, pts):
    results = {}
    for name, mod in IMPLS.items():
        sq = outcome(lambda: mod.Superquadric(a, eps))
        if sq[0] != "ok":
            results[name] = sq
            continue
        results[name] = outcome(lambda: sq[1].h(pts))
    kinds = {k: v[0] for k, v in results.items()}
    assert kinds["cpp"] == kinds["ref"], (results, a, eps, pts)
    if kinds["cpp"] == "ok":
        hc, hn = np.asarray(results["cpp"][1]), np.asarray(results["ref"][1])
        assert np.all(np.isfinite(hc))
        assert np.all(np.abs(hc - hn) <= 1e-12 * (1 + np.abs(hn)))


@given(
    a=st.lists(st.floats(min_value=1e-3, max_value=1e3), min_size=3, max_size=3),
    eps=st.lists(st.floats(min_value=0.1, max_value=2.0), min_size=2, max_size=2),
    x=st.lists(finite, min_size=3, max_size=3),
)
def test_kernels_agree_for_any_finite_point(a, eps, x):
    """Any finite point, tiny (subnormal) to 1e300: h finite, C++ == numpy, G and F saturate."""
    sc, sr = pair(np.array(a), eps)
    hc, Gc, Fc, gc, Hc = sc.eval(x)
    hn, Gn, Fn, gn, Hn = sr.eval(x)
    assert np.isfinite(hc) and abs(hc - hn) <= 1e-12 * (1 + abs(hn))
    assert np.isfinite(Gc) and np.isfinite(Fc) and Gc >= 0 and Fc >= -1
    assert abs(Gc - Gn) <= 1e-12 * (1 + abs(hn)) * max(Gn, 1e-300) or Gc == Gn
    assert np.all(np.isfinite(gc)) and np.all(np.isfinite(Hc))
    gs = np.linalg.norm(gn)
    assert np.linalg.norm(gc - gn) <= 1e-12 * gs or np.array_equal(gc, gn)


@given(
    T=st.lists(st.lists(any_float, min_size=3, max_size=3), min_size=3, max_size=3),
    warm=st.one_of(st.none(), st.lists(any_float, min_size=2, max_size=2)),
)
def test_garbage_poses_and_warm_starts_never_crash(T, warm):
    results = {}
    for name, mod in IMPLS.items():
        sq = mod.Superquadric([1.0, 0.5], 0.6)
        r = outcome(lambda: mod.critical_proxy(sq, T, sq, mod.pose2(3.0), warm_start=warm))
        results[name] = r if r[0] != "ok" else ("ok", r[1].h)
    assert results["cpp"][0] == results["ref"][0], results
    if results["cpp"][0] == "ok":
        assert np.isfinite(results["cpp"][1])


def test_critical_proxy_3d_known_local_minimum():
    """Regression: this pair (seed 13, pair 85 of the smooth eps <= 1.8 set) ended 'solved' at a local
    minimum, h = -1.28, where dense samples of A's surface reach h_B = -4.26 (a strict xfail until the
    capped / expanded Newton steps of the geospeed work; both implementations now reach the minimum)."""
    a_A, e_A = [1.2902899978003126, 0.07175505507912487, 1.5792765645957199], [0.6849428141730091, 0.1]
    T_A = np.array(
        [
            [0.08864356801197315, 0.05233208670668962, 0.9946877251434393, 0.8353540161966497],
            [0.3802514914906153, -0.9247652426454438, 0.014766489565087915, -0.29568474035692116],
            [0.9206253967109909, 0.37692253673113907, -0.10187384470458505, 0.6624113574811468],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    a_B, e_B = [0.05051387604526684, 0.642740176849106, 0.1694631709247124], [0.9849410700530358, 0.6260966438754128]
    T_B = np.array(
        [
            [0.24873830852673484, -0.5213391949342883, 0.8162932669675323, 1.3251874755321553],
            [-0.9623427744385251, -0.037604446608667796, 0.26922535185457147, -0.4645502726610926],
            [-0.10966147161706719, -0.8525205859218439, -0.5110606737191339, 0.0450392524775568],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    A, B = (np.array(a_A), e_A, T_A), (np.array(a_B), e_B, T_B)
    bf = Brute(A, B, DENSITY[3])
    for mod in (cpp, ref):
        px = mod.critical_proxy(mod.Superquadric(a_A, e_A), T_A, mod.Superquadric(a_B, e_B), T_B)
        assert px.h <= float(bf.hb_on_a.min()) + 1e-9, (mod.__name__, px.h, float(bf.hb_on_a.min()))


# ============================================================= cold critical proxy: global minimum
def global_min_h(A, B, n_refine=8):
    """Independent min of h_B over A's surface: a 60 x 120 grid of A's surface points from eq. 3 by
    homogeneity (sq_cases, no library code), h_B on them by the reference, then refinement by the C++
    proxy warm-started from the grid's best discrete local minima (each result re-checked to lie on
    A's surface by eq. 3 and re-evaluated by the reference)."""
    (a1, e1, TA), (a2, e2, TB) = A, B
    p, _ = surface_samples(a1, e1, 2)
    rb = ref.Superquadric(a2, e2)
    H = rb.h(to_world(TA, p), TB)
    best = float(H.min())
    G = H.reshape(60, 120)
    mins = np.ones(G.shape, bool)
    for sh in (-1, 1):
        mins &= G <= np.roll(G, sh, axis=1)  # longitude wraps
    mins[1:] &= G[1:] <= G[:-1]
    mins[:-1] &= G[:-1] <= G[1:]
    idx = np.flatnonzero(mins.ravel())
    ca, cb = cpp.Superquadric(a1, e1), cpp.Superquadric(a2, e2)
    for k in idx[np.argsort(H[idx])][:n_refine]:
        px = cpp.critical_proxy(ca, TA, cb, TB, warm_start=p[k])
        if abs(float(direct_F(a1, e1, px.point_local[None])[0])) <= 1e-9:
            best = min(best, float(rb.h(px.point[None], TB)[0]))
    return best


def test_critical_proxy_cold_start_reaches_global_minimum(rng):
    """Issue 16: a cold-started proxy must not end in a local minimum (an h above the true minimum is
    optimistic for the barrier). 200 seeded pairs, eps <= 1 and <= 1.8 alternately, thin shapes
    (semi-axes 0.02-0.6), centres 0-1.2 x (sum of the largest semi-axes) apart (deep overlaps
    included). main's A-centred seed grid alone missed such pairs (cpp/tests/test_proximity.cpp)."""
    misses, overlapping = [], 0
    for i in range(200):
        shapes = []
        for _ in range(2):
            a = np.exp(rng.uniform(np.log(0.02), np.log(0.6), 3))
            shapes.append((a, [random_eps(rng, eps_max=1.0 if i % 2 == 0 else 1.8) for _ in range(2)]))
        (a1, e1), (a2, e2) = shapes
        TA = random_pose(rng, 3, scale=0.25)
        u = unit_directions(rng, 1, 3)[0]
        TB = homogeneous(random_rotation(rng, 3), TA[:3, 3] + u * rng.uniform(0.0, 1.2) * (a1.max() + a2.max()))
        px = cpp.critical_proxy(cpp.Superquadric(a1, e1), TA, cpp.Superquadric(a2, e2), TB)
        hmin = global_min_h((a1, e1, TA), (a2, e2, TB))
        overlapping += hmin < 0
        gap = px.h - hmin
        record("3D cold proxy: h - independent global min", gap / (1 + abs(hmin)), 1e-6)
        if gap > 1e-6 * (1 + abs(hmin)):
            misses.append((i, px.h, hmin, e1, e2))
    assert 40 < overlapping < 160, overlapping
    assert not misses, f"{len(misses)} of 200 cold proxies above the global minimum, e.g. {misses[:3]}"


def test_critical_proxy_cold_start_deep_overlap_thin_b():
    """Regression (issue 16): B thin (0.09) with its centre inside A; the A-centred seed grid had one
    basin only (h -1.745, cpp/tests/test_proximity.cpp's critical-proxy test with a shifted random
    stream) where A's surface reaches h_B = -2.72 around B's long axis. Both implementations."""
    a_A, e_A = [0.26225547768991175, 0.30577435291593569, 0.55539103516081512], [0.98822088549059417, 0.12887469063257714]
    a_B, e_B = [0.50469540611174479, 0.092607618609302195, 0.20570581949766592], [0.98615728312925133, 0.67892406349174705]
    T_A, T_B = np.eye(4), np.eye(4)
    T_A[:3, :3] = [[-0.4030151197027716, 0.22384160082392215, 0.88739717772344973],
                   [-0.50189915086692971, 0.75675660826001634, -0.4188277428894257],
                   [-0.7652947508313479, -0.61417780291653312, -0.19263844568155308]]
    T_A[:3, 3] = [-0.40190998662080696, -0.22295429367712483, -0.42498800291945948]
    T_B[:3, :3] = [[-0.25649168853558169, 0.22422071419066608, -0.94017928345608304],
                   [-0.86078171997875597, 0.38943899821145178, 0.32770733470960861],
                   [0.43962125092240567, 0.893343348326884, 0.093117225783046043]]
    T_B[:3, 3] = [-0.137827684143911, -0.35513036032218903, -0.2647244237317069]
    A, B = (np.array(a_A), e_A, T_A), (np.array(a_B), e_B, T_B)
    hmin = global_min_h(A, B)
    assert hmin < -2.7
    for mod in (cpp, ref):
        px = mod.critical_proxy(mod.Superquadric(a_A, e_A), T_A, mod.Superquadric(a_B, e_B), T_B)
        assert px.h <= hmin + 1e-9 * (1 + abs(hmin)), (mod.__name__, px.h, hmin)


# ============================================================================ full exponent range
def full_range_pairs(rng, dim, n):
    """n pairs over eps in [0.1, 2]^k with 0.1 and 2 in every run, a third unrotated with the
    other centre exactly on an axis; centre distances from overlapping to well apart."""
    out = []
    for i in range(n):
        shapes = []
        for _ in range(2):
            a = rng.uniform(0.05, 0.6, dim)
            eps = rng.choice([0.1, 2.0, rng.uniform(1.9, 2.0), rng.uniform(0.1, 2.0)], size=dim - 1)
            shapes.append((a, eps))
        if i < 2:  # both ends in every run
            shapes[0] = (shapes[0][0], np.full(dim - 1, 2.0))
            shapes[1] = (shapes[1][0], np.full(dim - 1, 0.1))
        TA = random_pose(rng, dim, scale=0.3)
        reach = rng.uniform(0.3, 1.6) * (shapes[0][0].max() + shapes[1][0].max())
        if i % 3 == 0:
            TA[:dim, :dim] = np.eye(dim)
            u = np.eye(dim)[i % dim]
        else:
            u = unit_directions(rng, 1, dim)[0]
        TB = homogeneous(random_rotation(rng, dim), TA[:dim, dim] + u * reach)
        out.append(((shapes[0][0], shapes[0][1], TA), (shapes[1][0], shapes[1][1], TB)))
    return out


def support_bound(ra, TA, rb, TB, n):
    """phi(n) = min_B n.y - max_A n.x from the numpy reference's support function (independent
    of the C++ one)."""
    return float(-rb.support(-n, TB)[0] - ra.support(n, TA)[0])


@pytest.mark.parametrize("dim", [2, 3])
def test_support_function_cpp_vs_numpy_and_samples(dim, rng):
    for _ in range(20):
        a = rng.uniform(0.05, 0.6, dim)
        eps = rng.choice([0.1, 1.0, 1.95, 2.0, rng.uniform(0.1, 2.0)], size=dim - 1)
        sc, sr = pair(a, eps)
        T = random_pose(rng, dim, scale=0.5)
        v = np.vstack([np.eye(dim), unit_directions(rng, 30, dim)])
        hc, xc = sc.support(v, T)
        hr, xr = sr.support(v, T)
        check(f"{dim}D support: C++ vs numpy value", np.max(np.abs(hc - hr)), 1e-12)
        check(f"{dim}D support: C++ vs numpy point", np.max(np.abs(xc - xr)), 1e-9)
        assert np.allclose(np.sum(v * xc, axis=1), hc, atol=1e-12)
        samples, res = surface_samples(a, eps, DENSITY[dim] * 2)
        best = np.max(v @ to_world(T, samples).T, axis=1)
        assert np.all(hr >= best - 1e-12), (a, eps)  # an upper bound of every sample


@pytest.mark.parametrize("dim", [2, 3])
def test_closest_points_full_range_solved_and_certified(dim, rng):
    """Every result solved or intersecting; every solved distance within 1e-8 of a lower bound
    computed from the numpy support function at the returned certificate direction."""
    n = 120 if dim == 3 else 200
    counts = {"solved": 0, "intersecting": 0}
    for i, (A, B) in enumerate(full_range_pairs(rng, dim, n)):
        (ca, TA, cb, TB), (ra, _, rb, _) = pair_objects(A, B)
        res = cpp.closest_points(ca, TA, cb, TB)
        st = str(res.status)
        ctx = f"pair {i}: A={A[0]}, eps {A[1]}; B={B[0]}, eps {B[1]}; status {st}, distance {res.distance}"
        assert st in counts, ctx
        counts[st] += 1
        # beyond the touching band (1e-8 L: certified by the two critical proxies, proximity.hpp)
        if st == "solved" and res.distance > 1e-8 * max(A[0].max(), B[0].max()):
            lb = support_bound(ra, TA, rb, TB, np.asarray(res.certificate))
            check(f"{dim}D full range: distance - support bound", res.distance - lb, 1e-8, ctx)
            check(f"{dim}D full range: |F_A(point_a)|", abs(float(ca.F(res.point_a, TA))), 1e-9, ctx)
            check(f"{dim}D full range: |F_B(point_b)|", abs(float(cb.F(res.point_b, TB))), 1e-9, ctx)
    assert counts["solved"] > n // 5 and counts["intersecting"] > 0, counts


@pytest.mark.parametrize("dim", [2, 3])
def test_critical_proxy_full_range_certified(dim, rng):
    """Issue 16: with B's centre outside A every full-range proxy is 'solved'; its bound h_lower,
    recomputed from the returned direction with the numpy reference's support functions (gauge
    duality: min_A N_B >= [n.(t_A - t_B) - h_A(-n)] / h_B(n)), is within the tolerance of h (B scaled
    to the two levels differs by <= 1e-8 L) and below h_B at every dense sample of A's surface."""
    n_checked = 0
    for i, (A, B) in enumerate(full_range_pairs(rng, dim, 150 if dim == 3 else 300)):
        (ca, TA, cb, TB), (ra, _, rb, _) = pair_objects(A, B)
        tA, tB = TA[:dim, dim], TB[:dim, dim]
        if float(ra.h(tB[None], TA)[0]) <= 0.0:
            continue  # B's centre inside A: no certificate
        px = cpp.critical_proxy(ca, TA, cb, TB)
        ctx = f"pair {i}: A={A[0]}, eps {A[1]}; B={B[0]}, eps {B[1]}; h {px.h}, h_lower {px.h_lower}, status {px.status}"
        assert str(px.status) == "solved", ctx
        n = np.asarray(px.certificate)
        p = -float(ra.support(-n, TA)[0][()]) - n @ tB  # n.(t_A - t_B) - h_A(-R_A^T n)
        q = float(rb.support(n, TB)[0][()]) - n @ tB    # h_B(R_B^T n)
        c = 0.5 * float(np.atleast_1d(B[1])[0])          # B's gauge exponent: N_B = e^(c h)
        assert p > 0.0 and q > 0.0, ctx
        check(f"{dim}D proxy: h_lower vs numpy support bound", abs(np.log(p / q) / c - px.h_lower) / (1 + abs(px.h)), 1e-9, ctx)
        L = max(A[0].max(), B[0].max())
        check(f"{dim}D proxy: (N_B(h) - N_B(h_lower)) a_B,max / L", (np.exp(c * px.h) - p / q) * B[0].max() / L, 1e-8, ctx)
        if i % 3 == 0:
            bf = Brute(A, B, DENSITY[dim])
            assert float(bf.hb_on_a.min()) >= px.h_lower - 1e-9 * (1 + abs(px.h_lower)), ctx
        n_checked += 1
    assert n_checked > 50


@pytest.mark.parametrize("dim", [2, 3])
def test_batched_calls_match_single_calls(dim, rng):
    pairs = full_range_pairs(rng, dim, 12)
    (a1, e1, _), (a2, e2, _) = pairs[0]
    sa, sb = cpp.Superquadric(a1, e1), cpp.Superquadric(a2, e2)
    PA = np.array([p[0][2] for p in pairs])
    PB = np.array([p[1][2] for p in pairs])
    many = cpp.closest_points_many(sa, PA, sb, PB)
    assert len(many) == len(pairs)
    for k in range(len(pairs)):
        one = cpp.closest_points(sa, PA[k], sb, PB[k])
        assert many.status[k] == str(one.status)
        assert many.distance[k] == one.distance
        assert np.array_equal(many.point_a[k], one.point_a) and np.array_equal(many.point_b[k], one.point_b)
    # warm starts in and out: a small motion, warm answers agree with cold ones when solved
    PB2 = PB.copy()
    PB2[:, :dim, dim] += 1e-3
    warm = cpp.closest_points_many(sa, PA, sb, PB2, warm_start=many.warm_start)
    cold = cpp.closest_points_many(sa, PA, sb, PB2)
    ok = (warm.status == "solved") & (cold.status == "solved")
    assert np.all(np.abs(warm.distance[ok] - cold.distance[ok]) <= 1e-8)
    # a shared pose broadcasts
    shared = cpp.closest_points_many(sa, PA[0], sb, PB)
    assert np.array_equal(shared.distance[0], many.distance[0])
    px = cpp.critical_proxy_many(sa, PA, sb, PB)
    for k in range(len(pairs)):
        one = cpp.critical_proxy(sa, PA[k], sb, PB[k])
        assert px.status[k] == str(one.status) and px.h[k] == one.h
    pxw = cpp.critical_proxy_many(sa, PA, sb, PB2, warm_start=px.warm_start)
    assert np.all(np.isfinite(pxw.h))
    with pytest.raises(ValueError, match=r"poses_b: 11 poses, but the other argument has 12"):
        cpp.closest_points_many(sa, PA, sb, PB[:11])
    bad = PB.copy()
    bad[3, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"poses_b\[3\]"):
        cpp.closest_points_many(sa, PA, sb, bad)


def test_coal_reference_ellipsoids_and_hulls(rng):
    """coal (the maintained successor of hpp-fcl) as an outside reference: ellipsoid pairs exactly;
    general SQs through the convex hulls of dense surface samples (inscribed, so the hull distance
    bounds the true one from above, within the sampling error)."""
    import coal  # a test dependency (pyproject [test]): missing, this fails rather than skips

    def tf(T):
        return coal.Transform3s(np.asarray(T[:3, :3]), np.asarray(T[:3, 3]))

    def hull(points):
        v = coal.StdVec_Vec3s()  # coal's binding takes a std::vector of points, not an array
        v.extend(np.asarray(p, dtype=float) for p in points)
        return coal.Convex.convexHull(v, False, "")

    def dist(g1, T1, g2, T2):
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        # coal's default GJK stops at a duality gap of 1e-6 *relative to the distance* (pair 0: coal
        # 1.15e-6 m above sqam, whose distance is 1.5e-14 m above the numpy support bound); at 1e-12
        # the two agree to ~1e-10 m (worst seen 2.7e-10 m)
        req.gjk_tolerance = 1e-12
        return coal.distance(g1, tf(T1), g2, tf(T2), req, res)

    for i, (A, B) in enumerate(full_range_pairs(rng, 3, 40)):
        (a1, e1, TA), (a2, e2, TB) = A, B
        # ellipsoids: same semi-axes, eps = 1
        ea, eb = cpp.Superquadric(a1, [1.0, 1.0]), cpp.Superquadric(a2, [1.0, 1.0])
        r = cpp.closest_points(ea, TA, eb, TB)
        d_coal = dist(coal.Ellipsoid(*a1), TA, coal.Ellipsoid(*a2), TB)
        if str(r.status) == "solved" and d_coal > 1e-6:
            check("coal: ellipsoid distance |sqam - coal|", abs(r.distance - d_coal), 1e-8, f"pair {i}")
        # general SQs: hulls of dense samples
        ca, cb = cpp.Superquadric(a1, e1), cpp.Superquadric(a2, e2)
        r = cpp.closest_points(ca, TA, cb, TB)
        if str(r.status) != "solved":
            continue
        sa, res_a = surface_samples(a1, e1, 3)
        sb, res_b = surface_samples(a2, e2, 3)
        ha, hb = hull(sa), hull(sb)
        d_hull = dist(ha, TA, hb, TB)
        if d_hull > 1e-6:
            assert r.distance <= d_hull + 1e-7, f"pair {i}: sqam {r.distance} above the inscribed hulls' {d_hull}"
            check("coal: hull distance - sqam (<= sampling error)", (d_hull - r.distance) / (res_a + res_b), 1.0, f"pair {i}")
