"""Pure-numpy reference of the aerial-manipulator model, kinematics, DOB and plant RHS.

Written independently of the C++ where it can be: Xi is MATH.md 3's explicit table (the C++
builds it from the rotor geometry), B^-1 tau is a dense solve (the C++ uses the structure),
poses come from chains of 4x4 transforms, Q_dot and J_dot xi_dot come from complex-step
derivatives (exact to rounding) of Q and of the analytic Jacobian, and the plant's RHS is
assembled in the world frame. Same names and signatures as :mod:`sqam_tools.model`, except that
the configuration is a plain dict (the tests load and validate config/am.yaml with
``sqam_tools.load_config`` and pass the result): the reference reads no files.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from .geometry import Superquadric

_H = 1e-30  # complex-step size


# ----------------------------------------------------------------------------- rotations
def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.result_type(a, float))


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.result_type(a, float))


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.result_type(a, float))


def rotation_zyx(phi):
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return _rz(phi[2]) @ _ry(phi[1]) @ _rx(phi[0])


def euler_rate_matrix(phi):
    """Q(phi), omega_body = Q phi_dot (MATH.md 1)."""
    r, p = phi[0], phi[1]
    return np.array(
        [[1, 0, -np.sin(p)], [0, np.cos(r), np.sin(r) * np.cos(p)], [0, -np.sin(r), np.cos(r) * np.cos(p)]],
        dtype=np.result_type(r, p, float),
    )


def euler_rate_matrix_dot(phi, phi_dot):
    """dQ/dt by complex step along phi_dot."""
    phi = np.asarray(phi, float)
    return euler_rate_matrix(phi + 1j * _H * np.asarray(phi_dot, float)).imag / _H


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _homog(R, t):
    R, t = np.asarray(R), np.asarray(t)
    T = np.eye(4, dtype=np.result_type(R, t, float))
    T[:3, :3] = R
    T[:3, 3] = t
    return T


class AerialManipulator:
    """Numpy reference with the same surface as :class:`sqam_tools.AerialManipulator`."""

    def __init__(self, config: dict):
        if not isinstance(config, dict):
            raise TypeError("reference AerialManipulator: config must be the configuration dict "
                            f"(e.g. sqam_tools.load_config()), got {type(config).__name__}")
        c = config
        self.config = c
        v, a = c["vehicle"], c["arm"]
        self.m = v["mass"]
        self.J = np.diag(v["inertia"])
        self.g = v["gravity"]
        self.cos_min = v["gimbal_cos_min"]
        self.thrust_limits = (v["thrust_min"], v["thrust_max"])
        L, k_f = v["arm_length"], v["drag_coefficient"]
        s, co = math.sin(math.radians(v["tilt_deg"])), math.cos(math.radians(v["tilt_deg"]))
        P1, P2, r = L * co - k_f * s, L * s + k_f * co, math.sqrt(3) / 2
        # MATH.md 3, explicit (valid for the default azimuths and spins, which the test config keeps)
        self.Xi = np.array(
            [
                [-s / 2, -s / 2, s, -s / 2, -s / 2, s],
                [-r * s, r * s, 0, -r * s, r * s, 0],
                [co] * 6,
                [-P1 / 2, P1 / 2, P1, P1 / 2, -P1 / 2, -P1],
                [-r * P1, -r * P1, 0, r * P1, r * P1, 0],
                [-P2, P2, -P2, P2, -P2, P2],
            ]
        )
        az = np.radians(v["rotor_azimuth_deg"])
        self.rotor_r = L * np.stack([np.cos(az), np.sin(az), np.zeros(6)], axis=1)
        self.rotor_n = self.Xi[:3].T.copy()
        self.prop_height = c["propellers"]["height"]
        self.mount = np.array(a["mount"])
        self.l = np.array(a["link_lengths"])
        self.joint_min = np.radians(a["joint_min_deg"])
        self.joint_max = np.radians(a["joint_max_deg"])
        self.joint_speed_max = np.array(a["joint_speed_max"])
        self.arm_masses = np.array([a["link_masses"][0], a["link_masses"][1], a["eef_mass"]])
        self.plant_cfg = c["plant"]
        ctl = c["controller"]
        self.Kp, self.Kd = np.array(ctl["Kp"]), np.array(ctl["Kd"])
        self.rate_hz = ctl["rate_hz"]
        self.dob_a0, self.dob_a1, self.dob_eps = (np.array(ctl[k]) for k in ("dob_a0", "dob_a1", "dob_eps"))

    # ------------------------------------------------------------------ dynamics (eq. 1-2)
    def mass_matrix(self, phi):
        Q = euler_rate_matrix(np.asarray(phi, float))
        M = np.zeros((6, 6))
        M[:3, :3] = self.m * np.eye(3)
        M[3:, 3:] = Q.T @ self.J @ Q
        return M

    def coriolis(self, phi, phi_dot):
        phi, phi_dot = np.asarray(phi, float), np.asarray(phi_dot, float)
        Q, Qd = euler_rate_matrix(phi), euler_rate_matrix_dot(phi, phi_dot)
        w = Q @ phi_dot
        return np.concatenate([np.zeros(3), Q.T @ (self.J @ Qd @ phi_dot + np.cross(w, self.J @ w))])

    def gravity(self):
        return np.array([0, 0, self.m * self.g, 0, 0, 0], dtype=float)

    def allocation(self, phi):
        phi = np.asarray(phi, float)
        return scipy.linalg.block_diag(rotation_zyx(phi), euler_rate_matrix(phi).T) @ self.Xi

    def _check_phi(self, phi):
        if not np.all(np.isfinite(phi)):
            raise ValueError("non_finite_input")
        if not abs(math.cos(phi[1])) >= self.cos_min:
            raise ValueError("gimbal_lock (|cos(pitch)| below vehicle.gimbal_cos_min)")

    def thrusts(self, phi, tau):
        phi = np.asarray(phi, float)
        self._check_phi(phi)
        return np.linalg.solve(self.allocation(phi), np.asarray(tau, float))

    def solve_mass(self, phi, tau):
        phi = np.asarray(phi, float)
        self._check_phi(phi)
        return np.linalg.solve(self.mass_matrix(phi), np.asarray(tau, float))

    # ------------------------------------------------------------------ kinematics
    def _arm_T(self, theta):
        """Body-frame 4x4 transforms of Link1 and Link2 frames (chains of elementary moves)."""
        T1 = _homog(_rz(theta[0]) @ _ry(theta[1]), self.mount)
        T12 = _homog(_rz(theta[2]), np.array([self.l[0], 0, 0]))
        return T1, T1 @ T12

    def body_poses(self, q, theta):
        q, theta = np.asarray(q, float), np.asarray(theta, float)
        Tw = _homog(rotation_zyx(q[3:]), q[:3])
        out = np.zeros((8, 4, 4))
        for i in range(6):
            n = self.rotor_n[i]
            x = self.rotor_r[i] / np.linalg.norm(self.rotor_r[i])
            Rd = np.stack([x, np.cross(n, x), n], axis=1)
            out[i] = Tw @ _homog(Rd, self.rotor_r[i] + np.array([0, 0, self.prop_height]))
        T1, T2 = self._arm_T(theta)
        out[6] = Tw @ T1 @ _homog(np.eye(3), [self.l[0] / 2, 0, 0])
        out[7] = Tw @ T2 @ _homog(np.eye(3), [self.l[1] / 2, 0, 0])
        return out

    def eef_pose(self, q, theta):
        q, theta = np.asarray(q, float), np.asarray(theta, float)
        T1, T2 = self._arm_T(theta)
        return _homog(rotation_zyx(q[3:]), q[:3]) @ T2 @ _homog(np.eye(3), [self.l[1], 0, 0])

    @staticmethod
    def _frame(frame):
        return {"body": 0, "link1": 1, "link2": 2}.get(frame, frame)

    def _s(self, frame, r, theta):
        """Body-frame position of an attached point (complex-safe)."""
        r = np.asarray(r)
        if frame == 0:
            return r.astype(np.result_type(r, theta, float))
        R1 = _rz(theta[0]) @ _ry(theta[1])
        if frame == 1:
            return self.mount + R1 @ r
        return self.mount + R1 @ (np.array([self.l[0], 0, 0]) + _rz(theta[2]) @ r)

    def _position(self, frame, r, xi):
        return xi[:3] + rotation_zyx(xi[3:6]) @ self._s(frame, r, xi[6:9])

    def arm_weight_wrench(self, q, theta):
        """Generalized force holding the arm's weight (kinematics.hpp arm_weight_wrench):
        [0; Q^T sum_k s_k x R^T (m_k g e3)], s_k the body positions of the link midpoints and the
        end-effector, m_k their point masses."""
        q, theta = np.asarray(q, float), np.asarray(theta, float)
        R = rotation_zyx(q[3:])
        down = R.T @ np.array([0.0, 0.0, self.g])
        pts = ((1, [self.l[0] / 2, 0, 0]), (2, [self.l[1] / 2, 0, 0]), (2, [self.l[1], 0, 0]))
        tau = sum(mk * np.cross(self._s(f, r, theta), down) for mk, (f, r) in zip(self.arm_masses, pts))
        return np.r_[np.zeros(3), euler_rate_matrix(q[3:]).T @ tau]

    def _jacobian(self, frame, r, xi):
        """Analytic 3x9 Jacobian from derivative matrices dR/dangle (complex-safe)."""
        dRx = lambda a: np.array([[0, 0, 0], [0, -np.sin(a), -np.cos(a)], [0, np.cos(a), -np.sin(a)]])
        dRy = lambda a: np.array([[-np.sin(a), 0, np.cos(a)], [0, 0, 0], [-np.cos(a), 0, -np.sin(a)]])
        dRz = lambda a: np.array([[-np.sin(a), -np.cos(a), 0], [np.cos(a), -np.sin(a), 0], [0, 0, 0]])
        phi, th = xi[3:6], xi[6:9]
        s = self._s(frame, r, th)
        R = rotation_zyx(phi)
        J = np.zeros((3, 9), dtype=np.result_type(xi, float))
        J[:, :3] = np.eye(3)
        J[:, 3] = _rz(phi[2]) @ _ry(phi[1]) @ dRx(phi[0]) @ s
        J[:, 4] = _rz(phi[2]) @ dRy(phi[1]) @ _rx(phi[0]) @ s
        J[:, 5] = dRz(phi[2]) @ _ry(phi[1]) @ _rx(phi[0]) @ s
        if frame != 0:
            inner = np.asarray(r) if frame == 1 else np.array([self.l[0], 0, 0]) + _rz(th[2]) @ np.asarray(r)
            J[:, 6] = R @ dRz(th[0]) @ _ry(th[1]) @ inner
            J[:, 7] = R @ _rz(th[0]) @ dRy(th[1]) @ inner
            if frame == 2:
                J[:, 8] = R @ _rz(th[0]) @ _ry(th[1]) @ dRz(th[2]) @ np.asarray(r)
        return J

    def point_jacobian(self, frame, r_local, q, theta, q_dot=None, theta_dot=None):
        """(position, J 3x9, J_dot [q_dot; theta_dot])."""
        q_dot = np.zeros(6) if q_dot is None else q_dot
        theta_dot = np.zeros(3) if theta_dot is None else theta_dot
        f = self._frame(frame)
        xi = np.concatenate([q, theta]).astype(float)
        xid = np.concatenate([q_dot, theta_dot]).astype(float)
        J = self._jacobian(f, r_local, xi)
        Jd = self._jacobian(f, r_local, xi + 1j * _H * xid).imag / _H
        return self._position(f, np.asarray(r_local, float), xi), J, Jd @ xid

    def robot_superquadrics(self, planar: bool = False):
        """The eight robot SQs as reference Superquadrics: six propeller discs, then the links
        (semi-axes l_k / 2 along the link and its half width across it); ``planar``: top views."""
        arm, pr = self.config["arm"], self.config["propellers"]
        discs = [(np.asarray(pr["semi_axes"], float), np.asarray(pr["eps"], float))] * 6
        links = [(np.array([0.5 * L, w, w]), np.asarray(arm["link_eps"], float))
                 for L, w in zip(arm["link_lengths"], arm["link_half_widths"])]
        return [Superquadric(a[:2], e[1:]) if planar else Superquadric(a, e) for a, e in discs + links]

    # ------------------------------------------------------------------ planar (MATH.md 7)
    @staticmethod
    def _se2(x, y, a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, x], [s, c, y], [0, 0, 1]], dtype=np.result_type(x, y, a, float))

    def planar_poses(self, z_sys):
        x, y, psi, t1, t3 = z_sys
        Tb = self._se2(x, y, psi)
        out = np.zeros((8, 3, 3))
        for i in range(6):
            out[i] = Tb @ self._se2(self.rotor_r[i, 0], self.rotor_r[i, 1], 0.0)
        T1 = Tb @ self._se2(self.mount[0], self.mount[1], t1)
        out[6] = T1 @ self._se2(self.l[0] / 2, 0, 0)
        T2 = T1 @ self._se2(self.l[0], 0, t3)
        out[7] = T2 @ self._se2(self.l[1] / 2, 0, 0)
        return out

    def planar_eef(self, z_sys):
        x, y, psi, t1, t3 = z_sys
        T = self._se2(x, y, psi) @ self._se2(self.mount[0], self.mount[1], t1) @ self._se2(self.l[0], 0, t3)
        T = T @ self._se2(self.l[1], 0, 0)
        return np.array([T[0, 2], T[1, 2], psi + t1 + t3])

    def _planar_pos(self, f, r, z):
        x, y, psi, t1, t3 = z
        T = self._se2(x, y, psi)
        if f >= 1:
            T = T @ self._se2(self.mount[0], self.mount[1], t1)
        if f == 2:
            T = T @ self._se2(self.l[0], 0, t3)
        return (T @ np.array([r[0], r[1], 1.0]))[:2]

    def planar_point_jacobian(self, frame, r_local, z_sys):
        f = self._frame(frame)
        z = np.asarray(z_sys, float)
        J = np.stack([self._planar_pos(f, r_local, z + 1j * _H * e).imag / _H for e in np.eye(5)], axis=1)
        return self._planar_pos(f, r_local, z), J


# ----------------------------------------------------------------------------- DOB (eq. 15)
class DobController:
    """Reference of :class:`sqam_tools._core.DobController` (same step semantics)."""

    def __init__(self, model: AerialManipulator):
        self.model = model
        self.dt = 1.0 / model.rate_hz
        self.k0 = model.dob_a0 / model.dob_eps**2
        self.k1 = model.dob_a1 / model.dob_eps
        self.Phi, self.Gamma = [], []
        for i in range(6):
            A = np.array([[0, 1, 0], [-self.k0[i], -self.k1[i], self.k0[i]], [0, 0, 0]])
            E = scipy.linalg.expm(A * self.dt)
            self.Phi.append(E[:2, :2])
            self.Gamma.append(E[:2, 2])
        self.Phi, self.Gamma = np.array(self.Phi), np.array(self.Gamma)
        self.dob_enabled = True
        self.reset(np.zeros(6), np.zeros(6))

    def reset(self, q, q_dot, tau_hold=None):
        """Filters at rest; with tau_hold, as after a long hold with that generalized force."""
        m = self.model
        q, q_dot = np.asarray(q, float), np.asarray(q_dot, float)
        hold = m.coriolis(q[3:], q_dot[3:]) + m.gravity() if tau_hold is None else np.asarray(tau_hold, float)
        self.xq = np.stack([q, q_dot], axis=1)  # (6, 2): per axis [x1, x2]
        self.xp = np.stack([m.solve_mass(q[3:], hold), np.zeros(6)], axis=1)

    def step(self, q, q_dot, q_d, q_dot_d, dt):
        m = self.model
        q, q_dot = np.asarray(q, float), np.asarray(q_dot, float)
        phi = q[3:]
        M = m.mass_matrix(phi)
        cg = m.coriolis(phi, q_dot[3:]) + m.gravity()
        qdd_f = self.k0 * (q - self.xq[:, 0]) - self.k1 * self.xq[:, 1]
        d_hat = -M @ (self.xp[:, 0] - qdd_f) + cg
        tau = M @ (self.Kd_e(q_dot_d, q_dot) + m.Kp * (np.asarray(q_d) - q)) + cg
        if self.dob_enabled:
            tau = tau - d_hat
        T = m.thrusts(phi, tau)
        u = m.solve_mass(phi, tau)
        self.xq = np.einsum("ijk,ik->ij", self.Phi, self.xq) + self.Gamma * q[:, None]
        self.xp = np.einsum("ijk,ik->ij", self.Phi, self.xp) + self.Gamma * u[:, None]
        return tau, T, d_hat

    def Kd_e(self, q_dot_d, q_dot):
        return self.model.Kd * (np.asarray(q_dot_d, float) - q_dot)


# ----------------------------------------------------------------------------- plant RHS
def _quat_R(q):
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def gust_force(scenario: dict, t: float) -> np.ndarray:
    """Wind + fan gust force in F_W (same profile as the C++ plant)."""
    sc = scenario
    f = np.array(sc.get("wind_force", [0, 0, 0]), float)
    peak = sc.get("gust_peak", 0.0)
    if peak > 0:
        rise = sc.get("gust_rise", 0.5)
        t1 = t - sc.get("gust_start", 0.0)
        t2 = t1 - sc.get("gust_duration", 0.0)
        ramp = lambda tt: 0.0 if tt <= 0 else (1.0 if tt >= rise else 0.5 * (1 - math.cos(math.pi * tt / rise)))
        w = ramp(t1) - ramp(t2)
        if w != 0:
            turb = (math.sin(2 * math.pi * 0.7 * t1) + math.sin(2 * math.pi * 1.9 * t1 + 1) +
                    math.sin(2 * math.pi * 4.3 * t1 + 2)) / 3
            d = np.array(sc.get("gust_direction", [1, 0, 0]), float)
            f = f + peak * w * (1 + sc.get("gust_turbulence", 0.3) * turb) * d / np.linalg.norm(d)
    return f


def plant_derivative(model: AerialManipulator, scenario: dict, x, T_cmd, theta_d, t):
    """dx/dt of the simulator's plant, x = [p, v, quat(w,x,y,z), omega, theta, theta_dot, T] (25).

    Assembled in the world frame: unknowns p_ddot (world) and omega_dot (body); each arm point
    mass k has world acceleration p_ddot + R (omega_dot x s + omega x (omega x s) + 2 omega x
    s_dot + s_ddot); Newton for the whole system and Euler for the base plus the arm's moments.
    """
    m, sc = model, scenario
    x = np.asarray(x, float)
    p, v, qu, w, th, thd, T = x[:3], x[3:6], x[6:10], x[10:13], x[13:16], x[16:19], x[19:25]
    R = _quat_R(qu)
    pc = m.plant_cfg
    target = np.clip(theta_d, m.joint_min, m.joint_max)
    vcmd = np.clip(pc["servo_gain"] * (target - th), -m.joint_speed_max, m.joint_speed_max)
    thdd = (vcmd - thd) / pc["servo_time_constant"]
    Tdot = (np.clip(T_cmd, *m.thrust_limits) - T) / pc["motor_time_constant"]
    wrench = m.Xi @ T if sc.get("motors", True) else np.zeros(6)
    g = m.g if sc.get("gravity", True) else 0.0
    m_tot = m.m * (1 + sc.get("mass_error", 0.0))
    mk = m.arm_masses if sc.get("arm_dynamics", True) else np.zeros(3)
    mb = m_tot - mk.sum()
    Jb = np.diag(np.diag(m.J) * (1 + np.asarray(sc.get("inertia_error", [0, 0, 0]), float)))
    pts = [(1, [m.l[0] / 2, 0, 0]), (2, [m.l[1] / 2, 0, 0]), (2, [m.l[1], 0, 0])]
    # body-frame s, s_dot, s_ddot of the point masses from the reference Jacobians
    q0 = np.zeros(6)
    A = np.zeros((6, 6))
    b = np.zeros(6)
    # Newton (world): mb p_dd + sum mk xk_dd = R F_b + f_ext - m_tot g e3
    A[:3, :3] += mb * np.eye(3)
    b[:3] += R @ wrench[:3] + gust_force(sc, t) - m_tot * g * np.array([0, 0, 1])
    # Euler (body) of the base: Jb w_d + w x Jb w = tau_b - sum s_k x (R^T f_k)
    A[3:, 3:] += Jb
    b[3:] += wrench[3:] - np.cross(w, Jb @ w)
    for (f, r), mass in zip(pts, mk):
        if mass == 0:
            continue
        s, Js, _ = m.point_jacobian(f, r, q0, th, q0, thd)  # at q = 0 this is the body frame
        s_d = Js[:, 6:] @ thd
        _, _, bias = m.point_jacobian(f, r, q0, th, q0, thd)
        s_dd = Js[:, 6:] @ thdd + bias
        rest = np.cross(w, np.cross(w, s)) + 2 * np.cross(w, s_d) + s_dd  # body frame
        # x_k_dd = p_dd + R(-[s]x w_d + rest)
        A[:3, :3] += mass * np.eye(3)
        A[:3, 3:] += -mass * R @ skew(s)
        b[:3] -= mass * R @ rest
        # f_k = mk (x_k_dd + g e3) acts on the mass; the base feels -s x R^T f_k
        A[3:, :3] += mass * skew(s) @ R.T
        A[3:, 3:] += -mass * skew(s) @ skew(s)
        b[3:] -= mass * np.cross(s, rest + R.T @ np.array([0, 0, g]))
    acc = np.linalg.solve(A, b)
    wq, xq, yq, zq = qu
    ox, oy, oz = w
    qdot = 0.5 * np.array([-xq * ox - yq * oy - zq * oz, wq * ox + yq * oz - zq * oy,
                           wq * oy + zq * ox - xq * oz, wq * oz + xq * oy - yq * ox])
    return np.concatenate([v, acc[:3], qdot, acc[3:], thd, thdd, Tdot])
