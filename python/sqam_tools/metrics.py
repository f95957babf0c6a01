"""Planner metrics (paper Table 1), one implementation for every method (docs/planner.md).

* ``planning_time_s``: wall clock of the planner call (measured by the caller).
* ``min_distance_m``: signed distance between every robot SQ and every obstacle SQ along the
  path, minimized over samples and pairs, computed independently of any planner's proxies:
  each 2D SQ boundary is polygonized (``n_boundary`` points, equal arc length), a point is
  inside an SQ when its inside-outside function F < 0 (log space), the distance of two
  disjoint bodies is the smallest point-to-point distance of their boundaries; when a point of
  one boundary lies inside the other body the distance is negative: minus the largest distance
  from such a point to the other boundary. The path is resampled to ``n_samples`` uniform
  values of s (body poses interpolated through z_sys); pairs whose bounding circles are further
  apart than ``near`` are not polygonized (their distance is > ``near``).
* ``arc_length_m``: length of the end-effector's planar path (sum of segment lengths).
* ``jerkiness``: mean over uniform time t = s T_d in [0, T_d] (201 samples) of
  |d^3 p_EEF / dt^3|^2, third finite differences of the planar end-effector position resampled
  to uniform s [m^2/s^6] (T_d = the scenario's duration, 30 s in Table 2).
* ``reached``: final end-effector within ``pos_tol`` (1 cm) of the target position and
  ``heading_tol`` (0.05 rad) of the target heading.
"""
from __future__ import annotations

import functools

import numpy as np

POS_TOL = 0.01        # [m]
HEADING_TOL = 0.05    # [rad]

DEFINITIONS = {
    "planning_time_s": "wall-clock time of the planner call (global Voronoi + local equilibrium-manifold planner) [s]",
    "min_distance_m": "min over uniform-s resampled poses and (robot SQ, obstacle SQ) pairs of the signed distance of "
                      "polygonized 2D SQ boundaries (negative = penetration depth), independent of the planner's proxies [m]",
    "arc_length_m": "length of the end-effector's planar path [m]",
    "jerkiness": "mean over uniform t = s T_d of |d^3 p_EEF/dt^3|^2 (third finite differences of the planar "
                 "end-effector position resampled to 201 uniform s) [m^2/s^6]",
    "reached": f"final end-effector within {POS_TOL} m and {HEADING_TOL} rad of the target",
}


def _log_g(shape, x):
    """ln(F + 1) of 2D SQs at local points x (..., 2), log space (no overflow at eps = 0.1)."""
    a1, a2, eps = shape
    p = 2.0 / eps
    l1 = p * np.log(np.maximum(np.abs(x[..., 0]) / a1, 1e-100))
    l2 = p * np.log(np.maximum(np.abs(x[..., 1]) / a2, 1e-100))
    m = np.maximum(l1, l2)
    return m + np.log(np.exp(l1 - m) + np.exp(l2 - m))


def boundary(shape, n: int = 256) -> np.ndarray:
    """(n, 2) boundary points of a 2D SQ (a1, a2, eps) in its frame, equally spaced in arc length."""
    return _boundary(tuple(float(v) for v in shape), int(n)).copy()


@functools.lru_cache(maxsize=256)
def _boundary(shape, n):
    t = np.linspace(-np.pi, np.pi, 8 * n, endpoint=False)
    d = np.c_[np.cos(t), np.sin(t)]
    r = d * np.exp(-0.5 * shape[2] * _log_g(shape, d))[:, None]
    seg = np.linalg.norm(np.diff(np.vstack([r, r[:1]]), axis=0), axis=1)
    c = np.r_[0.0, np.cumsum(seg)]
    q = np.linspace(0.0, c[-1], n, endpoint=False)
    rr = np.vstack([r, r[:1]])
    return np.c_[np.interp(q, c, rr[:, 0]), np.interp(q, c, rr[:, 1])]


def boundaries(shapes, n: int) -> np.ndarray:
    """(K, n, 2) boundary points of K 2D SQs, each as :func:`boundary` (the same elementwise
    operations on a (K, 8 n) grid, the arc-length interpolation row by row: the same values)."""
    sh = np.asarray(shapes, float).reshape(-1, 3)
    K, n = len(sh), int(n)
    t = np.linspace(-np.pi, np.pi, 8 * n, endpoint=False)
    d = np.c_[np.cos(t), np.sin(t)]
    p = (2.0 / sh[:, 2])[:, None]
    l1 = p * np.log(np.maximum(np.abs(d[None, :, 0]) / sh[:, 0, None], 1e-100))
    l2 = p * np.log(np.maximum(np.abs(d[None, :, 1]) / sh[:, 1, None], 1e-100))
    m = np.maximum(l1, l2)
    lg = m + np.log(np.exp(l1 - m) + np.exp(l2 - m))
    r = d[None] * np.exp(-0.5 * sh[:, 2, None] * lg)[:, :, None]
    rr = np.concatenate([r, r[:, :1]], axis=1)
    seg = np.linalg.norm(np.diff(rr, axis=1), axis=2)
    out = np.empty((K, n, 2))
    # the rows' running sums and sample points at once (a cumsum along a row adds in the order of
    # the 1D cumsum; linspace with an array stop: arange(n) * (stop / n) + 0, as for each row)
    C = np.concatenate([np.zeros((K, 1)), np.cumsum(seg, axis=1)], axis=1)
    Q = np.linspace(0.0, C[:, -1], n, endpoint=False, axis=1)
    for k in range(K):
        c, q = C[k], Q[k]
        out[k, :, 0], out[k, :, 1] = np.interp(q, c, rr[k, :, 0]), np.interp(q, c, rr[k, :, 1])
    return out


def _to_world(T, pts):
    return pts @ T[:2, :2].T + T[:2, 2]


def _to_local(T, pts):
    return (pts - T[:2, 2]) @ T[:2, :2]


def pair_distance(shape_a, pose_a, shape_b, pose_b, n: int = 256, _cache=None) -> float:
    """Signed distance of two posed 2D SQs from polygonized boundaries (see module docstring)."""
    ba = _cache[0] if _cache else boundary(shape_a, n)
    bb = _cache[1] if _cache else boundary(shape_b, n)
    A, B = _to_world(pose_a, ba), _to_world(pose_b, bb)
    D = np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2)
    a_in_b = _log_g(shape_b, _to_local(pose_b, A)) < 0
    b_in_a = _log_g(shape_a, _to_local(pose_a, B)) < 0
    if a_in_b.any() or b_in_a.any():
        depth = 0.0
        if a_in_b.any():
            depth = max(depth, D[a_in_b].min(axis=1).max())
        if b_in_a.any():
            depth = max(depth, D[:, b_in_a].min(axis=0).max())
        return -float(depth)
    return float(D.min())


def _pair_distances(shape_a, poses_a, bnd_a, shape_b, pose_b, bnd_b, chunk: int = 64):
    """Signed distances of body A at many poses (K, 3, 3) to body B at one pose (K,).

    The same polygon computation as :func:`pair_distance`, with the nearest-neighbour distances
    of A's boundary points to B's (fixed) boundary from one k-d tree (exact Euclidean nearest
    neighbours, so the result equals the all-pairs minimum); the reverse direction (B's points
    inside A) is needed only for the few penetrating poses and is computed all-pairs there.
    """
    from scipy.spatial import cKDTree

    Bw = _to_world(pose_b, bnd_b)                       # (n, 2)
    tree = cKDTree(Bw)
    out = np.empty(len(poses_a))
    for c in range(0, len(poses_a), chunk):
        P = poses_a[c:c + chunk]
        k = len(P)
        Aw = np.einsum("kab,nb->kna", P[:, :2, :2], bnd_a) + P[:, None, :2, 2]   # (k, n, 2)
        dA = tree.query(Aw.reshape(-1, 2))[0].reshape(k, -1)                   # nearest B point of each A point
        a_in_b = _log_g(shape_b, _to_local(pose_b, Aw)) < 0                    # (k, nA)
        Bl = np.einsum("kab,kna->knb", P[:, :2, :2], Bw[None] - P[:, None, :2, 2])  # B in A's frames: R^T (x - t)
        b_in_a = _log_g(shape_a, Bl) < 0                                       # (k, nB)
        res = dA.min(axis=1)
        da = np.where(a_in_b, dA, 0.0).max(axis=1)
        for r in np.nonzero(a_in_b.any(axis=1) | b_in_a.any(axis=1))[0]:
            db = 0.0
            if b_in_a[r].any():
                Din = np.linalg.norm(Aw[r][:, None, :] - Bw[b_in_a[r]][None, :, :], axis=2)
                db = float(Din.min(axis=0).max())
            res[r] = -max(float(da[r]), db)
        out[c:c + k] = res
    return out


def signed_distances(body_poses, body_shapes, obstacle_poses, obstacle_shapes, n_boundary: int = 128, near: float = 0.3):
    """(N, 8, m) signed distances; pairs beyond the bounding-circle test get their lower bound."""
    body_poses = np.asarray(body_poses, float)
    obstacle_poses = np.asarray(obstacle_poses, float)
    rb = np.hypot(np.asarray(body_shapes)[:, 0], np.asarray(body_shapes)[:, 1])
    ro = np.hypot(np.asarray(obstacle_shapes)[:, 0], np.asarray(obstacle_shapes)[:, 1])
    lb = (np.linalg.norm(body_poses[:, :, None, :2, 2] - obstacle_poses[None, None, :, :2, 2], axis=3)
          - rb[None, :, None] - ro[None, None, :])
    out = lb.copy()
    bnd_b = [boundary(s, n_boundary) for s in body_shapes]
    bnd_o = [boundary(s, n_boundary) for s in obstacle_shapes]
    for i in range(len(body_shapes)):
        for j in range(len(obstacle_shapes)):
            ks = np.nonzero(lb[:, i, j] < near)[0]
            if ks.size:
                out[ks, i, j] = _pair_distances(body_shapes[i], body_poses[ks, i], bnd_b[i], obstacle_shapes[j],
                                                obstacle_poses[j], bnd_o[j])
    return out


def resample_uniform(s, values, n: int):
    """values (N, ...) at non-decreasing s resampled to n uniform s in [s0, s_end] (linear)."""
    s = np.asarray(s, float)
    v = np.asarray(values, float).reshape(len(s), -1)
    # strictly increasing abscissae for interp: drop repeated s (keep the last value)
    keep = np.r_[np.diff(s) > 0, True]
    s, v = s[keep], v[keep]
    su = np.linspace(s[0], s[-1], n)
    out = np.stack([np.interp(su, s, v[:, c]) for c in range(v.shape[1])], axis=1)
    return su, out.reshape((n,) + np.asarray(values).shape[1:])


def arc_length(eef) -> float:
    e = np.asarray(eef, float)[:, :2]
    return float(np.linalg.norm(np.diff(e, axis=0), axis=1).sum())


def jerkiness(s, eef, duration: float, n: int = 201) -> float:
    su, p = resample_uniform(s, np.asarray(eef, float)[:, :2], n)
    h = (su[1] - su[0]) * duration
    if h <= 0:
        return 0.0
    j = np.diff(p, 3, axis=0) / h**3
    return float(np.mean(np.sum(j * j, axis=1)))


def reached(eef_final, target, pos_tol: float = POS_TOL, heading_tol: float = HEADING_TOL):
    e, t = np.asarray(eef_final, float), np.asarray(target, float)
    dp = float(np.linalg.norm(e[:2] - t[:2]))
    dh = float(abs(np.remainder(e[2] - t[2] + np.pi, 2 * np.pi) - np.pi))
    return bool(dp <= pos_tol and dh <= heading_tol), dp, dh


def compute(s, eef, body_poses_fn, body_shapes, obstacle_poses, obstacle_shapes, target, planning_time_s,
            duration: float, n_samples: int = 400, n_boundary: int = 128) -> dict:
    """All Table-1 metrics. body_poses_fn(s_uniform) -> (n, 8, 3, 3) body poses at those s."""
    su = np.linspace(float(np.min(s)), float(np.max(s)), n_samples)
    D = signed_distances(body_poses_fn(su), body_shapes, obstacle_poses, obstacle_shapes, n_boundary)
    ok, dp, dh = reached(np.asarray(eef)[-1], target)
    none = D.size == 0  # no obstacle in the plane: min distance inf, pair -1
    if none:
        D = np.full((len(su), 1, 1), np.inf)
    k, i, j = np.unravel_index(int(np.argmin(D)), D.shape)
    if none:
        i = j = -1
    return {
        "planning_time_s": float(planning_time_s),
        "min_distance_m": float(D.min()),
        "min_distance_at": {"s": float(su[k]), "robot_sq": int(i), "obstacle": int(j)},
        "arc_length_m": arc_length(eef),
        "jerkiness": jerkiness(s, eef, duration),
        "reached": ok,
        "final_position_error_m": dp,
        "final_heading_error_rad": dh,
    }
