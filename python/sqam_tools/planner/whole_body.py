"""The equilibrium-manifold local planner in 3D (paper eq. 7-10 with the vehicle's height and the
arm's pitch joint; docs/planner.md "3D whole-body planning").

State z = [x, y, z, psi, theta1, theta2, theta3]: eq. 9's z_sys with the vehicle height z and the
pitch joint theta2 added (roll and pitch stay at the equilibrium 0, as in the planar model). The
robot is the full 3D model (``AerialManipulator.body_poses``: the tilted propeller discs and the
two links), the obstacles are the scenario's 3D SQs (no sections), and every (robot SQ,
obstacle) pair keeps a warm-started 3D closest-point proxy (C++ ``closest_points`` on
``Superquadric3``), exactly as the planar planner does in 2D:

    W = W_px + W_tgt + W_post
    W_px   = sum_ij 1/2 k(e_ij) e_ij^2,  e_ij = d_ij - d'            (eq. 7, proxies frozen)
    W_tgt  = 1/2 (u - z_EEF)^T K (u - z_EEF),  z_EEF = [p_EEF (3); psi + theta1 + theta3]
    W_post = 1/2 k_post (theta1^2 + theta3^2) + 1/2 k_pitch theta2^2

K = diag(K_tgt[0], K_tgt[1], K_tgt[0], K_tgt[2]) (the vertical stiffness is the horizontal
one). The heading of the end-effector is the planar formula psi + theta1 + theta3: exact at
theta2 = 0, a proxy (the yaw of the link-2 axis differs by O(theta2^2 theta3)) elsewhere.

Derivatives with the proxies frozen (gradient exact by the envelope theorem; Hessian without
the chain's second derivatives, a Gauss-Newton form -- the planar C++ planner adds them; here
the Levenberg floor and the step control carry the difference):

    d_z W_ij  = -(k' e^2/2 + k e) n^T J
    d2_zz W_ij ~ (k'' e^2/2 + 2 k' e) J^T n n^T J + k J^T J

The integrator is eq. 10a-b in the planar planner's form (``cpp/src/planar_planner.cpp``):
explicit Euler with eta h <= 1, a bound on any robot point's motion per step, halving on
penetration, then Newton settling at the final u. Python over the bound C++ geometry, one proxy
solve per step: the reference of the C++ port (``_core.WholeBodyPlanner``,
cpp/include/sqam/whole_body_planner.hpp), which :func:`.plan3d.plan_3d` runs by default
(:class:`CppWholeBody`; this module's planner behind the same interface: :class:`PythonWholeBody`;
agreement: python/tests/test_whole_body_cpp.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core

N_ROBOT = 8
_FRAME = np.array([0, 0, 0, 0, 0, 0, 1, 2])  # body, link 1, link 2 of each robot SQ


@dataclass(frozen=True)
class WholeBodyOptions:
    """The 3D local planner's settings beyond the planar ones (LocalPlannerSettings)."""

    k_pitch: float = 2.0      # [N m/rad] posture stiffness on theta2 (= k_post): the vehicle climbs, the arm stays level
    max_steps: int = 6000     # [-] path-phase steps at most


def _cross(a, B):
    """a x B[k] for a (3,) and B (P, 3) (np.cross is slow on small arrays)."""
    return np.stack([a[1] * B[:, 2] - a[2] * B[:, 1], a[2] * B[:, 0] - a[0] * B[:, 2],
                     a[0] * B[:, 1] - a[1] * B[:, 0]], axis=-1)


def wrap(a):
    return np.remainder(a + np.pi, 2.0 * np.pi) - np.pi


def xi_of(z):
    """q (6), theta (3) of a 3D state z (7)."""
    z = np.asarray(z, float)
    return np.array([z[0], z[1], z[2], 0.0, 0.0, z[3]]), z[4:7].copy()


class Chain:
    """Kinematics of the 3D state: joint positions and axes, point Jacobians, end-effector."""

    def __init__(self, cfg: dict):
        arm = cfg["arm"]
        self.mount = np.asarray(arm["mount"], float)
        self.l1, self.l2 = (float(v) for v in arm["link_lengths"])
        lim_lo, lim_hi = np.deg2rad(arm["joint_min_deg"]), np.deg2rad(arm["joint_max_deg"])
        self.joint_lo, self.joint_hi = np.asarray(lim_lo, float), np.asarray(lim_hi, float)
        # the largest distance of a robot point from the body centre (step control)
        self.reach = float(np.hypot(np.hypot(*self.mount[:2]) + self.l1 + self.l2, self.mount[2]))

    def joints(self, z):
        """(p, m, j2, e, R1, R2, a2, a3): body centre, joint-1/2 centre, joint 3, end-effector,
        link frames, the pitch axis and the joint-3 axis (world)."""
        x, y, h, psi, t1, t2, t3 = z
        c0, s0 = np.cos(psi), np.sin(psi)
        c1, s1 = np.cos(psi + t1), np.sin(psi + t1)
        c2, s2 = np.cos(t2), np.sin(t2)
        c3, s3 = np.cos(t3), np.sin(t3)
        p = np.array([x, y, h])
        m = p + np.array([c0 * self.mount[0] - s0 * self.mount[1], s0 * self.mount[0] + c0 * self.mount[1], self.mount[2]])
        Rz1 = np.array([[c1, -s1, 0.0], [s1, c1, 0.0], [0.0, 0.0, 1.0]])
        Ry2 = np.array([[c2, 0.0, s2], [0.0, 1.0, 0.0], [-s2, 0.0, c2]])
        R1 = Rz1 @ Ry2
        R2 = R1 @ np.array([[c3, -s3, 0.0], [s3, c3, 0.0], [0.0, 0.0, 1.0]])
        j2 = m + self.l1 * R1[:, 0]
        e = j2 + self.l2 * R2[:, 0]
        return p, m, j2, e, R1, R2, Rz1[:, 1], R1[:, 2]

    def point_jacobians(self, z, pts, frames, jt=None):
        """(P, 3, 7) Jacobians of world points `pts` (P, 3) attached to `frames` (0 body, 1 link 1,
        2 link 2); jt: :meth:`joints` of z (computed if None)."""
        p, m, j2, _, _, _, a2, a3 = self.joints(z) if jt is None else jt
        P = len(pts)
        J = np.zeros((P, 3, 7))
        J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
        J[:, 0, 3], J[:, 1, 3] = p[1] - pts[:, 1], pts[:, 0] - p[0]   # psi: e_z x (x - p)
        arm = frames >= 1
        if arm.any():
            rm = pts[arm] - m
            J[arm, 0, 4], J[arm, 1, 4] = -rm[:, 1], rm[:, 0]          # theta1: e_z x (x - m)
            J[arm, :, 5] = _cross(a2, rm)                             # theta2: a2 x (x - m)
        l2 = frames == 2
        if l2.any():
            J[l2, :, 6] = _cross(a3, pts[l2] - j2)                    # theta3: a3 x (x - j2)
        return J

    def eef(self, z, jt=None):
        """End-effector [x, y, z, heading] (heading: psi + theta1 + theta3)."""
        e = (self.joints(z) if jt is None else jt)[3]
        return np.array([e[0], e[1], e[2], z[3] + z[4] + z[6]])

    def eef_many(self, Z):
        return np.array([self.eef(z) for z in np.asarray(Z, float)])

    def eef_jacobian(self, z, jt=None):
        """(4, 7) Jacobian of eef(z)."""
        jt = self.joints(z) if jt is None else jt
        J = np.zeros((4, 7))
        J[:3] = self.point_jacobians(z, jt[3][None], np.array([2]), jt)[0]
        J[3, [3, 4, 6]] = 1.0
        return J

    def motion_bound(self, dz) -> float:
        """Upper bound on any robot point's displacement for a state change dz."""
        a = np.abs(dz)
        return float(np.linalg.norm(dz[:3]) + self.reach * a[3] + (self.l1 + self.l2) * (a[4] + a[5]) + self.l2 * a[6])


class WholeBodyPotential:
    """W, d_z W, d2_zz W and d2_zu W of the module doc, with the proxy pairs' warm starts."""

    def __init__(self, am, st, obstacles, options: WholeBodyOptions = WholeBodyOptions()):
        self.am, self.st, self.opt = am, st, options
        self.cfg = am.config
        self.chain = Chain(self.cfg)
        self.robot = [sq.core for sq in am.robot_superquadrics()]
        self.r_robot = np.array([np.linalg.norm(sq.a) for sq in am.robot_superquadrics()])
        self.obs = [sq.core for sq, _ in obstacles]
        self.obs_T = [np.asarray(T, float) for _, T in obstacles]
        self.m = len(obstacles)
        self.obs_R = np.array([T[:3, :3] for T in self.obs_T]).reshape(-1, 3, 3)
        self.obs_t = np.array([T[:3, 3] for T in self.obs_T]).reshape(-1, 3)
        self.obs_a = np.array([sq.a for sq, _ in obstacles], float).reshape(-1, 3)
        self.K = np.array([st.K_tgt[0], st.K_tgt[1], st.K_tgt[0], st.K_tgt[2]], float)
        self.warm = {}
        self.evaluations = 0

    def reset(self):
        self.warm = {}

    def poses(self, z):
        q, th = xi_of(z)
        return np.asarray(self.am.core.body_poses(q, th), float)

    def proxies(self, z):
        """The non-culled pairs at z: (i, j, distance, point on the robot, normal towards the obstacle)."""
        self.evaluations += 1
        if self.m == 0:
            return None
        P = self.poses(z)
        c = P[:, :3, 3]
        # lower bound: distance of each robot SQ's bounding sphere to each obstacle's box
        loc = np.einsum("jba,jib->jia", self.obs_R, c[None] - self.obs_t[:, None])   # (m, 8, 3) in obstacle frames
        out = np.maximum(np.abs(loc) - self.obs_a[:, None], 0.0)
        lb = np.linalg.norm(out, axis=2) - self.r_robot[None]                          # (m, 8)
        jj, ii = np.nonzero(lb - self.st.margin <= self.st.cull_distance)
        n = len(ii)
        d = np.empty(n)
        pa = np.empty((n, 3))
        nn = np.empty((n, 3))
        for k, (i, j) in enumerate(zip(ii.tolist(), jj.tolist())):
            r = _core.closest_points(self.robot[i], P[i], self.obs[j], self.obs_T[j], self.warm.get((i, j)), 40, 1e-12)
            self.warm[(i, j)] = r.warm_start
            d[k] = r.distance
            pa[k] = r.point_a
            v = np.asarray(r.normal, float)
            if not v @ v > 0.5:  # degenerate: towards the obstacle centre
                v = self.obs_t[j] - pa[k]
                v = v / max(np.linalg.norm(v), 1e-300)
            nn[k] = v
        return ii, jj, d, pa, nn

    def evaluate(self, z, u, pairs, order: int = 2):
        """(W, grad (7), hess (7x7), hess_zu (7x4), min distance) at z with the given proxies."""
        st, ch = self.st, self.chain
        z = np.asarray(z, float)
        jt = ch.joints(z)
        W = 0.0
        g = np.zeros(7)
        H = np.zeros((7, 7))
        dmin = np.inf
        if pairs is not None and len(pairs[0]):
            ii, jj, d, pa, nn = pairs
            dmin = float(d.min())
            e = d - st.margin
            t = np.tanh(e / st.d0)
            sech2 = 1.0 - t * t
            k = st.k_min + 0.5 * (1.0 - t) * st.k_max
            dk = -0.5 * st.k_max * sech2 / st.d0
            ddk = st.k_max * sech2 * t / (st.d0 * st.d0)
            W += float(np.sum(0.5 * k * e * e))
            if order >= 1:
                J = ch.point_jacobians(z, pa, _FRAME[ii], jt)
                nJ = np.einsum("pa,pab->pb", nn, J)
                g += -((0.5 * dk * e * e + k * e)[:, None] * nJ).sum(0)
                if order >= 2:
                    H += np.einsum("p,pa,pb->ab", 0.5 * ddk * e * e + 2.0 * dk * e, nJ, nJ)
                    H += np.einsum("p,pca,pcb->ab", k, J, J)
        ze = ch.eef(z, jt)
        r = np.asarray(u, float) - ze
        r[3] = wrap(r[3])
        Kr = self.K * r
        W += 0.5 * float(r @ Kr)
        kp = np.array([st.k_post, self.opt.k_pitch, st.k_post])
        W += 0.5 * float(kp @ (z[4:] ** 2))
        if order < 1:
            return W, None, None, None, dmin
        Je = ch.eef_jacobian(z, jt)
        g -= Je.T @ Kr
        g[4:] += kp * z[4:]
        if order < 2:
            return W, g, None, None, dmin
        H += Je.T @ (self.K[:, None] * Je)
        H[4:, 4:] += np.diag(kp)
        Hzu = -(Je.T * self.K[None, :])
        return W, g, H, Hzu, dmin


@dataclass
class WholeBodyRun:
    s: np.ndarray        # (N,) path parameter of each sample (settling samples at 1)
    z: np.ndarray        # (N, 7)
    u: np.ndarray        # (N, 4)
    info: dict


def _solve(H, rhs, mu_min):
    lam, V = np.linalg.eigh(H)
    shifted = lam[0] < mu_min
    if shifted:
        lam = lam + (mu_min - lam[0])
    return V @ ((V.T @ rhs) / lam), shifted


def run_whole_body(pot: WholeBodyPotential, z0, u_via, s_via) -> WholeBodyRun:
    """eq. 10a-b along the via points (n, 4) at path parameters s_via, then settling (module doc)."""
    st, ch = pot.st, pot.chain
    z = np.asarray(z0, float).copy()
    u_via, s_via = np.asarray(u_via, float), np.asarray(s_via, float)
    h_max = 1.0 / st.eta
    S, Z, U = [float(s_via[0])], [z.copy()], [u_via[0].copy()]
    info = {"steps": 0, "halvings": 0, "levenberg": 0, "settle_steps": 0, "status": "solved"}
    pot.reset()
    pairs = pot.proxies(z)
    dmin = np.inf
    steps = 0
    for k in range(len(s_via) - 1):
        ds = s_via[k + 1] - s_via[k]
        if not ds > 0.0:
            continue
        u0, du = u_via[k], (u_via[k + 1] - u_via[k]) / ds
        du[3] = wrap(u_via[k + 1][3] - u_via[k][3]) / ds
        s, h = 0.0, h_max
        while s < ds * (1.0 - 1e-12):
            h = min(h, ds - s)
            u = u0 + s * du
            _, g, H, Hzu, dm = pot.evaluate(z, u, pairs)
            dmin = min(dmin, dm)
            v, sh = _solve(H, -(Hzu @ du + st.eta * g), st.mu_min)
            info["levenberg"] += int(sh)
            hk = h
            b = ch.motion_bound(v) * hk
            if b > st.max_point_step:
                hk *= st.max_point_step / b
            zn = z + hk * v
            for _ in range(st.max_halvings):
                pairs = pot.proxies(zn)
                if pairs is None or not len(pairs[2]) or pairs[2].min() >= 0.0:
                    break
                hk *= 0.5
                zn = z + hk * v
                info["halvings"] += 1
            z = zn
            s += hk
            steps += 1
            h = min(h_max, 2.0 * hk)
            S.append(float(s_via[k] + s))
            Z.append(z.copy())
            U.append(u0 + s * du)
            if steps >= pot.opt.max_steps:
                info["status"] = "iteration_limit"
                break
        if info["status"] != "solved":
            break
    info["steps"] = steps
    n_path = len(S)
    # settling at the final u: Newton steps with the same step bound, W must not increase
    uf = u_via[-1]
    W, g, H, _, dm = pot.evaluate(z, uf, pairs)
    dmin = min(dmin, dm)
    for _ in range(st.settle_max_steps):
        if np.linalg.norm(g) <= st.settle_tolerance:
            break
        v, _ = _solve(H, -g, st.mu_min)
        t = 1.0
        b = ch.motion_bound(v)
        if b > st.max_point_step:
            t = st.max_point_step / b
        accepted = False
        for _ in range(st.max_halvings + 1):
            zn = z + t * v
            pn = pot.proxies(zn)
            Wn, gn, Hn, _, dn = pot.evaluate(zn, uf, pn)
            if dn >= 0.0 and Wn <= W + 1e-12 * (1.0 + abs(W)):
                accepted = True
                break
            t *= 0.5
            info["halvings"] += 1
        if not accepted:
            pairs = pot.proxies(z)
            break
        z, pairs, W, g, H = zn, pn, Wn, gn, Hn
        dmin = min(dmin, dn)
        info["settle_steps"] += 1
        S.append(1.0)
        Z.append(z.copy())
        U.append(uf.copy())
    info["final_gradient"] = float(np.linalg.norm(g))
    if info["status"] == "solved" and info["final_gradient"] > st.settle_tolerance:
        info["status"] = "iteration_limit"
    info["min_distance"] = float(dmin)
    info["evaluations"] = pot.evaluations
    info["path_samples"] = n_path
    return WholeBodyRun(np.array(S), np.array(Z), np.array(U), info)


class PythonWholeBody:
    """The local planner of this module (:class:`WholeBodyPotential` + :func:`run_whole_body`, the
    reference of the C++ one) behind the interface :func:`.plan3d.plan_3d` takes as
    ``local_planner``: built once per plan on the scene, ``run(z0, u_via, s_via)`` per route,
    ``eef_many(Z)``. ``info["evaluations"]`` counts the run's own proxy updates."""

    def __init__(self, am, st, obstacles, options: WholeBodyOptions = WholeBodyOptions()):
        self.pot = WholeBodyPotential(am, st, obstacles, options)

    def run(self, z0, u_via, s_via) -> WholeBodyRun:
        before = self.pot.evaluations
        r = run_whole_body(self.pot, z0, u_via, s_via)
        r.info["evaluations"] = self.pot.evaluations - before
        return r

    def eef_many(self, Z):
        return self.pot.chain.eef_many(Z)


def whole_body_settings(options: WholeBodyOptions = WholeBodyOptions()) -> "_core.WholeBodySettings":
    """The C++ WholeBodySettings of the options (validated: ValueError naming the field)."""
    wb = _core.WholeBodySettings()
    wb.k_pitch, wb.max_steps = float(options.k_pitch), int(options.max_steps)
    wb.validate()
    return wb


class CppWholeBody:
    """The C++ 3D local planner (``_core.WholeBodyPlanner``, cpp/include/sqam/whole_body_planner.hpp):
    the same algorithm as :class:`PythonWholeBody`, the default of :func:`.plan3d.plan_3d`."""

    def __init__(self, am, st, obstacles, options: WholeBodyOptions = WholeBodyOptions()):
        obs = [(sq.core if hasattr(sq, "core") else sq, np.asarray(T, float)) for sq, T in obstacles]
        self.planner = _core.WholeBodyPlanner(am.core, st, whole_body_settings(options), obs)

    def run(self, z0, u_via, s_via) -> WholeBodyRun:
        s, z, u, info = self.planner.run(np.asarray(z0, float), np.asarray(u_via, float), np.asarray(s_via, float))
        return WholeBodyRun(s, z, u, info)

    def eef_many(self, Z):
        return self.planner.eef(np.asarray(Z, float).reshape(-1, 7))


__all__ = ["Chain", "CppWholeBody", "PythonWholeBody", "WholeBodyOptions", "WholeBodyPotential", "WholeBodyRun",
           "run_whole_body", "whole_body_settings", "xi_of", "wrap"]
