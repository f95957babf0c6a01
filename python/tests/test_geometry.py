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
