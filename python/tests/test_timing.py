"""The trajectory timing (sqam_tools.timing, MATH.md 10): the timed trajectory keeps every limit it
was given, checked from samples of the trajectory with the thrusts recomputed by the numpy
reference simulator's dynamics (not from TOPP-RA's claim); it is no slower than the paper's
s = t / T_d wherever that timing is itself feasible; the mission's targets carry analytic
velocities; bad limits are errors naming the field."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sqam_tools import scenes, timing as tm
from sqam_tools.config import default_config_path, load_config
from sqam_tools.mission import MissionOptions, mission_targets
from sqam_tools.model import AerialManipulator
from sqam_tools.planner import plan
from sqam_tools.reference import model as ref
from sqam_tools.scenario import load_scenario


@pytest.fixture(scope="module")
def refm():
    return ref.AerialManipulator(load_config())


@pytest.fixture(scope="module")
def timed(am):
    """A generated narrow-gap scene and lab, each planned and timed."""
    out = {}
    lim = tm.TimingLimits.from_config(am.config)
    for name, sc in (("gap", scenes.generate("narrow_gap", 3)), ("lab", load_scenario("lab"))):
        p = plan(sc)
        out[name] = (p, tm.time_path(am, tm.WholeBodyPath.from_plan(p, "cubic", lim), lim))
    return out


def reference_thrusts(refm, xi, xd, xdd):
    """Thrusts that give the sampled accelerations in the numpy reference plant (plant_derivative):
    its accelerations are affine in the thrust state T, so seven evaluations (T = 0 and the unit
    vectors) give the map, solved for the wanted p_ddot and body omega_dot; the servo command is
    chosen so that the plant's servo model produces the wanted theta_ddot (asserted)."""
    pc = refm.plant_cfg
    out = np.empty((len(xi), 6))
    for k in range(len(xi)):
        q, qd, qdd = xi[k, :6], xd[k, :6], xdd[k, :6]
        th, thd, thdd = xi[k, 6:], xd[k, 6:], xdd[k, 6:]
        phi, dphi, ddphi = q[3:], qd[3:], qdd[3:]
        Q, Qd = ref.euler_rate_matrix(phi), ref.euler_rate_matrix_dot(phi, dphi)
        w, wd = Q @ dphi, Q @ ddphi + Qd @ dphi
        x, y, z, s = Rotation.from_euler("ZYX", phi[::-1]).as_quat()
        vcmd = thd + pc["servo_time_constant"] * thdd
        assert np.all(np.abs(vcmd) <= refm.joint_speed_max)
        th_d = th + vcmd / pc["servo_gain"]

        def acc(T):
            state = np.r_[q[:3], qd[:3], s, x, y, z, w, th, thd, T]
            d = ref.plant_derivative(refm, {}, state, T, th_d, 0.0)
            return np.r_[d[3:6], d[10:13]], d[16:19]

        b0, servo = acc(np.zeros(6))
        np.testing.assert_allclose(servo, thdd, atol=1e-9)
        A = np.column_stack([acc(e)[0] - b0 for e in np.eye(6)])
        out[k] = np.linalg.solve(A, np.r_[qdd[:3], wd] - b0)
    return out


def _samples(res, n):
    t = np.linspace(0.0, res.duration, n)
    return (t, *tm.sample(res.path, res.progress, t))


def test_thrust_rows_are_affine_in_u_and_x_against_the_reference_plant(timed, refm, am):
    """The C++ rows (path_thrust_rows) at random points of a timed path and random (u, x): a u + b x
    + c equals the thrusts the numpy reference plant needs for xi_dot = d1 sqrt(x), xi_ddot =
    d1 u + d2 x (an independent dynamics), and the force rows through B(phi) give the same."""
    rng = np.random.default_rng(7)
    p, res = timed["gap"]
    s = np.sort(rng.uniform(res.path.s[0], res.path.s[-1], 12))
    xi, d1, d2 = res.path(s, 0), res.path(s, 1), res.path(s, 2)
    a, b, c = tm.thrust_rows(am, xi, d1, d2)
    A, B, C = tm.base_force_rows(am, xi, d1, d2)
    u, x = rng.uniform(-0.02, 0.02, len(s)), rng.uniform(0.0, 0.01, len(s))
    T = a * u[:, None] + b * x[:, None] + c
    T_ref = reference_thrusts(refm, xi, d1 * np.sqrt(x)[:, None], d1 * u[:, None] + d2 * x[:, None])
    np.testing.assert_allclose(T, T_ref, atol=1e-8)
    alloc = np.array([am.allocation(phi) for phi in xi[:, 3:6]])
    tau = A * u[:, None] + B * x[:, None] + C
    np.testing.assert_allclose(np.einsum("nij,nj->ni", alloc, T), tau, atol=1e-9)
    with pytest.raises(ValueError, match="xi, d1, d2 have 12, 11, 12 rows"):
        tm.thrust_rows(am, xi, d1[:-1], d2)
    with pytest.raises(ValueError, match="of = 'torque'"):
        am.core.path_rows(xi, d1, d2, "torque")


@pytest.mark.parametrize("name", ["gap", "lab"])
def test_timed_path_keeps_every_limit_checked_from_samples(timed, refm, am, name):
    p, res = timed[name]
    lim = res.limits
    # kinematic limits from finite differences of the sampled positions (1 ms), which also
    # confirms the analytic rates and accelerations that the targets carry
    t, xi, xd, xdd = _samples(res, int(res.duration / 1e-3) + 1)
    h = t[1] - t[0]
    v_fd = np.gradient(xi, h, axis=0)
    a_fd = np.diff(xi, 2, axis=0) / h ** 2
    np.testing.assert_allclose(v_fd[1:-1], xd[1:-1], atol=2e-3)
    tol_v, tol_a = 1e-3, 2e-2  # finite-difference error of the checks themselves
    assert np.hypot(v_fd[:, 0], v_fd[:, 1]).max() <= lim.base_speed_max + tol_v
    assert np.abs(v_fd[:, 5]).max() <= lim.yaw_rate_max + tol_v
    assert np.all(np.abs(v_fd[:, 6:]).max(axis=0) <= np.asarray(lim.joint_speed_max) + tol_v)
    assert np.hypot(a_fd[:, 0], a_fd[:, 1]).max() <= lim.base_acceleration_max + tol_a
    assert np.abs(a_fd[:, 5]).max() <= lim.yaw_acceleration_max + tol_a
    assert np.all(np.abs(a_fd[:, 6:]).max(axis=0) <= np.asarray(lim.joint_acceleration_max) + tol_a)
    # thrusts recomputed by the numpy reference simulator's dynamics (arm reaction included)
    _, xi, xd, xdd = _samples(res, 60)
    T_ref = reference_thrusts(refm, xi, xd, xdd)
    lo, hi = lim.thrust_bounds
    assert T_ref.min() >= lo - 1e-6 and T_ref.max() <= hi + 1e-6, (T_ref.min(), T_ref.max(), lo, hi)
    # ... and the product's model rows agree with it, so its dense check (every 10 ms) means something
    np.testing.assert_allclose(tm.thrusts_along(am, xi, xd, xdd), T_ref, atol=1e-8)
    _, xi, xd, xdd = _samples(res, int(res.duration / 0.01) + 1)
    T = tm.thrusts_along(am, xi, xd, xdd)
    assert T.min() >= lo - 1e-9 and T.max() <= hi + 1e-9, (T.min(), T.max(), lo, hi)
    assert res.progress.sd[0] == 0.0 and res.progress.sd[-1] == 0.0


def test_no_slower_than_the_fastest_feasible_paper_timing(timed, am):
    """Bisect the shortest T_d for which eq. 11's s = t / T_d (with the mission's ramps) keeps
    every limit on the same path; TOPP-RA's duration must not exceed it."""
    p, res = timed["gap"]
    lim = res.limits

    def feasible(T_d):
        prog = tm.RampedProgress(T_d, 2.0)
        t = np.linspace(0.0, prog.duration, 600)
        c = tm.check(am, *tm.sample(res.path, prog, t), lim)
        lo, hi = lim.thrust_bounds
        return (c["base_speed"] <= lim.base_speed_max and c["base_acceleration"] <= lim.base_acceleration_max
                and c["yaw_rate"] <= lim.yaw_rate_max and c["yaw_acceleration"] <= lim.yaw_acceleration_max
                and np.all(np.asarray(c["joint_speed"]) <= lim.joint_speed_max)
                and np.all(np.asarray(c["joint_acceleration"]) <= lim.joint_acceleration_max)
                and lo <= c["thrust_min"] and c["thrust_max"] <= hi)

    lo_T, hi_T = 2.0, 200.0
    assert feasible(hi_T) and not feasible(lo_T)
    for _ in range(9):
        mid = 0.5 * (lo_T + hi_T)
        lo_T, hi_T = (lo_T, mid) if feasible(mid) else (mid, hi_T)
    assert res.duration <= hi_T + 2.0, (res.duration, hi_T + 2.0)


def test_reversed_timing_has_the_same_thrusts(timed, am):
    p, res = timed["lab"]
    t = np.linspace(0.0, res.duration, 50)
    fwd = tm.thrusts_along(am, *tm.sample(res.path, res.progress, t))
    back = tm.thrusts_along(am, *tm.sample(res.path, tm.Reversed(res.progress), res.duration - t))
    np.testing.assert_allclose(back, fwd, atol=1e-9)


def test_mission_targets_carry_analytic_velocities_and_every_leg_keeps_the_limits(timed, am):
    p, res = timed["lab"]
    opts = MissionOptions()
    tg = mission_targets(p, p.scenario, opts, 1e-3, 1.0, "feasible", am)
    dt = 1e-3
    for x, v, a in ((tg.q, tg.q_dot, tg.q_ddot), (tg.theta, tg.theta_dot, tg.theta_ddot)):
        np.testing.assert_allclose(np.gradient(x, dt, axis=0)[1:-1], v[1:-1], atol=5e-3)
        np.testing.assert_allclose(np.gradient(v, dt, axis=0)[2:-2], a[2:-2], atol=0.2)
    lim = res.limits
    c = tm.check(am, *(x[::20] for x in tg.xi), lim)
    assert c["base_speed"] <= lim.base_speed_max + 1e-9
    assert c["vertical_speed"] <= lim.vertical_speed_max + 1e-9
    assert c["yaw_rate"] <= lim.yaw_rate_max + 1e-9
    assert max(c["joint_speed"]) <= min(lim.joint_speed_max) + 1e-9
    assert c["thrust_min"] >= lim.thrust_bounds[0] - 1e-6 and c["thrust_max"] <= lim.thrust_bounds[1] + 1e-6
    assert [ph["name"] for ph in tg.phases] == ["takeoff", "deploy", "approach", "insert", "ascend", "withdraw",
                                               "return", "hold"]
    # the deploy leg (2.4 rad of theta3) is stretched from 3 s to what 1 rad/s allows
    assert tg.info["leg_durations_s"]["deploy"] >= 1.875 * 2.4 / lim.joint_speed_max[2] - 1e-9
    paper = mission_targets(p, p.scenario, opts, 1e-3, 1.0, "paper", am)
    assert paper.info["leg_durations_s"]["approach"] == pytest.approx(p.duration + opts.ramp_s)


@pytest.mark.parametrize("path, value, match", [
    (("timing", "base_speed_max"), -0.3, "timing.base_speed_max = -0.3"),
    (("timing", "joint_speed_max", 1), 5.0, r"timing.joint_speed_max\[1\] = 5.0 must be <= arm.joint_speed_max\[1\]"),
    (("timing", "thrust_margin"), 7.5, "timing.thrust_margin = 7.5"),
    (("timing", "grid_step"), 0, "timing.grid_step = 0"),
    (("timing", "yaw_rate_max"), "fast", "timing.yaw_rate_max = 'fast'"),
])
def test_bad_limits_name_the_field(path, value, match):
    import yaml

    doc = yaml.safe_load(default_config_path().read_text())
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(ValueError, match=match):
        load_config(doc)


def test_limit_overrides_and_scenario_timing_are_validated(am):
    with pytest.raises(ValueError, match="timing.base_speed_max = 0.0"):
        tm.TimingLimits.from_config(am.config, base_speed_max=0.0)
    with pytest.raises(ValueError, match="unknown limit 'speed'"):
        tm.TimingLimits.from_config(am.config, speed=1.0)
    lab = load_scenario("lab")
    d = scenes.scenario_dict(lab)
    assert load_scenario({**d, "timing": "paper"}).timing == "paper"
    with pytest.raises(ValueError, match="timing = 'fastest'"):
        load_scenario({**d, "timing": "fastest"})


def test_an_infeasible_margin_is_reported_not_flown(timed, am):
    p, _ = timed["lab"]
    cfg = copy.deepcopy(am.config)
    lim = tm.TimingLimits.from_config(cfg, thrust_margin=6.5)  # hover needs ~5.9 N a rotor: T_min + 6.5 > hover
    with pytest.raises(ValueError, match=r"thrust_\d = .* at rest .*timing.thrust_margin = 6.5"):
        tm.time_path(am, tm.WholeBodyPath.from_plan(p, "cubic", lim), lim)


@pytest.fixture(scope="module")
def long_path(am):
    """A generated forest path: long enough that TOPP-RA's stages span several fine grid points."""
    lim = tm.TimingLimits.from_config(am.config)
    return tm.WholeBodyPath.from_plan(plan(scenes.generate("forest", 1), compute_metrics=False), "cubic", lim), lim


def test_coarse_stages_keep_every_fine_grid_row_exactly(long_path, am):
    """With several fine grid points per TOPP-RA stage (timing.MAX_STAGES), the solution before
    the stretch keeps every row at every fine point: u is constant on a stage and x = s_dot^2
    linear, so the rows of _stage_rows are the fine points' own rows, not an approximation."""
    path, lim = long_path
    res = tm.time_path(am, path, lim)
    n_f, n_st = res.info["grid_points"], res.info["stages"]
    assert n_st <= tm.MAX_STAGES and (n_f - 1) / (n_st - 1) >= 3, (n_f, n_st)
    prog = tm.TimedProgress(res.progress.s, res.progress.sd * res.info["stretch"])  # TOPP-RA's own solution
    fine = np.linspace(path.s[0], path.s[-1], n_f)
    assert np.all(np.isin(prog.s, fine))
    a, b, c, lo, hi, x_max, _ = tm.limit_rows(am, path, fine, lim)
    k = np.clip(np.searchsorted(prog.s, fine, side="right") - 1, 0, len(prog.u) - 1)
    u = prog.u[k]
    x = prog.sd[k] ** 2 + 2.0 * (fine - prog.s[k]) * u   # exact on a constant-u stage
    np.testing.assert_allclose(np.interp(fine, prog.s, prog.sd ** 2), x, atol=1e-9)
    v = a * u[:, None] + b * x[:, None] + c
    room = hi - lo
    first6 = np.arange(len(lo)) < 6
    lo_t = np.where(first6, lo + tm.TIGHTEN * room, lo * (1 - tm.TIGHTEN))
    hi_t = np.where(first6, hi - tm.TIGHTEN * room, hi * (1 - tm.TIGHTEN))
    tol = 1e-6 * np.maximum(1.0, np.abs(hi_t))
    assert np.all(v >= lo_t - tol) and np.all(v <= hi_t + tol), (np.min(v - lo_t), np.min(hi_t - v))
    assert np.all(x <= x_max * (1 - tm.TIGHTEN) ** 2 * (1 + 1e-6) + 1e-12)
    # and the stretched timing keeps the real limits on a dense sample (every 10 ms)
    t = np.linspace(0.0, res.duration, int(res.duration / 0.01) + 1)
    T = tm.thrusts_along(am, *tm.sample(res.path, res.progress, t))
    t_lo, t_hi = lim.thrust_bounds
    assert T.min() >= t_lo - 1e-9 and T.max() <= t_hi + 1e-9


def test_a_sparsely_sampled_path_does_not_ring(long_path):
    """400 samples of a 17 m path (about one per 45 mm knot interval) fitted as they come made the
    least-squares spline interpolate and ring (|xi'| 50x the path's at the ends); the spline keeps
    at least timing.SAMPLES_PER_KNOT samples per knot interval."""
    path, lim = long_path
    s = np.linspace(0.0, 1.0, 400)
    sparse = tm.WholeBodyPath(s, path(s), "cubic", tm.KNOT_EVERY * lim.grid_step)
    assert sparse.knot_intervals <= (400 - 1) // tm.SAMPLES_PER_KNOT
    dense = np.linspace(0.0, 1.0, 20001)
    d1, ref_peak = np.abs(sparse(dense, 1)), np.abs(path(dense, 1)).max(axis=0)
    ends = (dense < 0.05) | (dense > 0.95)            # where the interpolating fit rang
    assert np.all(d1[ends].max(axis=0) <= 1.25 * ref_peak + 1e-6), (d1[ends].max(axis=0), ref_peak)
    # inside, a feature of the path narrower than a knot interval is smoothed with some overshoot
    # (measured 1.27x at s = 0.57 on this generated forest's plan, <= 1.11x on forest seeds 2-5)
    assert np.all(d1.max(axis=0) <= 1.5 * ref_peak + 1e-6), (d1.max(axis=0), ref_peak)
    assert sparse.deviation["position_m"] < 0.02
