"""Local planner on the equilibrium manifold (paper sec. 3.3-3.5, eq. 9-10).

* :func:`attracting_poses` turns the global Voronoi path into the via points u_i of eq. 10a:
  the path is resampled every ``spacing`` metres, s is the arc-length fraction, and the heading
  u_theta follows the path direction (the arm points along the passage: the end-effector leads,
  the vehicle trails behind it). The first ``blend_length`` metres blend from the start
  end-effector heading, the last ``blend_length`` metres into the scenario's target heading
  (smoothstep weights).
* :func:`local_settings` builds ``sqam_tools._core.LocalPlannerSettings`` from the robot file's
  ``planner:`` section (Table 2: d0, k_min, k_max, K_tgt) and the planner options below.
* :func:`run_local` integrates eq. 10a-b with the C++ planner. The numpy reference of the same
  algorithm (``sqam_tools.reference.planner.run``) is not reachable from here: the product never
  imports the reference; the tests (python/tests/parity.py) adapt it to :func:`run_local`'s
  signature and pass it to :func:`sqam_tools.planner.plan` as ``local_planner``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .. import _core

#: Options of the local planner that the paper does not fix (docs/planner.md).
@dataclass
class ViaOptions:
    spacing: float = 0.02          # [m] via-point spacing along the path
    heading_window: float = 0.15   # [m] half-width of the chord giving the path direction
    blend_length: float = 0.4      # [m] start / target heading blend lengths
    #: Keep the start heading along the path's first segment (the straight connector from the
    #: start end-effector position to its attachment point on the Voronoi graph, which is not
    #: a passage) and blend into the path direction over `blend_length` after it. False: the
    #: heading follows the connector too (the connector can point back over the vehicle, e.g.
    #: 2.1 rad on lab, and the vehicle then swings round the end-effector; docs/planner.md).
    hold_start_heading: bool = True
    #: Enter the target along its heading: the last `approach_length` metres of the path are
    #: the straight line ending at the target along the target heading (the arm reaches in
    #: straight and the vehicle trails on the line it ends on), spliced to the Voronoi path at
    #: its point nearest the line's start. Kept only where that line and the splice keep at
    #: least the end-effector clearance of the path part they replace (:func:`approach_splice`);
    #: 0 disables it (docs/planner.md).
    approach_length: float = 0.4
    #: Std [m] of the Gaussian smoothing of the path direction along the arc length before it
    #: becomes the heading of u (0: off). The Voronoi path is a polyline: its direction turns by
    #: up to 90 deg within 2 x heading_window at a corner, the body (0.65 m behind the
    #: end-effector) then swings round it and the local planner answers with theta1 / theta3
    #: reversals (issue 13 item 2); spreading the turn over ~ +-2 std bounds the heading rate
    #: per metre (docs/planner.md).
    heading_smoothing: float = 0.25


def local_settings(cfg: dict, **overrides) -> "_core.LocalPlannerSettings":
    """The C++ LocalPlannerSettings of a validated config: Table 2's d0, k_min, k_max, K_tgt, alpha from
    its ``planner:`` section, the rest from ``local_planner:`` (C++ defaults where the YAML is
    silent, sqam_tools.config.STRUCT_SECTIONS), then `overrides`."""
    p = cfg["planner"]
    st = _core.LocalPlannerSettings()
    st.d0, st.k_min, st.k_max, st.alpha = p["d0"], p["k_min"], p["k_max"], p["alpha"]
    st.K_tgt = np.asarray(p["K_tgt"], float)
    for k, v in {**cfg.get("local_planner", {}), **overrides}.items():
        if k not in _core.LocalPlannerSettings._fields:
            raise ValueError(f"local planner: unknown setting {k!r} (known: {', '.join(_core.LocalPlannerSettings._fields)})")
        setattr(st, k, v)
    return st


def _smooth(x, sigma: float):
    """Gaussian smoothing of a sampled signal (std `sigma` samples), edges held (nearest)."""
    if not (np.isfinite(sigma) and sigma > 0.0) or len(x) < 3:
        return x
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(x, sigma, mode="nearest")


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def attracting_poses(points, eef_start, target, options: ViaOptions | None = None):
    """Via points u_i (n x 3) and their path parameters s_i (arc-length fraction) from a polyline.

    points: (K, 2) global path from the start end-effector position to the target position.
    eef_start: start end-effector pose [x, y, heading]; target: [x, y, heading].
    """
    o = options or ViaOptions()
    P = np.asarray(points, float)
    keep = np.r_[True, np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-12]
    P = P[keep]
    if len(P) < 2:
        P = np.vstack([P, P])
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    sig = np.r_[0.0, np.cumsum(seg)]
    L = sig[-1]
    if L <= 1e-9:
        u = np.array([eef_start, target], float)
        return u, np.array([0.0, 1.0])
    n = max(2, int(np.ceil(L / o.spacing)) + 1)
    sg = np.linspace(0.0, L, n)

    def at(x):
        x = np.clip(x, 0.0, L)
        return np.c_[np.interp(x, sig, P[:, 0]), np.interp(x, sig, P[:, 1])]

    xy = at(sg)
    chord = at(sg + o.heading_window) - at(sg - o.heading_window)
    th = _smooth(np.unwrap(np.arctan2(chord[:, 1], chord[:, 0])), o.heading_smoothing / (sg[1] - sg[0]))
    lb = min(o.blend_length, 0.5 * L)
    # Start blend: from the start heading to the path direction over lb, beginning at the graph
    # entry (end of the connector P[0] -> P[1]) when hold_start_heading, else at the start.
    entry = min(float(sig[1]), max(0.0, L - 2.0 * lb)) if (o.hold_start_heading and len(P) > 2) else 0.0
    th_e = float(np.interp(entry, sg, th))
    h0 = th_e + float(np.remainder(eef_start[2] - th_e + np.pi, 2 * np.pi) - np.pi)
    h1 = th[-1] + float(np.remainder(target[2] - th[-1] + np.pi, 2 * np.pi) - np.pi)
    w0 = 1.0 - _smoothstep((sg - entry) / lb)
    w1 = _smoothstep((sg - (L - lb)) / lb)
    heading = th + w0 * (h0 - th) + w1 * (h1 - th)
    u = np.c_[xy, heading]
    u[0] = [eef_start[0], eef_start[1], h0]
    u[-1] = [target[0], target[1], h1]
    return u, sg / L


def approach_splice(points, target, length: float, clearance, body_ok, step: float = 0.02):
    """The path with its end replaced by the straight approach along the target heading.

    points: (K, 2) path ending at the target; clearance(pts) -> distances of points to the
    obstacles (point by point: one call answers for the connector and the path part it
    replaces); body_ok(pts) -> True if the robot, end-effector at each of the points with the
    target heading, keeps the margin (plan: the reach check's posture, whole-body check). The
    approach starts at a = target - length (cos h, sin h); the path is cut at its point c
    nearest to a and continues c -> a -> target. Returns (points, used): the original points
    when length <= 0, when |c - a| > length, when the connector c -> a (sampled every `step`)
    passes closer to an obstacle than the path part it replaces, or when body_ok fails on the
    approach line.
    """
    P = np.asarray(points, float)
    if not (np.isfinite(length) and length >= 0.0):
        raise ValueError(f"ViaOptions.approach_length must be finite and >= 0 (0 = off), got {length!r}")
    if length == 0.0 or len(P) < 2:
        return P, False
    tgt = np.asarray(target, float)
    h = float(tgt[2])
    a = tgt[:2] - length * np.array([np.cos(h), np.sin(h)])
    p, q = P[:-1], P[1:]
    d = q - p
    t = np.clip(np.einsum("ka,ka->k", a - p, d) / np.maximum(np.einsum("ka,ka->k", d, d), 1e-300), 0.0, 1.0)
    feet = p + t[:, None] * d
    k = int(np.argmin(np.linalg.norm(feet - a, axis=1)))
    c = feet[k]
    if np.linalg.norm(c - a) > length:
        return P, False

    def sample(u, v):
        n = max(1, int(np.ceil(np.linalg.norm(v - u) / step)))
        return u + (np.arange(0, n + 1)[:, None] / n) * (v - u)

    old = np.vstack([c, P[k + 1:]])
    old_s = np.vstack([sample(u, v) for u, v in zip(old[:-1], old[1:])])
    new_s = sample(c, a)
    cl = np.asarray(clearance(np.vstack([new_s, old_s])))  # one call: clearance is point by point
    if float(np.min(cl[:len(new_s)])) < float(np.min(cl[len(new_s):])) - 1e-9:
        return P, False
    if not body_ok(sample(a, tgt[:2])):
        return P, False
    pts = np.vstack([P[:k + 1], c, a, tgt[:2]])
    keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9]
    return pts[keep], True


def run_local(am, cfg: dict, obstacle_shapes, obstacle_poses, z0, u_via, s_via,
              settings: "_core.LocalPlannerSettings | None" = None, planner: "_core.PlanarPlanner | None" = None):
    """Integrate eq. 10a-b with the C++ planner; returns (s, z, u, info). ``am`` is a
    sqam_tools.AerialManipulator; ``planner`` a PlanarPlanner to reuse (reset first), else one is
    built on the obstacles with ``settings`` (default :func:`local_settings` of cfg)."""
    st = settings or local_settings(cfg)
    pl = planner or _core.PlanarPlanner(am.core, st, obstacle_shapes, obstacle_poses)
    pl.reset()
    s, z, u, info = pl.run(z0, u_via, s_via)
    info["status"] = str(info["status"])
    return s, z, u, info


__all__ = ["ViaOptions", "approach_splice", "attracting_poses", "local_settings", "run_local", "asdict"]


def settle_schedule(s, n_path: int, solved: bool, settle_fraction: float) -> np.ndarray:
    """Path parameters of a plan's samples: the settling samples after the first `n_path` (all at
    s = 1 from the integrator) get the last `settle_fraction` of s, uniformly, so the controller's
    targets move continuously into the settled state; the path phase is compressed to
    [0, 1 - settle_fraction] and, when the plan solved, ends at s = 1 exactly (not to rounding).
    Shared by the planar and the 3D planner."""
    s_out = np.asarray(s, float).copy()
    n_settle = len(s_out) - n_path
    if solved:
        s_out[n_path - 1] = 1.0
    if n_settle > 0:
        s_out[:n_path] *= 1.0 - settle_fraction
        s_out[n_path:] = 1.0 - settle_fraction + settle_fraction * np.arange(1, n_settle + 1) / n_settle
    return s_out
