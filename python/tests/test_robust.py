"""Feed-forward tracking, the observer-error bound of the HOCBF margin (MATH.md 11), the
loss-of-control supervisor and the pre-flight authority check (issue 13, items 3-5).

* The feed-forward step (ControlInput.q_dot_t, ...) against the numpy + qpsolvers reference.
* The bound kappa (dob_bound.hpp) against scipy quadrature, and against the DOB itself: the real
  DobController on a translational plant driven by rate- and range-bounded disturbances never
  has |a - a^| above e0 |h(t)| + kappa, and the adversarial ramp comes within a few % of it.
* The supervisor: an out-of-envelope gust makes the controller hold (no flyaway, no contact,
  within 0.5 m of where it stopped); a nominal flight never trips it.
* The lateral authority: at F_max a rotor is at its limit and all are inside; beyond, one is out.
"""
import numpy as np
import pytest

import sqam_tools as st
from sqam_tools import _core
from sqam_tools.reference import control as refc
from sqam_tools.reference.model import DobController as RefDob

from parity import REFERENCE_SAFETY, cpp_critical_proxy  # noqa: E402  (tests/ is on sys.path)


# ----------------------------------------------------------------------------- feed-forward
def _case(rng):
    q = np.array([*rng.uniform(-0.2, 0.2, 2), rng.uniform(0.9, 1.1), *rng.uniform(-0.2, 0.2, 2), rng.uniform(-1, 1)])
    qd = rng.uniform(-0.3, 0.3, 6)
    th = np.array([rng.uniform(-1, 1), rng.uniform(-0.3, 0.3), rng.uniform(-1, 1)])
    thd = rng.uniform(-0.8, 0.8, 3)
    obs = []
    for _ in range(2):
        a = rng.uniform(0.1, 0.4, 3)
        ang = rng.uniform(0, 2 * np.pi)
        c = q[:3] + np.array([0.75 * np.cos(ang), 0.75 * np.sin(ang), rng.uniform(-0.3, 0.3)])
        obs.append((st.Superquadric(a, rng.uniform(0.3, 1.2, 2)), st.pose3(c, (0, 0, rng.uniform(-3, 3)))))
    return q, qd, th, thd, obs


def test_feedforward_step_matches_numpy_reference(am, ref_am):
    """q_dot_t, q_ddot_t, theta_dot_t, theta_ddot_t in the C++ step = the reference's eq. 22 with
    feed-forward (caps on the correction only, tilt-limited axes without feed-forward)."""
    rng = np.random.default_rng(23)
    robot = am.robot_superquadrics()
    ref_dob = RefDob(ref_am)
    capped = tilted = 0
    for case in range(16):
        q, qd, th, thd, obs = _case(rng)
        ctrl = st.Controller(am, obs, safety=REFERENCE_SAFETY)
        tau_hold = am.allocation(q[3:]) @ am.thrusts(q[3:], am.gravity())
        ctrl.reset(q, qd, th, thd, tau_hold=tau_hold)
        q_d, th_d, thd_d = q + rng.uniform(-0.03, 0.03, 6), th + rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.5, 0.5, 3)
        ctrl.set_references(q_d, th_d, thd_d)
        q_t = q + rng.uniform(-0.5, 0.5, 6) * (3.0 if case % 4 == 0 else 0.1)  # some far: the cap binds
        if case % 5 == 1:
            q_t[3] = 0.6  # beyond tilt_max: this axis's feed-forward is dropped
            tilted += 1
        ff = dict(q_dot_t=rng.uniform(-0.6, 0.6, 6), q_ddot_t=rng.uniform(-1, 1, 6),
                  theta_dot_t=rng.uniform(-1, 1, 3), theta_ddot_t=rng.uniform(-2, 2, 3))
        th_t = rng.uniform(-1.2, 1.2, 3)
        out = ctrl.step(q, qd, th, thd, q_t, th_t, **ff)
        assert out["info"]["status"] in (_core.Status.solved, _core.Status.solved_relaxed)
        capped += bool(out["info"]["reference_limited"])
        M = ref_am.mass_matrix(q[3:])
        # with the arm's weight fed forward the filter starts at M^-1 (tau_hold - w0) (dob.hpp w_model)
        w0 = ref_am.arm_weight_wrench(q, th)
        d_hat = (-M @ (ref_am.solve_mass(q[3:], tau_hold - w0) + ref_dob.k1 * qd) + ref_am.coriolis(q[3:], qd[3:])
                 + ref_am.gravity())
        ref = refc.step(None, obs, q=q, q_dot=qd, theta=th, theta_dot=thd, q_t=q_t, theta_t=th_t, q_d=q_d,
                        theta_d=th_d, theta_dot_d=thd_d, d_hat=d_hat, model=ref_am, robot_sqs=robot, proxy=cpp_critical_proxy,
                        error_bound=out["info"]["error_bound"], **ff)
        qp = ctrl.qp()
        np.testing.assert_allclose(qp["q"], ref["qp"]["q"], atol=1e-9)
        scale = np.maximum(1.0, np.abs(ref["qp"]["h"]))
        np.testing.assert_allclose(qp["G"], ref["qp"]["G"], atol=1e-7)
        np.testing.assert_allclose(qp["h"] / scale, ref["qp"]["h"] / scale, atol=1e-7)
        np.testing.assert_allclose(out["q_dot_d"], ref["q_dot_d"], atol=1e-6)
        np.testing.assert_allclose(out["theta_ddot_d"], ref["theta_ddot_d"], atol=1e-6)
        np.testing.assert_allclose(out["thrust"], ref["thrust"], atol=1e-6)
        np.testing.assert_allclose(out["tau"], ref["tau"], atol=1e-6)
        np.testing.assert_allclose(out["q_d"], ref["q_d"], atol=1e-9)
    assert capped >= 3 and tilted >= 3


def test_zero_feedforward_is_eq22_as_printed(am):
    """Zero feed-forward arrays give bit-identical commands to omitting them."""
    rng = np.random.default_rng(5)
    q, qd, th, thd, obs = _case(rng)
    outs = []
    for kw in ({}, dict(q_dot_t=np.zeros(6), q_ddot_t=np.zeros(6), theta_dot_t=np.zeros(3), theta_ddot_t=np.zeros(3))):
        ctrl = st.Controller(am, obs)
        ctrl.reset(q, qd, th, thd)
        outs.append(ctrl.step(q, qd, th, thd, q + 0.2, th + 0.3, **kw))
    for k in ("thrust", "q_dot_d", "theta_ddot_d", "q_d"):
        np.testing.assert_array_equal(outs[0][k], outs[1][k])


def test_feedforward_removes_the_ramp_lag(am):
    """A target moving at 0.5 m/s (above ref_speed_max = 0.3): eq. 22 as printed lags without
    bound (the capped reference is slower than the target), with q_dot_t the lag stays small."""
    v = 0.5
    kw = dict(duration=6.0, q_t=lambda t: [v * t, 0, 1, 0, 0, 0], q0=[0, 0, 1, 0, 0, 0])
    plain = st.simulate_controlled(am, **kw)
    ff = st.simulate_controlled(am, q_dot_t=[v, 0, 0, 0, 0, 0], **kw)
    lag = lambda log: np.abs(log["q"][:, 0] - log["q_t"][:, 0])  # noqa: E731
    assert lag(plain)[-1] > 0.5  # 0.2 m/s short for ~5 s
    assert lag(ff)[-1] < 0.02 and lag(ff)[2000:].max() < 0.05
    with pytest.raises(ValueError, match="q_dot_t"):
        st.simulate_controlled(am, q_dot_t=np.zeros((3, 6)), **kw)
    with pytest.raises(ValueError, match="not finite"):
        st.simulate_controlled(am, q_dot_t=[np.nan, 0, 0, 0, 0, 0], **kw)


# ----------------------------------------------------------------------------- the error bound
@pytest.mark.parametrize("eps,a0,a1", [(0.95, 1.0, 2.0), (0.3, 1.0, 2.0), (0.5, 1.0, 1.0), (0.2, 2.0, 1.5)])
def test_error_gain_matches_scipy_quadrature(eps, a0, a1):
    for r, D in ((6.0, np.inf), (6.0, 1.0), (0.5, 0.2), (20.0, 0.05)):
        k = _core.dob_error_gain(eps, a0, a1, r, D, 1e-3)
        assert k == pytest.approx(refc.dob_error_gain(eps, a0, a1, r, D, 1e-3), rel=1e-5)
    l1 = _core.dob_error_l1(eps, a0, a1)
    if a0 / a1**2 <= 0.25:  # monotone h: ||h||_1 = H(0) = a1 eps / a0
        assert l1 == pytest.approx(a1 * eps / a0, rel=1e-6)
    else:
        assert l1 > a1 * eps / a0
    with pytest.raises(ValueError, match="eps"):
        _core.dob_error_gain(-1.0, a0, a1, 1.0, 1.0, 1e-3)


def test_controller_margin_bound_follows_the_filter(am):
    """info['error_bound'] of the controller's k-th step after a reset is e0 |h(k dt)| + kappa per
    axis, with h and kappa from the reference (scipy), for the default envelope."""
    ctrl = st.Controller(am)
    s, c = ctrl.safety, am.config["controller"]
    q = np.array([0.0, 0.0, 1.0, 0, 0, 0])
    z3, z6 = np.zeros(3), np.zeros(6)
    ctrl.reset(q)
    dt = ctrl.dt
    r = [s.disturbance_rate_trans] * 3 + [s.disturbance_rate_rot] * 3
    D = [s.disturbance_range_trans] * 3 + [s.disturbance_range_rot] * 3
    e0 = [s.dob_initial_error_trans] * 3 + [s.dob_initial_error_rot] * 3
    kappa = np.array([refc.dob_error_gain(c["dob_eps"][i], c["dob_a0"][i], c["dob_a1"][i], r[i], D[i], dt) for i in range(6)])
    np.testing.assert_allclose(ctrl.core.error_bound_kappa, kappa, rtol=1e-5)
    for k in range(1500):
        out = ctrl.step(q, z6, z3, z3, q, z3)
        if k in (0, 1, 700, 1499):
            h = np.array([refc.dob_error_response(c["dob_eps"][i], c["dob_a0"][i], c["dob_a1"][i], k * dt)[0][0]
                          for i in range(6)])
            np.testing.assert_allclose(out["info"]["error_bound"], np.array(e0) * np.abs(h) + kappa, rtol=1e-6)


def _dob_on_translation(am, a_of_t, n, e0_jump=0.0):
    """The C++ DobController on a translational double integrator q_ddot = tau/m - g e3 + a(t)
    (attitude held at 0), PD to q_d = q0; returns (a, a^) per step for the x axis. a(t) is
    integrated with 10 sub-steps per period (tau held, ZOH)."""
    dt = 1e-3
    ctrl = _core.DobController(am.core)
    q = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    v = np.zeros(6)
    g = am.config["vehicle"]["gravity"]
    m = am.mass
    # Warm start on the hold force of a(0) - e0_jump: the initial error is e0_jump.
    hold = am.gravity() - m * np.r_[a_of_t(0.0) - e0_jump, 0, 0, 0, 0, 0]
    ctrl.reset(q, v, hold)
    a_true, a_hat = np.empty(n), np.empty(n)
    for k in range(n):
        t = k * dt
        o = ctrl.step(q, v, np.array([0, 0, 1.0, 0, 0, 0]), np.zeros(6), dt)
        a_hat[k] = o.d_hat[0] / m  # M^ q_ddot + G^ = tau + d with d = m a: a^ = d^_x / m
        a_true[k] = a_of_t(t)
        tau = np.array(o.tau)
        for j in range(10):
            tj = t + (j + 0.5) * dt / 10
            acc = tau[:3] / m - np.array([0, 0, g]) + np.array([a_of_t(tj), 0.0, 0.0])
            q[:3] += v[:3] * dt / 10 + 0.5 * acc * (dt / 10) ** 2
            v[:3] += acc * dt / 10
    return a_true, a_hat


def test_error_bound_holds_on_the_dob(am):
    """|a - a^| <= e0 |h(t)| + kappa on the real DOB for disturbances with |a_dot| <= r and a range
    Delta: ramps, triangle waves, a gust-like cosine pulse, random rates; the adversarial ramp
    (rate r for Delta / r, then flat) reaches >= 95 % of kappa (the bound is not vacuous)."""
    c = am.config["controller"]
    eps, a0, a1 = c["dob_eps"][0], c["dob_a0"][0], c["dob_a1"][0]
    r, D, e0, dt = 2.0, 0.6, 0.3, 1e-3
    kappa = _core.dob_error_gain(eps, a0, a1, r, D, dt)
    n = 6000
    tt = np.arange(n) * dt
    h, _ = refc.dob_error_response(eps, a0, a1, tt)
    bound = e0 * np.abs(h) + kappa
    rng = np.random.default_rng(2)
    # a random rate-limited signal kept inside a band of width D (reflected at its edges)
    rates = rng.uniform(-r, r, n + 1)
    rand = np.empty(n + 1)
    rand[0] = 0.0
    for k in range(n):
        x = rand[k] + rates[k] * dt
        rand[k + 1] = x if 0.0 <= x <= D else rand[k] - rates[k] * dt
    signals = {
        "ramp": lambda t: min(r * max(t - 4.0, 0.0), D),  # late: the initial error has decayed
        "triangle": lambda t: D / 2 * (1 - abs(((r * t / D) % 2.0) - 1.0)) * 2 - D / 2,
        "gust": lambda t: D / 2 * (1 - np.cos(np.pi * np.clip((t - 1.0) * 2 * r / (np.pi * D), 0, 1))),
        "random": lambda t: np.interp(t, np.arange(n + 1) * dt, rand),
    }
    worst = {}
    for name, f in signals.items():
        a, ah = _dob_on_translation(am, f, n, e0_jump=e0)
        err = np.abs(a - ah)
        assert np.all(err <= bound + 1e-9), (name, float(np.max(err - bound)))
        worst[name] = float(np.max(err[3500:] - e0 * np.abs(h[3500:])) / kappa)  # driven part, lower estimate
    assert worst["ramp"] >= 0.95, worst


# ----------------------------------------------------------------------------- lateral authority
def test_lateral_authority_is_the_thrust_limit(am):
    """At F_max (worst direction) every rotor is inside [T_min, T_max] and one is at a limit; 2 %
    more force in that direction puts a rotor outside. Checked by an independent T = B^-1 tau."""
    from sqam_tools.envelope import arm_weight_torque, lateral_authority

    for theta, yaw in (((0, 0, 0), 0.0), ((-1.0, 0.5, 0.3), 0.7)):
        a = lateral_authority(am, theta, yaw)
        F, beta = a["min_N"], a["worst_dir_rad"]
        assert 1.0 < F < 10.0
        tau_arm = arm_weight_torque(am, [0, 0, 1, 0, 0, yaw], theta)
        Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        for scale, inside in ((1.0, True), (1.02, False)):
            push = -scale * F * np.array([np.cos(beta), np.sin(beta), 0.0])  # rotors push against the disturbance
            tau = np.r_[push + [0, 0, am.mass * 9.81], -(Rz.T @ tau_arm)]
            T = np.linalg.solve(am.allocation([0, 0, yaw]), tau)
            ok = np.all(T >= 1.0 - 1e-9) and np.all(T <= 15.0 + 1e-9)
            assert ok == inside, (theta, scale, T)
            if inside:
                assert np.min(np.minimum(T - 1.0, 15.0 - T)) < 1e-6


def test_preflight_flags_an_envelope_beyond_the_authority(am):
    from sqam_tools.envelope import lateral_authority, preflight

    auth = lateral_authority(am)["min_N"]
    ok = preflight(am, [[0, 0, 0]], wind=[0.3, 0, 0], gust_peak=[0, 1.0, 0])
    bad = preflight(am, [[0, 0, 0]], gust_peak=[auth, 0, 0])
    assert ok.ok and ok.disturbance_N == pytest.approx(0.3 + 1.3)
    assert not bad.ok and "exceeds" in bad.message and bad.authority_N <= auth + 1e-9


# ----------------------------------------------------------------------------- barrier under gusts
def _push_at_obstacle(am, sc, gust_peak, safety=None, duration=7.0):
    """The vehicle 0.9 m (plus the obstacle's bounding radius) before the generated scene's
    obstacle nearest to its start, a target 1 m behind that obstacle's centre (approached at
    ref_speed_max, the barrier has to stop it), and a gust of gust_peak [N] pushing it on from
    t = 2 s for 4 s, with the scene's wind, mismatch and noise and a 10 ms latency."""
    obs = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    start = np.asarray(sc.start[:2], float)
    centers = np.array([T[:3, 3] for _, T in obs])
    j = int(np.argmin(np.linalg.norm(centers[:, :2] - start, axis=1)))
    u = np.r_[centers[j, :2] - start, 0.0]
    u /= np.linalg.norm(u)
    rho = float(np.linalg.norm(obs[j][0].a[:2]))
    p0 = np.r_[centers[j, :2], 1.0] - u * (rho + 0.9)
    yaw = float(np.arctan2(u[1], u[0]))
    q0 = np.r_[p0, 0.0, 0.0, yaw]
    q_t = np.r_[np.r_[centers[j, :2], 1.0] + u, 0.0, 0.0, yaw]
    sim = sc.simulation
    plant = {"gust_peak": gust_peak, "gust_direction": u.tolist(), "gust_start": 2.0, "gust_duration": 4.0,
             "wind_force": [float(v) for v in sim.wind], "mass_error": float(sim.mass_error),
             "inertia_error": [float(sim.inertia_error)] * 3, "noise_position": 0.002, "noise_attitude": 0.002,
             "measurement_delay": 0.01, "seed": 7}
    log = st.simulate_controlled(am, duration=duration, q_t=q_t, q0=q0, obstacles=obs, scenario=plant, safety=safety)
    return log, obs


@pytest.mark.parametrize("kind,seed", [("cluttered", 1), ("forest", 2), ("narrow_gap", 3)])
def test_barrier_holds_under_envelope_gusts_on_generated_scenes(am, kind, seed):
    """Generated scenes (sqam_tools.scenes, no setting tuned on them): pushed at the nearest
    obstacle by the sweep envelope's largest gust (2.5 N) on top of the approach, h_co >= 0
    throughout and no contact by the independent closest_points check; the robot is stopped by
    the barrier (it does not pass the obstacle)."""
    from sqam_tools import scenes

    sc = scenes.generate(kind, seed, disturbance=True, validate=False)
    log, obs = _push_at_obstacle(am, sc, 2.5)
    assert np.min(log["h_min"]) >= 0.0
    assert st.collision_depth(am, log, obs, every=10)["min_distance"] > 0.0
    assert log["T"].min() >= 1.0 - 1e-9 and log["T"].max() <= 15.0 + 1e-9


# ----------------------------------------------------------------------------- supervisor
def _gust_run(am, peak, supervisor=True, duration=7.0):
    box = (st.Superquadric([0.2, 0.155, 0.515], [0.1, 0.1]), st.pose3([1.3, 0.0, 1.0]))
    sc = {"gust_peak": peak, "gust_direction": [1.0, 0.0, 0.0], "gust_start": 0.5, "gust_duration": 5.0,
          "wind_force": [0.2, 0.1, 0.0], "seed": 3}
    log = st.simulate_controlled(am, duration=duration, q_t=[0, 0, 1, 0, 0, 0], obstacles=[box], scenario=sc,
                                 safety={"supervisor_enabled": supervisor})
    return log, [box]


def test_out_of_envelope_gust_stops_and_holds(am):
    """A 7 N gust (about twice the level vehicle's lateral authority, envelope.py) towards a box
    1.3 m away: the supervisor latches Hold (thrust saturation), the vehicle leans into the gust
    and stays within 0.5 m of where it stopped, level within tilt_max + 0.1 rad, no contact
    (independent closest_points), h > 0. Without the supervisor it is pushed further."""
    from sqam_tools.envelope import lateral_authority

    peak = 7.0
    assert peak > 1.5 * lateral_authority(am)["min_N"]
    log, obs = _gust_run(am, peak)
    mode = log["mode"]
    held = np.nonzero(mode[:, 0] == 1)[0]
    assert len(held) and np.all(mode[held[0]:, 0] == 1)  # latched
    assert mode[held[0], 1] in (1, 2)  # thrust_saturation or tracking_error
    k0 = held[0]
    q = log["q"]
    drift = np.linalg.norm(q[k0:, :3] - q[k0, :3], axis=1).max()
    assert drift <= 0.5, drift
    assert np.abs(q[:, 3:5]).max() < 0.35 + 0.1
    assert np.abs(q[k0 + 3000:, 4]).max() > 0.1  # it leans (pitch) into the +x gust
    assert np.min(log["h_min"]) > 0.0
    assert st.collision_depth(am, log, obs, every=20)["min_distance"] > 0.0
    assert np.all(np.isfinite(log["T"])) and log["T"].min() >= 1.0 - 1e-9 and log["T"].max() <= 15.0 + 1e-9
    free, _ = _gust_run(am, peak, supervisor=False)
    assert np.all(free["mode"][:, 0] == 0)
    drift_free = np.linalg.norm(free["q"][k0:, :3] - free["q"][k0, :3], axis=1).max()
    assert drift_free > drift + 0.1, (drift_free, drift)


def test_in_envelope_gust_does_not_stop(am):
    """A 2 N gust (inside the authority) is rejected in Track: no Hold, position within 0.15 m."""
    log, _ = _gust_run(am, 2.0)
    assert np.all(log["mode"][:, 0] == 0)
    assert np.linalg.norm(log["q"][:, :3] - [0, 0, 1], axis=1).max() < 0.15


def test_request_hold_and_resume(am):
    ctrl = st.Controller(am)
    q = np.array([0.0, 0.0, 1.0, 0, 0, 0])
    z3, z6 = np.zeros(3), np.zeros(6)
    ctrl.reset(q)
    assert ctrl.mode == "track"
    ctrl.request_hold()
    out = ctrl.step(q, z6, z3, z3, q + [1.0, 0, 0, 0, 0, 0], z3)
    assert out["info"]["mode"] == "hold" and out["info"]["hold_reason"] == "requested"
    assert out["q_dot_d"][0] == pytest.approx(0.0, abs=1e-9)  # the far target is ignored in Hold
    ctrl.resume()
    out = ctrl.step(q, z6, z3, z3, q + [1.0, 0, 0, 0, 0, 0], z3)
    assert out["info"]["mode"] == "track" and out["q_dot_d"][0] > 0.1


def test_settings_table_lists_every_safety_field():
    """docs/controller.md's SafetySettings table names every field (one source of truth). A cell
    "a_x, _y" names a_x and a_y."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "controller.md").read_text()
    table = text[text.index("## Settings (`SafetySettings`"):]
    table = table[: table.index("\n## ", 5)]
    names = set()
    for line in table.splitlines():
        if not line.startswith("| ") or line.startswith("| field") or line.startswith("|---"):
            continue
        first = None
        for part in (p.strip() for p in line.split("|")[1].split(",")):
            if part.startswith("_") and first:
                names.add(first.rsplit("_", 1)[0] + part)
            else:
                first = part
                names.add(part)
    missing = [f for f in _core.SafetySettings._fields if f not in names]
    assert not missing, missing
