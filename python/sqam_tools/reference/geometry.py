"""Pure-numpy reference of sqam's superquadric kernels and proximity routines.

Same class, functions, signatures and result attributes as :mod:`sqam_tools.geometry` (which
binds the C++ core); pytest compares the two on every run, so the formulas here follow
cpp/src/superquadric.cpp and cpp/src/proximity.cpp line by line (log-space kernels, radial map,
tangent-plane Newton with a Levenberg shift and backtracking). Readable first: the kernels are
vectorized over (N, d) rows, the proximity solvers are plain Python loops.

Paper equations: eq. 3 (F), eq. 4 (surface point, a2 erratum applied), eq. 13-14 (proxy, h).
Differences from the C++ are limited to rounding (numpy's exp/log and matrix products may round
differently from libm/Eigen in the last bit). Status values are plain strings: "solved",
"iteration_limit", "intersecting".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

EPS_MIN = 0.1  #: smallest supported shape exponent [-]
EPS_MAX = 2.0  #: largest supported shape exponent [-] (convexity limit)
AXIS_FLOOR = 1e-100  #: floor on |x_k|/a_k inside the log-space kernels
_LOG_MAX = 709.0  # exp() overflows beyond ~709.78
_DBL_MAX = float(np.finfo(float).max)

_ERR_TEXT = {
    "invalid_semi_axis": "; semi-axes must be finite and > 0",
    "invalid_exponent": f"; supported range is [{EPS_MIN:g}, {EPS_MAX:g}]",
}


def _invalid(context, field_name, index, value, code):
    """ValueError worded like the C++ bindings' raise_if()."""
    idx = f"[{index}]" if index is not None and index >= 0 else ""
    return ValueError(f"{context}: {field_name}{idx} = {value:g} is invalid ({code}){_ERR_TEXT.get(code, '')}")


# ----------------------------------------------------------------------------------- poses
def pose2(x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """3x3 homogeneous planar pose (the reference's own; test_geometry compares it with sqam_tools.pose2)."""
    T = np.eye(3)
    T[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    T[:2, 2] = x, y
    return T


def pose3(position=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 homogeneous pose from a position and ZYX Euler angles: R = Rz(yaw) Ry(pitch) Rx(roll),
    built as the product of the three elementary rotations."""
    T = np.eye(4)
    for axis, angle in ((2, rpy[2]), (1, rpy[1]), (0, rpy[0])):
        E = np.eye(3)
        i, j = [k for k in range(3) if k != axis]
        c, s = math.cos(angle), math.sin(angle)
        E[i, i], E[j, j] = c, c
        E[i, j], E[j, i] = (-s, s) if axis != 1 else (s, -s)
        T[:3, :3] = T[:3, :3] @ E
    T[:3, 3] = position
    return T


def _float_array(obj, name):
    try:
        return np.asarray(obj, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected an array of floats") from None


def _pose_from(obj, d, name):
    """(R, t) of a homogeneous pose, validated like the C++ bindings (None = identity)."""
    if obj is None:
        return np.eye(d), np.zeros(d)
    T = _float_array(obj, name)
    if T.shape != (d + 1, d + 1):
        raise ValueError(f"{name}: expected a {d + 1}x{d + 1} homogeneous pose, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name}: pose contains NaN or Inf")
    last = np.zeros(d + 1)
    last[d] = 1.0
    if np.max(np.abs(T[d] - last)) > 1e-12:
        row = ", ".join(["0"] * d + ["1"])
        raise ValueError(f"{name}: last row of a {d + 1}x{d + 1} homogeneous pose must be [{row}]")
    R, t = T[:d, :d].copy(), T[:d, d].copy()
    orth = float(np.max(np.abs(R.T @ R - np.eye(d))))
    if orth > 1e-9:
        raise _invalid(name, "pose.R (orthonormality error)", -1, orth, "invalid_pose")
    det = float(np.linalg.det(R))
    if det < 0.0:
        raise _invalid(name, "pose.R (determinant)", -1, det, "invalid_pose")
    return R, t


def _rows(obj, d, name):
    """(N, d) float rows of a (d,) or (N, d) input, and whether it was a single row."""
    x = _float_array(obj, name)
    if x.ndim == 1 and x.shape[0] == d:
        rows, single = x.reshape(1, d), True
    elif x.ndim == 2 and x.shape[1] == d:
        rows, single = x, False
    else:
        raise ValueError(f"{name}: expected shape ({d},) or (N, {d}), got {tuple(x.shape)}")
    bad = np.flatnonzero(~np.isfinite(rows.reshape(-1)))
    if bad.size:
        raise ValueError(f"{name}: entry {bad[0]} is not finite ({rows.reshape(-1)[bad[0]]})")
    return rows, single


def _vec(obj, d, name):
    rows, single = _rows(obj, d, name)
    if not single:
        raise ValueError(f"{name}: expected shape ({d},), got {rows.shape}")
    return rows[0].copy()


# --------------------------------------------------------------------------- log-space kernels
def _lse2(t0, t1):
    """Max-shifted log-sum-exp of two terms and the two softmax weights."""
    first = t0 >= t1
    hi = np.where(first, t0, t1)
    lo = np.where(first, t1, t0)
    r = np.exp(lo - hi)
    inv = 1.0 / (1.0 + r)
    return hi + np.log1p(r), np.where(first, inv, r * inv), np.where(first, r * inv, inv)


def _fill_values(h):
    """G = exp(h), F = expm1(h), saturated at the largest double past h = 709."""
    big = h > _LOG_MAX
    hc = np.where(big, 0.0, h)
    return np.where(big, _DBL_MAX, np.exp(hc)), np.where(big, _DBL_MAX, np.expm1(hc))


def _diag_factor(w, w_other, t, u, p2):
    """w-weighted diagonal factor s2p1 w + p2 (1 - w) - 1 without cancellation, from
    t = s2p1 - p2 and u = s2p1 - 1 (computed cancellation-free by the caller)."""
    return np.where(w <= w_other, (p2 - 1.0) + w * t, u - w_other * t)


def _sgn(v):
    """sign(v) with +0 for both zeros, like the C++ sgn() (np.sign(-0.0) is -0.0)."""
    return np.sign(v) + 0.0


def _spow(c, e):
    """Signed power sign(c) |c|^e."""
    return _sgn(c) * np.abs(c) ** e


def _dspow_abs(c, e):
    """e |c|^(e-1) with |c| floored at 1e-300."""
    return e * np.maximum(np.abs(c), 1e-300) ** (e - 1.0)


def _normalized(v):
    """Eigen's normalized(): v / |v|, or v itself when |v|^2 is 0."""
    sq = np.sum(v * v, axis=-1, keepdims=True)
    safe = np.where(sq > 0.0, sq, 1.0)
    return np.where(sq > 0.0, v / np.sqrt(safe), v)


def _dual_exponent(eps):
    """q with 1/p + 1/q = 1 for p = 2/eps (inf at eps = 2)."""
    return math.inf if eps >= 2.0 else 2.0 / (2.0 - eps)


def _lq_norm(y, q):
    """Row-wise ||y||_q of y >= 0 (N, k) and the maximizer w of y . w over the unit l_p ball:
    w_k = (y_k / ||y||_q)^(q - 1) (ties at q = inf share the weight)."""
    m = np.max(y, axis=1)
    zero = ~(m > 0.0)  # a zero row: value 0, weights 0
    t = np.where(zero[:, None], 0.0, y / np.where(zero, 1.0, m)[:, None])
    t[zero, 0] = 1.0  # placeholder so every row has a largest entry 1; zeroed below
    if math.isinf(q):
        top = (t == 1.0).astype(float)
        w = top / np.sum(top, axis=1, keepdims=True)
        return m, np.where(zero[:, None], 0.0, w)
    with np.errstate(divide="ignore"):
        lt = np.where(t > 0.0, np.log(np.where(t > 0.0, t, 1.0)), -np.inf)
    lnorm = np.log(np.sum(np.exp(q * lt), axis=1)) / q  # ln ||t||_q (>= 0)
    w = np.exp((q - 1.0) * (lt - lnorm[:, None]))
    return np.where(zero, 0.0, m * np.exp(lnorm)), np.where(zero[:, None], 0.0, w)


class Superquadric:
    """A 2D (a1, a2, eps) or 3D (a1, a2, a3, eps1, eps2) superquadric (numpy reference)."""

    def __init__(self, a, eps):
        a = np.asarray(a, dtype=float).reshape(-1)
        eps = np.atleast_1d(np.asarray(eps, dtype=float)).reshape(-1)
        if a.size == 2 and eps.size == 1:
            self.dim = 2
        elif a.size == 3 and eps.size == 2:
            self.dim = 3
        else:
            raise ValueError(
                f"Superquadric: a has {a.size} entries and eps has {eps.size}; "
                "expected 2 semi-axes + 1 exponent (2D) or 3 semi-axes + 2 exponents (3D)"
            )
        context = f"Superquadric{self.dim}"
        for k in range(self.dim):
            if not (math.isfinite(a[k]) and a[k] > 0.0):
                raise _invalid(context, "a", k, a[k], "invalid_semi_axis")
        for k, e in enumerate(eps):
            if not (math.isfinite(e) and EPS_MIN <= e <= EPS_MAX):
                raise _invalid(context, "eps", k if self.dim == 3 else -1, e, "invalid_exponent")
        self.a = a.copy()
        self.eps = eps.copy()
        self._inv_a = 1.0 / a
        if self.dim == 2:
            self._p = 2.0 / eps[0]
        else:
            self._p1, self._p2, self._ratio = 2.0 / eps[0], 2.0 / eps[1], eps[1] / eps[0]

    def __repr__(self) -> str:
        return f"Superquadric(a={self.a.tolist()}, eps={self.eps.tolist()})"

    @property
    def gauge_exponent(self) -> float:
        """N = G^(gauge_exponent) is homogeneous of degree 1."""
        return 0.5 * float(self.eps[0])

    @property
    def max_semi_axis(self) -> float:
        return float(np.max(self.a))

    # -- kernels on local rows (N, d), no validation -----------------------------------
    def _eval_local(self, x, order):
        if self.dim == 2:
            return self._eval2(x, order)
        return self._eval3(x, order)

    def _eval2(self, x, order):
        p, ia, a = self._p, self._inv_a, self.a
        ux = np.maximum(np.abs(x[:, 0]) * ia[0], AXIS_FLOOR)
        uy = np.maximum(np.abs(x[:, 1]) * ia[1], AXIS_FLOOR)
        h, wu, wv = _lse2(p * np.log(ux), p * np.log(uy))
        G, F = _fill_values(h)
        if order < 1:
            return h, G, F, None, None
        sx, sy = _sgn(x[:, 0]), _sgn(x[:, 1])
        ix, iy = 1.0 / (ux * a[0]), 1.0 / (uy * a[1])  # 1 / floored |x_k|
        g = np.stack([sx * p * wu * ix, sy * p * wv * iy], axis=-1)
        if order < 2:
            return h, G, F, g, None
        H = np.empty((x.shape[0], 2, 2))
        H[:, 0, 0] = p * wu * _diag_factor(wu, wv, -p, -1.0, p) * ix * ix
        H[:, 1, 1] = p * wv * _diag_factor(wv, wu, -p, -1.0, p) * iy * iy
        H[:, 0, 1] = H[:, 1, 0] = -sx * sy * p * p * wu * wv * ix * iy
        return h, G, F, g, H

    def _eval3(self, x, order):
        p1, p2, ia = self._p1, self._p2, self._inv_a
        u = np.maximum(np.abs(x) * ia, AXIS_FLOOR)
        lnA, wu, wv = _lse2(p2 * np.log(u[:, 0]), p2 * np.log(u[:, 1]))
        h, s1, s2 = _lse2(self._ratio * lnA, p1 * np.log(u[:, 2]))
        G, F = _fill_values(h)
        if order < 1:
            return h, G, F, None, None
        sx, sy, sz = _sgn(x[:, 0]), _sgn(x[:, 1]), _sgn(x[:, 2])
        ix, iy, iz = ia[0] / u[:, 0], ia[1] / u[:, 1], ia[2] / u[:, 2]
        gx, gy, gz = p1 * s1 * wu, p1 * s1 * wv, p1 * s2  # dh / d ln|x_k|
        g = np.stack([sx * gx * ix, sy * gy * iy, sz * gz * iz], axis=-1)
        if order < 2:
            return h, G, F, g, None
        s2p1 = s2 * p1
        # s2 p1 - p2, s2 p1 - 1, s1 p1 - 1 through the smaller of s1, s2 (s1 + s2 = 1); e.g. for
        # eps1 = 2 on the z = 0 plane s1 - 1 is exactly -s2, which 1 - s1 rounds away
        s1_small = s1 <= s2
        t = np.where(s1_small, (p1 - p2) - p1 * s1, s2p1 - p2)
        u_ = np.where(s1_small, (p1 - 1.0) - p1 * s1, s2p1 - 1.0)
        fz = np.where(s1_small, p1 * s1 - 1.0, (p1 - 1.0) - p1 * s2)
        H = np.empty((x.shape[0], 3, 3))
        H[:, 0, 0] = gx * _diag_factor(wu, wv, t, u_, p2) * ix * ix
        H[:, 1, 1] = gy * _diag_factor(wv, wu, t, u_, p2) * iy * iy
        H[:, 2, 2] = gz * fz * iz * iz
        H[:, 0, 1] = H[:, 1, 0] = sx * sy * gx * wv * t * ix * iy
        H[:, 0, 2] = H[:, 2, 0] = -sx * sz * gx * s2p1 * ix * iz
        H[:, 1, 2] = H[:, 2, 1] = -sy * sz * gy * s2p1 * iy * iz
        return h, G, F, g, H

    def _eval_world(self, x, order, R, t):
        h, G, F, g, H = self._eval_local((x - t) @ R, order)
        if g is not None:
            g = g @ R.T
        if H is not None:
            H = R @ H @ R.T
        return h, G, F, g, H

    # -- public API (validated, vectorized) -----------------------------------------------
    def eval(self, points, order: int = 2, pose=None):
        """(h, G, F, grad_h, hess_h); points in the SQ frame, or world frame when posed."""
        if order not in (0, 1, 2):
            raise ValueError("order must be 0, 1 or 2")
        x, single = _rows(points, self.dim, "points")
        if pose is None:
            out = self._eval_local(x, order)
        else:
            R, t = _pose_from(pose, self.dim, "pose")
            out = self._eval_world(x, order, R, t)
        if single:
            out = tuple(None if v is None else np.asarray(v[0]) for v in out)
        return out

    def F(self, points, pose=None):
        """Inside-outside function (eq. 3): < 0 inside, 0 on the surface, > 0 outside."""
        return self.eval(points, 0, pose)[2]

    def G(self, points, pose=None):
        """G = F + 1."""
        return self.eval(points, 0, pose)[1]

    def h(self, points, pose=None):
        """h = ln G (eq. 14)."""
        return self.eval(points, 0, pose)[0]

    def grad(self, points, pose=None, of: str = "F"):
        """Gradient of F, G or h with respect to the point (world frame if posed)."""
        _h, G, _F, g, _H = self.eval(points, 1, pose)
        if of == "h":
            return g
        if of in ("F", "G"):
            return np.asarray(G)[..., None] * g
        raise ValueError(f"of: expected 'F', 'G' or 'h', got {of!r}")

    def hess(self, points, pose=None, of: str = "F"):
        """Hessian of F, G or h: grad2 F = G (grad2 h + grad h grad h^T)."""
        _h, G, _F, g, H = self.eval(points, 2, pose)
        if of == "h":
            return H
        if of in ("F", "G"):
            return np.asarray(G)[..., None, None] * (H + g[..., :, None] * g[..., None, :])
        raise ValueError(f"of: expected 'F', 'G' or 'h', got {of!r}")

    def _gamma_rows(self, gamma):
        g = _float_array(gamma, "gamma")
        if self.dim == 2:
            scalar = g.ndim == 0
            rows, _ = _rows(g.reshape(-1, 1) if g.ndim >= 1 else g.reshape(1), 1, "gamma")
            return rows, scalar
        rows, single = _rows(g, 2, "gamma")
        return rows, single

    def _surface_local(self, g):
        a, e = self.a, self.eps
        if self.dim == 2:
            return np.stack([a[0] * _spow(np.cos(g[:, 0]), e[0]), a[1] * _spow(np.sin(g[:, 0]), e[0])], axis=-1)
        c1, s1 = _spow(np.cos(g[:, 0]), e[0]), _spow(np.sin(g[:, 0]), e[0])
        c2, s2 = _spow(np.cos(g[:, 1]), e[1]), _spow(np.sin(g[:, 1]), e[1])
        return np.stack([a[0] * c1 * c2, a[1] * c1 * s2, a[2] * s1], axis=-1)  # eq. 4, a2 erratum

    def surface(self, gamma, pose=None):
        """Surface point p(gamma) of eq. 4 (signed powers; a2 erratum applied)."""
        g, single = self._gamma_rows(gamma)
        out = self._surface_local(g)
        if pose is not None:
            R, t = _pose_from(pose, self.dim, "pose")
            out = out @ R.T + t
        return out[0] if single else out

    def surface_jacobian(self, gamma):
        """d p / d gamma: (d,) in 2D, (3, 2) in 3D (per row)."""
        g, single = self._gamma_rows(gamma)
        a, e = self.a, self.eps
        if self.dim == 2:
            c, s = np.cos(g[:, 0]), np.sin(g[:, 0])
            out = np.stack([-a[0] * _dspow_abs(c, e[0]) * s, a[1] * _dspow_abs(s, e[0]) * c], axis=-1)
        else:
            cg1, sg1, cg2, sg2 = np.cos(g[:, 0]), np.sin(g[:, 0]), np.cos(g[:, 1]), np.sin(g[:, 1])
            c1, c2, s2 = _spow(cg1, e[0]), _spow(cg2, e[1]), _spow(sg2, e[1])
            dc1, ds1 = -_dspow_abs(cg1, e[0]) * sg1, _dspow_abs(sg1, e[0]) * cg1
            dc2, ds2 = -_dspow_abs(cg2, e[1]) * sg2, _dspow_abs(sg2, e[1]) * cg2
            out = np.zeros((g.shape[0], 3, 2))
            out[:, 0, 0], out[:, 0, 1] = a[0] * dc1 * c2, a[0] * c1 * dc2
            out[:, 1, 0], out[:, 1, 1] = a[1] * dc1 * s2, a[1] * c1 * ds2
            out[:, 2, 0] = a[2] * ds1
        return out[0] if single else out

    def _radial_local(self, d):
        h = self._eval_local(d, 0)[0]
        return d * np.exp(-self.gauge_exponent * h)[:, None]

    def surface_radial(self, directions, pose=None):
        """Smooth surface point along each direction (SQ frame): d * G(d)^(-eps1/2)."""
        d, single = _rows(directions, self.dim, "directions")
        with np.errstate(over="ignore", under="ignore"):
            zero = np.sum(d * d, axis=1) == 0.0  # as the C++: squaredNorm() == 0
        if np.any(zero):
            raise ValueError("directions: a zero direction has no surface point")
        out = self._radial_local(d)
        if pose is not None:
            R, t = _pose_from(pose, self.dim, "pose")
            out = out @ R.T + t
        return out[0] if single else out

    def _gamma_of_local(self, p):
        ia = self._inv_a
        if self.dim == 2:
            e = self.eps[0]
            return np.arctan2(_spow(p[:, 1] * ia[1], 1.0 / e), _spow(p[:, 0] * ia[0], 1.0 / e))[:, None]
        e1, e2 = self.eps
        ux, uy = np.abs(p[:, 0]) * ia[0], np.abs(p[:, 1]) * ia[1]
        sz = _spow(p[:, 2] * ia[2], 1.0 / e1)
        with np.errstate(divide="ignore"):
            lx = np.where(ux > 0.0, self._p2 * np.log(ux), -1e300)
            ly = np.where(uy > 0.0, self._p2 * np.log(uy), -1e300)
        hi, lo = np.maximum(lx, ly), np.minimum(lx, ly)
        lA = hi + np.log1p(np.exp(lo - hi))
        cg1 = np.where((ux > 0.0) | (uy > 0.0), np.exp(lA * e2 / (2.0 * e1)), 0.0)
        g1 = np.arctan2(sz, cg1)
        g2 = np.arctan2(_spow(p[:, 1] * ia[1], 1.0 / e2), _spow(p[:, 0] * ia[0], 1.0 / e2))
        return np.stack([g1, g2], axis=-1)

    def gamma_of(self, points):
        """eq. 4 parameters of surface points (SQ frame)."""
        p, single = _rows(points, self.dim, "points")
        out = self._gamma_of_local(p)
        if self.dim == 2:
            out = out[:, 0]
        return out[0] if single else out

    def normal(self, points, pose=None):
        """Unit outward normal (world frame if posed)."""
        x, single = _rows(points, self.dim, "points")
        R, t = _pose_from(pose, self.dim, "pose")
        g = self._eval_local((x - t) @ R, 1)[3]
        out = _normalized(g) @ R.T
        return out[0] if single else out

    # -- support function ---------------------------------------------------------------
    def support(self, directions, pose=None):
        """Support function max over the SQ of v . x and a maximizer, for each direction v.

        Returns (values (N,), points (N, d)); world frame when posed (value of v . x with x in
        the world). The gauge is a nested l_p norm of x / a (inner exponent 2/eps2 over x-y,
        outer 2/eps1), so the support function is the nested l_q norm of a * v with
        q = 2 / (2 - eps) (q = inf at eps = 2), evaluated here in log space.
        """
        v, single = _rows(directions, self.dim, "directions")
        R, t = _pose_from(pose, self.dim, "pose")
        y = (v @ R) * self.a  # local direction scaled by the semi-axes
        ay = np.abs(y)
        if self.dim == 2:
            val, w = _lq_norm(ay, _dual_exponent(self.eps[0]))
            u = np.sign(y) * w
        else:
            rho, w_in = _lq_norm(ay[:, :2], _dual_exponent(self.eps[1]))
            val, w_out = _lq_norm(np.stack([rho, ay[:, 2]], axis=1), _dual_exponent(self.eps[0]))
            u = np.sign(y) * np.concatenate([w_in * w_out[:, :1], w_out[:, 1:]], axis=1)
        pts = (u * self.a) @ R.T + t
        val = val + v @ t
        return (val[0], pts[0]) if single else (val, pts)

    # -- single-point helpers for the proximity loops ------------------------------------
    def _eval1(self, x, order=2):
        h, G, F, g, H = self._eval_local(np.asarray(x, dtype=float).reshape(1, self.dim), order)
        return float(h[0]), None if g is None else g[0], None if H is None else H[0]

    def _normalized_local(self, x):
        """Unit outward normal at one local point (Eigen-style normalization)."""
        return _normalized(self._eval1(x, 1)[1])

    def _radial1(self, d):
        h = self._eval1(d, 0)[0]
        return d * math.exp(-self.gauge_exponent * h)


# ----------------------------------------------------------------------------------- proximity
@dataclass
class ClosestPointsResult:
    status: str = "not_initialized"
    distance: float = 0.0  #: separation [m]; negative (= -penetration) if intersecting
    penetration: float = 0.0  #: radial penetration depth when intersecting [m]
    point_a: np.ndarray = None  #: closest point on A's surface, world frame [m]
    point_b: np.ndarray = None  #: closest point on B's surface, world frame [m]
    normal: np.ndarray = None  #: unit vector from point_a to point_b (disjoint)
    iterations: int = 0
    warm_start: tuple = None  #: (dir_a, dir_b) in each SQ's own frame; pass back as warm_start=


@dataclass
class CriticalProxyResult:
    status: str = "not_initialized"
    h: float = 0.0  #: h_B at the proxy; > 0 means outside B
    point: np.ndarray = None  #: proxy on A's surface, world frame [m]
    point_local: np.ndarray = None  #: proxy in A's frame, p(gamma_A) of eq. 13 [m]
    point_in_b: np.ndarray = None  #: proxy in B's frame, Delta X of eq. 13 [m]
    gamma: np.ndarray = None  #: eq. 4 parameters of point_local
    iterations: int = 0
    decrement: float = 0.0  #: final Newton decrement
    warm_start: np.ndarray = field(default=None)
    #: certified: min of h_B over A's surface >= h_lower (B's centre outside A; -inf otherwise)
    h_lower: float = -math.inf


class _RadialPoint:
    """Boundary point r = d / N(d) with the radial map's derivatives at d = r (N(r) = 1)."""

    __slots__ = ("r", "grad_n", "hess_n", "jac", "basis", "grad_h", "hess_h")

    def __init__(self, sq, d):
        c = sq.gauge_exponent
        h, g, H = sq._eval1(d, 2)
        lam = math.exp(-c * h)
        self.r = lam * d
        self.grad_h = g / lam  # homogeneity: h(l x) = h(x) + (2/eps) ln l
        self.hess_h = H / (lam * lam)
        self.grad_n = c * self.grad_h
        self.hess_n = c * (self.hess_h + c * np.outer(self.grad_h, self.grad_h))
        self.jac = np.eye(sq.dim) - np.outer(self.r, self.grad_n)
        self.basis = _tangent_basis(self.r)

    def curvature(self, w):
        """sum_k w_k d2 r_k / dd dd at d = r."""
        wr = float(w @ self.r)
        gn = self.grad_n
        return -(np.outer(w, gn) + np.outer(gn, w)) - wr * self.hess_n + 2.0 * wr * np.outer(gn, gn)


def _tangent_basis(r):
    u = r / np.linalg.norm(r)
    if r.shape[0] == 2:
        return np.array([[-u[1]], [u[0]]])
    k = 0
    if abs(u[1]) < abs(u[k]):
        k = 1
    if abs(u[2]) < abs(u[k]):
        k = 2
    b1 = np.cross(u, np.eye(3)[k])
    b1 = b1 / np.linalg.norm(b1)
    return np.stack([b1, np.cross(u, b1)], axis=-1)


SEED_RING = 64  # 2D: directions on a ring
SEED_LAT, SEED_LON = 8, 16  # 3D: latitude x longitude grid (no poles)


def _seed_directions(D):
    """Unit cold-start directions of the critical proxy (scaled by the semi-axes before use)."""
    if D == 2:
        th = np.arange(SEED_RING) * (2 * np.pi / SEED_RING)
        return np.stack([np.cos(th), np.sin(th)], axis=-1)
    out = []
    for i in range(SEED_LAT):
        lat = -np.pi / 2 + np.pi * (i + 0.5) / SEED_LAT
        for j in range(SEED_LON):
            lon = j * (2 * np.pi / SEED_LON)
            out.append([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    return np.array(out)


def _seed_neighbours(D):
    """Grid neighbours of each seed (ring in 2D; lat-long 4-neighbourhood, longitude wrapping)."""
    if D == 2:
        return [((k - 1) % SEED_RING, (k + 1) % SEED_RING) for k in range(SEED_RING)]
    nb = []
    for i in range(SEED_LAT):
        for j in range(SEED_LON):
            n = [i * SEED_LON + (j - 1) % SEED_LON, i * SEED_LON + (j + 1) % SEED_LON]
            if i > 0:
                n.append((i - 1) * SEED_LON + j)
            if i < SEED_LAT - 1:
                n.append((i + 1) * SEED_LON + j)
            nb.append(tuple(n))
    return nb


KINK_STEP = 1e-2  # Newton steps shorter than this fraction of the radius also try safeguard steps
KINK_GRADIENT = 1e-4  # ... while the gradient is not small (a converging Newton also takes short steps)
LINEAR_RATE = 0.05  # decrement falling by less than this per iteration: linear convergence, expand steps
MAX_EXPAND = 32.0  # longest expanded step (multiple of the Newton step)


def _backtrack(trial, f0, slope, max_ls):
    """Armijo backtracking: halve alpha from 1 until trial(alpha)[0] <= f0 + 1e-4 alpha slope.
    Returns (accepted, value, payload, alpha)."""
    alpha = 1.0
    for _ in range(max_ls):
        v, payload = trial(alpha)
        if v <= f0 + 1e-4 * alpha * slope:
            return True, v, payload, alpha
        alpha *= 0.5
    return False, None, None, alpha


def _proxy_trial(a, hb_of, d):
    return hb_of(a._radial1(d)), d


def _newton_step(H, g, with_shift=False):
    """Solve (H + mu I) s = -g with the smallest mu >= 0 (1e-10 scale, x10) making it PD.
    Returns (s, decrement), or (s, decrement, mu) with with_shift."""
    s, dec, mu = _newton_step_shift(H, g)
    return (s, dec, mu) if with_shift else (s, dec)


def _newton_step_shift(H, g):
    n = g.shape[0]
    scale = max(float(np.max(np.abs(np.diag(H)))), 1e-300)
    mu = 0.0
    for _ in range(60):
        Hm = H + mu * np.eye(n)
        try:
            L = np.linalg.cholesky(Hm)
        except np.linalg.LinAlgError:
            L = None
        if L is not None and np.all(np.isfinite(L)):
            if float(np.min(np.diag(L) ** 2)) > 1e-14 * scale:
                s = -np.linalg.solve(L.T, np.linalg.solve(L, g))
                return s, float(-(g @ s)), mu
        mu = 1e-10 * scale if mu == 0.0 else mu * 10.0
    return -g / scale, float(g @ g) / scale, scale


def _capped_step(H, g, shift, cap):
    """Step of norm below cap: -(H + (shift + |g|/cap) I)^-1 g (Levenberg-Marquardt / trust-region
    step; keeps the well-curved components, shortens the nearly flat ones). See capped_step in
    cpp/src/proximity.cpp."""
    gn = float(np.linalg.norm(g))
    if not (gn > 0.0) or not (cap > 0.0):
        return np.zeros_like(g)
    try:
        L = np.linalg.cholesky(H + (shift + gn / cap) * np.eye(g.shape[0]))
        s = -np.linalg.solve(L.T, np.linalg.solve(L, g))
        if np.linalg.norm(s) <= cap:
            return s
    except np.linalg.LinAlgError:
        pass
    return g * (-cap / gn)


def _expand(trial, v_best, payload, al_max):
    """Longer trial steps (alpha = 2, 4, ... <= al_max) while they keep decreasing the objective
    (after a full step was accepted during linear convergence; see kLinearRate in proximity.cpp)."""
    al = 2.0
    while al <= al_max:
        v, pl = trial(al)
        if not (v < v_best):
            break
        v_best, payload = v, pl
        al *= 2.0
    return v_best, payload


def _settings(max_iterations, tolerance):
    if max_iterations < 0:
        raise ValueError("max_iterations must be >= 0")
    if not (tolerance > 0.0):
        raise ValueError("tolerance must be > 0")
    return int(max_iterations), float(tolerance), 30  # max_line_search


def _check_pair(sq_a, sq_b):
    for name, sq in (("sq_a", sq_a), ("sq_b", sq_b)):
        if not isinstance(sq, Superquadric):
            raise TypeError(f"{name}: expected sqam_tools.reference.Superquadric, got {type(sq).__name__}")
    if sq_a.dim != sq_b.dim:
        raise ValueError(f"sq_a is {sq_a.dim}D but sq_b is {sq_b.dim}D")


PROXY_STARTS = 3


def _proxy_local(a, b, M, o, d, hb_of, max_it, tol, max_ls):
    """Tangent-plane Newton for min h_B over A's surface from direction d."""
    rp = _RadialPoint(a, d)
    it, status, dec, psi, dec_prev = 0, "iteration_limit", 0.0, 0.0, -1.0
    while True:
        y = M @ rp.r + o
        psi, gb, Hb = b._eval1(y, 2)
        K = M @ rp.jac @ rp.basis
        g = K.T @ gb
        w = M.T @ gb
        H = K.T @ Hb @ K + rp.basis.T @ rp.curvature(w) @ rp.basis
        s, dec, shift = _newton_step(H, g, with_shift=True)
        if 0.5 * dec <= tol * (1.0 + abs(psi)):
            status = "solved"
            break
        if it >= max_it:
            break
        rn, sn = np.linalg.norm(rp.r), np.linalg.norm(s)
        if sn > 0.5 * rn:
            s = _capped_step(H, g, shift, 0.5 * rn)
            sn = np.linalg.norm(s)

        def ptrial(al, s=s):
            return _proxy_trial(a, hb_of, rp.r + al * (rp.basis @ s))

        accepted, v, d_new, alpha = _backtrack(ptrial, psi, float(g @ s), max_ls)
        if accepted and alpha == 1.0 and dec_prev > 0.0 and dec > LINEAR_RATE * dec_prev:
            v, d_new = _expand(ptrial, v, d_new, min(MAX_EXPAND, 0.5 * rn / sn if sn > 0.0 else 1.0))
        dec_prev = dec
        gn = float(np.linalg.norm(g))
        crawl = it > 0 and alpha * np.linalg.norm(s) < KINK_STEP * rn and gn * rn > KINK_GRADIENT * (1.0 + abs(psi))
        if (not accepted or crawl) and gn > 0.0:
            # Newton failed or crawled: near a (near-)vertex of an eps -> 2 shape the curvature is
            # unbounded and Newton steps vanish; try a steepest-descent step too, keep the better.
            sg = g * (-0.25 * rn / gn)
            ok2, v2, d2, _ = _backtrack(lambda al: _proxy_trial(a, hb_of, rp.r + al * (rp.basis @ sg)), psi, float(g @ sg), max_ls)
            if ok2 and (not accepted or v2 < v):
                accepted, v, d_new = True, v2, d2
        if not accepted:  # no descent at machine precision: optimal to rounding
            status = "solved"
            break
        rp = _RadialPoint(a, d_new)
        it += 1

    return rp, psi, status, it, dec


RAY_STARTS = 2  # B-centred ray seeds run besides the PROXY_STARTS A-centred ones
RAY_ITERATIONS = 6  # Newton iterations per ray crossing (a seed, not an answer)


def _best_starts(items, values, n):
    """The n lowest-valued items (stable: earlier wins ties; +inf values are dropped)."""
    order = [i for i in np.argsort(values, kind="stable") if values[i] < math.inf]
    return [items[i] for i in order[:n]]


def _grid_minima(vals, dirs, nbrs):
    """(items, values) of the discrete local minima of vals over the seed grid."""
    idx = [k for k, nb in enumerate(nbrs) if all(vals[k] <= vals[j] for j in nb)]
    return [dirs[k] for k in idx], [vals[k] for k in idx]


def _gauge(sq, x):
    """N = G^(eps1/2) at x (homogeneous of degree 1, 1 on the surface)."""
    return math.exp(sq.gauge_exponent * sq._eval1(x, 0)[0])


def _ray_crossing(a, c, w, n_c):
    """First crossing c + t w (t > 0) of a ray with a's surface by Newton on the convex gauge
    phi(t) = N(c + t w): from t = (1 + n_c) / N(w) inside (n_c < 1), from t = 0 outside; None when
    the ray misses. See ray_crossing in cpp/src/proximity.cpp."""
    k = a.gauge_exponent
    t = 0.0
    if n_c < 1.0:
        n_w = _gauge(a, w)
        if not (n_w > 0.0):
            return None
        t = (1.0 + n_c) / n_w
    for _ in range(RAY_ITERATIONS):
        h, g, _ = a._eval1(c + t * w, 1)
        phi = math.exp(k * h)
        dphi = k * phi * float(g @ w)
        if not (abs(phi - 1.0) > 1e-12):
            break
        if phi > 1.0 and n_c >= 1.0 and not (dphi < 0.0):
            return None
        if not (dphi != 0.0):
            break
        t -= (phi - 1.0) / dphi
    y = c + t * w
    return y if bool(np.all(np.isfinite(y))) and float(y @ y) > 0.0 else None


#: A proxy solve of fewer Newton iterations is a truncated tracking step: no certificate.
MIN_CERTIFIED_ITERATIONS = 4
#: 'solved' = B scaled to the proxy's level and B scaled to the certified bound differ by at most
#: this times B's largest semi-axis, relative to the pair's largest semi-axis (C++: kProxyTolerance
#: * certificate_tolerance = 1e-8).
PROXY_TOLERANCE = 1e-8


def _proxy_lower_bound(a, Ra, ta, b, Rb, tb, n):
    """Lower bound on min over A of N_B from a direction n (world, B's centre towards A), by gauge
    duality N_B(z) = max_m m.z / h_B(m): [n.(t_A - t_B) - h_A(-R_A^T n)] / h_B(R_B^T n); 0 when
    the numerator or denominator is not positive."""
    nn = float(np.linalg.norm(n))
    if not nn > 0.0:
        return 0.0
    u = n / nn
    num = float(u @ (ta - tb)) - float(a.support(-(Ra.T @ u))[0])
    den = float(b.support(Rb.T @ u)[0])
    return num / den if num > 0.0 and den > 0.0 else 0.0


def _proxy(a, Ra, ta, b, Rb, tb, warm, max_it, tol, max_ls):
    D = a.dim
    M = Rb.T @ Ra  # A local -> B local
    o = Rb.T @ (ta - tb)  # A's centre in B's frame

    def hb_of(r):
        return b._eval1(M @ r + o, 0)[0]

    if warm is not None and float(warm @ warm) > 0.0:
        starts = [warm.copy()]
    else:
        # two seed families, each ranked by h_B at its surface point (see critical_proxy_impl in
        # cpp/src/proximity.cpp): A-centred (the direction to B's centre and the local minima of
        # h_B over A-scaled grid directions) and B-centred (rays from B's centre along B-scaled grid
        # directions to their first crossing with A's surface; h_B grows along such a ray, so the
        # global minimizer is the first crossing of some ray)
        centre_b = M.T @ (-o)  # B's centre in A's frame
        towards = centre_b if float(centre_b @ centre_b) > 0.0 else np.eye(D)[0]  # concentric
        seeds = _seed_directions(D)
        nbrs = _seed_neighbours(D)
        dirs = [a.a * e for e in seeds]
        vals = [hb_of(a._radial1(d)) for d in dirs]
        min_dirs, min_vals = _grid_minima(vals, dirs, nbrs)
        fam_a = _best_starts([towards] + min_dirs, [hb_of(a._radial1(towards))] + min_vals, PROXY_STARTS)
        n_c = _gauge(a, centre_b)
        dirs_b, vals_b = [], []
        for e in seeds:
            y = _ray_crossing(a, centre_b, M.T @ (b.a * e), n_c)
            dirs_b.append(y)
            vals_b.append(math.inf if y is None else hb_of(a._radial1(y)))
        fam_b = _best_starts(*_grid_minima(vals_b, dirs_b, nbrs), RAY_STARTS)
        starts = list(fam_a)
        for d in fam_b:  # skip a ray seed on the ray of an A-centred start
            if all(np.linalg.norm(_normalized(d) - _normalized(s)) >= 1e-6 for s in fam_a):
                starts.append(d)
    best = None
    total_it = 0
    for d in starts:
        out = _proxy_local(a, b, M, o, d, hb_of, max_it, tol, max_ls)
        total_it += out[3]
        if best is None or out[1] < best[1]:
            best = out
    rp, psi, status, it, dec = best
    it = total_it
    r = rp.r
    h_lower = -math.inf
    if max_it >= MIN_CERTIFIED_ITERATIONS and _gauge(a, M.T @ (-o)) > 1.0:
        # B's centre outside A: certified (or not) by gauge duality, see _proxy_lower_bound
        n_lower = max(_proxy_lower_bound(a, Ra, ta, b, Rb, tb, Rb @ b._eval1(M @ r + o, 1)[1]),
                      _proxy_lower_bound(a, Ra, ta, b, Rb, tb, -(Ra @ a._eval1(r, 1)[1])))
        if n_lower > 0.0:
            h_lower = math.log(n_lower) / b.gauge_exponent
        tol_n = PROXY_TOLERANCE * max(a.max_semi_axis, b.max_semi_axis) / b.max_semi_axis
        status = "solved" if math.exp(b.gauge_exponent * psi) - n_lower <= tol_n else "iteration_limit"
    return CriticalProxyResult(
        status=status,
        h_lower=h_lower,
        h=psi,
        point=Ra @ r + ta,
        point_local=r.copy(),
        point_in_b=M @ r + o,
        gamma=np.atleast_1d(a._gamma_of_local(r.reshape(1, D))[0]),
        iterations=it,
        decrement=dec,
        warm_start=r.copy(),
    )


def _distance_newton(a, Ra, ta, b, Rb, tb, da, db, max_it, tol, max_ls):
    """Newton on (direction of A, direction of B) for min 1/2 |x_A - x_B|^2."""
    D = a.dim
    T = D - 1
    A, B = _RadialPoint(a, da), _RadialPoint(b, db)
    L = max(a.max_semi_axis, b.max_semi_axis)

    def gap(ra, rb):
        return (Ra @ ra + ta) - (Rb @ rb + tb)

    it, converged, dec_prev = 0, False, -1.0
    while True:
        delta = gap(A.r, B.r)
        f = 0.5 * float(delta @ delta)
        KA = Ra @ A.jac @ A.basis
        KB = Rb @ B.jac @ B.basis
        g = np.concatenate([KA.T @ delta, -KB.T @ delta])
        H = np.zeros((2 * T, 2 * T))
        H[:T, :T] = KA.T @ KA + A.basis.T @ A.curvature(Ra.T @ delta) @ A.basis
        H[T:, T:] = KB.T @ KB + B.basis.T @ B.curvature(-(Rb.T @ delta)) @ B.basis
        H[:T, T:] = -KA.T @ KB
        H[T:, :T] = -KB.T @ KA
        s, dec, shift = _newton_step(H, g, with_shift=True)
        dnow = math.sqrt(2.0 * f)
        if 0.5 * dec <= tol * L * max(dnow, 1e-6 * L):
            converged = True
            break
        if it >= max_it:
            break

        def step_limit(st_):
            sa, sb = np.linalg.norm(st_[:T]), np.linalg.norm(st_[T:])
            return min(0.5 * np.linalg.norm(A.r) / sa if sa > 0 else 1e300, 0.5 * np.linalg.norm(B.r) / sb if sb > 0 else 1e300)

        lim = step_limit(s)
        if lim < 1.0:
            s = _capped_step(H, g, shift, 0.5 * min(np.linalg.norm(A.r), np.linalg.norm(B.r)))
            lim = step_limit(s)
            if lim < 1.0:
                s = s * lim
        al_max = min(MAX_EXPAND, lim)
        def trial(step):
            def at(al):
                na = A.r + al * (A.basis @ step[:T])
                nb = B.r + al * (B.basis @ step[T:])
                dn = gap(a._radial1(na), b._radial1(nb))
                return 0.5 * float(dn @ dn), (na, nb)

            return at

        accepted, v, pts, alpha = _backtrack(trial(s), f, float(g @ s), max_ls)
        if accepted and alpha == 1.0 and dec_prev > 0.0 and dec > LINEAR_RATE * dec_prev:
            v, pts = _expand(trial(s), v, pts, al_max)
        dec_prev = dec
        rmin = min(np.linalg.norm(A.r), np.linalg.norm(B.r))
        gn = float(np.linalg.norm(g))
        crawl = it > 0 and alpha * np.linalg.norm(s) < KINK_STEP * rmin and gn * rmin > KINK_GRADIENT * L * max(dnow, 1e-6 * L)
        if (not accepted or crawl) and gn > 0.0:
            # Newton failed or crawled (near a vertex of an eps -> 2 shape one body's kink blocks
            # the joint step): also try steepest descent and a Newton step of each body alone.
            alts = [g * (-0.25 * rmin / gn)]
            for blk, r_blk in ((slice(0, T), A.r), (slice(T, 2 * T), B.r)):
                sb_ = np.zeros(2 * T)
                sb_[blk], _ = _newton_step(H[blk, blk], g[blk])
                nb_ = np.linalg.norm(sb_)
                if nb_ > 0.5 * np.linalg.norm(r_blk):
                    sb_ *= 0.5 * np.linalg.norm(r_blk) / nb_
                alts.append(sb_)
            for alt in alts:
                ok2, v2, pts2, _ = _backtrack(trial(alt), f, float(g @ alt), max_ls)
                if ok2 and (not accepted or v2 < v):
                    accepted, v, pts = True, v2, pts2
        if not accepted:
            converged = True  # stationary to rounding
            break
        A, B = _RadialPoint(a, pts[0]), _RadialPoint(b, pts[1])
        it += 1
    return A.r.copy(), B.r.copy(), float(np.linalg.norm(gap(A.r, B.r))), converged, it


def closest_points(sq_a, pose_a, sq_b, pose_b, warm_start=None, max_iterations: int = 40, tolerance: float = 1e-12):
    """Closest points between two posed SQs (port of cpp/src/proximity.cpp closest_points).

    Disjointness is certified by normal alignment (cosine >= 1 - 1e-6); otherwise the two
    critical proxies classify the pair (any negative h: intersecting, penetration = radial depth).
    """
    _check_pair(sq_a, sq_b)
    max_it, tol, max_ls = _settings(max_iterations, tolerance)
    D = sq_a.dim
    Ra, ta = _pose_from(pose_a, D, "pose_a")
    Rb, tb = _pose_from(pose_b, D, "pose_b")
    if warm_start is not None:
        try:
            wa, wb = warm_start
        except (TypeError, ValueError):
            raise ValueError("warm_start: expected a pair (dir_a, dir_b) as returned in .warm_start") from None
        wa, wb = _vec(wa, D, "warm_start[0]"), _vec(wb, D, "warm_start[1]")
    a, b = sq_a, sq_b
    L = max(a.max_semi_axis, b.max_semi_axis)
    if warm_start is not None and float(wa @ wa) > 0 and float(wb @ wb) > 0:
        da, db = wa, wb
    else:
        c = tb - ta
        da = Ra.T @ c
        db = -(Rb.T @ c)
        if float(da @ da) == 0.0:
            da = np.eye(D)[0]
            db = Rb.T @ (-(Ra @ da))

    def certify(ra, rb):
        xa, xb = Ra @ ra + ta, Rb @ rb + tb
        u = xb - xa
        n = float(np.linalg.norm(u))
        if not (n > 1e-12 * L):
            return None
        normal = u / n
        na = Ra @ a._normalized_local(ra)
        nb = Rb @ b._normalized_local(rb)
        if float(na @ normal) >= 1.0 - 1e-6 and float(nb @ -normal) >= 1.0 - 1e-6:
            return normal
        return None

    res = ClosestPointsResult()
    ra, rb, dist, conv, its = _distance_newton(a, Ra, ta, b, Rb, tb, da, db, max_it, tol, max_ls)
    res.iterations = its
    normal = certify(ra, rb) if conv else None
    if normal is not None:
        return _fill_closest(res, "solved", dist, Ra @ ra + ta, Rb @ rb + tb, normal, (ra, rb))

    cab = _proxy(a, Ra, ta, b, Rb, tb, None, max_it, tol, max_ls)
    cba = _proxy(b, Rb, tb, a, Ra, ta, None, max_it, tol, max_ls)
    res.iterations += cab.iterations + cba.iterations
    # a centre inside the other body is an interior point of both (also: one body inside the other)
    b_in_a = a._eval1(Ra.T @ (tb - ta), 0)[0] < 0.0
    a_in_b = b._eval1(Rb.T @ (ta - tb), 0)[0] < 0.0
    if cab.h < 0.0 or cba.h < 0.0 or b_in_a or a_in_b:

        def depth(body, R, t, x):
            """Distance from x to body's surface along the ray from body's centre."""
            d = R.T @ (x - t)
            dn = float(np.linalg.norm(d))
            if not dn > 0.0:
                return float(np.min(body.a))
            return max(0.0, float(np.linalg.norm(body.surface_radial(d))) - dn)

        pen = max(depth(b, Rb, tb, cab.point) if cab.h < 0.0 else 0.0, depth(a, Ra, ta, cba.point) if cba.h < 0.0 else 0.0)
        if b_in_a:
            pen = max(pen, depth(a, Ra, ta, tb))
        if a_in_b:
            pen = max(pen, depth(b, Rb, tb, ta))
        gh = b._eval1(Rb.T @ (cab.point - tb), 1)[1] @ Rb.T
        nrm = -_normalized(gh) if float(gh @ gh) > 0 else np.zeros(D)
        res.penetration = pen
        return _fill_closest(res, "intersecting", -pen, cab.point, cba.point, nrm, (cab.point_local, cba.point_local))

    # Disjoint (or touching) but the first solve did not certify: restart from the proxies.
    ra2, rb2, dist2, conv2, its2 = _distance_newton(a, Ra, ta, b, Rb, tb, cab.point_local, cba.point_local, max_it, tol, max_ls)
    res.iterations += its2
    if dist2 < dist:  # both are distances between surface points: the smaller is the better answer
        ra, rb, dist, conv = ra2, rb2, dist2, conv2
    pa, pb = Ra @ ra + ta, Rb @ rb + tb
    normal = certify(ra, rb)
    if normal is not None:
        status = "solved" if conv else "iteration_limit"
    elif dist <= 1e-9 * L:  # touching: normals undefined, distance ~ 0
        normal, status = Ra @ a._normalized_local(ra), "solved"
    else:
        normal, status = _normalized(pb - pa), "iteration_limit"
    return _fill_closest(res, status, dist, pa, pb, normal, (ra, rb))


def _fill_closest(res, status, distance, pa, pb, normal, warm):
    res.status, res.distance = status, float(distance)
    res.point_a, res.point_b, res.normal = np.array(pa), np.array(pb), np.array(normal)
    res.warm_start = (np.array(warm[0]), np.array(warm[1]))
    return res


def critical_proxy(sq_a, pose_a, sq_b, pose_b, warm_start=None, max_iterations: int = 40, tolerance: float = 1e-12):
    """The point of SQ a's surface that minimizes G of SQ b, with its h value (eq. 13-14).

    Cold start: multi-start from A-centred and B-centred seeds (see _proxy); warm start: a
    previous ``point_local`` (any nonzero direction in A's frame; zero means cold).
    """
    _check_pair(sq_a, sq_b)
    max_it, tol, max_ls = _settings(max_iterations, tolerance)
    D = sq_a.dim
    Ra, ta = _pose_from(pose_a, D, "pose_a")
    Rb, tb = _pose_from(pose_b, D, "pose_b")
    warm = None if warm_start is None else _vec(warm_start, D, "warm_start")
    return _proxy(sq_a, Ra, ta, sq_b, Rb, tb, warm, max_it, tol, max_ls)


__all__ = [
    "EPS_MIN",
    "EPS_MAX",
    "AXIS_FLOOR",
    "Superquadric",
    "ClosestPointsResult",
    "CriticalProxyResult",
    "closest_points",
    "critical_proxy",
    "pose2",
    "pose3",
]
