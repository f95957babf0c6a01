"""The safety-critical controller (controller.hpp) against its numpy + qpsolvers reference, the
HOCBF terms against finite differences along a simulated trajectory, and the closed-loop
guarantees: thrusts in [1, 15] N and no collision with the barrier, collision without it
(checked independently with closest_points), under a fan gust and with a moving arm."""
import numpy as np
import pytest

import sqam_tools as st
from sqam_tools import _core
from sqam_tools.reference import control as refc
from sqam_tools.reference.model import DobController as RefDob

from parity import REFERENCE_SAFETY, cpp_critical_proxy  # noqa: E402  (tests/ is on sys.path)

CUBOID_A = [0.2, 0.155, 0.515]  # the paper's 0.4 x 0.31 x 1.03 m cuboid (MATH.md 9)


def _obstacles_scene():
    box0 = (st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([0.0, 0.85, 1.0]))
    box1 = (st.Superquadric([0.24, 0.195, 0.635], [0.1, 0.1]), st.pose3([0.5, -0.68, 1.0]))
    # A third box 1.9 m ahead: at the edge of the skip distance (its pairs come and go).
    box2 = (st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([1.9, 0.3, 1.0]))
    return [box0, box1, box2]


# ----------------------------------------------------------------------------- kernels
def test_numpy_sq_kernel_matches_cpp():
    rng = np.random.default_rng(3)
    for _ in range(40):
        a = rng.uniform(0.1, 0.6, 3)
        eps = rng.uniform(0.1, 2.0, 2)
        sq = st.Superquadric(a, eps)
        x = rng.uniform(-1.5, 1.5, 3) * a * 1.5
        h, g, H = refc.sq_h_derivatives(a, eps, x)
        assert h == pytest.approx(float(sq.h(x)), rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(g, sq.grad(x, of="h"), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(H, sq.hess(x, of="h"), rtol=1e-8, atol=1e-8 * np.abs(H).max())


# ----------------------------------------------------------------------------- one step vs reference
def _random_case(rng):
    q = np.array([*rng.uniform(-0.2, 0.2, 2), rng.uniform(0.9, 1.1), *rng.uniform(-0.2, 0.2, 2), rng.uniform(-1, 1)])
    qd = rng.uniform(-0.3, 0.3, 6)
    th = np.array([rng.uniform(-1, 1), rng.uniform(-0.3, 0.3), rng.uniform(-1, 1)])
    thd = rng.uniform(-0.8, 0.8, 3)
    obs = []
    for _ in range(2):
        a = rng.uniform(0.1, 0.4, 3)
        eps = rng.uniform(0.3, 1.2, 2)
        ang = rng.uniform(0, 2 * np.pi)
        c = q[:3] + np.array([0.75 * np.cos(ang), 0.75 * np.sin(ang), rng.uniform(-0.3, 0.3)])
        obs.append((st.Superquadric(a, eps), st.pose3(c, (0, 0, rng.uniform(-3, 3)))))
    return q, qd, th, thd, obs


def test_step_matches_numpy_qpsolvers_reference(am, ref_am):
    rng = np.random.default_rng(11)
    robot = am.robot_superquadrics()
    ref_dob = RefDob(ref_am)
    compared = rows_seen = 0
    for case in range(25):
        q, qd, th, thd, obs = _random_case(rng)
        ctrl = st.Controller(am, obs, safety=REFERENCE_SAFETY)
        T_hold = am.thrusts(q[3:], am.gravity() + rng.uniform(-0.5, 0.5, 6))
        tau_hold = am.allocation(q[3:]) @ T_hold
        ctrl.reset(q, qd, th, thd, tau_hold=tau_hold)
        q_d = q + rng.uniform(-0.03, 0.03, 6)
        th_d = th + rng.uniform(-0.05, 0.05, 3)
        thd_d = rng.uniform(-0.5, 0.5, 3)
        ctrl.set_references(q_d, th_d, thd_d)
        q_t = q + rng.uniform(-0.5, 0.5, 6)
        th_t = rng.uniform(-1.2, 1.2, 3)
        out = ctrl.step(q, qd, th, thd, q_t, th_t)
        assert out["info"]["status"] in (_core.Status.solved, _core.Status.solved_relaxed)
        # d^ of the DOB right after reset(q, q_dot, tau_hold) (eq. 15): p_dob = [M^-1 tau_hold; 0],
        # q_dob = [q; q_dot], so E2 q_dob_dot = -k1 q_dot.
        M = ref_am.mass_matrix(q[3:])
        # with the arm's weight fed forward the filter starts at M^-1 (tau_hold - w0) (dob.hpp w_model)
        w0 = ref_am.arm_weight_wrench(q, th)
        d_hat = (-M @ (ref_am.solve_mass(q[3:], tau_hold - w0) + ref_dob.k1 * qd) + ref_am.coriolis(q[3:], qd[3:])
                 + ref_am.gravity())
        np.testing.assert_allclose(out["d_hat"], d_hat, atol=1e-9)
        ref = refc.step(None, obs, q=q, q_dot=qd, theta=th, theta_dot=thd, q_t=q_t, theta_t=th_t, q_d=q_d,
                        theta_d=th_d, theta_dot_d=thd_d, d_hat=d_hat, model=ref_am, robot_sqs=robot, proxy=cpp_critical_proxy,
                        error_bound=out["info"]["error_bound"])
        # The QP rows themselves.
        qp = ctrl.qp()
        np.testing.assert_allclose(qp["P_diag"], ref["qp"]["P_diag"])
        np.testing.assert_allclose(qp["q"], ref["qp"]["q"], atol=1e-9)
        assert qp["G"].shape == ref["qp"]["G"].shape
        scale = np.maximum(1.0, np.abs(ref["qp"]["h"]))
        np.testing.assert_allclose(qp["G"], ref["qp"]["G"], atol=1e-7)
        np.testing.assert_allclose(qp["h"] / scale, ref["qp"]["h"] / scale, atol=1e-7)
        rows_seen += qp["G"].shape[0] - 12
        for p in ref["pairs"]:
            c = ctrl.pair(*p["pair"])
            assert c["h"] == pytest.approx(p["h"], rel=1e-9, abs=1e-9)
            assert c["h_dot"] == pytest.approx(p["h_dot"], rel=1e-7, abs=1e-7)
            assert c["b_co"] == pytest.approx(p["b_co"], rel=1e-7, abs=1e-6)
        # The command.
        np.testing.assert_allclose(out["q_dot_d"], ref["q_dot_d"], atol=1e-6)
        np.testing.assert_allclose(out["theta_ddot_d"], ref["theta_ddot_d"], atol=1e-6)
        np.testing.assert_allclose(out["thrust"], ref["thrust"], atol=1e-6)
        np.testing.assert_allclose(out["q_d"], ref["q_d"], atol=1e-9)
        np.testing.assert_allclose(out["theta_d"], ref["theta_d"], atol=1e-9)
        assert np.all(out["thrust"] >= 1.0 - 1e-6) and np.all(out["thrust"] <= 15.0 + 1e-6)
        compared += 1
    assert compared == 25 and rows_seen == 25 * 16


@pytest.mark.parametrize("band", [0.0, 0.02, np.inf])
def test_attitude_and_altitude_bands_bound_the_reference_rate_and_match_the_reference(am, ref_am, band):
    """Attitude and altitude first (docs/controller.md): z, roll and pitch of q_dot_d stay within
    x_ref +- band (x_ref = -q / P of the QP's cost), the thrusts within their limits, and the step
    agrees with the numpy reference with the same bounds; +inf is eq. 22 as printed."""
    rng = np.random.default_rng(29)
    robot = am.robot_superquadrics()
    safety = dict(REFERENCE_SAFETY, attitude_rate_band=band, altitude_rate_band=band)
    moved = 0
    for case in range(12):
        q, qd, th, thd, obs = _random_case(rng)
        ctrl = st.Controller(am, obs, safety=safety)
        T_hold = am.thrusts(q[3:], am.gravity() + rng.uniform(-2.0, 2.0, 6))  # large d^: rows may bind
        tau_hold = am.allocation(q[3:]) @ T_hold
        ctrl.reset(q, qd, th, thd, tau_hold=tau_hold)
        q_d = q + rng.uniform(-0.03, 0.03, 6)
        ctrl.set_references(q_d, th, np.zeros(3))
        q_t = q + rng.uniform(-0.5, 0.5, 6)
        out = ctrl.step(q, qd, th, thd, q_t, th)
        assert out["info"]["status"] in (_core.Status.solved, _core.Status.solved_relaxed)
        qp = ctrl.qp()
        x_ref = -qp["q"] / qp["P_diag"]
        dev = np.abs(out["q_dot_d"][2:5] - x_ref[2:5])
        # the bands are the QP's simple bounds (Controller.qp(): lb, ub, has_bounds), on z, roll, pitch only
        assert qp["has_bounds"] == bool(np.isfinite(band))
        if np.isfinite(band):
            np.testing.assert_allclose(qp["lb"][2:5], x_ref[2:5] - band, atol=1e-12)
            np.testing.assert_allclose(qp["ub"][2:5], x_ref[2:5] + band, atol=1e-12)
        free = np.r_[0, 1, 5:9]
        assert np.all(qp["lb"][free] == -np.inf) and np.all(qp["ub"][free] == np.inf)
        if np.isfinite(band):
            assert np.all(dev <= band + 1e-9), (case, dev)
        moved += bool(np.any(dev > 0.02 - 1e-9))  # at (band 0.02) or beyond (no band) the 0.02 bound
        d_hat = out["d_hat"]
        ref = refc.step(None, obs, q=q, q_dot=qd, theta=th, theta_dot=thd, q_t=q_t, theta_t=th, q_d=q_d,
                        theta_d=th, theta_dot_d=np.zeros(3), d_hat=d_hat, model=ref_am, robot_sqs=robot,
                        proxy=cpp_critical_proxy, error_bound=out["info"]["error_bound"],
                        safety={"attitude_rate_band": band, "altitude_rate_band": band})
        np.testing.assert_allclose(out["q_dot_d"], ref["q_dot_d"], atol=1e-6)
        np.testing.assert_allclose(out["thrust"], ref["thrust"], atol=1e-6)
        assert np.all(out["thrust"] >= 1.0 - 1e-6) and np.all(out["thrust"] <= 15.0 + 1e-6)
    if band > 0.0:
        # some case pushes z / roll / pitch off x_ref by 0.02 or more without a band, and onto the
        # bound with band 0.02 (otherwise the test would prove nothing)
        assert moved, band


@pytest.mark.parametrize("field,value", [("attitude_rate_band", -0.1), ("attitude_rate_band", float("nan")),
                                         ("altitude_rate_band", -1.0)])
def test_bad_band_is_an_error_naming_the_field(am, field, value):
    with pytest.raises(ValueError, match=f"safety.{field}"):
        st.Controller(am, [], safety={field: value})


def test_reference_terms_with_its_own_proxy_match_the_cpp_proxy(am, ref_am):
    """reference.control with its own numpy critical proxy (the default, no product code) gives
    the HOCBF terms it gives on the C++ proxy point that the step tests feed it (a few pairs:
    the numpy proxy takes ~0.1 s each)."""
    rng = np.random.default_rng(5)
    robot = am.robot_superquadrics()
    for i in (0, 4, 6, 7):
        q, qd, th, thd, obs = _random_case(rng)
        mine = refc.hocbf_terms(ref_am, robot[i], obs[0], q, qd, th, thd, i)
        fed = refc.hocbf_terms(ref_am, robot[i], obs[0], q, qd, th, thd, i, cpp_critical_proxy)
        assert mine["h"] == pytest.approx(fed["h"], rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(mine["grad_h"], fed["grad_h"], rtol=1e-6, atol=1e-6 * np.abs(fed["grad_h"]).max())
        np.testing.assert_allclose(mine["A_dx"], fed["A_dx"], atol=1e-6)


# ----------------------------------------------------------------------------- invalid input
def test_invalid_input_gives_the_safe_command(am):
    ctrl = st.Controller(am, _obstacles_scene())
    q = np.array([0, 0, 1.0, 0, 0, 0])
    ctrl.reset(q)
    z3, z6 = np.zeros(3), np.zeros(6)
    bad = q.copy()
    bad[0] = np.nan
    out = ctrl.step(bad, z6, z3, z3, q, z3)
    assert out["info"]["status"] == _core.Status.invalid_input
    assert out["info"]["error"] == _core.Error.non_finite_input
    np.testing.assert_allclose(out["thrust"], np.clip(am.thrusts(q[3:], am.gravity()), 1, 15))
    lock = q.copy()
    lock[4] = np.pi / 2
    out = ctrl.step(lock, z6, z3, z3, q, z3)
    assert out["info"]["error"] == _core.Error.gimbal_lock
    assert np.all(np.isfinite(out["thrust"])) and np.all(out["thrust"] >= 1) and np.all(out["thrust"] <= 15)
    out = ctrl.step(q, z6, z3, z3, q, np.array([0, np.inf, 0]))
    assert out["info"]["status"] == _core.Status.invalid_input
    out = ctrl.step(q, z6, z3, z3, q, z3)
    assert out["info"]["status"] == _core.Status.solved
    with pytest.raises(ValueError, match="unknown key"):
        st.Controller(am, safety={"no_such_key": 1})
    with pytest.raises(ValueError, match="slack_l1"):
        st.Controller(am, safety={"slack_l1": -1.0})
    for key, bad in (("ref_speed_max", 0.0), ("ref_speed_max", np.nan), ("ref_rate_max", -1.0),
                     ("tilt_max", 0.0), ("tilt_max", 2.0), ("tilt_max", np.inf)):
        with pytest.raises(ValueError, match=key):
            st.Controller(am, safety={key: bad})
    st.Controller(am, safety={"ref_speed_max": np.inf, "ref_rate_max": np.inf})  # inf = no bound


# ----------------------------------------------------------------------------- closed loop
DURATION = 10.0


def _targets(t):
    return np.array([0.0, min(0.6, 0.25 * t), 1.0, 0, 0, 0])


def _arm(t):
    return np.array([-1.5 * min(1.0, t / 10.0), 0.0, 0.0])


GUST = {"gust_peak": 1.5, "gust_direction": [0, 1, 0], "gust_start": 3.0, "gust_duration": 3.0}


@pytest.fixture(scope="module")
def runs(am):
    obs = _obstacles_scene()
    out = {}
    for name, safety in (("on", {}), ("off", {"barrier_enabled": False}), ("noskip", {"skip_far_pairs": False})):
        out[name] = st.simulate_controlled(am, duration=DURATION, q_t=_targets, theta_t=_arm, obstacles=obs,
                                           q0=[0, 0, 1, 0, 0, 0], scenario=GUST, safety=safety)
    for name, safety in (("arm_on", {}), ("arm_off", {"barrier_enabled": False})):
        out[name] = st.simulate_controlled(am, duration=DURATION, q_t=[0, 0, 1, 0, 0, 0], theta_t=_arm, obstacles=obs,
                                           q0=[0, 0, 1, 0, 0, 0], safety=safety)
    return obs, out


def test_barrier_keeps_h_positive_and_thrusts_in_limits(am, runs):
    obs, r = runs
    on, off = r["on"], r["off"]
    ok = (_core.Status.solved.value, _core.Status.solved_relaxed.value)
    assert np.all(np.isin(on["status"], ok))
    assert on["h_min"].min() > 0.0, on["h_min"].min()
    assert on["T_cmd"].min() >= 1.0 - 1e-6 and on["T_cmd"].max() <= 15.0 + 1e-6
    assert on["T"].min() >= 1.0 - 1e-9 and on["T"].max() <= 15.0 + 1e-9
    # The target was reached where it was free (x, z) and the arm moved (theta1 towards -1.5).
    assert abs(on["q"][-1, 0]) < 0.05 and abs(on["q"][-1, 2] - 1.0) < 0.05
    assert on["theta"][-1, 0] < -1.0
    # Without the barrier the same targets collide.
    assert off["h_min"].min() < 0.0
    assert off["T_cmd"].min() >= 1.0 - 1e-6 and off["T_cmd"].max() <= 15.0 + 1e-6


def test_collisions_checked_independently(am, runs):
    obs, r = runs
    d_on = st.collision_depth(am, r["on"], obs, every=25)
    d_off = st.collision_depth(am, r["off"], obs, every=25)
    print(f"barrier on: min distance {d_on}; barrier off: {d_off}")
    assert d_on["min_distance"] > 0.0
    assert d_off["min_distance"] < -0.05  # a propeller disc deep in the box


def test_barrier_stops_the_swinging_arm(am, runs):
    """Hovering at the origin, theta1 ramps to -1.5 rad: link 2 would sweep through box 1."""
    obs, r = runs
    on, off = r["arm_on"], r["arm_off"]
    assert on["h_min"].min() > 0.0 and off["h_min"].min() < 0.0
    assert on["T_cmd"].min() >= 1.0 - 1e-6 and on["T_cmd"].max() <= 15.0 + 1e-6
    arm_on = st.collision_depth(am, on, obs, every=25, robot_sqs=(6, 7))
    arm_off = st.collision_depth(am, off, obs, every=25, robot_sqs=(6, 7))
    print(f"arm: barrier on {arm_on}; off {arm_off}")
    assert arm_on["min_distance"] > 0.0
    assert arm_off["min_distance"] < 0.0 and arm_off["obstacle"] == 1


def test_skipped_pairs_were_never_needed(runs):
    _, r = runs
    on, noskip = r["on"], r["noskip"]
    assert np.all(on["rows"][:, 0] <= noskip["rows"][:, 0])
    assert on["rows"][:, 0].min() < noskip["rows"][:, 0].min() or on["rows"][:, 0].max() < 16
    np.testing.assert_allclose(on["T_cmd"], noskip["T_cmd"], atol=1e-6)
    np.testing.assert_allclose(on["h_min"], noskip["h_min"], atol=1e-6)


def test_hocbf_terms_match_finite_differences(am, ref_am, runs):
    """Along the simulated (barrier-on) trajectory, h at the frozen proxy point: the predicted
    h_dot = grad h DX_dot and h_ddot = grad h (A_DX xi_ddot + b_DX) + DX_dot' hess h DX_dot match
    central differences of h(t); h_dot also matches the moving proxy's h (envelope theorem)."""
    obs, r = runs
    log = r["on"]
    robot = am.robot_superquadrics()
    dt = log["t"][1] - log["t"][0]
    checked = 0
    for k in range(1500, 9000, 500):
        i, j = (int(v) for v in log["h_pair"][k])
        q, qd, th, thd = log["q"][k], log["q_dot"][k], log["theta"][k], log["theta_dot"][k]
        terms = refc.hocbf_terms(ref_am, robot[i], obs[j], q, qd, th, thd, i, cpp_critical_proxy)
        xidd = (np.concatenate([log["q_dot"][k + 1], log["theta_dot"][k + 1]]) -
                np.concatenate([log["q_dot"][k - 1], log["theta_dot"][k - 1]])) / (2 * dt)
        hd_pred, hdd_pred = refc.predicted_h_derivatives(terms, xidd)
        Rj, tj = obs[j][1][:3, :3], obs[j][1][:3, 3]

        def h_frozen(kk):
            x = ref_am.point_jacobian(terms["frame"], terms["r"], log["q"][kk], log["theta"][kk], np.zeros(6), np.zeros(3))[0]
            return refc.sq_h_derivatives(obs[j][0].a, obs[j][0].eps, Rj.T @ (x - tj))[0]

        hm, h0, hp = h_frozen(k - 1), h_frozen(k), h_frozen(k + 1)
        assert h0 == pytest.approx(terms["h"], abs=1e-9)
        hd_fd, hdd_fd = (hp - hm) / (2 * dt), (hp - 2 * h0 + hm) / dt**2
        assert hd_pred == pytest.approx(hd_fd, rel=1e-3, abs=1e-4)
        assert hdd_pred == pytest.approx(hdd_fd, rel=2e-2, abs=2e-2)
        # The moving proxy: its h (the logged h_min) has the same first derivative.
        hmin_fd = (log["h_min"][k + 1] - log["h_min"][k - 1]) / (2 * dt)
        if log["h_pair"][k - 1].tolist() == log["h_pair"][k + 1].tolist() == [i, j]:
            assert hd_pred == pytest.approx(hmin_fd, rel=2e-2, abs=2e-3)
        checked += 1
    assert checked >= 10


# ----------------------------------------------------------------------------- far targets (issue 4)
# The runaway reproduced needs the loss-of-control supervisor off too (it would stop the flight
# in Hold, issue 13); the bounded run keeps every default.
UNBOUNDED_REF = {"ref_speed_max": np.inf, "ref_rate_max": np.inf, "tilt_max": 1.5, "supervisor_enabled": False,
                 "attitude_rate_band": np.inf, "altitude_rate_band": np.inf}  # eq. 22 as printed


@pytest.mark.parametrize("obstacle, target, duration", [
    ([1.5, 0.0, 1.0], [4.0, 0.0, 1.0], 4.0),    # the target 2.5 m behind a box on the line of flight
    ([0.0, 30.0, 1.0], [0.0, 10.0, 1.0], 6.0),  # a far target in free space (the box far away)
])
def test_far_target_does_not_run_away(am, obstacle, target, duration):
    """The runaway of issue 4: with the unbounded reference x_ref = Gamma_q (q_t - q_d) (eq. 22)
    a far target asks for ~Gamma |q_t - q_d| of speed; the thrust rows cannot give the
    acceleration and the QP buys it with attitude: the vehicle pitches past 1 rad, the thrusts
    saturate and it flies off (or into the box), all with status 'solved'. With the bounded
    reference (docs/controller.md "Far targets") the same run stays level, stops short of the box
    (h > 0) or cruises at ref_speed_max, and the info flags say the reference was limited."""
    obs = [(st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3(obstacle))]
    q_t = [*target, 0, 0, 0]
    runs = {name: st.simulate_controlled(am, duration=duration, q_t=q_t, obstacles=obs, q0=[0, 0, 1, 0, 0, 0], safety=safety)
            for name, safety in (("old", UNBOUNDED_REF), ("new", {}))}
    old, new = runs["old"], runs["new"]
    tilt = {k: np.abs(r["q"][:, 3:5]).max() for k, r in runs.items()}
    print(f"max tilt: unbounded {tilt['old']:.3f} rad, bounded {tilt['new']:.3f} rad")
    # The old behaviour, reproduced: extreme attitude, far off the line, yet 'solved' throughout.
    assert tilt["old"] > 1.0
    assert np.abs(old["q"][:, 2] - 1.0).max() > 1.0  # lost or gained > 1 m of height
    ok = (_core.Status.solved.value, _core.Status.solved_relaxed.value)
    assert np.all(np.isin(old["status"], ok))  # ... while the QP status said all was well
    # Bounded: level flight, thrusts inside the limits, no collision, height held.
    assert tilt["new"] < 0.1
    assert np.abs(new["q"][:, 2] - 1.0).max() < 0.05
    assert np.all(np.isin(new["status"], ok))
    assert new["T_cmd"].min() >= 1.0 - 1e-6 and new["T_cmd"].max() <= 15.0 + 1e-6
    assert new["h_min"].min() > 0.0
    speed = np.linalg.norm(new["q_dot"][:, :3], axis=1)
    assert speed.max() < 0.3 * 1.2  # ref_speed_max plus the tracking overshoot
    d = st.collision_depth(am, new, obs, every=25)
    assert d["min_distance"] > 0.0
    # The logs tell the truth: the unbounded run left the envelope (status notwithstanding); the
    # bounded one never did, and it says its reference was limited (the target is far).
    assert old["tracking"][:, 2].any() and not new["tracking"][:, 2].any()
    assert new["tracking"][:, 0].mean() > 0.5
    assert old["tracking"][:, 1].max() >= 1  # thrust rows active in the runaway
    # Truthful info: the step reports that the reference was limited (the target is far).
    ctrl = st.Controller(am, obs)
    q0 = np.array([0, 0, 1.0, 0, 0, 0])
    ctrl.reset(q0)
    z3, z6 = np.zeros(3), np.zeros(6)
    info = ctrl.step(q0, z6, z3, z3, np.array(q_t, float), z3)["info"]
    assert info["reference_limited"] and not info["outside_envelope"]
    info = ctrl.step(q0, z6, z3, z3, q0 + [0.05, 0, 0, 0, 0, 0], z3)["info"]
    assert not info["reference_limited"]
    tilted = q0 + [0, 0, 0, 0, 0.5, 0]
    ctrl.reset(tilted)
    assert ctrl.step(tilted, z6, z3, z3, tilted, z3)["info"]["outside_envelope"]


# ----------------------------------------------------------------------------- pair-skip bound (issue 4)
@pytest.mark.parametrize("speed", [1.0, 3.0])
def test_pair_skip_bound_under_fast_approach(am, speed):
    """docs/controller.md "Pair skipping": a skipped pair cannot need its row before it
    re-enters. The robot is driven (prescribed state, so both controllers see identical input)
    straight at a box at `speed` m/s with the arm swinging, until a propeller is 5 cm from the
    face. Skipping on and off give the same commands to round-off (until a pair whose two proxies
    split on a flat minimizing set with equal h, a tie, checked, has a binding row; from there on
    only the row properties below; at least 100 compared steps after three re-entries); every pair that was skipped
    re-entered with h > skip_h_keep while its row was slack in the run without skipping
    (b_co - sigma - A_co x > 0 at the solution x), and the barrier did become active later."""
    box = (st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([0.0, 0.0, 1.0]))
    x_face = -CUBOID_A[0]
    reach = am.config["vehicle"]["arm_length"] + am.config["propellers"]["semi_axes"][0]
    x_end = x_face - reach - 0.05
    x0 = x_end - speed * 1.2 - 1.5  # start well outside the skip distance
    # Converged proxies every step (20 warm Newton iterations, no frozen proxies), so that the two
    # runs differ only in the skipping and not in the proxies' tracking histories.
    ctrl = {k: st.Controller(am, [box], safety={"skip_far_pairs": k == "on", "proxy_iterations": 20,
                                                "proxy_refresh_period": 1}) for k in ("on", "off")}
    q_t = np.array([0.0, 0.0, 1.0, 0, 0, 0])  # the target is the box centre: the barrier must act
    dt = ctrl["on"].dt
    n = int(round((x_end - x0) / speed / dt))
    for c in ctrl.values():
        c.reset(np.array([x0, 0, 1.0, 0, 0, 0]), np.array([speed, 0, 0, 0, 0, 0]))
    skipped = np.zeros(8, bool)
    entered_h, max_active = {}, 0.0
    tie_step, agreed_after_reentry = None, 0
    for k in range(n):
        t = k * dt
        q = np.array([x0 + speed * t, 0.02 * np.sin(3 * t), 1.0, 0, 0, 0.1 * np.sin(2 * t)])
        qd = np.array([speed, 0.06 * np.cos(3 * t), 0, 0, 0, 0.2 * np.cos(2 * t)])
        th = np.array([0.8 * np.sin(2.5 * t), 0.0, 0.5 * np.sin(1.5 * t)])
        thd = np.array([2.0 * np.cos(2.5 * t), 0.0, 0.75 * np.cos(1.5 * t)])
        out = {name: c.step(q, qd, th, thd, q_t, np.zeros(3)) for name, c in ctrl.items()}
        if out["off"]["info"]["status"] != _core.Status.solved:
            # The prescribed motion does not brake: once the barrier needs slack the run has left
            # the regime of the claim (deep in the barrier, far rows of the flat-faced SQs become
            # active too and their proxies are not unique). Stop here.
            break
        pairs = [(ctrl["on"].pair(i, 0), ctrl["off"].pair(i, 0)) for i in range(8)]
        if tie_step is None:
            x_on = np.concatenate([out["on"]["q_dot_d"], out["on"]["theta_ddot_d"]])
            x_off = np.concatenate([out["off"]["q_dot_d"], out["off"]["theta_ddot_d"]])
            for i, (p_on, p_off) in enumerate(pairs):
                if p_on["in_qp"] and p_off["in_qp"] and np.linalg.norm(
                        np.asarray(p_on["point_local"]) - np.asarray(p_off["point_local"])) > 1e-6:
                    # The two runs' proxies of this pair differ: legitimate only as a tie, the same
                    # minimum value h at two points of a flat minimizing set (a flat link face parallel
                    # to the cuboid's face), reached from different warm starts (the skipping run's pair
                    # re-entered cold). Either row is the HOCBF of eq. 21 at a critical proxy. While the
                    # two rows are slack they cannot change the solution; once one binds, the commands
                    # may differ and the comparison ends there.
                    assert abs(p_on["h"] - p_off["h"]) <= 1e-9 * (1.0 + abs(p_off["h"])), (k, i)
                    sc = 1.0 + abs(p_off["b_co"])
                    if (p_on["b_co"] - p_on["sigma"] - p_on["A_co"] @ x_on < 1e-6 * sc
                            or p_off["b_co"] - p_off["sigma"] - p_off["A_co"] @ x_off < 1e-6 * sc):
                        tie_step = k
        if tie_step is None:
            for key in ("thrust", "q_dot_d", "theta_ddot_d"):
                np.testing.assert_allclose(out["on"][key], out["off"][key], atol=1e-6, err_msg=f"step {k} {key}")
            if len(entered_h) >= 3:
                agreed_after_reentry += 1
        x = np.concatenate([out["off"]["q_dot_d"], out["off"]["theta_ddot_d"]])
        for i, (p_on, p_off) in enumerate(pairs):
            margin = p_off["b_co"] - p_off["sigma"] - p_off["A_co"] @ x  # >= 0 holds; ~0 = active
            scale = 1.0 + abs(p_off["b_co"])
            if not p_on["in_qp"]:
                skipped[i] = True
                # The row the skipping run left out was slack at the true solution.
                assert margin > 1e-6 * scale, (k, i, margin)
                assert p_off["h"] > ctrl["on"].safety.skip_h_keep
            elif skipped[i] and i not in entered_h:
                entered_h[i] = p_on["h"]
                assert margin > 1e-6 * scale, (k, i, margin)
            if p_off["in_qp"] and margin < 1e-6 * scale:
                max_active = 1.0
    print(f"speed {speed}: {k} of {n} steps, a tied pair's row binds at step {tie_step}, commands equal for "
          f"{agreed_after_reentry} steps after 3 re-entries; pairs re-entered with h = "
          + ", ".join(f"{i}: {h:.2f}" for i, h in sorted(entered_h.items())))
    assert agreed_after_reentry >= 100  # the commands were compared well past the re-entries
    assert skipped.all()  # every pair started out skipped ...
    assert len(entered_h) >= 3  # ... the front propellers and the arm re-entered ...
    assert min(entered_h.values()) > ctrl["on"].safety.skip_h_keep
    assert max_active == 1.0  # ... and the barrier did act before the end


def test_pair_skip_bound_table_holds_for_the_defaults(am):
    """The quantitative half of the skip argument (docs/controller.md "Pair skipping", item 2):
    for the paper's cuboid, the distance at which a face-normal approach at speed v with nominal
    acceleration a_n towards the face makes the HOCBF row bind (D_act, from the radial-gauge
    inequality) is below the distance at which a skipped pair re-enters (d_skip(v) + d_h minus
    one step of motion), with d_skip taken from the C++ controller itself (skip_distance at a
    state moving at v). Guards the defaults (alpha_co, skip_accel_max, skip_horizon_factor,
    skip_h_keep, disturbance_bound) against a change that would void the claim."""
    from scipy.optimize import brentq

    box = (st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([5.0, 0.0, 1.0]))
    ctrl = st.Controller(am, [box])
    s, c = ctrl.safety, am.config["controller"]
    # The margin's disturbance term: the fixed norm bound a_d, or the observer-error bound after
    # its initial transient (|sum_i g_i b_i| <= |g| |kappa|, dob_bound.hpp), whichever is larger.
    a_d = max(s.disturbance_bound, float(np.linalg.norm(ctrl.core.error_bound_kappa)))
    alpha, sigma_co, eps1 = c["alpha_co"], c["sigma_co"], 0.1
    dt = ctrl.dt
    rho = np.linalg.norm(CUBOID_A)
    d_h = np.expm1(0.5 * s.skip_h_keep * eps1) * rho
    q0 = np.array([0.0, 0.0, 1.0, 0, 0, 0])
    z3 = np.zeros(3)

    def slack(D, v, a_n, a_f):  # > 0: the row of eq. 21 is slack
        u = a_f + D
        return alpha**2 * np.log(u / a_f) - (v / u) ** 2 - (2 * alpha * v + a_n + a_d) / u - eps1 * sigma_co / 2

    checked = 0
    for v in (0.25, 0.5, 1.0, 2.0, 3.0, 5.0):
        ctrl.reset(q0, np.array([v, 0, 0, 0, 0, 0]))
        ctrl.step(q0, np.array([v, 0, 0, 0, 0, 0]), z3, z3, q0, z3)
        d_skip = ctrl.core.skip_distance
        assert d_skip == pytest.approx(v * (1 / alpha + dt) + 0.5 * s.skip_accel_max * (1 / alpha + dt) ** 2, rel=1e-9)
        reentry = d_skip + d_h - v * dt - 0.5 * s.skip_accel_max * dt**2
        for a_f, a_n_max in ((min(CUBOID_A), 40.0), (max(CUBOID_A), 20.0)):
            for a_n in (0.0, 0.5 * a_n_max, a_n_max):
                D_act = brentq(slack, 1e-9, 100.0, args=(v, a_n, a_f))
                assert D_act < reentry, (v, a_f, a_n, D_act, reentry)
                checked += 1
    assert checked == 36


def test_thrust_only_fallback_releases_the_bands_it_cannot_meet(am):
    """Review F1: a first solve stopped at its cap (qp_max_iterations 8) while the vehicle falls or
    climbs at 3-5 m/s: the thrust rows and the z band (x_ref_z +- 0.1 m/s) exclude each other, so
    the thrust-only fallback must drop the bands too (bands_released) and command a thrust-limited
    QP solution, not the hover-with-estimate last resort (what main gave before the fix)."""
    box = (st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([0.6, 0.0, 1.0]))
    for vz in (-3.0, -5.0, 3.0):
        c = st.Controller(am, [box], safety={"qp_max_iterations": 8})
        c.reset([0, 0, 1, 0, 0, 0])
        out = c.step([0, 0, 1, 0, 0, 0], [0.3, 0, vz, 0, 0, 0], np.zeros(3), np.zeros(3),
                     np.array([1.0, 0, 1, 0, 0, 0]), np.zeros(3))
        info = out["info"]
        assert info["qp_status"] == _core.Status.iteration_limit, (vz, info["qp_status"])
        assert str(info["source"]) == "thrust_only_qp" and info["bands_released"], (vz, info["source"])
        assert np.all(out["thrust"] >= 1.0 - 1e-9) and np.all(out["thrust"] <= 15.0 + 1e-9)
        assert info["qp_iterations"] <= 3 * 8  # the work bound: full QP, thrust rows with and without the bands


# ----------------------------------------------------------------------------- hard barrier rows (issue 18)
def test_hard_barrier_rows_hold_or_fall_back_with_a_reported_status(am):
    """safety.barrier_hard (eq. 21 as a constraint of eq. 22, the paper variant): where the soft
    QP needed no slack the hard QP gives the same command and every barrier row holds at the
    solution (G x <= h, no slack); where the hard rows and the thrust rows exclude each other (a
    propeller 2 cm from the cuboid's face, closing at 3 m/s) the step reports status infeasible,
    source thrust_only_qp, and keeps the thrusts within limits."""
    rng = np.random.default_rng(11)
    hard_safety = dict(REFERENCE_SAFETY, barrier_hard=True)
    compared = 0
    for _ in range(12):
        q, qd, th, thd, obs = _random_case(rng)
        q_t = q + rng.uniform(-0.5, 0.5, 6)
        th_t = rng.uniform(-1.2, 1.2, 3)
        outs = {}
        for name, safety in (("soft", REFERENCE_SAFETY), ("hard", hard_safety)):
            ctrl = st.Controller(am, obs, safety=safety)
            ctrl.reset(q, qd, th, thd)
            outs[name] = (ctrl.step(q, qd, th, thd, q_t, th_t), ctrl.qp())
        (soft, _), (hard, qp) = outs["soft"], outs["hard"]
        if soft["info"]["relaxed_rows"]:
            continue
        assert hard["info"]["status"] == _core.Status.solved and hard["info"]["source"] == "qp"
        assert not np.any(qp["soft"][12:])                                   # hard rows
        x = np.r_[hard["q_dot_d"], hard["theta_ddot_d"]]
        assert np.all(qp["G"] @ x <= qp["h"] + 1e-9 * np.maximum(1.0, np.abs(qp["h"])))  # primal feasibility
        np.testing.assert_allclose(hard["thrust"], soft["thrust"], atol=1e-9)
        compared += 1
    assert compared >= 8
    box = (st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([0.0, 0.85, 1.0]))
    face = 0.85 - CUBOID_A[1]
    reach = float(am.config["vehicle"]["arm_length"] + am.config["propellers"]["semi_axes"][0])
    q = np.array([0.0, face - reach - 0.02, 1.0, 0.0, 0.0, 0.0])
    qd = np.array([0.0, 3.0, 0.0, 0.0, 0.0, 0.0])
    for barrier_hard, status, source in ((False, _core.Status.solved_relaxed, "qp"),
                                         (True, _core.Status.infeasible, "thrust_only_qp")):
        ctrl = st.Controller(am, [box], safety=dict(REFERENCE_SAFETY, barrier_hard=barrier_hard))
        ctrl.reset(q, qd, np.zeros(3), np.zeros(3))
        out = ctrl.step(q, qd, np.zeros(3), np.zeros(3), q, np.zeros(3))
        assert out["info"]["status"] == status and out["info"]["source"] == source, barrier_hard
        assert out["info"]["h_min"] > 0.0
        assert np.all(out["thrust"] >= 1.0 - 1e-9) and np.all(out["thrust"] <= 15.0 + 1e-9)
