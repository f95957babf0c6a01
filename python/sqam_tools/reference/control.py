"""Numpy + qpsolvers reference of one step of the safety-critical controller (controller.hpp).

Same inputs as ``Controller.step`` plus the controller's internal state (q_d, theta_d,
theta_dot_d and the DOB estimate d_hat), every QP row built with numpy from
:mod:`sqam_tools.reference.model` (dynamics, allocation, point Jacobians) and a numpy superquadric
kernel (:func:`sq_h_derivatives`, log-space, eq. 14), and the QP solved by qpsolvers (DAQP,
quadprog or OSQP) with the soft rows' slacks as explicit variables. No pair skipping (every pair
gets a row).

The proxy point is an input: ``proxy`` (a ``critical_proxy(sq_a, pose_a, sq_b, pose_b)`` whose
result has ``point_local``) defaults to the reference's own
:func:`sqam_tools.reference.geometry.critical_proxy` (cold start, converged; ~0.1 s a pair in
Python), with the shapes (any objects with ``a`` and ``eps``, e.g. sqam_tools.Superquadric)
rebuilt as reference Superquadrics. The parity tests pass the C++ kernel instead
(python/tests/parity.py ``cpp_critical_proxy``; it has its own tests against this one and dense
sampling), as the step test did before the layering split, so a step comparison costs seconds.

Readable first, fast second: the benchmark reports its cost next to the C++ step.
"""
from __future__ import annotations

import numpy as np

from .geometry import Superquadric, critical_proxy
from .model import AerialManipulator, euler_rate_matrix, rotation_zyx

_N_ROBOT_SQ = 8


def sq_h_derivatives(a, eps, x):
    """h = ln G (eq. 14) of a 3D SQ at a local point x, its gradient and Hessian (log space).

    With y_k = ln(|x_k| / a_k), p1 = 2/eps1, p2 = 2/eps2, r = eps2/eps1:
    h = LSE(r LSE(p2 y1, p2 y2), p1 y3); derivatives w.r.t. y from the softmax weights, then
    d/dx_k = (1/x_k) d/dy_k.
    """
    a = np.asarray(a, float)
    e1, e2 = float(eps[0]), float(eps[1])
    x = np.asarray(x, float).copy()
    tiny = a * 1e-100
    x = np.where(np.abs(x) < tiny, np.where(x < 0, -tiny, tiny), x)
    y = np.log(np.abs(x) / a)
    p1, p2, r = 2.0 / e1, 2.0 / e2, e2 / e1
    lA = np.logaddexp(p2 * y[0], p2 * y[1])
    h = np.logaddexp(r * lA, p1 * y[2])
    w1, w2 = np.exp(p2 * y[0] - lA), np.exp(p2 * y[1] - lA)
    v, v3 = np.exp(r * lA - h), np.exp(p1 * y[2] - h)
    gy = np.array([p1 * v * w1, p1 * v * w2, p1 * v3])
    Hy = np.empty((3, 3))
    Hy[0, 0] = p1 * (v * v3 * p1 * w1 * w1 + v * p2 * w1 * w2)
    Hy[1, 1] = p1 * (v * v3 * p1 * w2 * w2 + v * p2 * w1 * w2)
    Hy[0, 1] = Hy[1, 0] = p1 * (v * v3 * p1 * w1 * w2 - v * p2 * w1 * w2)
    Hy[0, 2] = Hy[2, 0] = -p1 * p1 * v * v3 * w1
    Hy[1, 2] = Hy[2, 1] = -p1 * p1 * v * v3 * w2
    Hy[2, 2] = p1 * p1 * v * v3
    g = gy / x
    H = Hy / np.outer(x, x) - np.diag(gy / x**2)
    return float(h), g, H


def _as_reference(sq) -> Superquadric:
    """A reference Superquadric with the shape of `sq` (anything with ``a`` and ``eps``)."""
    return sq if isinstance(sq, Superquadric) else Superquadric(np.asarray(sq.a, float), np.asarray(sq.eps, float))


def _frame_point(model: AerialManipulator, i: int, q, theta, point_local):
    """(frame, r): the proxy of robot SQ i fixed in its body (0) or link (1, 2) frame."""
    if i < 6:
        Tw = np.eye(4)
        Tw[:3, :3] = rotation_zyx(q[3:])
        Tw[:3, 3] = q[:3]
        Tb = np.linalg.solve(Tw, model.body_poses(q, theta)[i])  # SQ pose in the body frame
        return 0, Tb[:3, :3] @ point_local + Tb[:3, 3]
    k = i - 6
    return 1 + k, np.asarray(point_local) + np.array([model.l[k] / 2, 0.0, 0.0])


def _reference_proxy(sq_a, pose_a, sq_b, pose_b):
    return critical_proxy(_as_reference(sq_a), pose_a, _as_reference(sq_b), pose_b)


def hocbf_terms(model: AerialManipulator, robot_sq, obstacle, q, q_dot, theta, theta_dot, i: int, proxy=None):
    """h, grad h, hess h, A_DX, b_DX, Delta X, Delta X_dot of pair (robot SQ i, obstacle) (eq. 13-14, 21).
    proxy: the critical-proxy solver (module doc; None: the reference's)."""
    sq_j, pose_j = obstacle
    poses = model.body_poses(q, theta)
    pr = (proxy or _reference_proxy)(robot_sq, poses[i], sq_j, pose_j)
    frame, r = _frame_point(model, i, q, theta, np.asarray(pr.point_local, float))
    x, J, Jd_xid = model.point_jacobian(frame, r, q, theta, q_dot, theta_dot)
    Rj, tj = np.asarray(pose_j)[:3, :3], np.asarray(pose_j)[:3, 3]
    dX = Rj.T @ (x - tj)
    h, g, H = sq_h_derivatives(sq_j.a, sq_j.eps, dX)
    A_dx, b_dx = Rj.T @ J, Rj.T @ Jd_xid
    xi_dot = np.concatenate([q_dot, theta_dot])
    return {"h": h, "grad_h": g, "hess_h": H, "A_dx": A_dx, "b_dx": b_dx, "delta_x": dX,
            "delta_x_dot": A_dx @ xi_dot, "point_local": np.asarray(pr.point_local, float), "frame": frame, "r": r}


def _solve(P, q, G, h, solver, lb=None, ub=None):
    import qpsolvers

    kw = {}
    if solver == "osqp":
        kw = dict(eps_abs=1e-12, eps_rel=1e-12, max_iter=200000, polish=True)
    x = qpsolvers.solve_qp(P, q, G, h, lb=lb, ub=ub, solver=solver, **kw)
    if x is None:
        raise RuntimeError(f"reference QP: {solver} found no solution")
    return x


def step(config, obstacles, *, q, q_dot, theta, theta_dot, q_t, theta_t, q_d, theta_d, theta_dot_d, d_hat,
         q_dot_t=None, q_ddot_t=None, theta_dot_t=None, theta_ddot_t=None, error_bound=None,
         safety=None, solver="daqp", model=None, robot_sqs=None, proxy=None) -> dict:
    """One controller step in numpy. obstacles: [(Superquadric, 4x4 pose)]. d_hat: the DOB
    estimate the C++ controller applies this step (e.g. C^ + G^ - tau_hold right after a reset).
    q_dot_t, q_ddot_t, theta_dot_t, theta_ddot_t: the target's rates and accelerations (feed-
    forward, default zero = eq. 22 as printed). error_bound: per-axis bound b (6,) on
    |M^-1 (d - d^)| that sizes the HOCBF margin (MATH.md 11; the C++ controller's
    ``info['error_bound']`` of the same step; None: zero); the margin is
    max(sigma_co, |g_q| disturbance_bound, sum_i |g_i| b_i).
    safety: dict with barrier_enabled, slack_l1, slack_l2, disturbance_bound, ref_speed_max,
    ref_rate_max, tilt_max, attitude_rate_band, altitude_rate_band (C++ defaults). proxy: the critical-proxy solver (module doc; None: the
    reference's own).
    Returns x = [q_dot_d; theta_ddot_d], thrust, tau, the next q_d / theta_d / theta_dot_d, the QP
    (P_diag, q, G, h, soft) and per-pair terms."""
    m = model or AerialManipulator(config)
    c = m.config["controller"]
    s = {"barrier_enabled": True, "slack_l1": 1e4, "slack_l2": 1e5, "disturbance_bound": 0.0,
         "ref_speed_max": 0.3, "ref_rate_max": 1.0, "tilt_max": 0.35, "attitude_rate_band": 0.1, "altitude_rate_band": 0.1,
         "arm_weight_feedforward": True}
    s.update(safety or {})
    if robot_sqs is None:
        robot_sqs = m.robot_superquadrics()
    q, q_dot, theta, theta_dot = (np.asarray(v, float) for v in (q, q_dot, theta, theta_dot))
    q_t, theta_t, q_d, theta_d, theta_dot_d, d_hat = (np.asarray(v, float) for v in (q_t, theta_t, q_d, theta_d, theta_dot_d, d_hat))
    z6, z3 = np.zeros(6), np.zeros(3)
    q_dot_t, q_ddot_t = (z6 if v is None else np.asarray(v, float) for v in (q_dot_t, q_ddot_t))
    theta_dot_t, theta_ddot_t = (z3 if v is None else np.asarray(v, float) for v in (theta_dot_t, theta_ddot_t))
    Kp, Kd = np.array(c["Kp"]), np.array(c["Kd"])
    alpha, sigma_co = c["alpha_co"], c["sigma_co"]
    dt = 1.0 / c["rate_hz"]
    phi = q[3:]
    M = m.mass_matrix(phi)
    CG = m.coriolis(phi, q_dot[3:]) + m.gravity()
    e = q_d - q
    # Target tilt limited to +-tilt_max (docs/controller.md "Far targets"); on a limited axis the
    # target is held there, so its feed-forward rate and acceleration are dropped.
    q_tb = q_t.copy()
    q_tb[3:5] = np.clip(q_tb[3:5], -s["tilt_max"], s["tilt_max"])
    held = np.zeros(6, bool)
    held[3:5] = q_tb[3:5] != q_t[3:5]
    v_ff = np.where(held, 0.0, q_dot_t)
    a_ff = np.where(held, 0.0, q_ddot_t)
    u_q = a_ff - Kd * q_dot + Kp * e  # q_ddot = K_d q_dot_d + u_q (eq. 15 with the target's acceleration)
    # the arm's weight wrench fed forward (SafetySettings.arm_weight_feedforward; dob.hpp w_model)
    w_arm = m.arm_weight_wrench(q, theta) if s["arm_weight_feedforward"] else np.zeros(6)
    c0 = M @ u_q + CG + w_arm - d_hat
    Binv = np.linalg.inv(m.allocation(phi))
    A_T = Binv @ M @ np.diag(Kd)
    T0 = Binv @ c0
    Tmin, Tmax = m.thrust_limits
    # Cost (eq. 22, MATH.md 6): 1/2 x'Px + q'x, P = diag(Q_q, Q_theta_ddot), q = -P x_ref.
    G_ = np.array(c["Gamma_theta"])
    # Bounded reference (docs/controller.md "Far targets"): the correction Gamma_q (q_t - q_d)
    # scaled to its translational / rotational norm bounds, then the target's own rate added
    # (feed-forward, eq. 22 with q_dot_t): the bounds limit only the correction.
    v_ref = np.array(c["Gamma_q"]) * (q_tb - q_d)
    for sl, vmax in ((slice(0, 3), s["ref_speed_max"]), (slice(3, 6), s["ref_rate_max"])):
        nv = np.linalg.norm(v_ref[sl])
        if nv > vmax:
            v_ref[sl] *= vmax / nv
    v_ref = v_ref + v_ff
    # The arm's analogue: theta_ddot_t - 2 Gamma_theta (theta_dot_d - theta_dot_t) + Gamma_theta^2 (theta_t - theta_d).
    x_ref = np.concatenate([v_ref, theta_ddot_t - 2 * G_ * (theta_dot_d - theta_dot_t) + G_**2 * (theta_t - theta_d)])
    w = np.concatenate([c["Q_q"], c["Q_theta_ddot"]])
    rows_G = [np.hstack([A_T, np.zeros((6, 3))]), np.hstack([-A_T, np.zeros((6, 3))])]
    rows_h = [Tmax - T0, T0 - Tmin]
    soft_G, soft_h, pairs = [], [], []
    xi_dot = np.concatenate([q_dot, theta_dot])
    for i in range(_N_ROBOT_SQ):
        for j, ob in enumerate(obstacles):
            t = hocbf_terms(m, robot_sqs[i], ob, q, q_dot, theta, theta_dot, i, proxy)
            g = t["grad_h"] @ t["A_dx"]
            h_dot = g @ xi_dot
            bias = t["grad_h"] @ t["b_dx"] + t["delta_x_dot"] @ t["hess_h"] @ t["delta_x_dot"]
            b_co = g[:6] @ u_q + bias + 2 * alpha * h_dot + alpha**2 * t["h"]  # eq. 21
            A_co = -np.concatenate([g[:6] * Kd, g[6:]])
            # Margin: |grad h A_DX,q M^-1 (d - d^)| <= sum_i |g_i| b_i (per-axis bound, MATH.md 11)
            # or |g_q| a_d (a norm bound a_d on the 6-vector).
            b = np.zeros(6) if error_bound is None else np.asarray(error_bound, float)
            sig = max(sigma_co, np.linalg.norm(g[:6]) * s["disturbance_bound"], np.abs(g[:6]) @ b)
            t.update(h_dot=h_dot, h_ddot_bias=bias, b_co=b_co, A_co=A_co, sigma=sig, pair=(i, j))
            pairs.append(t)
            if s["barrier_enabled"]:
                nrm = np.linalg.norm(A_co)
                nrm = nrm if nrm > 1e-12 else 1.0
                soft_G.append(A_co / nrm)
                soft_h.append((b_co - sig) / nrm)
    Gh = np.vstack(rows_G)
    hh = np.concatenate(rows_h)
    ns = len(soft_G)
    # Soft rows with explicit slacks s >= 0: cost rho1 s + 1/2 rho2 s^2.
    P = np.diag(np.concatenate([w, np.full(ns, s["slack_l2"])]))
    qv = np.concatenate([-w * x_ref, np.full(ns, s["slack_l1"])])
    G = np.vstack([np.hstack([Gh, np.zeros((12, ns))])] +
                  ([np.hstack([np.array(soft_G), -np.eye(ns)]), np.hstack([np.zeros((ns, 9)), -np.eye(ns)])] if ns else []))
    hv = np.concatenate([hh] + ([np.array(soft_h), np.zeros(ns)] if ns else []))
    lb = ub = None
    band = np.array([s["altitude_rate_band"], s["attitude_rate_band"], s["attitude_rate_band"]], float)
    if np.isfinite(band).any():  # attitude and altitude first: z, roll, pitch of q_dot_d within x_ref +- band
        lb, ub = np.full(9 + ns, -np.inf), np.full(9 + ns, np.inf)
        lb[2:5], ub[2:5] = x_ref[2:5] - band, x_ref[2:5] + band  # inf - inf does not occur: x_ref is finite
    try:
        z = _solve(P, qv, G, hv, solver, lb, ub)
    except RuntimeError:
        if lb is None:
            raise
        lb = ub = None  # the bands made it infeasible: eq. 22 as printed (controller.cpp bands_released)
        z = _solve(P, qv, G, hv, solver)
    x, slack = z[:9], z[9:]
    tau = M @ (a_ff + Kd * (x[:6] - q_dot) + Kp * e) + CG + w_arm - d_hat  # eq. 15 with the row's e (+ feed-forward, arm weight)
    T = m.thrusts(phi, tau)
    q_d_next = q_d + dt * x[:6]
    thd_next = theta_dot_d + dt * x[6:]
    th_next = theta_d + dt * thd_next
    hi, lo = m.joint_max, m.joint_min
    thd_next = np.where(th_next > hi, np.minimum(0.0, thd_next), np.where(th_next < lo, np.maximum(0.0, thd_next), thd_next))
    th_next = np.clip(th_next, lo, hi)
    return {"x": x, "q_dot_d": x[:6], "theta_ddot_d": x[6:], "thrust": T, "tau": tau, "q_d": q_d_next,
            "theta_d": th_next, "theta_dot_d": thd_next, "slack": slack, "pairs": pairs,
            "qp": {"P_diag": w, "q": -w * x_ref, "G": np.vstack([Gh] + ([np.array(soft_G)] if ns else [])),
                   "h": np.concatenate([hh] + ([np.array(soft_h)] if ns else [])),
                   "lb": None if lb is None else lb[:9], "ub": None if ub is None else ub[:9]}}


def dob_error_response(eps, a0, a1, tau):
    """(h, h') of the DOB's estimation error e = (1 - Q(s)) a per unit impulse of a_dot, i.e. the
    impulse response of H(s) = (s + k1) / (s^2 + k1 s + k0), k0 = a0/eps^2, k1 = a1/eps (MATH.md
    11), at the times tau; closed form from the roots l1, l2 of s^2 + k1 s + k0 (complex for an
    underdamped filter): h = (l1 e^(l2 t) - l2 e^(l1 t)) / (l1 - l2), h' = -k0 (e^(l1 t) - e^(l2 t)) /
    (l1 - l2); for a double root l: h = (1 - l t) e^(l t), h' = -k0 t e^(l t)."""
    k0, k1 = a0 / eps**2, a1 / eps
    t = np.atleast_1d(np.asarray(tau, float))
    disc = k1 * k1 - 4.0 * k0
    if abs(disc) <= 1e-12 * k1 * k1:
        lam = -0.5 * k1
        e = np.exp(lam * t)
        return (1.0 - lam * t) * e, -k0 * t * e
    r = np.sqrt(complex(disc))
    l1, l2 = (-k1 + r) / 2.0, (-k1 - r) / 2.0
    e1, e2 = np.exp(l1 * t), np.exp(l2 * t)
    return np.real((l1 * e2 - l2 * e1) / (l1 - l2)), np.real(-k0 * (e1 - e2) / (l1 - l2))


def dob_error_gain(eps, a0, a1, rate_max, range_=np.inf, dt=0.0) -> float:
    """kappa: the driven part of the bound |e| <= e0 |h(t)| + kappa for |a_dot| <= rate_max and
    |a(t) - a(s)| <= range_ (MATH.md 11, dob_bound.hpp): min(r ||h||_1, int |h'| min(r tau, Delta))
    + min(r dt, Delta) (one sample of delay). Integrals by scipy.integrate.quad."""
    from scipy.integrate import quad

    if rate_max == 0.0 or range_ == 0.0:
        return 0.0
    T = 80.0 * eps / a1
    h = lambda t: abs(dob_error_response(eps, a0, a1, t)[0][0])  # noqa: E731
    hd = lambda t: abs(dob_error_response(eps, a0, a1, t)[1][0]) * min(rate_max * t, range_)  # noqa: E731
    pts = [min(range_ / rate_max, T)] if np.isfinite(range_) else None
    l1 = quad(h, 0.0, T, limit=400, epsabs=1e-12, epsrel=1e-10)[0]
    bp = quad(hd, 0.0, T, limit=400, points=pts, epsabs=1e-12, epsrel=1e-10)[0]
    return float(min(rate_max * l1, bp) + min(rate_max * dt, range_))


def predicted_h_derivatives(terms: dict, xi_ddot) -> tuple[float, float]:
    """(h_dot, h_ddot) of a pair with gamma frozen: h_dot = grad h DX_dot, h_ddot = grad h
    (A_DX xi_ddot + b_DX) + DX_dot' hess h DX_dot (sec. 5, the equations before eq. 20)."""
    g, H, dXd = terms["grad_h"], terms["hess_h"], terms["delta_x_dot"]
    return float(g @ dXd), float(g @ (terms["A_dx"] @ np.asarray(xi_ddot) + terms["b_dx"]) + dXd @ H @ dXd)


__all__ = ["step", "hocbf_terms", "sq_h_derivatives", "predicted_h_derivatives", "euler_rate_matrix",
           "dob_error_response", "dob_error_gain"]
