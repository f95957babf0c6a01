"""The mission end to end (sec. 6): take-off, deploy, plan, ring, grasp, return on lab, tree and
pillars, checked from the saved trajectory.npz (not from the run's own log or checks); the
HOCBF / DOB ablations; the CLI, the Python API and examples/run_lab.py agree."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import sqam_tools
from sqam_tools import cli, mission
from sqam_tools.geometry import Superquadric, closest_points

ROOT = Path(__file__).resolve().parents[2]
POSE_EVERY = 100  # a multiple of the run's check stride (20): the file's samples are a subset


def _example():
    spec = importlib.util.spec_from_file_location("run_lab_example", ROOT / "examples" / "run_lab.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """One mission per scenario: lab through examples/run_lab.py (sqam_tools.run), tree and
    pillars through mission.run + save; each with its trajectory.npz and summary.json."""
    out = {}
    d = tmp_path_factory.mktemp("lab")
    res = _example().main(["--out", str(d), "--pose-every", str(POSE_EVERY)])
    out["lab"] = (res, d)
    for name in ("tree", "pillars"):
        d = tmp_path_factory.mktemp(name)
        res = mission.run(name)
        mission.save(res, d, every=POSE_EVERY)
        out[name] = (res, d)
    return out


SCENARIOS = ("lab", "tree", "pillars")


def _npz(flights, name):
    return np.load(flights[name][1] / "trajectory.npz")


def _phase(data, name):
    k = list(data["phase_names"]).index(name)
    return float(data["phase_t0"][k]), float(data["phase_t1"][k])


@pytest.mark.parametrize("name", SCENARIOS)
def test_h_positive_and_thrusts_within_limits_throughout(flights, name):
    data = _npz(flights, name)
    assert np.all(np.isfinite(data["q"])) and np.all(np.isfinite(data["T"]))
    assert data["h_min"].min() > 0.0
    assert data["T"].min() >= 1.0 - 1e-9 and data["T"].max() <= 15.0 + 1e-9
    s = flights[name][0].summary
    assert s["control_lost_at_s"] is None and s["safe"] and s["task_completed"]


@pytest.mark.parametrize("name", SCENARIOS)
def test_bundled_missions_never_stop_and_pass_preflight(flights, name):
    """The supervisor never trips on the bundled missions (no false loss-of-control), and their
    disturbances are inside the level vehicle's lateral authority (envelope.py)."""
    s = flights[name][0].summary
    assert s["stopped"] is False and s["hold"]["reason"] is None
    sim = flights[name][0].scenario.simulation
    # lab carries a gust and wind (simulation: block); tree and pillars fly undisturbed (0 N)
    disturbed = sim.gust is not None or bool(np.any(sim.wind != 0))
    assert (s["preflight"]["disturbance_N"] > 0) == disturbed
    assert s["preflight"]["ok"] and 0 <= s["preflight"]["disturbance_N"] < s["preflight"]["authority_N"]
    mode = np.asarray(flights[name][0].log["mode"])
    assert np.all(mode == 0)


def _bounding_radius(shape):
    return float(np.linalg.norm(shape[:3]))  # an SQ with eps <= 2 lies inside its box


@pytest.mark.parametrize("name", SCENARIOS)
def test_no_collision_by_independent_3d_check_of_saved_poses(flights, name):
    data = _npz(flights, name)
    bodies, shapes = data["body_poses"], data["body_shapes"]
    obs_T, obs_s = data["obstacle_poses"], data["obstacle_shapes"]
    assert bodies.shape[1:] == (8, 4, 4) and shapes.shape == (8, 5) and obs_s.shape == (len(obs_T), 5)
    robot = [Superquadric(s[:3], s[3:]) for s in shapes]
    obst = [Superquadric(s[:3], s[3:]) for s in obs_s]
    r_rob = np.array([_bounding_radius(s) for s in shapes])
    r_obs = np.array([_bounding_radius(s) for s in obs_s])
    worst, solved = np.inf, 0
    for poses in bodies:
        lb = np.linalg.norm(poses[:, None, :3, 3] - obs_T[None, :, :3, 3], axis=2) - r_rob[:, None] - r_obs[None]
        for i, j in zip(*np.nonzero(lb < 0.3)):
            worst = min(worst, closest_points(robot[i], poses[i], obst[j], obs_T[j]).distance)
            solved += 1
        worst = min(worst, max(lb.min(), 0.3))
    assert solved > 0  # the check looked at close pairs, not only bounds
    assert worst > 0.0
    summary = json.loads((flights[name][1] / "summary.json").read_text())
    # the run's own check samples a superset of these poses (every 20 vs every 100 periods)
    assert summary["min_distance_m"] <= worst + 1e-9


def _disc_cuts(P, center, radius, axis_yaw):
    n = np.array([np.cos(axis_yaw), np.sin(axis_yaw), 0.0])
    side = (P - center) @ n
    cuts = []
    for k in range(len(P) - 1):
        if side[k] * side[k + 1] < 0.0:
            w = side[k] / (side[k] - side[k + 1])
            cuts.append(np.linalg.norm(P[k] + w * (P[k + 1] - P[k]) - center))
    return np.array(cuts)


@pytest.mark.parametrize("name", SCENARIOS)
def test_end_effector_passes_through_the_ring(flights, name):
    data = _npz(flights, name)
    # end-effector = far end of link 2 from the saved link-2 SQ pose (centre at mid-length, x along it)
    l2_half = data["body_shapes"][7, 0]
    tip = data["body_poses"][:, 7, :3, :3] @ np.array([l2_half, 0.0, 0.0]) + data["body_poses"][:, 7, :3, 3]
    # ... which agrees with the run's own end-effector path
    e_t, e = data["eef_t"], data["eef"]
    k = np.searchsorted(e_t, data["body_poses_t"])
    assert np.abs(e[k] - tip).max() < 1e-9
    ring_c, ring_r, ring_yaw = data["ring_center"], float(data["ring_radius"]), float(data["ring_axis_yaw"])
    cuts = _disc_cuts(tip, ring_c, ring_r, ring_yaw)
    assert len(cuts) >= 1 and cuts.min() < ring_r
    # it passes at the end of the approach (the plan reaches the target at s = 0.95, ~2.5 s
    # before the approach ends, and settles there) or while inserting, and at the end of the
    # insertion the tip is beyond the disc, inside the radius
    ramp = 5.0
    t0, t1 = _phase(data, "insert")
    sel = (data["body_poses_t"] >= t0 - ramp) & (data["body_poses_t"] <= t1)
    cut_in = _disc_cuts(tip[sel], ring_c, ring_r, ring_yaw)
    assert len(cut_in) >= 1 and cut_in.min() < ring_r
    k1 = np.searchsorted(data["body_poses_t"], t1) - 1
    n = np.array([np.cos(ring_yaw), np.sin(ring_yaw), 0.0])
    side0 = (tip[np.searchsorted(data["body_poses_t"], t0 - ramp)] - ring_c) @ n
    side1 = (tip[k1] - ring_c) @ n
    # crossed and beyond the disc. Not the full insert_depth in lab: the robust HOCBF margin (sized
    # for the 2.5 N sweep envelope, docs/controller.md "Robust barrier") holds the rotors off the
    # cuboids of the gap, so the base stops ~3.4 cm short of the inserted target (measured)
    assert side0 * side1 < 0 and side1 * np.sign(-side0) > 0.002
    assert np.linalg.norm((tip[k1] - ring_c) - side1 * n) < ring_r
    assert flights[name][0].summary["ring_passed"]


@pytest.mark.parametrize("name", SCENARIOS)
def test_returns_to_the_initial_position(flights, name):
    data = _npz(flights, name)
    res = flights[name][0]
    sc = res.scenario
    t = data["t"]
    home = np.r_[res.plan.z_sys[0, :2], sc.altitude]  # the plan's start at h_t
    assert np.allclose(data["q"][0, :2], home[:2], atol=0.02)           # took off from below it
    assert data["q"][0, 2] < sc.altitude - 0.4
    t_hold = _phase(data, "hold")[0]
    err = np.linalg.norm(data["q"][t >= t_hold, :3] - home, axis=1)
    tol = res.summary["return_tolerance_m"]
    assert err.max() < tol
    assert res.summary["returned"] and abs(res.summary["return_error_m"] - err[-1]) < 1e-12


def test_phases_cover_the_flight_in_order_and_targets_do_not_jump(flights):
    res, d = flights["lab"]
    data = _npz(flights, "lab")
    names = [p["name"] for p in res.summary["phases"]]
    assert names == ["takeoff", "deploy", "approach", "insert", "ascend", "withdraw", "return", "hold"]
    t0, t1 = data["phase_t0"], data["phase_t1"]
    assert t0[0] == 0.0 and np.allclose(t0[1:], t1[:-1]) and np.all(t1 > t0)
    # the flight ends with the phases plus the time the targets' governor waited (docs/mission.md)
    extra = res.summary["governor"]["extra_s"]
    assert 0.0 <= extra < 5.0
    # (the timed mission has round(total / dt) samples: its end is within dt / 2 of the phases')
    dt = data["t"][1] - data["t"][0]
    assert abs(t1[-1] + extra - (data["t"][-1] + dt)) <= 0.5 * dt + 1e-9
    dt = data["t"][1] - data["t"][0]
    for key in ("q_t", "theta_t"):
        x = data[key].copy()
        if key == "q_t":
            x[:, 3:] = np.unwrap(x[:, 3:], axis=0)
        v = np.diff(x, axis=0) / dt
        a = np.diff(v, axis=0) / dt
        assert np.abs(v).max() < 2.0, key       # [m/s], [rad/s]: no steps anywhere
        # no velocity step at any phase boundary: the acceleration there is no larger than
        # the largest inside the phases (the plan's own samples are piecewise linear in s)
        edges = np.searchsorted(data["t"], t0[1:])
        around = np.abs(a[np.clip(np.r_[edges - 2, edges - 1, edges], 0, len(a) - 1)]).max()
        assert around < 5.0, key
    # with timing 'paper' the approach follows eq. 11 with s = t / T_d between the ramps (the
    # flight above uses the default 'feasible' timing, docs/timing.md)
    paper = mission.mission_targets(res.plan, res.scenario, res.options, dt, 5.0, "paper")
    ph = {p["name"]: (p["t0"], p["t1"]) for p in paper.phases}
    ta, tb = ph["approach"]
    T_d, ramp = res.scenario.duration, res.options.ramp_s
    mid = (paper.t >= ta + ramp + 0.5) & (paper.t <= tb - ramp - 0.5)
    s = (paper.t[mid] - ta - 0.5 * ramp) / T_d
    q_plan, th_plan = res.plan.targets(s * T_d)
    assert np.abs(paper.q[mid] - q_plan).max() < 1e-9
    assert np.abs(paper.theta[mid] - th_plan).max() < 1e-9


def test_ramped_progress_and_min_jerk():
    T_d, ramp = 30.0, 2.0
    tau = np.linspace(0.0, T_d + ramp, 32001)
    s = mission.ramped_progress(tau, T_d, ramp)
    assert s[0] == 0.0 and abs(s[-1] - 1.0) < 1e-12 and np.all(np.diff(s) >= 0.0)
    v = np.gradient(s, tau)
    assert abs(v[0]) < 1e-4 and abs(v[-1]) < 1e-4
    mid = (tau > ramp + 0.1) & (tau < T_d - 0.1)
    assert np.allclose(v[mid], 1.0 / T_d, rtol=1e-6)
    x = np.linspace(0.0, 1.0, 1001)
    m = mission.min_jerk(x)
    dm = np.gradient(m, x)
    assert m[0] == 0.0 and m[-1] == 1.0 and abs(dm[0]) < 1e-5 and abs(dm[-1]) < 1e-5
    assert np.allclose(m + mission.min_jerk(1.0 - x), 1.0)  # symmetric
    with pytest.raises(ValueError, match="ramp_s"):
        mission.ramped_progress(tau, 1.0, 2.0)


def test_ring_crossings_geometry():
    c, r = np.array([0.3, 0.0, 0.88]), 0.06
    line = np.c_[np.linspace(0.0, 0.5, 11), np.zeros(11), np.full(11, 0.88)]
    assert mission.ring_crossings(line, c, r, 0.0)["passed"]
    assert not mission.ring_crossings(line + [0, 0, 0.07], c, r, 0.0)["passed"]   # above the ring
    hit = mission.ring_crossings(line + [0, 0.05, 0.0], c, r, 0.0)
    assert hit["passed"] and abs(hit["min_radial_m"] - 0.05) < 1e-12
    assert mission.ring_crossings(line[:5], c, r, 0.0)["crossings"] == 0           # stops short
    side = np.c_[np.full(11, 0.3 + 1e-3), np.linspace(-1, 1, 11), np.full(11, 0.88)]
    assert not mission.ring_crossings(side, c, r, 0.0)["passed"]                   # parallel to the disc
    rot = line[:, [1, 0, 2]] + [0.3, -0.3, 0.0]                                    # along y, axis_yaw = pi/2
    assert mission.ring_crossings(rot, c, r, np.pi / 2)["passed"]


def test_mission_options_are_validated():
    with pytest.raises(ValueError, match="mission: unknown option 'bogus'"):
        mission.run("lab", mission={"bogus": 1.0})
    with pytest.raises(ValueError, match="mission.takeoff_s = 0"):
        mission.mission_options({"takeoff_s": 0.0})
    with pytest.raises(ValueError, match="mission.insert_depth = nan"):
        mission.mission_options({"insert_depth": float("nan")})
    with pytest.raises(ValueError, match="settle"):
        mission.run("lab", settle=-1.0)


def test_ablations_show_what_the_hocbf_and_the_dob_buy(flights, tmp_path):
    base = flights["lab"][0]
    ab = mission.ablate(base.scenario, ("hocbf", "dob"), base=base)
    tab = ab["table"]
    full, no_cbf, no_dob = tab["full"], tab["hocbf_off"], tab["dob_off"]
    assert full["safe"] and full["control_lost_at_s"] is None
    # Without the HOCBF rows the vehicle comes closer to the cuboids while grasping (measured
    # on lab, seed 1: 2.0 cm with them, 0.8 cm without) and h_co drops well below its minimum.
    assert no_cbf["min_distance_m"] < full["min_distance_m"] - 0.005
    assert no_cbf["min_h"] < 0.5 * full["min_h"]
    # Without the DOB the PD outer loop is left with the mass error, the wind and the gust (the
    # arm's weight torque is fed forward, docs/controller.md; before that, control was lost at
    # 9.0 s as the arm deployed): measured max / rms tracking error 0.117 / 0.069 m vs 0.064 / 0.020 m.
    assert no_dob["rms_tracking_error_m"] > 2.0 * full["rms_tracking_error_m"]
    assert no_dob["max_tracking_error_m"] > 1.4 * full["max_tracking_error_m"]
    files = mission.save_ablation(ab, tmp_path)
    doc = json.loads(Path(files["ablation_json"]).read_text())
    assert set(doc["table"]) == {"full", "hocbf_off", "dob_off"}
    assert doc["table"]["hocbf_off"]["min_distance_m"] == no_cbf["min_distance_m"]
    assert Path(files["ablation_png"]).stat().st_size > 0


def test_cli_summary_equals_the_api_summary(flights, tmp_path, capsys):
    api = flights["lab"][0].summary  # sqam_tools.run via examples/run_lab.py, default settle and seed
    assert sqam_tools.run is mission.run
    rc = cli.main(["run", "lab", "--out", str(tmp_path / "cli"), "--json", str(tmp_path / "s.json")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "ring passed True" in text and "returned True" in text and "SAFE" in text
    cli_s = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert json.loads((tmp_path / "s.json").read_text()) == cli_s
    expect = json.loads(json.dumps(mission.summary_without_timing(api)))
    assert mission.summary_without_timing(cli_s) == expect
    assert set(mission.TIMING_FIELDS) <= set(cli_s)


def test_plan_holds_the_start_heading_along_the_start_connector():
    """Joined to its nearest edge only (attach_reach = 0, the join before issue 13's route work),
    the lab plan's start connector points back over the vehicle (120 deg): following it made psi
    swing to ~2.1 rad and back (docs/planner.md); holding the start heading along it keeps psi
    small with the same end-effector path and clearance."""
    from sqam_tools.planner import plan
    from sqam_tools.planner.local import ViaOptions

    nearest = {"attach_reach": 0.0}
    held = plan("lab", global_options=nearest)
    follow = plan("lab", via=ViaOptions(hold_start_heading=False), global_options=nearest)
    assert held.path.points[1, 1] - held.path.points[0, 1] > 0.5      # the connector heads north-west
    assert np.abs(held.z_sys[:, 2]).max() < 0.5
    assert follow.z_sys[:, 2].max() > 1.5
    for p in (held, follow):
        assert p.metrics["reached"] and p.metrics["min_distance_m"] > 0.0
    assert abs(held.metrics["arc_length_m"] - follow.metrics["arc_length_m"]) < 0.01 * follow.metrics["arc_length_m"]


def test_animation_writes_a_gif_of_the_flight(flights, tmp_path):
    from PIL import Image

    res = flights["lab"][0]
    path = mission.animate_mission(res, tmp_path / "m.gif", max_frames=6, fps=5)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 6
        im.seek(0)
        first = np.asarray(im.convert("RGB"), float)
        im.seek(5)
        last = np.asarray(im.convert("RGB"), float)
    assert np.abs(first - last).mean() > 0.1  # the robot moved between the first and last frame


def test_hocbf_keeps_the_vehicle_off_the_cuboid_under_a_gust_at_the_grasp(tmp_path):
    """The 2 N fan gust moved to the grasp (38-46 s: the arm in the gap between the cuboids).
    Measured on lab, seed 1: with the HOCBF rows the closest approach is 2.8 mm (h_co dips to
    -0.29: the 2 N push exceeds the margin's disturbance bound, the soft rows relax, but the
    bodies stay apart); without them a propeller enters cuboid_2 by 5.5 cm."""
    gust = {"gust_start": 38.0, "gust_duration": 8.0}
    # the paper's timing (38-46 s is its grasp; the feasible timing reaches the ring sooner)
    ab = mission.ablate("lab", ("hocbf",), disturbance=gust, check_every=50, timing="paper")
    full, off = ab["table"]["full"], ab["table"]["hocbf_off"]
    assert full["min_distance_m"] > 0.0 and full["control_lost_at_s"] is None
    assert off["min_distance_m"] < -0.02
    assert off["min_h"] < full["min_h"]
    assert ab["results"]["hocbf_off"].summary["disturbance_overrides"] == gust
    doc = json.loads(Path(mission.save_ablation(ab, tmp_path)["ablation_json"]).read_text())
    assert doc["disturbances"]["gust_start"] == 38.0


def test_mission_flies_from_a_zero_dob_start(flights):
    """MissionOptions.dob_start = 'zero' (issue 18: the DOB's initial state an option): the
    filters start at d^ = 0 instead of converged on the hold wrench; the take-off then carries the
    estimation transient, and the mission still completes safely."""
    base = flights["lab"][0]
    cold = mission.run("lab", settle=1.0, mission={"dob_start": "zero"})
    s0, s1 = base.summary, cold.summary
    assert s1.mission_options["dob_start"] == "zero" and s0.mission_options["dob_start"] == "converged"
    assert s1.safe and s1.task_completed and s1.min_h >= 0.0
    def takeoff_error(res):
        t1 = next(p["t1"] for p in res.phases if p["name"] == "takeoff")
        k = np.asarray(res.log["t"]) < t1
        return np.linalg.norm(np.asarray(res.log["q"])[k, :3] - np.asarray(res.log["q_t"])[k, :3], axis=1).max()

    err_cold, err_base = takeoff_error(cold), takeoff_error(base)
    assert err_cold > 2.0 * err_base, (err_cold, err_base)   # the transient is real ...
    assert s1.max_tracking_error_m < 0.15                     # ... and bounded
    with pytest.raises(ValueError, match=r"mission.dob_start = 'cold': expected one of converged, zero"):
        mission.mission_options({"dob_start": "cold"})


def test_a_stalled_governor_is_reported_as_a_blocked_stop():
    """The targets' clock stopped for MissionOptions.governor_stall_s in a row (the vehicle held
    off its targets: the supervisor's loc_target_error cannot see it, the governor keeps the
    targets within governor_stop_m) counts as a stop, reason 'blocked', detected by the governor;
    a shorter wait does not; the supervisor's own Hold, when earlier, wins."""
    from sqam_tools.mission.checks import governor_stall, hold_report

    dt = 1e-3
    t = np.arange(30000) * dt
    tau = t.copy()
    tau[5000:17000] = tau[5000]              # stalled 12 s from t = 5 s
    tau[17000:] = tau[5000] + (t[17000:] - t[17000])
    q = np.zeros((len(t), 6))
    q[:, 0] = np.minimum(t, 5.0) * 0.1       # it moved, then stayed
    log = {"t": t, "target_time": tau, "q": q, "mode": np.zeros((len(t), 2), np.int32)}
    assert governor_stall(log, 10.0) == 5000 and governor_stall(log, 14.0) is None and governor_stall(log, 0.0) is None
    creep = dict(log, target_time=np.where((t >= 5.0) & (t < 17.0), tau + 0.02 * (t - 5.0), tau))  # 2 % of the rate
    assert governor_stall(creep, 10.0) == 5000
    h = hold_report(log, stall_s=10.0)
    assert h.stopped and h.reason == "blocked" and h.detected_by == "governor" and h.t_s == pytest.approx(5.0)
    assert h.drift_m == pytest.approx(0.0) and h.held_safely
    assert not hold_report(log, stall_s=0.0).stopped
    log["mode"][3000:, 0], log["mode"][3000:, 1] = 1, 2    # the supervisor held first (tracking_error)
    h = hold_report(log, stall_s=10.0)
    assert h.detected_by == "supervisor" and h.reason == "tracking_error" and h.t_s == pytest.approx(3.0)
