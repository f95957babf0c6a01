"""Pure-numpy reference of the equilibrium-manifold local planner (paper eq. 8-10, MATH.md 7).

Same model as ``cpp/include/sqam/planar_planner.hpp`` (see docs/planner.md):

* ``potential(geom, settings, z, u, pairs, order)``: W, d_z W, d2_zz W, d2_zu W with the proxy
  pairs frozen (vectorized over pairs). pytest compares it with the C++ planner (~1e-9) and
  with finite differences.
* ``update_pairs(geom, settings, z, obstacles, closest_points, warm)``: proxies at the 2D closest
  points of every (robot SQ, obstacle) pair that the bounding-circle test does not cull.
* ``run(...)``: the same integration loop as ``PlanarPlanner::run`` (Euler steps of eq. 10b with
  eta h <= 1, point-motion step bound, halving on penetration, settling) with these numpy
  kernels; the peer of the C++ planner in test_planner and benchmarks/bench_planner.py, which
  reach it through the adapter in python/tests/parity.py (the product never imports this file).
* The paper's variant (``Settings.paper_potential``: W_px = 1/2 k(F_j(p_i) - d') |p_i - p_j|^2;
  ``proxy_flow``: the proxies by eq. 10c, :func:`init_pairs`, :func:`flow_pairs`) with its own
  2D SQ kernels (:func:`sq_eval`), as planar_planner.hpp describes it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NUM_ROBOT_SQS = 8


def _rot(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def _perp(v):
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def wrap_pi(a):
    """Wrap to (-pi, pi]."""
    a = np.remainder(np.asarray(a, float) + np.pi, 2 * np.pi) - np.pi
    return np.where(a <= -np.pi, a + 2 * np.pi, a)


@dataclass
class Settings:
    """Mirror of sqam::LocalPlannerSettings (same names, same defaults)."""

    d0: float = 1e-3
    k_min: float = 1e-7
    k_max: float = 1e3
    K_tgt: np.ndarray = field(default_factory=lambda: np.array([1600.0, 1600.0, 800.0]))
    margin: float = 0.04
    k_post: float = 2.0
    eta: float = 100.0
    mu_min: float = 1e-6
    cull_distance: float = 0.05
    max_point_step: float = 0.02
    settle_max_steps: int = 400
    settle_tolerance: float = 1e-4
    max_halvings: int = 12
    paper_potential: bool = False
    proxy_flow: bool = False
    alpha: float = 20.0
    proxy_point_step: float = 2e-3
    proxy_substeps: int = 64


@dataclass
class Geometry:
    """Planar robot geometry (MATH.md 7) from a validated config dict (the tests pass
    ``sqam_tools.load_config()``); one state at a time, as chains of frames."""

    rotors: np.ndarray        # (6, 2) rotor centres in the body frame [m]
    mount: np.ndarray         # (2,) joint-1 centre in the body frame [m]
    lengths: np.ndarray       # (2,) l1, l2 [m]
    shapes: np.ndarray        # (8, 3) planar robot SQs (a1, a2, eps)

    @classmethod
    def from_config(cls, cfg: dict) -> "Geometry":
        v, pr, arm = cfg["vehicle"], cfg["propellers"], cfg["arm"]
        az = np.deg2rad(np.asarray(v["rotor_azimuth_deg"], float))
        rotors = v["arm_length"] * np.c_[np.cos(az), np.sin(az)]
        L = np.asarray(arm["link_lengths"], float)
        w = np.asarray(arm["link_half_widths"], float)
        shapes = np.array([[pr["semi_axes"][0], pr["semi_axes"][1], pr["eps"][1]]] * 6
                          + [[L[k] / 2, w[k], arm["link_eps"][1]] for k in range(2)])
        return cls(rotors, np.asarray(arm["mount"], float)[:2], L, shapes)

    def frames(self, z):
        """Joint positions j (3, 2): base, o1, o2 and frame rotations R (3, 2, 2)."""
        R = np.stack([_rot(z[2]), _rot(z[2] + z[3]), _rot(z[2] + z[3] + z[4])])
        j0 = np.asarray(z[:2], float)
        j1 = j0 + R[0] @ self.mount
        j2 = j1 + self.lengths[0] * R[1][:, 0]
        return np.stack([j0, j1, j2]), R

    def sq_poses(self, z):
        """(8, 3, 3) planar poses of the robot SQs (propellers 0..5, link 1, link 2)."""
        j, R = self.frames(z)
        out = np.tile(np.eye(3), (8, 1, 1))
        for i in range(6):
            out[i, :2, :2] = R[0]
            out[i, :2, 2] = j[0] + R[0] @ self.rotors[i]
        for k in range(2):
            out[6 + k, :2, :2] = R[1 + k]
            out[6 + k, :2, 2] = j[1 + k] + 0.5 * self.lengths[k] * R[1 + k][:, 0]
        return out

    def eef(self, z):
        j, R = self.frames(z)
        p = j[2] + self.lengths[1] * R[2][:, 0]
        return np.array([p[0], p[1], z[2] + z[3] + z[4]])

    def reach(self):
        r_sq = np.hypot(self.shapes[:, 0], self.shapes[:, 1])
        return max(np.max(np.linalg.norm(self.rotors, axis=1) + r_sq[:6]),
                   np.linalg.norm(self.mount) + self.lengths.sum() + self.shapes[6:, 1].max())


FRAME_OF_SQ = np.array([0, 0, 0, 0, 0, 0, 1, 2])


def stiffness(s: Settings, e):
    """k(e) = k_min + 1/2 (1 - tanh(e/d0)) k_max and its first two derivatives."""
    t = np.tanh(np.asarray(e, float) / s.d0)
    sech2 = 1.0 - t * t
    return s.k_min + 0.5 * (1.0 - t) * s.k_max, -0.5 * s.k_max * sech2 / s.d0, s.k_max * sech2 * t / s.d0**2


def sq_eval(shape, pose, p):
    """F, dF/dx, d2F/dx2 of the 2D SQ shape = (a1, a2, eps) posed by the 3x3 `pose` at the world
    points p (P, 2) (eq. 3; |x_k| / a_k floored at 1e-100 as in the C++ kernels)."""
    a = np.asarray(shape[:2], float)
    e = 2.0 / float(shape[2])
    R, t = np.asarray(pose)[:2, :2], np.asarray(pose)[:2, 2]
    x = (np.atleast_2d(p) - t) @ R
    u = np.maximum(np.abs(x) / a, 1e-100)
    F = np.sum(u**e, axis=1) - 1.0
    g_loc = e * np.sign(x) * u ** (e - 1.0) / a
    h_loc = e * (e - 1.0) * u ** (e - 2.0) / a**2
    g = g_loc @ R.T
    H = np.einsum("ia,pa,ja->pij", R, h_loc, R)
    return F, g, H


def _tangent(shape, g):
    """d p / d gamma of eq. 4 (2D) with |cos|, |sin| floored at 1e-12 (as the C++ flow)."""
    a1, a2, e = shape
    c, sn = np.cos(g), np.sin(g)
    return np.array([-a1 * e * max(abs(c), 1e-12) ** (e - 1.0) * sn, a2 * e * max(abs(sn), 1e-12) ** (e - 1.0) * c])


def _surface(shape, g):
    a1, a2, e = shape
    c, sn = np.cos(g), np.sin(g)
    return np.array([a1 * np.sign(c) * abs(c) ** e, a2 * np.sign(sn) * abs(sn) ** e])


def _gamma_of(shape, p):
    a1, a2, e = shape
    return float(np.arctan2(np.sign(p[1]) * abs(p[1] / a2) ** (1.0 / e), np.sign(p[0]) * abs(p[0] / a1) ** (1.0 / e)))


def _points(geom, z, frame, r_local):
    """World positions (P, 2) and Jacobians (P, 2, 5) of points attached to their frames."""
    j, R = geom.frames(z)
    p = j[frame] + np.einsum("pab,pb->pa", R[frame], r_local)
    P = len(frame)
    J = np.zeros((P, 2, 5))
    J[:, 0, 0] = J[:, 1, 1] = 1.0
    for col in range(3):
        moving = frame >= col
        J[moving, :, 2 + col] = _perp(p[moving] - j[col])
    return p, J, j


def _curvature(j, frame, p, w, H):
    """H[a, b] += w^T d2p/dz_a dz_b, d2p = -(p - j_max(a,b)) for revolute a, b of the point's chain."""
    for a in range(3):
        for b in range(3):
            c = max(a, b)
            moving = frame >= c
            if np.any(moving):
                H[2 + a, 2 + b] -= np.sum(w[moving] * (p[moving] - j[c]))


def potential(geom: Geometry, s: Settings, z, u, pairs: dict, order: int = 2, obstacles=None) -> dict:
    """W and its derivatives at (z, u) with frozen proxy pairs.

    pairs: dict with arrays over (8, m): ``active`` (bool), ``p_obstacle``, ``normal``,
    ``r_local`` (2-vectors) as returned by ``PlanarPlanner.pairs()`` or :func:`update_pairs`.
    obstacles: (shapes (m, 3), poses (m, 3, 3)), needed with ``s.paper_potential`` (F_j).
    """
    z = np.asarray(z, float)
    u = np.asarray(u, float)
    act = np.asarray(pairs["active"], bool)
    ii, _ = np.nonzero(act)
    frame = FRAME_OF_SQ[ii]
    pj = np.asarray(pairs["p_obstacle"])[act]
    n = np.asarray(pairs["normal"])[act]
    p, J, jt = _points(geom, z, frame, np.asarray(pairs["r_local"])[act])
    if s.paper_potential:
        if obstacles is None:
            raise ValueError("potential: paper_potential needs obstacles=(shapes (m, 3), poses (m, 3, 3))")
        out = _paper_pairs(s, order, obstacles, p, J, jt, frame, pj, n, act)
    else:
        out = _metric_pairs(s, order, p, J, jt, frame, pj, n)
    return _with_target(geom, s, z, u, order, out)


def _metric_pairs(s, order, p, J, jt, frame, pj, n):
    """W_px = sum 1/2 k(e) |p_i - q_j|^2, e = d - d', q_j = p_j - d' n, and its z-derivatives."""
    d = np.einsum("pa,pa->p", n, pj - p)
    e = d - s.margin
    delta = p - (pj - s.margin * n)
    b = 0.5 * np.einsum("pa,pa->p", delta, delta)
    k, dk, ddk = stiffness(s, e)
    out = {"W_px": float(np.sum(k * b)), "min_distance": float(d.min()) if d.size else 1e300, "active_pairs": int(d.size)}
    if order < 1:
        return out
    nJ = np.einsum("pa,pac->pc", n, J)
    dJ = np.einsum("pa,pac->pc", delta, J)
    out["grad"] = ((-dk * b)[:, None] * nJ + k[:, None] * dJ).sum(0)
    if order < 2:
        return out
    H = np.einsum("p,pa,pb->ab", ddk * b, nJ, nJ)
    H -= np.einsum("p,pa,pb->ab", dk, nJ, dJ) + np.einsum("p,pa,pb->ab", dk, dJ, nJ)
    H += np.einsum("p,pca,pcb->ab", k, J, J)
    _curvature(jt, frame, p, k[:, None] * delta - (dk * b)[:, None] * n, H)
    out["hess"] = H
    return out


def _paper_pairs(s, order, obstacles, p, J, jt, frame, pj, n, act):
    """The paper's W_px (sec. 3.4 (1)): sum 1/2 k(F_j(p_i) - d') |p_i - p_j|^2, frozen proxies."""
    shapes, poses = np.asarray(obstacles[0], float), np.asarray(obstacles[1], float)
    _, jj = np.nonzero(act)
    F = np.empty(len(jj))
    gF = np.zeros((len(jj), 2))
    HF = np.zeros((len(jj), 2, 2))
    for q, j in enumerate(jj):
        f, g, H = sq_eval(shapes[j], poses[j], p[q])
        F[q], gF[q], HF[q] = f[0], g[0], H[0]
    delta = p - pj
    r = np.linalg.norm(delta, axis=1)
    d = np.where(F < 0, -r, r) if s.proxy_flow else np.einsum("pa,pa->p", n, pj - p)
    b = 0.5 * r * r
    k, dk, ddk = stiffness(s, F - s.margin)
    out = {"W_px": float(np.sum(k * b)), "min_distance": float(d.min()) if d.size else 1e300, "active_pairs": int(d.size)}
    if order < 1:
        return out
    g = np.einsum("pca,pc->pa", J, gF)       # J^T grad F
    dJ = np.einsum("pca,pc->pa", J, delta)   # J^T delta
    out["grad"] = ((dk * b)[:, None] * g + k[:, None] * dJ).sum(0)
    if order < 2:
        return out
    H = np.einsum("p,pa,pb->ab", ddk * b, g, g)
    H += np.einsum("p,pa,pb->ab", dk, g, dJ) + np.einsum("p,pa,pb->ab", dk, dJ, g)
    H += np.einsum("p,pca,pcd,pdb->ab", dk * b, J, HF, J)
    H += np.einsum("p,pca,pcb->ab", k, J, J)
    _curvature(jt, frame, p, k[:, None] * delta + (dk * b)[:, None] * gF, H)
    out["hess"] = H
    return out


def _with_target(geom, s, z, u, order, out):
    """Add W_tgt (eq. 8) and W_post to the pair terms `out` (W_px, its gradient and Hessian)."""
    pe, Je_pos, _ = _points(geom, z, np.array([2]), np.array([[geom.lengths[1], 0.0]]))
    r = np.array([u[0] - pe[0, 0], u[1] - pe[0, 1], float(wrap_pi(u[2] - z[2] - z[3] - z[4]))])
    Kr = s.K_tgt * r
    out["W_tgt"] = 0.5 * float(r @ Kr)
    out["W_post"] = 0.5 * s.k_post * (z[3] ** 2 + z[4] ** 2)
    out["W"] = out["W_px"] + out["W_tgt"] + out["W_post"]
    if order < 1:
        return out
    Je = np.vstack([Je_pos[0], [0.0, 0.0, 1.0, 1.0, 1.0]])
    g = out["grad"] - Je.T @ Kr
    g[3] += s.k_post * z[3]
    g[4] += s.k_post * z[4]
    out["grad"] = g
    if order < 2:
        return out
    H = out["hess"] + Je.T @ np.diag(s.K_tgt) @ Je
    _curvature(geom.frames(z)[0], np.array([2]), pe, -Kr[None, :2], H)
    H[3, 3] += s.k_post
    H[4, 4] += s.k_post
    out["hess"] = H
    out["hess_zu"] = -(Je.T * s.K_tgt)
    return out


class Pairs:
    """Proxy pairs (8 x m) and their warm starts, updated by :func:`update_pairs`."""

    def __init__(self, m: int):
        self.active = np.zeros((8, m), bool)
        self.distance = np.zeros((8, m))
        self.p_robot = np.zeros((8, m, 2))
        self.p_obstacle = np.zeros((8, m, 2))
        self.normal = np.zeros((8, m, 2))
        self.r_local = np.zeros((8, m, 2))
        self.gamma_robot = np.zeros((8, m))
        self.gamma_obstacle = np.zeros((8, m))
        self.gamma_valid = np.zeros((8, m), bool)
        self.warm = [[None] * m for _ in range(8)]

    def __getitem__(self, key):
        return getattr(self, key)


def _shape_of(o):
    return np.array([o.a[0], o.a[1], o.eps[0]], float)


def _culled(s: Settings, lb, r_obs, eps_obs):
    """The C++ culling (planar_planner.hpp): metric bound, or with paper_potential the bound
    F_j >= (1 + lb / rho_j)^(2 / eps_j) - 1."""
    if not s.paper_potential:
        return lb - s.margin > s.cull_distance
    with np.errstate(over="ignore", invalid="ignore"):
        F_lb = np.where(lb > 0, np.expm1((2.0 / eps_obs) * np.log1p(np.maximum(lb, 0.0) / r_obs)), -np.inf)
    return F_lb - s.margin > s.cull_distance


def _place_flow(geom, pairs, i, jj, P, j, R, obst_shape, obst_pose):
    """Proxy points of pair (i, jj) from its gammas (eq. 4) at the robot SQ poses P."""
    f = FRAME_OF_SQ[i]
    pa = P[i][:2, :2] @ _surface(geom.shapes[i], pairs.gamma_robot[i, jj]) + P[i][:2, 2]
    pb = obst_pose[:2, :2] @ _surface(obst_shape, pairs.gamma_obstacle[i, jj]) + obst_pose[:2, 2]
    F = sq_eval(obst_shape, obst_pose, pa)[0][0]
    dl = pb - pa
    r = float(np.linalg.norm(dl))
    n = dl / r if r > 0 else np.array([1.0, 0.0])
    pairs.distance[i, jj] = -r if F < 0 else r
    pairs.normal[i, jj] = -n if F < 0 else n
    pairs.p_robot[i, jj] = pa
    pairs.p_obstacle[i, jj] = pb
    pairs.r_local[i, jj] = R[f].T @ (pa - j[f])


def _init_gamma(geom, pairs, i, jj, P, robot_sqs, obstacles, obstacle_poses, closest_points):
    res = closest_points(robot_sqs[i], P[i], obstacles[jj], obstacle_poses[jj])
    Ti, Tj = P[i], np.asarray(obstacle_poses[jj])
    pairs.gamma_robot[i, jj] = _gamma_of(geom.shapes[i], Ti[:2, :2].T @ (np.asarray(res.point_a) - Ti[:2, 2]))
    pairs.gamma_obstacle[i, jj] = _gamma_of(_shape_of(obstacles[jj]), Tj[:2, :2].T @ (np.asarray(res.point_b) - Tj[:2, 2]))
    pairs.gamma_valid[i, jj] = True


def update_pairs(geom: Geometry, s: Settings, z, robot_sqs, obstacles, obstacle_poses, closest_points, pairs: Pairs):
    """Warm-started closest points of every non-culled (robot SQ, obstacle) pair at z (with
    ``s.proxy_flow``: the proxies placed at z from their gammas, eq. 4).

    robot_sqs / obstacles: 2D ``Superquadric`` objects of the backend that provides
    ``closest_points`` (C++ ``sqam_tools`` or numpy ``sqam_tools.reference``).
    """
    P = geom.sq_poses(z)
    j, R = geom.frames(z)
    r_robot = np.hypot(geom.shapes[:, 0], geom.shapes[:, 1])
    obs_t = np.asarray(obstacle_poses)[:, :2, 2]
    r_obs = np.array([np.hypot(o.a[0], o.a[1]) for o in obstacles])
    eps_obs = np.array([o.eps[0] for o in obstacles])
    lb = np.linalg.norm(P[:, None, :2, 2] - obs_t[None], axis=2) - r_robot[:, None] - r_obs[None]
    pairs.active = ~_culled(s, lb, r_obs[None], eps_obs[None])
    for i, jj in zip(*np.nonzero(pairs.active)):
        if s.proxy_flow:
            if not pairs.gamma_valid[i, jj]:
                _init_gamma(geom, pairs, i, jj, P, robot_sqs, obstacles, obstacle_poses, closest_points)
            _place_flow(geom, pairs, i, jj, P, j, R, _shape_of(obstacles[jj]), np.asarray(obstacle_poses[jj]))
            continue
        res = closest_points(robot_sqs[i], P[i], obstacles[jj], obstacle_poses[jj], warm_start=pairs.warm[i][jj])
        pairs.warm[i][jj] = res.warm_start
        n = np.asarray(res.normal, float)
        pa = np.asarray(res.point_a, float)
        if not n @ n > 0.5:
            c = obs_t[jj] - pa
            n = c / np.linalg.norm(c) if c @ c > 0 else np.array([1.0, 0.0])
        f = FRAME_OF_SQ[i]
        pairs.distance[i, jj] = res.distance
        pairs.p_robot[i, jj] = pa
        pairs.normal[i, jj] = n
        pairs.p_obstacle[i, jj] = pa + res.distance * n
        pairs.r_local[i, jj] = R[f].T @ (pa - j[f])
    return pairs


def init_pairs(geom: Geometry, s: Settings, z, robot_sqs, obstacles, obstacle_poses, closest_points, pairs: Pairs):
    """proxy_flow: every pair's gammas at its closest points at z (eq. 10's initial Gamma), then
    :func:`update_pairs`."""
    P = geom.sq_poses(z)
    for i in range(NUM_ROBOT_SQS):
        for jj in range(len(obstacles)):
            _init_gamma(geom, pairs, i, jj, P, robot_sqs, obstacles, obstacle_poses, closest_points)
    return update_pairs(geom, s, z, robot_sqs, obstacles, obstacle_poses, closest_points, pairs)


def flow_pairs(geom: Geometry, s: Settings, z, robot_sqs, obstacles, obstacle_poses, closest_points, pairs: Pairs,
               ds: float):
    """eq. 10c over ds with z held: dGamma/ds = -alpha d_gamma W, explicit Euler sub-steps moving
    no proxy point more than proxy_point_step, at most proxy_substeps per pair (as the C++).
    Returns (sub-steps, pairs cut short)."""
    taken = capped = 0
    if not s.proxy_flow or not ds > 0:
        return taken, capped
    P = geom.sq_poses(z)
    for i, jj in zip(*np.nonzero(pairs.active & pairs.gamma_valid)):
        shp_i, shp_j, Tj = geom.shapes[i], _shape_of(obstacles[jj]), np.asarray(obstacle_poses[jj])
        Ri, ti = P[i][:2, :2], P[i][:2, 2]
        Rj, tj = Tj[:2, :2], Tj[:2, 2]
        rem, n = ds, 0
        while rem > 0 and n < s.proxy_substeps:
            gi, gj = pairs.gamma_robot[i, jj], pairs.gamma_obstacle[i, jj]
            pi = Ri @ _surface(shp_i, gi) + ti
            Ti_ = Ri @ _tangent(shp_i, gi)
            pj = Rj @ _surface(shp_j, gj) + tj
            Tj_ = Rj @ _tangent(shp_j, gj)
            F, gF, _ = sq_eval(shp_j, Tj, pi)
            k, dk, _ = stiffness(s, F[0] - s.margin)
            delta = pi - pj
            b = 0.5 * float(delta @ delta)
            ri = -s.alpha * float((dk * b * gF[0] + k * delta) @ Ti_)
            rj = s.alpha * k * float(delta @ Tj_)
            motion = max(abs(ri) * np.linalg.norm(Ti_), abs(rj) * np.linalg.norm(Tj_))
            h = rem
            if motion * h > s.proxy_point_step:
                h = s.proxy_point_step / motion
            if not (np.isfinite(h) and np.isfinite(ri) and np.isfinite(rj)):
                break
            W0 = k * b
            for _ in range(9):  # descent safeguard: halve until the pair's W does not increase
                gi1, gj1 = float(wrap_pi(gi + h * ri)), float(wrap_pi(gj + h * rj))
                p1 = Ri @ _surface(shp_i, gi1) + ti
                q1 = Rj @ _surface(shp_j, gj1) + tj
                k1 = stiffness(s, sq_eval(shp_j, Tj, p1)[0][0] - s.margin)[0]
                if 0.5 * k1 * float((p1 - q1) @ (p1 - q1)) <= W0 + 1e-14 * abs(W0):
                    break
                h *= 0.5
            else:  # stationary to round-off: this pair stops for the step
                break
            pairs.gamma_robot[i, jj], pairs.gamma_obstacle[i, jj] = gi1, gj1
            rem -= h
            n += 1
        taken += n
        capped += rem > 0
    update_pairs(geom, s, z, robot_sqs, obstacles, obstacle_poses, closest_points, pairs)
    return taken, capped


def _solve(s: Settings, H, rhs):
    lam, V = np.linalg.eigh(H)
    if lam[0] < s.mu_min:
        lam = lam + (s.mu_min - lam[0])
    return V @ ((V.T @ rhs) / lam)


def _motion_bound(geom, v, reach):
    return np.linalg.norm(v[:2]) + reach * abs(v[2]) + geom.lengths.sum() * abs(v[3]) + geom.lengths[1] * abs(v[4])


def run(geom: Geometry, s: Settings, z0, u_via, s_via, robot_sqs, obstacles, obstacle_poses, closest_points,
        capacity: int = 8192):
    """Integrate eq. 10a-b through the via points, then settle (same algorithm as the C++ run())."""
    z = np.asarray(z0, float).copy()
    u_via = np.asarray(u_via, float)
    s_via = np.asarray(s_via, float)
    pairs = Pairs(len(obstacles))
    reach = geom.reach()
    S, Z, U = [s_via[0]], [z.copy()], [u_via[0].copy()]
    info = {"steps": 0, "settle_steps": 0, "halvings": 0, "min_distance": 1e300, "proxy_substeps": 0, "proxy_capped": 0,
            "stalled": False}
    h_max = 1.0 / s.eta
    obst = (np.array([_shape_of(o) for o in obstacles]).reshape(-1, 3), np.asarray(obstacle_poses))
    args = (robot_sqs, obstacles, obstacle_poses, closest_points, pairs)

    def evaluate(zz, uu, order):
        update_pairs(geom, s, zz, *args)
        return potential(geom, s, zz, uu, pairs, order, obst)

    def flow(zz, ds):  # eq. 10c with z held
        n, c = flow_pairs(geom, s, zz, *args, ds)
        info["proxy_substeps"] += n
        info["proxy_capped"] += c

    if s.proxy_flow:
        init_pairs(geom, s, z, *args)
    else:
        update_pairs(geom, s, z, *args)
    for k in range(len(s_via) - 1):
        ds = s_via[k + 1] - s_via[k]
        if not ds > 0:
            continue
        if info["stalled"]:
            break
        u0 = u_via[k]
        du = (u_via[k + 1] - u0) / ds
        sk, h = 0.0, h_max
        while sk < ds * (1 - 1e-12) and len(S) < capacity:
            h = min(h, ds - sk)
            u = u0 + sk * du
            ev = potential(geom, s, z, u, pairs, 2, obst)
            v = _solve(s, ev["hess"], -(ev["hess_zu"] @ du + s.eta * ev["grad"]))
            hk = h
            bound = _motion_bound(geom, v, reach) * hk
            if bound > s.max_point_step:
                hk *= s.max_point_step / bound
            zn = z + hk * v
            for _ in range(s.max_halvings):
                e0 = evaluate(zn, u + hk * du, 0)
                if e0["min_distance"] >= 0:
                    break
                hk *= 0.5
                zn = z + hk * v
                info["halvings"] += 1
            if not s_via[k] + (sk + hk) > s_via[k] + sk:  # penetrating whatever the step: stalled
                info["stalled"] = True
                break
            z = zn
            if s.proxy_flow:
                flow(z, hk)
            sk += hk
            info["steps"] += 1
            info["min_distance"] = min(info["min_distance"], ev["min_distance"])
            h = min(h_max, 2 * hk)
            S.append(s_via[k] + sk)
            Z.append(z.copy())
            U.append(u0 + sk * du)
    uf = u_via[-1]
    ev = evaluate(z, uf, 2)
    for _ in range(0 if info["stalled"] else s.settle_max_steps):
        if np.linalg.norm(ev["grad"]) <= s.settle_tolerance or len(S) >= capacity:
            break
        v = _solve(s, ev["hess"], -ev["grad"])
        bound = _motion_bound(geom, v, reach)
        t = min(1.0, s.max_point_step / bound) if bound > 0 else 1.0
        accepted = False
        for _ in range(s.max_halvings + 1):
            zn = z + t * v
            en = evaluate(zn, uf, 2)
            if en["min_distance"] >= 0 and en["W"] <= ev["W"] + 1e-12 * (1 + abs(ev["W"])):
                accepted = True
                break
            t *= 0.5
            info["halvings"] += 1
        if not accepted:
            ev = evaluate(z, uf, 2)
            break
        z, ev = zn, en
        if s.proxy_flow:
            flow(z, t / s.eta)
            ev = evaluate(z, uf, 2)
        info["settle_steps"] += 1
        info["min_distance"] = min(info["min_distance"], ev["min_distance"])
        S.append(1.0)
        Z.append(z.copy())
        U.append(uf.copy())
    info["final_gradient"] = float(np.linalg.norm(ev["grad"]))
    info["samples"] = len(S)
    info["status"] = "solved" if info["final_gradient"] <= s.settle_tolerance and not info["stalled"] else "iteration_limit"
    return np.array(S), np.array(Z), np.array(U), info
