"""MPPI baseline (paper sec. 4: "MPPI uses N = 50 rollouts and penalizes target distance and
trajectory smoothness"; Williams et al. 2017), in numpy.

Receding horizon over z_sys = [x, y, psi, theta1, theta3] with the increments v_t = z_{t+1} - z_t
as controls (one control step = one time step of the executed path):

* sample N rollouts of H increments v = U + noise, noise ~ N(0, diag(sigma^2)), clipped to
  |v_c| <= v_max_c; joints are clipped to their limits along the rollout;
* cost of a rollout (per step t, then a terminal term at t = H):
    target      w_pos |p_EEF - p_tgt|^2 + w_head wrap(h_EEF - h_tgt)^2   (x w_terminal at t = H)
    smoothness  w_smooth |v_t - v_{t-1}|^2 / |sigma|^2 + w_effort |v_t|^2 / |sigma|^2
    collision   w_col max(0, margin - d_t)^2 / margin^2 + w_hit [d_t <= 0]
  with d_t the whole-body SQ distance of the C++ checker (``min_distances``, pairs beyond the
  margin not solved);
* information-theoretic update U <- U + sum_k w_k noise_k, w_k ~ exp(-(S_k - min S) / lambda);
* execute v = U_0 (the mean, not a noisy sample), shift U; stop when the end-effector is within
  the metrics' tolerance of the target, or after ``max_steps``.

Seeded (numpy Generator), deterministic. planning_time_s = wall clock of the whole loop (every
step is an online optimization; the sum is the cost of producing the path).
"""
from __future__ import annotations

import time

import numpy as np

from .. import metrics
from .common import Problem, Result

DEFAULTS = {
    "rollouts": 50, "horizon": 20, "max_steps": 800, "temperature": 1.0,
    "sigma": (0.015, 0.015, 0.02, 0.02, 0.02),           # per-step noise std [m, m, rad, rad, rad]
    "v_max": (0.025, 0.025, 0.04, 0.05, 0.05),           # per-step increment bound
    "w_pos": 10.0, "w_head": 1.0, "w_terminal": 10.0, "w_smooth": 1.0, "w_effort": 0.005,
    "w_col": 50.0, "w_hit": 1e3, "margin": 0.05,
}


def _wrap(a):
    return np.remainder(a + np.pi, 2.0 * np.pi) - np.pi


def run_mppi(problem: Problem, seed: int = 0, **options) -> Result:
    o = dict(DEFAULTS)
    o.update({k: v for k, v in options.items() if k in DEFAULTS})
    rng = np.random.default_rng(seed)
    N, H = int(o["rollouts"]), int(o["horizon"])
    sig, vmax = np.asarray(o["sigma"], float), np.asarray(o["v_max"], float)
    sig2 = float(sig @ sig)
    lo, hi = problem.joint_lo, problem.joint_hi
    tgt, g, chk = problem.target, problem.geom, problem.checker
    margin = float(o["margin"])

    def target_cost(Z):
        e = g.eef_many(Z.reshape(-1, 5)).reshape(Z.shape[:-1] + (3,))
        dp2 = np.sum((e[..., :2] - tgt[:2]) ** 2, axis=-1)
        dh = _wrap(e[..., 2] - tgt[2])
        return o["w_pos"] * dp2 + o["w_head"] * dh * dh

    z = problem.start.copy()
    U = np.zeros((H, 5))
    path = [z.copy()]
    status = "max_steps"
    t0 = time.perf_counter()
    n_dist = 0
    for step in range(int(o["max_steps"])):
        eps = rng.standard_normal((N, H, 5)) * sig
        V = np.clip(U[None] + eps, -vmax, vmax)
        eps = V - U[None]
        Z = z + np.cumsum(V, axis=1)
        Z[..., 3:] = np.clip(Z[..., 3:], lo, hi)
        tc = target_cost(Z)                                         # (N, H)
        S = tc[:, :-1].sum(axis=1) + o["w_terminal"] * tc[:, -1]
        dV = np.diff(np.concatenate([np.broadcast_to(U[:1], (N, 1, 5)), V], axis=1), axis=1)
        S += (o["w_smooth"] * np.sum(dV * dV, axis=(1, 2)) + o["w_effort"] * np.sum(V * V, axis=(1, 2))) / sig2
        d = chk.min_distances(Z.reshape(-1, 5), margin).reshape(N, H)
        n_dist += N * H
        S += o["w_col"] * np.sum(np.maximum(0.0, margin - d) ** 2, axis=1) / margin**2 + o["w_hit"] * np.sum(d <= 0.0, axis=1)
        w = np.exp(-(S - S.min()) / o["temperature"])
        w /= w.sum()
        U = U + np.einsum("k,khc->hc", w, eps)
        U = np.clip(U, -vmax, vmax)
        z = z + U[0]
        z[3:] = np.clip(z[3:], lo, hi)
        path.append(z.copy())
        U = np.vstack([U[1:], U[-1:]])
        ok, _, _ = metrics.reached(g.eef_many(z[None])[0], tgt)
        if ok:
            status = "reached"
            break
    elapsed = time.perf_counter() - t0
    Zp = np.array(path)
    s = np.linspace(0.0, 1.0, len(Zp))        # one MPPI step = one time step
    info = {"status": status, "steps": len(Zp) - 1, "distance_queries": n_dist,
            **{k: (list(v) if isinstance(v, tuple) else v) for k, v in o.items()}}
    return Result("mppi", seed, s, Zp, elapsed, info=info)
