"""MPPI baseline (paper sec. 4: "MPPI uses N = 50 rollouts and penalizes target distance and
trajectory smoothness"; Williams et al. 2017), in numpy.

Receding horizon over z_sys = [x, y, psi, theta1, theta3] with the increments v_t = z_{t+1} - z_t
as controls (one control step = one time step of the executed path):

* sample N rollouts of H increments v = U + noise, clipped to |v_c| <= v_max_c; joints are
  clipped to their limits along the rollout. The noise is time-correlated (AR(1) along the
  horizon, coefficient ``noise_corr``, stationary std sigma): with white noise every rollout is
  a random walk and the weighted mean jitters from step to step. sigma is annealed,
  x clip(min(dist_EEF / anneal_distance, d / anneal_clearance), anneal_min, 1) with dist_EEF
  the end-effector's distance to the target and d the current whole-body clearance: wide
  exploration in the open, fine moves in gaps (the lab's gap leaves 4.7 cm) and near the
  1 cm / 0.05 rad tolerance.
* cost of a rollout (per step t, then a terminal term at t = H, x w_terminal):
    target      w_pos rho(|p_EEF - p_tgt|^2) + w_head wrap(h_EEF - h_tgt)^2
    cost-to-go  w_ctg G(x, y) + w_goal_pose |(wrap(psi - psi_g), theta1 - theta1_g, theta3 - theta3_g)|^2
    smoothness  w_smooth |v_t - v_{t-1}|^2 / |sigma|^2 + w_effort |v_t|^2 / |sigma|^2
    collision   w_col max(0, m - d_t)^2 / m^2 + w_hit [d_t <= 0]
  with d_t the whole-body SQ distance of the C++ checker (``min_distances``, pairs beyond the
  margin not solved) and m = min(margin, clearance of the goal pose - 1 cm) (a hinge wider than
  what the goal pose allows walls the goal off: lab).
* cost-to-go (our addition, ``cost_to_go=True``): the target term alone is a straight-line
  pull, and a local method with it stalls in front of anything the vehicle must go around (the
  pillar lattice, the lab's gap narrower than the vehicle). G is the grid geodesic distance of
  the vehicle base (x, y) to the base position of the *goal pose* z_g (the collision-free body
  pose with the end-effector on the target and the smallest joint angles: the same search over
  a 13 x 13 (theta1, theta3) grid as the planner's reach check and RRT*'s goal region), through
  the cells whose clearance (polygonized obstacle boundaries) is at least the vehicle's
  footprint radius, or the goal's own base clearance when that is smaller (so the goal cell is
  free). Built once per run (counted in the planning time), looked up bilinearly. With it the
  end-effector pull saturates, rho(x) = x / (1 + x / r_near^2) (quadratic within ~r_near,
  bounded beyond), so far away G leads and the straight line into the lattice does not.
* information-theoretic update U <- U + smooth(sum_k w_k noise_k), w_k ~ exp(-(S_k - min S) / lambda),
  smooth = a moving average of ``smooth_window`` steps along the horizon (edges renormalized);
  ``temperature_relative``: lambda = temperature x (mean S - min S) instead of temperature;
* execute v = U_0 (the mean) if the state it leads to is collision-free, else the first
  increment of the lowest-cost free rollout, else stay (``info['guarded_steps']`` counts the
  fall-backs); shift U; stop when the end-effector is within the metrics' tolerance of the
  target, or after ``max_steps``.

Seeded (numpy Generator), deterministic. planning_time_s = wall clock of the whole loop, the
cost-to-go map included (every step is an online optimization; the sum is the cost of
producing the path); ``distance_queries`` counts the rollout states. ``cost_to_go=False,
noise_corr=0, anneal_min=1, smooth_window=1`` gives the plain MPPI of the paper's description
(the benchmark's MPPI before this tuning, apart from the guarded execution; docs/benchmark.md).
"""
from __future__ import annotations

import time

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .. import metrics
from .common import Problem, Result

DEFAULTS = {
    "rollouts": 50, "horizon": 20, "max_steps": 800, "temperature": 1.0,
    "temperature_relative": False,                       # True: lambda = temperature x (mean S - min S)
    "sigma": (0.015, 0.015, 0.02, 0.02, 0.02),           # per-step noise std [m, m, rad, rad, rad]
    "v_max": (0.025, 0.025, 0.04, 0.05, 0.05),           # per-step increment bound
    "smooth_window": 3,                                  # moving average of the update along the horizon (1 = off)
    "noise_corr": 0.8,                                   # AR(1) coefficient of the noise along the horizon
    "anneal_distance": 0.3, "anneal_clearance": 0.3, "anneal_min": 0.1,   # sigma x clip(min(dist_EEF, d) / 0.3 m, 0.1, 1)
    "w_pos": 10.0, "w_head": 1.0, "w_terminal": 10.0, "w_smooth": 1.0, "w_effort": 0.005,
    "w_col": 50.0, "w_hit": 1e3, "margin": 0.05,
    "cost_to_go": True, "w_ctg": 2.0, "grid": 0.04,      # G weight [1/m], grid cell [m]
    "r_near": 0.3,                                       # [m] end-effector pull saturation radius
    "w_goal_pose": 1.0,                                  # (psi, theta1, theta3) towards the goal pose [1/rad^2]
}


def _wrap(a):
    return np.remainder(a + np.pi, 2.0 * np.pi) - np.pi


def goal_pose(problem: Problem, grid: int = 13) -> np.ndarray | None:
    """The collision-free z_sys with the end-effector on the target and the smallest joint
    angles (13 x 13 grid within the joint limits), or None if there is none."""
    from ..planner.plan import reach_pose

    return reach_pose(problem.cfg, problem.target, lambda z: problem.checker.min_distance(z, 0.05) > 0.0, grid)


class CostToGo:
    """Grid geodesic distance G(x, y) of the vehicle base to a goal base position (see module doc)."""

    def __init__(self, problem: Problem, goal_xy, cell: float, radius: float):
        ws = np.asarray(problem.scenario.workspace, float)
        self.x0, self.y0, self.h = ws[0], ws[2], float(cell)
        nx = int(np.ceil((ws[1] - ws[0]) / cell)) + 1
        ny = int(np.ceil((ws[3] - ws[2]) / cell)) + 1
        X, Y = np.meshgrid(ws[0] + cell * np.arange(nx), ws[2] + cell * np.arange(ny), indexing="ij")
        P = np.c_[X.ravel(), Y.ravel()]
        self.clear = self._clearance(problem, P).reshape(nx, ny)
        goal_xy = np.asarray(goal_xy, float)
        r_goal = float(self._clearance(problem, goal_xy[None])[0])
        self.radius = min(float(radius), r_goal - 0.5 * cell)
        free = self.clear >= self.radius
        gi = np.clip(np.round((goal_xy - [self.x0, self.y0]) / cell).astype(int), 0, [nx - 1, ny - 1])
        free[gi[0], gi[1]] = True
        idx = -np.ones((nx, ny), int)
        idx[free] = np.arange(int(free.sum()))
        rows, cols, w = [], [], []
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):   # 8-connected: each neighbour pair once
            a = idx[0:nx - dx, max(0, -dy):ny - max(0, dy)]
            b = idx[dx:nx, max(0, dy):ny - max(0, -dy)]
            ok = (a >= 0) & (b >= 0)
            rows.append(a[ok]); cols.append(b[ok]); w.append(np.full(int(ok.sum()), cell * np.hypot(dx, dy)))
        r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        n = int(free.sum())
        Gm = coo_matrix((np.r_[ww, ww], (np.r_[r, c], np.r_[c, r])), shape=(n, n)).tocsr()
        g = dijkstra(Gm, directed=False, indices=int(idx[gi[0], gi[1]]))
        G = np.full((nx, ny), np.inf)
        G[free] = g
        # Cells that are blocked or unreachable: the G of the nearest reachable cell plus the
        # distance to it (a continuous extension; the collision cost handles real contact).
        reach = np.isfinite(G)
        dist, (ii, jj) = distance_transform_edt(~reach, sampling=cell, return_indices=True)
        self.G = np.where(reach, G, G[ii, jj] + dist)

    @staticmethod
    def _clearance(problem: Problem, pts, n_boundary: int = 48):
        """Signed distance of points to the nearest polygonized obstacle boundary (k-d tree)."""
        out = np.full(len(pts), np.inf)
        for sh, T in zip(problem.obstacle_shapes, problem.obstacle_poses):
            b = metrics.boundary(sh, n_boundary) @ T[:2, :2].T + T[:2, 2]
            d, _ = cKDTree(b).query(pts)
            inside = metrics._log_g(sh, (pts - T[:2, 2]) @ T[:2, :2]) < 0
            out = np.minimum(out, np.where(inside, -d, d))
        return out

    def __call__(self, xy):
        """Bilinear G at points (..., 2) (clamped to the grid)."""
        nx, ny = self.G.shape
        u = np.clip((xy[..., 0] - self.x0) / self.h, 0.0, nx - 1.000001)
        v = np.clip((xy[..., 1] - self.y0) / self.h, 0.0, ny - 1.000001)
        i, j = np.floor(u).astype(int), np.floor(v).astype(int)
        fu, fv = u - i, v - j
        G = self.G
        return ((1 - fu) * (1 - fv) * G[i, j] + fu * (1 - fv) * G[i + 1, j]
                + (1 - fu) * fv * G[i, j + 1] + fu * fv * G[i + 1, j + 1])


def run_mppi(problem: Problem, seed: int = 0, **options) -> Result:
    o = dict(DEFAULTS)
    unknown = set(options) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"mppi: unknown option(s) {sorted(unknown)} (known: {', '.join(DEFAULTS)})")
    o.update(options)
    rng = np.random.default_rng(seed)
    N, H = int(o["rollouts"]), int(o["horizon"])
    sig0, vmax = np.asarray(o["sigma"], float), np.asarray(o["v_max"], float)
    sig2 = float(sig0 @ sig0)
    lo, hi = problem.joint_lo, problem.joint_hi
    tgt, g, chk = problem.target, problem.geom, problem.checker
    margin = float(o["margin"])
    a = float(o["noise_corr"])
    if not 0.0 <= a < 1.0:
        raise ValueError(f"mppi: noise_corr must be in [0, 1), got {a!r}")

    win = int(o["smooth_window"])
    if win < 1 or win % 2 == 0:
        raise ValueError(f"mppi: smooth_window must be an odd integer >= 1, got {o['smooth_window']!r}")
    kernel = np.ones(win) / win if win > 1 else None
    knorm = np.convolve(np.ones(H), kernel, mode="same") if kernel is not None else None

    t0 = time.perf_counter()
    ctg, zg = None, None
    if o["cost_to_go"]:
        zg = goal_pose(problem)
        if zg is not None:
            from ..planner.plan import footprint_radius

            ctg = CostToGo(problem, zg[:2], float(o["grid"]), footprint_radius(problem.cfg))
            # the collision hinge must not exceed what the goal pose allows (else it walls the goal off)
            margin = min(margin, max(0.01, chk.min_distance(zg, 1.0) - 0.01))
    t_map = time.perf_counter() - t0

    def target_cost(Z):
        e = g.eef_many(Z.reshape(-1, 5)).reshape(Z.shape[:-1] + (3,))
        dp2 = np.sum((e[..., :2] - tgt[:2]) ** 2, axis=-1)
        dh = _wrap(e[..., 2] - tgt[2])
        if ctg is not None:
            # far from the target the cost-to-go guides; the end-effector's straight-line pull
            # saturates (Cauchy: quadratic within ~r_near, bounded by w_pos r_near^2 beyond)
            r2 = o["r_near"] ** 2
            dp2 = dp2 / (1.0 + dp2 / r2)
        c = o["w_pos"] * dp2 + o["w_head"] * dh * dh
        if ctg is not None:
            c = c + o["w_ctg"] * ctg(Z[..., :2])
            dq = Z[..., 2:] - zg[2:]
            dq[..., 0] = _wrap(dq[..., 0])
            c = c + o["w_goal_pose"] * np.sum(dq * dq, axis=-1)
        return c

    z = problem.start.copy()
    U = np.zeros((H, 5))
    path = [z.copy()]
    status = "max_steps"
    n_dist, guarded = 0, 0
    dist_eef = float(np.linalg.norm(g.eef_many(z[None])[0, :2] - tgt[:2]))
    d_now = float(chk.min_distance(z, 1.0))
    for step in range(int(o["max_steps"])):
        f = min(dist_eef / o["anneal_distance"], d_now / o["anneal_clearance"])
        sig = sig0 * float(np.clip(f, o["anneal_min"], 1.0))
        w_ = rng.standard_normal((N, H, 5))
        if a > 0.0:
            for t in range(1, H):
                w_[:, t] = a * w_[:, t - 1] + np.sqrt(1.0 - a * a) * w_[:, t]
        eps = w_ * sig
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
        lam = float(o["temperature"])
        if o["temperature_relative"]:
            lam *= max(float(S.mean() - S.min()), 1e-12)
        w = np.exp(-(S - S.min()) / lam)
        w /= w.sum()
        dU = np.einsum("k,khc->hc", w, eps)
        if kernel is not None:   # smooth the update along the horizon (moving average, edges renormalized)
            dU = np.stack([np.convolve(dU[:, c], kernel, mode="same") for c in range(5)], axis=1) / knorm[:, None]
        U = np.clip(U + dU, -vmax, vmax)
        z_new = z + U[0]
        z_new[3:] = np.clip(z_new[3:], lo, hi)
        d_new = float(chk.min_distance(z_new, 1.0))
        if d_new <= 0.0:
            guarded += 1
            free = np.nonzero(d[:, 0] > 0.0)[0]
            z_new = Z[free[np.argmin(S[free])], 0].copy() if free.size else z.copy()
            d_new = float(chk.min_distance(z_new, 1.0))
        z, d_now = z_new, d_new
        path.append(z.copy())
        U = np.vstack([U[1:], U[-1:]])
        e = g.eef_many(z[None])[0]
        dist_eef = float(np.linalg.norm(e[:2] - tgt[:2]))
        ok, _, _ = metrics.reached(e, tgt)
        if ok:
            status = "reached"
            break
    elapsed = time.perf_counter() - t0
    Zp = np.array(path)
    s = np.linspace(0.0, 1.0, len(Zp))        # one MPPI step = one time step
    info = {"status": status, "steps": len(Zp) - 1, "distance_queries": n_dist, "guarded_steps": guarded,
            "cost_to_go_map_s": t_map, "cost_to_go_radius_m": (ctg.radius if ctg is not None else None),
            "collision_margin_m": margin,
            **{k: (list(v) if isinstance(v, tuple) else v) for k, v in o.items()}}
    return Result("mppi", seed, s, Zp, elapsed, info=info)
