"""Superquadrics (paper eq. 3-4, 14) backed by the C++ kernels.

``Superquadric(a, eps)`` is 2D for two semi-axes and one exponent, 3D for three semi-axes and
two exponents. Every method accepts one point ``(d,)`` or many ``(N, d)``; a ``pose`` is a
homogeneous transform (3x3 in 2D, 4x4 in 3D) mapping the SQ's frame to the world, and when it is
given, points and results are in the world frame.

The same class and functions, with the same signatures, exist in
:mod:`sqam_tools.reference.geometry` (pure numpy).
"""
from __future__ import annotations

import math

import numpy as np

from . import _core
from .poses import pose2, pose3  # noqa: F401  (re-exported)

EPS_MIN = _core.EPS_MIN
EPS_MAX = _core.EPS_MAX


def _shape_args(a, eps):
    a = np.asarray(a, dtype=float).reshape(-1)
    eps = np.atleast_1d(np.asarray(eps, dtype=float)).reshape(-1)
    if a.size == 2 and eps.size == 1:
        return 2, a, eps
    if a.size == 3 and eps.size == 2:
        return 3, a, eps
    raise ValueError(
        f"Superquadric: a has {a.size} entries and eps has {eps.size}; "
        "expected 2 semi-axes + 1 exponent (2D) or 3 semi-axes + 2 exponents (3D)"
    )


class Superquadric:
    """A 2D (a1, a2, eps) or 3D (a1, a2, a3, eps1, eps2) superquadric."""

    def __init__(self, a, eps):
        self.dim, a, eps = _shape_args(a, eps)
        if self.dim == 2:
            self._impl = _core.Superquadric2(a, float(eps[0]))
        else:
            self._impl = _core.Superquadric3(a, float(eps[0]), float(eps[1]))
        self.a = a.copy()
        self.eps = eps.copy()

    def __repr__(self) -> str:
        return f"Superquadric(a={self.a.tolist()}, eps={self.eps.tolist()})"

    @property
    def core(self):
        """The bound C++ shape (``_core.Superquadric2`` / ``_core.Superquadric3``) that the C++
        entry points taking shapes (proximity, clearance, the controller's obstacles) accept."""
        return self._impl

    # -- inside-outside function and its log form ---------------------------------------
    def F(self, points, pose=None):
        """Inside-outside function (eq. 3): < 0 inside, 0 on the surface, > 0 outside."""
        return self._impl.eval(points, 0, pose)[2]

    def G(self, points, pose=None):
        """G = F + 1."""
        return self._impl.eval(points, 0, pose)[1]

    def h(self, points, pose=None):
        """h = ln G (eq. 14): finite for every finite point."""
        return self._impl.eval(points, 0, pose)[0]

    def grad(self, points, pose=None, of: str = "F"):
        """Gradient of F, G or h with respect to the point (world frame if posed)."""
        h, G, F, g, _ = self._impl.eval(points, 1, pose)
        if of == "h":
            return g
        if of in ("F", "G"):
            return np.asarray(G)[..., None] * g
        raise ValueError(f"of: expected 'F', 'G' or 'h', got {of!r}")

    def hess(self, points, pose=None, of: str = "F"):
        """Hessian of F, G or h with respect to the point (world frame if posed)."""
        h, G, F, g, H = self._impl.eval(points, 2, pose)
        if of == "h":
            return H
        if of in ("F", "G"):
            return np.asarray(G)[..., None, None] * (H + g[..., :, None] * g[..., None, :])
        raise ValueError(f"of: expected 'F', 'G' or 'h', got {of!r}")

    def eval(self, points, order: int = 2, pose=None):
        """(h, G, F, grad_h, hess_h) in one call."""
        return self._impl.eval(points, order, pose)

    # -- surface ----------------------------------------------------------------------
    def surface(self, gamma, pose=None):
        """Surface point p(gamma) of eq. 4 (signed powers; a2 erratum applied)."""
        g = np.asarray(gamma, dtype=float)
        if self.dim == 2:
            g = g.reshape(-1, 1) if g.ndim >= 1 else g.reshape(1)
        out = self._impl.surface(g, pose)  # the C++ side validates the pose
        if self.dim == 2 and np.ndim(gamma) == 0:
            out = out.reshape(2)
        return out

    def surface_jacobian(self, gamma):
        """d p / d gamma: (d,) in 2D, (3, 2) in 3D (per row)."""
        g = np.asarray(gamma, dtype=float)
        if self.dim == 2:
            out = self._impl.surface_derivative(g.reshape(-1, 1) if g.ndim >= 1 else g.reshape(1))
            return out.reshape(2) if g.ndim == 0 else out
        out = self._impl.surface_derivative(g)
        return out.reshape(out.shape[:-1] + (3, 2))

    def surface_radial(self, directions, pose=None):
        """Smooth surface point along each direction (SQ frame): d * G(d)^(-eps1/2)."""
        return self._impl.surface_radial(directions, pose)

    def gamma_of(self, points):
        """eq. 4 parameters of surface points (SQ frame)."""
        out = self._impl.gamma_of(points)
        if self.dim == 2:
            return out[..., 0]
        return out

    def normal(self, points, pose=None):
        """Unit outward normal (world frame if posed)."""
        return self._impl.normal(points, pose)

    def support(self, directions, pose=None):
        """Support function: (max over the SQ of v . x, a maximizer) for each direction v
        (world frame when posed). Closed form: the dual (nested l_q) norm of the gauge."""
        return self._impl.support(directions, pose)


def _check_pair(sq_a, sq_b):
    for name, sq in (("sq_a", sq_a), ("sq_b", sq_b)):
        if not isinstance(sq, Superquadric):
            raise TypeError(f"{name}: expected sqam_tools.Superquadric, got {type(sq).__name__}")
    if sq_a.dim != sq_b.dim:
        raise ValueError(f"sq_a is {sq_a.dim}D but sq_b is {sq_b.dim}D")


def closest_points(sq_a, pose_a, sq_b, pose_b, warm_start=None, max_iterations: int = 40, tolerance: float = 1e-12):
    """Closest points between two posed SQs.

    Returns an object with ``distance`` (negative = -penetration when intersecting),
    ``point_a``, ``point_b``, ``normal``, ``penetration``, ``status`` (``solved``,
    ``iteration_limit`` or ``intersecting``), ``iterations`` and ``warm_start`` (pass it back
    as ``warm_start=`` on the next call).
    """
    _check_pair(sq_a, sq_b)
    return _core.closest_points(sq_a.core, pose_a, sq_b.core, pose_b, warm_start, max_iterations, tolerance)


def critical_proxy(sq_a, pose_a, sq_b, pose_b, warm_start=None, max_iterations: int = 40, tolerance: float = 1e-12):
    """The point of SQ a's surface that minimizes G of SQ b, with its h value (eq. 13-14)."""
    _check_pair(sq_a, sq_b)
    return _core.critical_proxy(sq_a.core, pose_a, sq_b.core, pose_b, warm_start, max_iterations, tolerance)


class BatchResult:
    """Results of a ``*_many`` call: one numpy array per field, row i for pair i.

    ``status`` is an array of status names (``solved``, ``intersecting``, ``iteration_limit``,
    ...); ``status_code`` the raw int8 codes; ``warm_start`` feeds the next call's ``warm_start=``.
    """

    _NAMES = np.array(_core.STATUS_NAMES)

    def __init__(self, fields: dict):
        self.status_code = fields.pop("status")
        self.__dict__.update(fields)

    @property
    def status(self):
        return self._NAMES[self.status_code]

    def __len__(self) -> int:
        return len(self.status_code)


def closest_points_many(sq_a, poses_a, sq_b, poses_b, warm_start=None, max_iterations: int = 40,
                        tolerance: float = 1e-12):
    """:func:`closest_points` for N pairs in one call.

    ``poses_a`` / ``poses_b``: (N, d+1, d+1) homogeneous poses, or one (d+1, d+1) pose shared by
    every pair. ``warm_start``: ``(dir_a, dir_b)`` of shape (N, d) from a previous call's
    ``.warm_start`` (a zero row = cold start for that pair). Returns a :class:`BatchResult` with
    ``distance``, ``penetration`` (N,), ``point_a``, ``point_b``, ``normal`` (N, d), ``status``,
    ``iterations`` and ``warm_start``.
    """
    _check_pair(sq_a, sq_b)
    return BatchResult(_core.closest_points_many(sq_a.core, poses_a, sq_b.core, poses_b, warm_start,
                                                 max_iterations, tolerance))


def critical_proxy_many(sq_a, poses_a, sq_b, poses_b, warm_start=None, max_iterations: int = 40,
                        tolerance: float = 1e-12):
    """:func:`critical_proxy` for N pairs in one call (poses and warm starts as in
    :func:`closest_points_many`; ``warm_start`` is an (N, d) array of ``point_local`` rows).
    Returns a :class:`BatchResult` with ``h``, ``h_lower`` (N,), ``point``, ``point_local``, ``point_in_b``
    (N, d), ``status``, ``iterations`` and ``warm_start``."""
    _check_pair(sq_a, sq_b)
    return BatchResult(_core.critical_proxy_many(sq_a.core, poses_a, sq_b.core, poses_b, warm_start,
                                                 max_iterations, tolerance))



def set_clearance(shapes_a, poses_a, obstacles, exact_below: float = math.inf) -> dict:
    """The smallest distance between a set of 3D SQs `shapes_a` at poses_a (K, len(shapes_a), 4, 4)
    (one frame per row) and the fixed posed SQs `obstacles` [(Superquadric, 4x4)], per frame: C++
    set_clearance (proximity.hpp), branch and bound on the boxes' separations, closest_points on the
    pairs that can be the closest. Pairs whose lower bound exceeds `exact_below` are not solved, so a
    distance is exact where <= exact_below (always, by default) and a lower bound above it.
    Returns a dict of distance (K,), pair (K, 2; -1 where a culled bound is the value), point_a,
    point_b (K, 3) and exact (K,: False if a solved pair stopped at its iteration limit)."""
    for sq in list(shapes_a) + [sq for sq, _ in obstacles]:
        if sq.dim != 3:
            raise ValueError("set_clearance: 3D superquadrics only")
    return _core.set_clearance([sq.core for sq in shapes_a], np.asarray(poses_a, float),
                               [(sq.core, np.asarray(T, float)) for sq, T in obstacles], float(exact_below))


def _cover_scale(eps, pieces, a_long: float) -> float:
    """The factor lambda >= 1 by which pieces of an SQ split along its local x-axis must scale
    their two other semi-axes so that their union contains the SQ (semi-axis a_long along x;
    `pieces`: [(centre x, half-length)]). With X = (x/a)^(2/eps2), Y = (y/b)^(2/eps2), p =
    eps2/eps1 and Z = (z/c)^(2/eps1), a point is inside when (X + Y)^p + Z <= 1 (eq. 3); the worst
    points have Z = 1 - (X + Y)^p. A piece scaled by lambda holds it when
    (X_m + Y lambda^(-2/eps2))^p + Z lambda^(-2/eps1) <= 1. Bisection on lambda over a grid of
    (x, Y), the grid's resolution covered by a 1e-3 safety factor (the cover is tested on random
    points, test_barrier_pieces.py)."""
    e1, e2 = float(eps[0]), float(eps[1])
    p = e2 / e1
    x = np.linspace(0.0, a_long, max(401, math.ceil(200.0 * a_long / min(L for _, L in pieces)) + 1))  # 200 per piece
    X = (x / a_long) ** (2.0 / e2)
    Xm = np.min([np.where(np.abs(x - c) <= L * (1.0 + 1e-12), np.minimum(np.abs(x - c) / L, 1.0) ** (2.0 / e2), np.inf)
                 for c, L in pieces], axis=0)  # the best piece at each x: X_m is all that differs between them
    Y = np.linspace(0.0, 1.0, 201)[None, :] * (1.0 - X[:, None])   # (x, Y) with X + Y <= 1
    Z = np.clip(1.0 - (X[:, None] + Y) ** p, 0.0, None)

    def worst(lam):
        return float(np.max((Xm[:, None] + Y * lam ** (-2.0 / e2)) ** p + Z * lam ** (-2.0 / e1)))

    lo, hi = 1.0, 1.5
    if worst(lo) <= 1.0:
        return 1.0
    if worst(hi) > 1.0:
        raise ValueError("barrier_pieces: the pieces do not overlap enough to cover the SQ")
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if worst(mid) <= 1.0 else (mid, hi)
    return hi * (1.0 + 1e-3)


#: barrier_pieces splits only SQs whose horizontal section is box-like (eps2 at most this): the
#: ghost standoff below comes from the section's corners; a round section has none.
BOX_EPS_MAX = 0.5


def barrier_pieces(a, eps, max_aspect: float, overlap: float = 0.5) -> list[tuple[np.ndarray, np.ndarray]]:
    """A 3D SQ as the controller's barrier sees it: itself when the ratio of its horizontal
    semi-axes is at most `max_aspect` or its section is round (eps2 > BOX_EPS_MAX); else three SQs
    along its long horizontal axis whose union contains it: two end pieces of half-length
    max_aspect * (short semi-axis) that keep its ends, and a middle piece reaching `overlap` of
    an end piece's half-length into each (two end pieces only when those meet), with the other
    two semi-axes scaled by :func:`_cover_scale` (about 1 % for eps = 0.1). Why: the robust
    margin sigma is proportional to |grad h| (MATH.md 11), and near an end of a long SQ the
    short axis's steep gradient meets level sets of h that are the SQ scaled (h = ln G), so
    there the barrier's standoff h >= sigma / alpha^2 reaches about (aspect x the metric
    standoff) out along the long axis, into a gap beside the end (docs/controller.md "Elongated
    obstacles"). Returns [(semi-axes (3,), centre (3,) in the SQ's frame)]; the pieces keep its
    exponents and orientation."""
    a = np.asarray(a, float).reshape(3)
    if isinstance(max_aspect, bool) or not isinstance(max_aspect, (int, float)) or not max_aspect >= 1.0:
        raise ValueError(f"barrier_pieces: max_aspect = {max_aspect!r} must be a number >= 1 (inf: never split)")
    i = 0 if a[0] >= a[1] else 1
    a_l, a_s = float(a[i]), float(a[1 - i])
    if a_l <= max_aspect * a_s or float(eps[1]) > BOX_EPS_MAX:  # short, or a round section (no corners)
        return [(a.copy(), np.zeros(3))]
    L_e = max_aspect * a_s
    if 2.0 * L_e * (1.0 - overlap / 2.0) >= a_l:      # two pieces meet: halves with the overlap
        L_e = 0.5 * a_l * (1.0 + overlap / 2.0)
        pieces = [(a_l - L_e, L_e), (-(a_l - L_e), L_e)]
    else:
        L_m = a_l - 2.0 * L_e + overlap * L_e
        pieces = [(a_l - L_e, L_e), (-(a_l - L_e), L_e), (0.0, L_m)]
    lam = _cover_scale(eps, [(abs(c), L) for c, L in pieces] + [(-abs(c), L) for c, L in pieces], a_l)
    out = []
    for c, L in pieces:
        ap = a * lam
        ap[i] = L
        centre = np.zeros(3)
        centre[i] = c
        out.append((ap, centre))
    return out
