"""The aerial manipulator (paper eq. 1-2, 15) backed by the C++ core, and the closed loop.

``AerialManipulator(config)`` is built from config/am.yaml (a path, a dict, or None for the
packaged default). Single states in, numpy arrays out; errors (gimbal lock, NaN) raise
ValueError with the status text. The same names exist in :mod:`sqam_tools.reference.model`.

``simulate(...)`` runs the whole closed loop (DOB inner loop + plant) in one C++ call and
returns the logs as numpy arrays.
"""
from __future__ import annotations

import numpy as np

from . import _core
from .config import load_config, plant_settings, to_settings
from .poses import quat_from_rotation

FRAMES = ("body", "link1", "link2")


class AerialManipulator:
    """Model, allocation and whole-body kinematics of the aerial manipulator."""

    def __init__(self, config=None):
        self.config = load_config(config)
        self.settings = to_settings(self.config)
        #: the robot file's plant: section, for the simulator (``_core.Plant``): not part of the flight model
        self.plant_settings = plant_settings(self.config)
        self._core = _core.AerialManipulatorCore(self.settings)

    @property
    def core(self) -> "_core.AerialManipulatorCore":
        """The bound C++ model, for the C++ objects built on it (``_core.Plant``,
        ``_core.DobController``, ``_core.PlanarPlanner``, ``_core.PlanarCollisionChecker``)."""
        return self._core

    # -- dynamics ------------------------------------------------------------------------
    @property
    def Xi(self) -> np.ndarray:
        """6x6 allocation thrusts -> body wrench [f_b; tau_b] (MATH.md 3)."""
        return self._core.Xi

    @property
    def mass(self) -> float:
        return self._core.mass

    @property
    def inertia(self) -> np.ndarray:
        return self._core.inertia

    def mass_matrix(self, phi):
        """M(phi) = blkdiag(m I3, Q^T J Q) (eq. 2)."""
        return self._core.mass_matrix(phi)

    def coriolis(self, phi, phi_dot):
        """C(phi, phi_dot) (eq. 2), a 6-vector."""
        return self._core.coriolis(phi, phi_dot)

    def gravity(self):
        """G = [m g e3; 0]."""
        return self._core.gravity()

    def allocation(self, phi):
        """B(phi) = blkdiag(R, Q^T) Xi."""
        return self._core.allocation(phi)

    def thrusts(self, phi, tau):
        """T = B^-1(phi) tau; ValueError on gimbal lock or NaN."""
        return self._core.thrusts(phi, tau)

    def solve_mass(self, phi, tau):
        """M^-1(phi) tau; ValueError on gimbal lock or NaN."""
        return self._core.solve_mass(phi, tau)

    # -- kinematics ----------------------------------------------------------------------
    def body_poses(self, q, theta):
        """(8, 4, 4) world poses of the robot SQs: propellers 0..5, link 1, link 2."""
        return self._core.body_poses(q, theta)

    def eef_pose(self, q, theta):
        """4x4 world pose of the end-effector."""
        return self._core.eef_pose(q, theta)

    def point_jacobian(self, frame, r_local, q, theta, q_dot=None, theta_dot=None):
        """(x, J, J_dot xi_dot) of a point fixed in frame 'body' | 'link1' | 'link2'.

        J is 3x9 w.r.t. [p; phi; theta] with Euler-angle columns; J_dot xi_dot uses
        [q_dot; theta_dot] (zeros when omitted).
        """
        q_dot = np.zeros(6) if q_dot is None else q_dot
        theta_dot = np.zeros(3) if theta_dot is None else theta_dot
        return self._core.point_jacobian(frame, r_local, q, theta, q_dot, theta_dot)

    def arm_weight_wrench(self, q, theta):
        """Generalized force [N; N m, Euler-angle coordinates] holding the arm's weight at (q, theta)
        (kinematics.hpp; the controller's feed-forward, SafetySettings.arm_weight_feedforward)."""
        return self._core.arm_weight_wrench(q, theta)

    def planar_poses(self, z_sys):
        """(8, 3, 3) SE(2) poses of the 2D robot SQs from z_sys = [x, y, psi, theta1, theta3]."""
        return self._core.planar_poses(z_sys)

    def planar_eef(self, z_sys):
        """End-effector [x, y, heading] in the plane."""
        return self._core.planar_eef(z_sys)

    def planar_point_jacobian(self, frame, r_local, z_sys):
        """(x 2, J 2x5) of a planar point fixed in a frame, w.r.t. z_sys."""
        return self._core.planar_point_jacobian(frame, r_local, z_sys)

    def robot_superquadrics(self, planar: bool = False):
        """The eight robot SQs (3D, or their 2D top views) as sqam_tools.Superquadric."""
        from .geometry import Superquadric

        c = self.config
        pa, pe = c["propellers"]["semi_axes"], c["propellers"]["eps"]
        out = []
        for i in range(8):
            if i < 6:
                a, e = pa, pe
            else:
                k = i - 6
                l, w = c["arm"]["link_lengths"][k], c["arm"]["link_half_widths"][k]
                a, e = [l / 2, w, w], c["arm"]["link_eps"]
            out.append(Superquadric(a[:2], e[1]) if planar else Superquadric(a, e))
        return out

    def clearance(self, q, theta, obstacles, exact_below: float = 0.5):
        """The robot's smallest distance [m] to the scene at configurations q (N, 6), theta (N, 3):
        closest_points between the eight robot SQs and each obstacle ([(Superquadric, 4x4 pose)]).
        Branch and bound (geometry.set_clearance): pairs whose distance lower bound (an SQ lies in
        its box: the boxes' face-normal separations) exceeds `exact_below` are not solved, so a value is exact
        where it is <= exact_below and a lower bound above it. Returns (distances (N,), the
        (robot SQ, obstacle) of each minimum (N, 2), -1 where a culled pair's bound is the value);
        +inf with no obstacles. One C++ call (kinematics.hpp robot_clearance)."""
        from .geometry import Superquadric

        q = np.atleast_2d(np.asarray(q, float))
        theta = np.atleast_2d(np.asarray(theta, float))
        r = self._core.clearance(q, theta, [(sq.core if isinstance(sq, Superquadric) else sq, np.asarray(T, float)) for sq, T in obstacles],
                                 float(exact_below))
        return r["distance"], r["pair"]
        robot = self.robot_superquadrics()
        r_rob = np.array([np.linalg.norm(s.a) for s in robot])
        r_obs = np.array([np.linalg.norm(sq.a) for sq, _ in obstacles])
        c_obs = np.array([np.asarray(T, float)[:3, 3] for _, T in obstacles])
        for n in range(len(q)):
            poses = self.body_poses(q[n], theta[n])
            lb = np.linalg.norm(poses[:, None, :3, 3] - c_obs[None], axis=2) - r_rob[:, None] - r_obs[None]
            culled = lb > exact_below
            best = float(lb[culled].min()) if culled.any() else np.inf
            for i, j in zip(*np.nonzero(~culled)):
                d = closest_points(robot[i], poses[i], obstacles[j][0], obstacles[j][1]).distance
                if d < best:
                    best = d
                    pair[n] = (i, j)
            dist[n] = best
        return dist, pair


def scenario_from(d: dict | None) -> "_core.PlantConditions":
    """A _core.PlantConditions from a dict of its fields (unknown keys are errors)."""
    sc = _core.PlantConditions()
    for k, v in (d or {}).items():
        if k not in _core.PlantConditions._fields:
            raise ValueError(f"scenario: unknown key {k!r} (expected one of {', '.join(_core.PlantConditions._fields)})")
        setattr(sc, k, v)
    return sc


def _sample(ref, t, width, name):
    n = t.size
    if ref is None:
        return None
    if callable(ref):
        arr = np.array([np.asarray(ref(tk), float).reshape(width) for tk in t])
    else:
        arr = np.asarray(ref, float)
        if arr.shape == (width,):
            arr = np.tile(arr, (n, 1))
    if arr.shape != (n, width):
        raise ValueError(f"{name}: expected shape ({width},), ({n}, {width}) or a callable t -> ({width},); got {arr.shape}")
    return np.ascontiguousarray(arr)


def plant_at_rest(am: "AerialManipulator", scenario, q0, theta0=None):
    """A C++ Plant built from `scenario` (dict of _core.PlantConditions fields or None), reset at
    rest at q0 = [p, roll, pitch, yaw] with arm angles theta0 (default 0) and its rotors at the hover
    thrusts of that attitude (held within the thrust limits). Returns (plant, hover thrusts)."""
    q0 = np.asarray(q0, float)
    plant = _core.Plant(am.core, am.plant_settings, scenario_from(scenario))
    st = _core.PlantState()
    st.p = q0[:3]
    st.quat = quat_from_rotation(_core.rotation_zyx(q0[3:]))
    st.theta = np.zeros(3) if theta0 is None else np.asarray(theta0, float)
    plant.reset(st)
    T_hold = plant.hover_thrust(q0[3:])
    st.thrust = np.clip(T_hold, am.config["vehicle"]["thrust_min"], am.config["vehicle"]["thrust_max"])
    plant.reset(st)
    return plant, T_hold


def simulate(config=None, *, duration, q_d, theta_d=None, q_dot_d=None, q0=None, theta0=None,
             scenario=None, use_dob=True, dob_warm_start=True) -> dict:
    """Run the DOB inner loop on the plant for `duration` seconds at controller.rate_hz.

    q_d: (6,), (n, 6) or a callable t -> (6,), sampled at t_k = k dt before the C++ call.
    theta_d: the same with 3 columns (default: theta0). q_dot_d: the same, default zeros (the
    reference's rate is not differentiated numerically). q0 / theta0 default to the first
    reference samples; the plant starts at rest there with its hover thrusts.
    scenario: dict of _core.PlantConditions fields (mass_error, inertia_error, wind_force, gust_*,
    noise_*, seed, arm_dynamics, gravity, motors). use_dob=False applies d^ = 0 (baseline).
    dob_warm_start=True starts the DOB converged on the plant's static hold wrench at q0 (as after
    a long hover: the arm's weight torque and any mass error are already estimated); False starts
    it at d^ = 0. Disturbances of the scenario (wind, gust) are never pre-estimated.
    Returns a dict of numpy arrays: t, q, q_dot (true), q_meas, theta, theta_d, T_cmd, T (actual),
    tau, d_hat, d_ext, status, error (int codes of Status / Error), first_status.
    """
    am = config if isinstance(config, AerialManipulator) else AerialManipulator(config)
    dt = 1.0 / am.config["controller"]["rate_hz"]
    n = int(round(duration / dt))
    if n < 1:
        raise ValueError(f"duration = {duration!r} must cover at least one control period ({dt} s)")
    t = np.arange(n) * dt
    Q = _sample(q_d, t, 6, "q_d")
    Qd = _sample(q_dot_d, t, 6, "q_dot_d")
    if Qd is None:
        Qd = np.zeros((n, 6))
    q0 = Q[0].copy() if q0 is None else np.asarray(q0, float)
    Th = _sample(theta_d, t, 3, "theta_d")
    if Th is None:
        Th = np.tile(np.zeros(3) if theta0 is None else np.asarray(theta0, float), (n, 1))
    theta0 = Th[0].copy() if theta0 is None else np.asarray(theta0, float)
    plant, T_hold = plant_at_rest(am, scenario, q0, theta0)
    ctrl = _core.DobController(am.core)
    ctrl.dob_enabled = bool(use_dob)
    ctrl.reset(q0, np.zeros(6), am.allocation(q0[3:]) @ T_hold if dob_warm_start else None)
    return _core.run_dob_loop(plant, ctrl, Q, Qd, Th)
