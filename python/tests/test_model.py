"""Aerial-manipulator model, kinematics, DOB and plant: C++ vs the numpy reference, physics
checks, finite differences and bad input. Run from outside the tree:
    cd /tmp && python -m pytest /path/to/python/tests/test_model.py
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

import sqam_tools as st
from sqam_tools import _core
from sqam_tools import reference as ref
from sqam_tools.config import SCHEMA, SECTIONS, default_config_path, load_config

RNG = np.random.default_rng(20261213)
N_RANDOM = 200


@pytest.fixture(scope="module")
def am_ref():
    return ref.AerialManipulator(load_config())


def rand_phi(rng=RNG, pitch=1.3):
    return np.array([rng.uniform(-1.2, 1.2), rng.uniform(-pitch, pitch), rng.uniform(-3, 3)])


def rand_state(rng=RNG):
    q = np.concatenate([rng.uniform(-2, 2, 3), rand_phi(rng)])
    th = rng.uniform(-1.5, 1.5, 3)
    return q, th, rng.normal(size=6), rng.normal(size=3)


def raw_config():
    with open(default_config_path(), encoding="utf-8") as fh:
        return yaml.safe_load(fh)


# ----------------------------------------------------------------------------- config
def test_default_config_loads_and_covers_every_cpp_field():
    cfg = load_config()
    assert cfg["vehicle"]["mass"] == 3.5
    s, ps = st.to_settings(cfg), st.config.plant_settings(cfg)
    for sec in SECTIONS:
        struct = ps if sec == "plant" else getattr(s, sec)  # plant: the simulator's, not the flight model's
        cpp_fields = set(getattr(_core, type(struct).__name__)._fields)
        schema_fields = {f.cpp for f in SCHEMA if f.section == sec}
        assert cpp_fields == schema_fields, sec
    assert set(_core.AMSettings._fields) == set(SECTIONS) - {"plant"}
    assert s.vehicle.tilt == pytest.approx(math.radians(15))
    assert s.controller.Kp.tolist() == [6, 6, 8, 80, 80, 35]
    assert s.controller.Kd.tolist() == [5, 5, 6, 35, 35, 20]


def test_config_errors_name_the_key(tmp_path):
    raw = raw_config()
    raw["arm"]["link_lengths"][1] = -0.3
    p = tmp_path / "am.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ValueError, match=r"^am\.yaml: arm\.link_lengths\[1\] = -0\.3 must be > 0$"):
        load_config(p)
    raw = raw_config()
    raw["vehicle"]["masss"] = 3.5  # typo
    with pytest.raises(ValueError, match=r"unknown key vehicle\.masss"):
        load_config(raw)
    raw = raw_config()
    raw["controler"] = raw.pop("controller")
    with pytest.raises(ValueError, match=r"unknown key 'controler'"):
        load_config(raw)
    for sec, key, val, pat in [
        ("vehicle", "mass", 0.0, r"vehicle\.mass = 0\.0 must be > 0"),
        ("vehicle", "mass", -1, r"vehicle\.mass = -1\.0 must be > 0"),
        ("vehicle", "inertia", [0.06, 0.0, 0.1], r"vehicle\.inertia\[1\] = 0\.0 must be > 0"),
        ("vehicle", "mass", "heavy", r"vehicle\.mass = 'heavy' must be a number"),
        ("vehicle", "inertia", [0.06, 0.06], r"vehicle\.inertia = .* must be a list of 3"),
        ("controller", "dob_eps", [0.95] * 5 + [1.0], r"controller\.dob_eps\[5\] = 1\.0 must be in \(0, 1\)"),
        ("controller", "dob_a1", [2.0] * 5 + [0.0], r"controller\.dob_a1\[5\] = 0\.0 must be > 0"),
        ("controller", "dob_strict_conditions", 1, r"dob_strict_conditions = 1 must be true or false"),
        ("plant", "substeps", 2.5, r"plant\.substeps = 2\.5 must be an integer"),
        ("vehicle", "rotor_spin", [1, 1, -1, 1, -1, 0], r"rotor_spin\[5\] = 0\.0 must be -1 or \+1"),
        ("vehicle", "thrust_max", 0.5, r"vehicle\.thrust_max = 0\.5 must be > vehicle\.thrust_min"),
        ("propellers", "eps", [0.05, 1.0], r"propellers\.eps\[0\] = 0\.05 must be in"),
    ]:
        raw = raw_config()
        raw[sec][key] = val
        with pytest.raises(ValueError, match=pat):
            st.AerialManipulator(raw)
    # the paper's stated a0/a1^2 > 1/2 is enforced in strict mode; its own Table 2 gives 1/4
    raw = raw_config()
    raw["controller"]["dob_strict_conditions"] = True
    with pytest.raises(ValueError, match=r"controller\.dob_a0\[0\] = 1\.0 with controller\.dob_a1\[0\] = 2\.0 gives a0/a1\^2 = 0\.25; eq\. 15 needs"):
        load_config(raw)
    raw["controller"]["dob_a1"] = [1.2] * 6
    load_config(raw)
    raw = raw_config()
    del raw["arm"]["eef_mass"]
    with pytest.raises(ValueError, match=r"missing key arm\.eef_mass"):
        load_config(raw)


def test_struct_sections_are_the_cpp_defaults_and_are_validated(tmp_path):
    """safety: and local_planner: fill the bound C++ structs: the bundled file states their C++
    defaults (so the simulator flies what the firmware build flies), every key is optional,
    typos, wrong types and out-of-range values are errors naming the key, and a set value
    reaches the controller and the local planner."""
    from sqam_tools.config import STRUCT_SECTIONS, struct_defaults
    from sqam_tools.control import Controller
    from sqam_tools.planner.local import local_settings

    cfg = load_config()
    for sec, (cls, excluded) in STRUCT_SECTIONS.items():
        assert set(cfg[sec]) == set(getattr(_core, cls)._fields) - set(excluded), sec
        assert cfg[sec] == struct_defaults(sec), sec                      # bundled = C++ defaults
        assert set(raw_config()[sec]) == set(cfg[sec]), sec               # ... and states every key
    raw = raw_config()
    del raw["safety"], raw["local_planner"]
    assert load_config(raw)["safety"] == struct_defaults("safety")        # optional sections
    for sec, key, val, pat in [
        ("safety", "slack_l", 1.0, r"unknown key safety\.slack_l \(expected one of barrier_enabled"),
        ("safety", "barrier_enabled", 1, r"safety\.barrier_enabled = 1 must be true or false"),
        ("safety", "qp_max_iterations", 10.5, r"safety\.qp_max_iterations = 10\.5 must be an integer"),
        ("safety", "slack_l1", "big", r"safety\.slack_l1 = 'big' must be a number"),
        ("safety", "slack_l1", float("nan"), r"safety\.slack_l1 = nan must be a number \(not \.nan\)"),
        ("safety", "slack_l1", -1.0, r"^config: SafetySettings: safety\.slack_l1 = -1 is invalid"),
        ("local_planner", "margin", -0.01, r"LocalPlannerSettings: local_planner\.margin = -0\.01 is invalid"),
        ("local_planner", "max_halvings", 61, r"local_planner\.max_halvings = 61 is invalid"),
        ("local_planner", "d0", 1e-3, r"local_planner\.d0 is set in the planner: section"),
    ]:
        raw = raw_config()
        raw[sec][key] = val
        with pytest.raises(ValueError, match=pat):
            load_config(raw)
    raw = raw_config()
    raw["safety"] = [1, 2]
    with pytest.raises(ValueError, match=r"section 'safety' must be a mapping of SafetySettings fields"):
        load_config(raw)
    # set values reach the C++ structs; a caller's safety= still wins over the file
    raw = raw_config()
    raw["safety"]["ref_speed_max"] = 0.25
    raw["safety"]["attitude_rate_band"] = float("inf")
    raw["local_planner"]["k_post"] = 3.0
    c = Controller(raw)
    assert c.safety.ref_speed_max == 0.25 and c.safety.attitude_rate_band == float("inf")
    assert Controller(raw, safety={"ref_speed_max": 0.2}).safety.ref_speed_max == 0.2
    assert local_settings(load_config(raw)).k_post == 3.0
    assert local_settings(load_config(raw), k_post=1.0).k_post == 1.0


def test_the_plant_section_reaches_the_simulator_not_the_flight_model():
    raw = raw_config()
    raw["plant"]["motor_time_constant"] = 0.05
    raw["plant"]["substeps"] = 3
    am = st.AerialManipulator(raw)
    assert not hasattr(am.settings, "plant")
    plant = _core.Plant(am.core, am.plant_settings, st.model.scenario_from({}))
    assert (plant.settings.motor_time_constant, plant.settings.substeps) == (0.05, 3)
    # the lag it simulates is the file's: a step in the command relaxes with exp(-t / 0.05)
    T0 = plant.hover_thrust([0.0, 0.0, 0.0])
    state = _core.PlantState()
    state.p = [0.0, 0.0, 1.0]
    state.thrust = T0
    plant.reset(state)
    dT = np.full(6, 1.0)
    plant.step(T0 + dT, [0.0, 0.0, 0.0], 0.01, 3)
    np.testing.assert_allclose(plant.state.thrust - T0, dT * (1.0 - math.exp(-0.01 / 0.05)), rtol=1e-9)
    bad = _core.PlantSettings()
    bad.substeps = 0
    with pytest.raises(ValueError, match=r"plant.substeps = 0"):
        bad.validate()
    with pytest.raises(ValueError, match=r"plant.substeps = 0"):
        _core.Plant(am.core, bad, st.model.scenario_from({}))


def test_cpp_validation_rejects_bad_settings():
    s = st.to_settings(None)
    s.vehicle.mass = -1.0
    with pytest.raises(ValueError, match="vehicle.mass"):
        _core.AerialManipulatorCore(s)
    s = st.to_settings(None)
    s.vehicle.inertia = [0.06, float("nan"), 0.1]
    with pytest.raises(ValueError, match=r"vehicle.inertia\[1\]"):
        _core.AerialManipulatorCore(s)
    s = st.to_settings(None)
    s.controller.dob_strict_conditions = True
    with pytest.raises(ValueError, match="dob_a0 / dob_a1"):
        _core.AerialManipulatorCore(s)
    s = st.to_settings(None)
    s.controller.dob_eps = [1.2] * 6
    with pytest.raises(ValueError, match="dob_eps"):
        _core.DobController(_core.AerialManipulatorCore(s))


# ----------------------------------------------------------------------------- allocation
def test_allocation_checks_of_math_md(am, am_ref):
    Xi = am.Xi
    np.testing.assert_allclose(Xi, am_ref.Xi, atol=1e-15)  # geometric build == explicit table
    assert np.linalg.matrix_rank(Xi) == 6
    assert np.linalg.cond(Xi) == pytest.approx(11.05, abs=0.01)
    T = am.thrusts([0, 0, 0], am.gravity())
    np.testing.assert_allclose(T, 5.924, atol=5e-4)
    assert np.all((T > 1) & (T < 15))
    # hover at any yaw needs the same thrusts
    np.testing.assert_allclose(am.thrusts([0, 0, 1.0], am.gravity()), T, atol=1e-12)


def test_dynamics_match_reference_on_random_states(am, am_ref):
    for _ in range(N_RANDOM):
        phi, phid, tau = rand_phi(), RNG.normal(size=3) * 2, RNG.normal(size=6) * 10
        np.testing.assert_allclose(am.mass_matrix(phi), am_ref.mass_matrix(phi), atol=1e-12)
        np.testing.assert_allclose(am.coriolis(phi, phid), am_ref.coriolis(phi, phid), atol=1e-12)
        B = am.allocation(phi)
        np.testing.assert_allclose(B, am_ref.allocation(phi), atol=1e-12)
        T = am.thrusts(phi, tau)
        np.testing.assert_allclose(T, am_ref.thrusts(phi, tau), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(B @ T, tau, atol=1e-10)  # B B^-1 = I
        np.testing.assert_allclose(am.solve_mass(phi, tau), am_ref.solve_mass(phi, tau), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(_core.euler_rate_matrix_dot(phi, phid), ref.euler_rate_matrix_dot(phi, phid), atol=1e-12)
    np.testing.assert_allclose(am.gravity(), am_ref.gravity(), atol=1e-15)


def test_coriolis_is_euler_lagrange(am):
    """C = M_dot phi_dot - dT/dphi, T = 1/2 phi_dot^T M phi_dot, by finite differences."""
    for _ in range(20):
        phi, phid = rand_phi(pitch=1.2), RNG.normal(size=3)
        h = 1e-6
        Mr = lambda ph: am.mass_matrix(ph)[3:, 3:]
        Md = (Mr(phi + h * phid) - Mr(phi - h * phid)) / (2 * h)
        dT = np.array([(phid @ Mr(phi + h * e) @ phid - phid @ Mr(phi - h * e) @ phid) / (4 * h) for e in np.eye(3)])
        np.testing.assert_allclose(am.coriolis(phi, phid)[3:], Md @ phid - dT, atol=1e-7)
        assert np.all(am.coriolis(phi, phid)[:3] == 0)


def test_model_matches_newton_euler_of_the_plant(am):
    """Rigid body (arm lumped): M q_dd + C + G = B T agrees with the plant's Newton-Euler RHS."""
    plant = _core.Plant(am.core, am.plant_settings, st.model.scenario_from({"arm_dynamics": False}))
    for _ in range(50):
        phi, phid = rand_phi(pitch=1.2), RNG.normal(size=3)
        T = RNG.uniform(1, 15, 6)
        R = _core.rotation_zyx(phi)
        Q = _core.euler_rate_matrix(phi)
        s = _core.PlantState()
        s.p = RNG.normal(size=3)
        s.v = RNG.normal(size=3)
        w4 = math.sqrt(1 + np.trace(R)) / 2
        s.quat = [w4, (R[2, 1] - R[1, 2]) / (4 * w4), (R[0, 2] - R[2, 0]) / (4 * w4), (R[1, 0] - R[0, 1]) / (4 * w4)]
        s.omega = Q @ phid
        s.thrust = T
        dx = plant.derivative(s.to_vector(), T, np.zeros(3), 0.0)
        qdd = am.solve_mass(phi, am.allocation(phi) @ T - am.coriolis(phi, phid) - am.gravity())
        np.testing.assert_allclose(dx[3:6], qdd[:3], atol=1e-10)
        # omega_dot = Q_dot phi_dot + Q phi_dd
        np.testing.assert_allclose(dx[10:13], _core.euler_rate_matrix_dot(phi, phid) @ phid + Q @ qdd[3:], atol=1e-9)


# ----------------------------------------------------------------------------- kinematics
def test_kinematics_match_reference(am, am_ref):
    for _ in range(N_RANDOM):
        q, th, qd, thd = rand_state()
        np.testing.assert_allclose(am.body_poses(q, th), am_ref.body_poses(q, th), atol=1e-12)
        np.testing.assert_allclose(am.eef_pose(q, th), am_ref.eef_pose(q, th), atol=1e-12)
        frame = ("body", "link1", "link2")[RNG.integers(3)]
        r = RNG.normal(size=3) * 0.3
        for a, b in zip(am.point_jacobian(frame, r, q, th, qd, thd), am_ref.point_jacobian(frame, r, q, th, qd, thd)):
            np.testing.assert_allclose(a, b, atol=1e-12)
        z = np.array([*RNG.uniform(-2, 2, 2), *RNG.uniform(-3, 3, 3)])
        np.testing.assert_allclose(am.planar_poses(z), am_ref.planar_poses(z), atol=1e-12)
        np.testing.assert_allclose(am.planar_eef(z), am_ref.planar_eef(z), atol=1e-12)
        r2 = RNG.normal(size=2) * 0.3
        for a, b in zip(am.planar_point_jacobian(frame, r2, z), am_ref.planar_point_jacobian(frame, r2, z)):
            np.testing.assert_allclose(a, b, atol=1e-12)


def test_reference_takes_a_config_dict_and_builds_the_same_robot_sqs(am, am_ref):
    """The reference reads no files (CONTRIBUTING.md "Layers"): a path or None is refused by
    name; its own robot SQs (3D and planar) have the product's shapes."""
    with pytest.raises(TypeError, match="config must be the configuration dict"):
        ref.AerialManipulator(str(default_config_path()))
    with pytest.raises(TypeError, match="got NoneType"):
        ref.AerialManipulator(None)
    for planar in (False, True):
        mine, theirs = am_ref.robot_superquadrics(planar), am.robot_superquadrics(planar)
        assert len(mine) == len(theirs) == 8
        for a, b in zip(mine, theirs):
            assert isinstance(a, ref.Superquadric) and a.dim == b.dim == (2 if planar else 3)
            np.testing.assert_array_equal(a.a, b.a)
            np.testing.assert_array_equal(a.eps, b.eps)


def test_jacobians_match_finite_differences(am):
    h = 1e-6
    for _ in range(60):
        q, th, qd, thd = rand_state()
        frame = ("body", "link1", "link2")[RNG.integers(3)]
        r = RNG.normal(size=3) * 0.3
        x, J, Jdxd = am.point_jacobian(frame, r, q, th, qd, thd)
        xi, xid = np.concatenate([q, th]), np.concatenate([qd, thd])
        pos = lambda v: am.point_jacobian(frame, r, v[:6], v[6:])[0]
        Jfd = np.stack([(pos(xi + h * e) - pos(xi - h * e)) / (2 * h) for e in np.eye(9)], axis=1)
        np.testing.assert_allclose(J, Jfd, atol=1e-8)
        Jat = lambda v: am.point_jacobian(frame, r, v[:6], v[6:])[1]
        Jd_fd = (Jat(xi + h * xid) - Jat(xi - h * xid)) / (2 * h) @ xid
        np.testing.assert_allclose(Jdxd, Jd_fd, atol=1e-7 * (1 + np.abs(Jd_fd).max()))
        # the eef is the Link2 point [l2, 0, 0]; link SQ centres are [l/2, 0, 0]
        T = am.eef_pose(q, th)
        np.testing.assert_allclose(am.point_jacobian("link2", [0.3, 0, 0], q, th)[0], T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(am.point_jacobian("link1", [0.175, 0, 0], q, th)[0], am.body_poses(q, th)[6][:3, 3],
                                   atol=1e-12)
        z = np.array([*RNG.uniform(-2, 2, 2), *RNG.uniform(-3, 3, 3)])
        r2 = r[:2]
        p2, J2 = am.planar_point_jacobian(frame, r2, z)
        J2fd = np.stack([(am.planar_point_jacobian(frame, r2, z + h * e)[0] - am.planar_point_jacobian(frame, r2, z - h * e)[0])
                         / (2 * h) for e in np.eye(5)], axis=1)
        np.testing.assert_allclose(J2, J2fd, atol=1e-8)


def test_planar_model_is_the_top_view_of_the_3d_model(am):
    for _ in range(50):
        x, y, psi, t1, t3 = RNG.uniform(-2, 2), RNG.uniform(-2, 2), RNG.uniform(-3, 3), RNG.uniform(-2, 2), RNG.uniform(-2, 2)
        q, th = np.array([x, y, 1.0, 0, 0, psi]), np.array([t1, 0.0, t3])
        P3, P2 = am.body_poses(q, th), am.planar_poses([x, y, psi, t1, t3])
        np.testing.assert_allclose(P3[:, :2, 3], P2[:, :2, 2], atol=1e-12)
        np.testing.assert_allclose(P3[6:, :2, :2], P2[6:, :2, :2], atol=1e-12)
        e3, e2 = am.eef_pose(q, th), am.planar_eef([x, y, psi, t1, t3])
        np.testing.assert_allclose(e3[:2, 3], e2[:2], atol=1e-12)
        assert math.isclose(math.atan2(e3[1, 0], e3[0, 0]), math.remainder(e2[2], 2 * math.pi), abs_tol=1e-12)
    # propeller discs: z axis along the tilted thrust axis
    P = am.body_poses(np.zeros(6), np.zeros(3))
    np.testing.assert_allclose(P[:6, :3, 2], am.Xi[:3].T, atol=1e-15)
    assert len(am.robot_superquadrics()) == 8 and am.robot_superquadrics(planar=True)[0].dim == 2


# ----------------------------------------------------------------------------- plant
def random_plant_state(rng=RNG):
    s = _core.PlantState()
    s.p, s.v, s.omega = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    qu = rng.normal(size=4)
    s.quat = qu / np.linalg.norm(qu)
    s.theta, s.theta_dot = rng.uniform(-1.5, 1.5, 3), rng.normal(size=3)
    s.thrust = rng.uniform(0, 16, 6)
    return s


def test_plant_rhs_matches_reference(am, am_ref):
    scen = {"mass_error": 0.1, "inertia_error": [0.2, -0.1, 0.05], "wind_force": [1.0, -0.5, 0.2], "gust_peak": 3.0,
            "gust_start": 0.2, "gust_duration": 1.0, "gust_rise": 0.3, "gust_direction": [1, 1, 0]}
    plant = _core.Plant(am.core, am.plant_settings, st.model.scenario_from(scen))
    for _ in range(60):
        s = random_plant_state()
        T, thd, t = RNG.uniform(0, 16, 6), RNG.uniform(-3, 3, 3), RNG.uniform(0, 2)
        a = plant.derivative(s.to_vector(), T, thd, t)
        b = ref.plant_derivative(am_ref, scen, s.to_vector(), T, thd, t)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(plant.disturbance(t), ref.gust_force(scen, t), atol=1e-12)


def _conservation_run(am, dt, moving_arm, duration=2.0):
    plant = _core.Plant(am.core, am.plant_settings, st.model.scenario_from({"gravity": False, "motors": False}))
    s = _core.PlantState()
    s.v = [0.3, -0.2, 0.1]
    s.omega = [1.0, -2.0, 3.0]
    s.theta = [0.3, 0.2, -0.4]
    plant.reset(s)
    th_d = np.array([1.5, -0.8, 1.2]) if moving_arm else np.array([0.3, 0.2, -0.4])
    E0, L0, P0 = plant.energy(plant.state), plant.angular_momentum(plant.state), plant.linear_momentum(plant.state)
    for _ in range(int(round(duration / dt))):
        plant.step(np.zeros(6), th_d, dt, 1)
    S = plant.state
    return abs(plant.energy(S) - E0) / E0, np.abs(plant.angular_momentum(S) - L0).max(), np.abs(
        plant.linear_momentum(S) - P0).max(), S


def test_rigid_body_conserves_energy_and_momentum_to_rk4_order(am):
    e1, l1, p1, _ = _conservation_run(am, 2e-3, False)
    e2, l2, p2, _ = _conservation_run(am, 1e-3, False)
    assert e2 < 1e-9 and l2 < 1e-9 and p2 < 1e-12
    assert e1 / e2 > 10 and l1 / l2 > 10  # fourth order: ~16x per halving
    # a moving arm exchanges energy with the servos but conserves both momenta (internal forces)
    _, lm, pm, S = _conservation_run(am, 1e-3, True)
    assert np.abs(np.asarray(S.theta) - [0.3, 0.2, -0.4]).max() > 0.5  # the arm did move
    assert lm < 1e-7 and pm < 1e-7


def _closed_loop_states(am, method, substeps, duration=4.0):
    """A realistic closed loop (DOB at 1 kHz): the arm swinging through its range, a 4 N fan
    gust plus wind, mass/inertia mismatch and a set-point step; the plant advanced with
    Plant.<method>(..., substeps). Returns the (n, 25) plant states after every period."""
    scen = {"gust_peak": 4.0, "gust_start": 0.5, "gust_duration": 2.0, "gust_rise": 0.3, "gust_direction": [1, 0.5, 0],
            "mass_error": 0.05, "inertia_error": [0.1, -0.1, 0.1], "wind_force": [0.3, 0.0, 0.0]}
    target = np.array([0.1, -0.1, 1.1, 0.0, 0.0, 0.2])
    plant, _ = st.model.plant_at_rest(am, scen, HOVER)
    c = _core.DobController(am.core)
    c.reset(HOVER, np.zeros(6))
    step = getattr(plant, method)
    out = np.empty((int(round(duration * 1000)), 25))
    for k in range(out.shape[0]):
        t = k * c.dt
        q, qd = plant.measure()
        u = c.step(q, qd, HOVER if t < 0.3 else target, np.zeros(6), c.dt)
        step(u.thrust, [1.2 * math.sin(0.8 * t), 0.5 * math.sin(1.3 * t), 1.0 * math.sin(1.1 * t)], c.dt, substeps)
        out[k] = plant.state.to_vector()
    return out


def _state_errors(X, R):
    """Max over time of the position [m], velocity [m/s], attitude angle [rad], body-rate
    [rad/s] and thrust [N] differences of two state histories."""
    qa, qb = X[:, 6:10], R[:, 6:10]
    # rotation angle of qa^-1 qb from the vector part of the relative quaternion
    vec = (qa[:, :1] * qb[:, 1:] - qb[:, :1] * qa[:, 1:] - np.cross(qa[:, 1:], qb[:, 1:]))
    att = 2 * np.arcsin(np.minimum(1.0, np.linalg.norm(vec, axis=1)))
    return np.array([np.abs(X[:, :3] - R[:, :3]).max(), np.abs(X[:, 3:6] - R[:, 3:6]).max(), att.max(),
                     np.abs(X[:, 10:13] - R[:, 10:13]).max(), np.abs(X[:, 19:] - R[:, 19:]).max()])


def test_plant_integrator_against_a_fine_step_reference(am):
    # Reference: classical RK4 of all 25 states at 16 substeps per period (16 kHz). The plant's
    # step() (RK4 at plant.substeps = 2, i.e. 2 kHz, rotor lag exact) must stay within the bound
    # docs/model.md states, be at least as accurate as the all-state RK4 at the same rate (the
    # integrator before issue 3's speed work), and converge at fourth order.
    assert am.config["plant"]["substeps"] == 2
    R = _closed_loop_states(am, "step_rk4", 16)
    e2 = _state_errors(_closed_loop_states(am, "step", 2), R)
    old2 = _state_errors(_closed_loop_states(am, "step_rk4", 2), R)
    e4 = _state_errors(_closed_loop_states(am, "step", 4), R)
    e1 = _state_errors(_closed_loop_states(am, "step", 1), R)
    bound = np.array([2e-7, 5e-7, 1e-7, 5e-7, 1e-5])  # docs/model.md: p, v, attitude, omega, T
    assert np.all(e2 < bound), (e2, bound)
    assert np.all(e2 <= old2), (e2, old2)
    assert np.all(e2 / e4 > 10), e2 / e4  # ~16 per halving of the step
    assert not np.all(e1 < bound)  # one substep (1 kHz) would not meet the bound: a real check


# ----------------------------------------------------------------------------- DOB
def test_dob_matches_reference(am, am_ref):
    c, r = _core.DobController(am.core), ref.DobController(am_ref)
    for i in range(6):
        np.testing.assert_allclose(c.Phi(i), r.Phi[i], atol=1e-14)
        np.testing.assert_allclose(c.Gamma(i), r.Gamma[i], atol=1e-14)
    q0 = np.array([0.1, -0.2, 1.0, 0.05, -0.03, 0.4])
    c.reset(q0, np.zeros(6))
    r.reset(q0, np.zeros(6))
    for k in range(200):
        q = q0 + 0.05 * RNG.normal(size=6)
        qd, qdes, qddes = RNG.normal(size=6), q0 + 0.1 * RNG.normal(size=6), 0.1 * RNG.normal(size=6)
        out = c.step(q, qd, qdes, qddes, c.dt)
        tau, T, d = r.step(q, qd, qdes, qddes, r.dt)
        assert out.status == _core.Status.solved
        np.testing.assert_allclose(out.tau, tau, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(out.thrust, T, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(out.d_hat, d, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(c.q_dob, r.xq.T.reshape(-1), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(c.p_dob, r.xp.T.reshape(-1), rtol=1e-10, atol=1e-10)
    # warm start: d^ = C^ + G^ - tau_hold at rest
    hold = am.gravity() + np.array([0.3, -0.2, 0.5, 0.05, -0.4, 0.02])
    c.reset(HOVER, np.zeros(6), hold)
    r.reset(HOVER, np.zeros(6), hold)
    out = c.step(HOVER, np.zeros(6), HOVER, np.zeros(6), c.dt)
    np.testing.assert_allclose(out.d_hat, am.gravity() - hold, atol=1e-12)
    np.testing.assert_allclose(out.tau, hold, atol=1e-12)
    np.testing.assert_allclose(out.d_hat, r.step(HOVER, np.zeros(6), HOVER, np.zeros(6), r.dt)[2], atol=1e-12)


HOVER = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def test_dob_estimate_converges_with_the_q_filter_time_constant(am):
    f = np.array([2.0, -1.5, 1.0])
    log = st.simulate(am, duration=8.0, q_d=HOVER, scenario={"wind_force": f, "arm_dynamics": False})
    eps = am.config["controller"]["dob_eps"][0]
    t = log["t"]
    # a0/(eps^2 s^2 + 2 eps s + 1) with a0 = 1, a1 = 2: double pole at -1/eps, step response
    expected = 1 - (1 + t / eps) * np.exp(-t / eps)
    err = np.abs(log["d_hat"][:, :3] - expected[:, None] * f).max()
    assert err < 0.05 * np.abs(f).max(), err
    np.testing.assert_allclose(log["d_hat"][-1, :3], f, atol=0.02)
    # the pose returns to the set point: steady-state error removed
    assert np.abs(log["q"][-1, :3] - HOVER[:3]).max() < 0.01


def test_step_is_tracked_without_thrust_saturation(am):
    # the 15 deg tilts give ~3.8 N of lateral force at hover: a 0.1 m step asks m Kp e = 2.1 N
    target = np.array([0.1, -0.1, 1.2, 0.0, 0.0, 0.15])
    q_d = lambda t: HOVER if t < 0.5 else target
    log = st.simulate(am, duration=10.0, q_d=q_d)
    lo, hi = am.config["vehicle"]["thrust_min"], am.config["vehicle"]["thrust_max"]
    assert log["T_cmd"].min() > lo and log["T_cmd"].max() < hi
    assert np.all(log["status"] == int(_core.Status.solved))
    assert np.abs(log["q"][-1] - target).max() < 0.02
    assert np.abs(log["q"][:, 3:5]).max() < 0.2  # roll/pitch stay small (fully actuated)


def _rms_errors(model, th_d, scen, use_dob):
    log = st.simulate(model, duration=10.0, q_d=HOVER, theta_d=th_d, scenario=scen, use_dob=use_dob)
    e = log["q"][1000:] - HOVER  # after the first second
    return np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1))), np.sqrt(np.mean(np.sum(e[:, 3:] ** 2, axis=1)))


def test_dob_rejects_arm_motion_and_fan_gust_better_than_without(am):
    th_d = lambda t: np.array([0.3 * math.sin(0.8 * t), 0.1 * math.sin(1.3 * t), 1.0 + 0.3 * math.sin(1.1 * t)])
    scen = {"gust_peak": 1.5, "gust_start": 2.0, "gust_duration": 4.0, "gust_rise": 0.5, "gust_direction": [1, 0.5, 0],
            "mass_error": 0.05, "inertia_error": [0.1, 0.1, 0.1], "noise_position": 1e-4, "noise_attitude": 1e-4}
    # (a) a light arm (90 g), so that the PD-only baseline stays inside its thrust authority
    raw = raw_config()
    raw["arm"]["link_masses"], raw["arm"]["eef_mass"] = [0.04, 0.03], 0.02
    light = st.AerialManipulator(raw)
    dob, base = _rms_errors(light, th_d, scen, True), _rms_errors(light, th_d, scen, False)
    assert base[0] / dob[0] > 2.0 and base[1] / dob[1] > 2.0, (dob, base)
    assert base[0] < 1.0  # the baseline did not lose control: a real ratio
    # (b) the configured arm: the DOB loop stays close, the baseline saturates and loses control
    dob, base = _rms_errors(am, th_d, scen, True), _rms_errors(am, th_d, scen, False)
    assert dob[0] < 0.05 and dob[1] < 0.05, dob
    assert base[0] > 10 * dob[0], (dob, base)


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs_give_clear_errors_and_never_nan_thrusts(am):
    with pytest.raises(ValueError, match="gimbal_lock"):
        am.thrusts([0.0, math.pi / 2, 0.0], am.gravity())
    with pytest.raises(ValueError, match="gimbal_lock"):
        am.thrusts([0.0, -math.pi / 2 + 1e-4, 0.0], am.gravity())
    am.thrusts([0.0, math.pi / 2 - 0.01, 0.0], am.gravity())  # 89.4 deg is fine
    with pytest.raises(ValueError, match="non_finite"):
        am.thrusts([0.0, 0.0, 0.0], [0, 0, float("nan"), 0, 0, 0])
    with pytest.raises(ValueError, match="not finite"):
        am.mass_matrix([float("nan"), 0, 0])
    c = _core.DobController(am.core)
    c.reset(HOVER, np.zeros(6))
    ok = c.step(HOVER, np.zeros(6), HOVER, np.zeros(6), c.dt)
    for q, err in [(np.array([0, 0, 1, 0, math.pi / 2, 0.0]), _core.Error.gimbal_lock),
                   (np.array([0, 0, float("nan"), 0, 0, 0.0]), _core.Error.non_finite_input)]:
        out = c.step(q, np.zeros(6), HOVER, np.zeros(6), c.dt)
        assert out.status == _core.Status.invalid_input and out.error == err
        assert np.all(np.isfinite(out.thrust)) and np.allclose(out.thrust, ok.thrust)
    out = c.step(HOVER, np.zeros(6), HOVER, np.zeros(6), 2 * c.dt)
    assert out.status == _core.Status.invalid_input and out.error == _core.Error.invalid_parameter
    with pytest.raises(ValueError, match="scenario: unknown key 'wind'"):
        st.simulate(am, duration=0.01, q_d=HOVER, scenario={"wind": [1, 0, 0]})
    with pytest.raises(ValueError, match=r"scenario.mass_error"):
        st.simulate(am, duration=0.01, q_d=HOVER, scenario={"mass_error": -2.0})
    with pytest.raises(ValueError, match="q_d: expected shape"):
        st.simulate(am, duration=0.01, q_d=np.zeros(5))


def test_simulate_logs(am):
    log = st.simulate(am, duration=0.5, q_d=HOVER, theta_d=[0.5, 0.0, -0.5])
    n = 500
    for k, shape in [("t", (n,)), ("q", (n, 6)), ("q_dot", (n, 6)), ("theta", (n, 3)), ("theta_d", (n, 3)),
                     ("T", (n, 6)), ("T_cmd", (n, 6)), ("d_hat", (n, 6)), ("status", (n,))]:
        assert log[k].shape == shape, k
    np.testing.assert_allclose(log["t"][1] - log["t"][0], 1e-3)
    # the servos respect the rate limit
    rate = np.diff(log["theta"], axis=0) / 1e-3
    assert np.abs(rate).max() <= 4.0 + 1e-6


def test_docs_settings_table_lists_every_key():
    from pathlib import Path

    doc = Path(__file__).resolve().parents[2] / "docs" / "model.md"
    if not doc.exists():
        pytest.skip("docs/model.md not found next to the tests (installed tests)")
    text = doc.read_text(encoding="utf-8")
    rows = {line.split("|")[1].strip(): line.split("|")[2] for line in text.splitlines()
            if line.startswith("| ") and line.split("|")[1].strip() in SECTIONS}
    assert set(rows) == set(SECTIONS)
    for f in SCHEMA:
        assert f.key in [k.strip() for k in rows[f.section].split(",")], f"{f.section}.{f.key} missing from docs/model.md"


def test_simulation_is_reproducible_with_a_seed(am):
    scen = {"noise_position": 1e-3, "noise_attitude": 1e-3, "noise_velocity": 1e-3, "noise_rate": 1e-3, "seed": 7}
    a = st.simulate(am, duration=0.3, q_d=HOVER, scenario=scen)
    b = st.simulate(am, duration=0.3, q_d=HOVER, scenario=scen)
    c = st.simulate(am, duration=0.3, q_d=HOVER, scenario={**scen, "seed": 8})
    np.testing.assert_array_equal(a["q_meas"], b["q_meas"])
    assert np.abs(a["q_meas"] - c["q_meas"]).max() > 1e-4
    noise = a["q_meas"][:, :3] - a["q"][:, :3]
    assert 0.5e-3 < noise.std() < 2e-3
