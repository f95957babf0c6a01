"""One disturbance envelope for the barrier, its pre-flight check, the targets' time governor and
the supervisor's blocked trigger (issue 13: narrow gaps flown or refused, a vehicle pushed or held
off its plan waited for instead of left behind).

- barrier_envelope's range and rate bound the plant's own gust (the reference gust_force sampled
  finely, independent of the formula), and are reached (not vacuous) on a ramp-only gust;
- barrier_preflight: a passage wider than the robot plus twice the standoff is flown, a narrower
  one is blocked, the standoff grows with the envelope;
- the governor: on track it changes nothing (the same run to the bit, target_time = t); behind a
  wall the targets wait (|p_t - p| stays near error_stop) where, without it, the supervisor stops
  with reason 'blocked' once the target ran away; the barrier holds in both (independent check);
- mission.run refuses a blocked scene before flying, and a sweep row records 'refused'.
"""
from __future__ import annotations

import numpy as np
import pytest

from sqam_tools import envelope, mission
from sqam_tools.control import collision_depth, simulate_controlled
from sqam_tools.geometry import Superquadric
from sqam_tools.poses import pose3
from sqam_tools.reference.model import gust_force


def _box(center, half):
    return Superquadric(list(half), [0.1, 0.1]), pose3(center)


@pytest.mark.parametrize("rise,turb", [(0.5, 0.3), (0.2, 0.0), (1.0, 0.5), (0.35, 0.15)])
def test_barrier_envelope_bounds_the_plant_gust(am, rise, turb):
    P, m = 2.2, am.mass
    plant = {"gust_peak": P, "gust_rise": rise, "gust_turbulence": turb, "gust_start": 1.0, "gust_duration": 6.0,
             "gust_direction": [0.6, 0.8, 0.0], "wind_force": [0.3, -0.4, 0.0]}
    env = envelope.barrier_envelope(am, plant, floor={"range": 0.0, "rate": 0.0, "initial": 0.0})
    dt = 1e-4
    t = np.arange(0.0, 9.0, dt)
    a = np.array([gust_force(plant, tk) for tk in t]) / m
    # the wind is constant and the gust is a non-negative profile along one direction that starts
    # at 0: the largest |a(t) - a(s)| is the largest |a(t) - a(0)|
    rng_max = float(np.max(np.linalg.norm(a - a[0], axis=1)))
    rate_max = float(np.max(np.linalg.norm(np.diff(a, axis=0), axis=1)) / dt)
    assert rng_max <= env["disturbance_range_trans"] + 1e-9
    assert rate_max <= env["disturbance_rate_trans"] + 1e-6
    assert env["dob_initial_error_trans"] == pytest.approx(0.5 / m)
    if turb == 0.0:  # a pure cosine ramp: both bounds are attained
        assert rng_max == pytest.approx(env["disturbance_range_trans"], rel=1e-6)
        assert rate_max == pytest.approx(env["disturbance_rate_trans"], rel=1e-3)
    else:  # the sines do not all peak together; the bounds stay within their sum
        assert rng_max >= P / m
        assert rate_max >= 0.5 * env["disturbance_rate_trans"]


def test_barrier_envelope_floor_and_validation(am):
    env0 = envelope.barrier_envelope(am, {})
    f = envelope.ENVELOPE_FLOOR
    assert env0 == {"disturbance_range_trans": f["range"], "disturbance_rate_trans": f["rate"],
                    "dob_initial_error_trans": f["initial"]}
    with pytest.raises(ValueError, match="gust_peak"):
        envelope.barrier_envelope(am, {"gust_peak": -1.0})
    with pytest.raises(ValueError, match="gust_rise"):
        envelope.barrier_envelope(am, {"gust_peak": 1.0, "gust_rise": 0.0})
    # mission.barrier_safety: the caller's safety fields win, the report says where each came from
    saf, info = mission.barrier_safety(am, {"gust_peak": 2.0}, {"disturbance_range_trans": 0.7})
    assert saf["disturbance_range_trans"] == 0.7 and info["disturbance_range_trans"]["source"] == "safety"
    assert info["disturbance_rate_trans"]["source"] == "envelope"
    assert saf["disturbance_rate_trans"] == envelope.barrier_envelope(am, {"gust_peak": 2.0})["disturbance_rate_trans"]


def _gap_scene(half_opening):
    """Two wall boxes across the x axis at x = 1.5 with an opening of 2 half_opening [m] at y = 0,
    and straight-line targets through it at 1 m height (the arm stowed along the body)."""
    obstacles = [_box([1.5, half_opening + 1.0, 1.0], [0.1, 1.0, 1.0]),
                 _box([1.5, -half_opening - 1.0, 1.0], [0.1, 1.0, 1.0])]
    t = np.arange(0.0, 10.0, 1e-3)
    x = np.clip(t / 10.0, 0.0, 1.0) * 3.0
    q_t = np.c_[x, np.zeros_like(x), np.ones_like(x), np.zeros((len(x), 3))]
    theta_t = np.tile([0.0, 0.0, 0.0], (len(x), 1))
    return t, q_t, theta_t, obstacles


def _robot_half_width(am):
    """Half the robot's extent across the line of flight at heading 0 (exact from SQ surface samples)."""
    poses = am.body_poses(np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], np.zeros(3))
    ys = []
    for sq, T in zip(am.robot_superquadrics(), poses):
        pts = mission.sq_surface_points(np.asarray(sq.a), np.asarray(sq.eps), 17, 32)
        ys.append(np.abs((pts @ T[:3, :3].T + T[:3, 3])[:, 1]).max())
    return float(max(ys))


def test_barrier_preflight_flies_a_wide_gap_and_blocks_a_narrow_one(am):
    w = _robot_half_width(am)
    strong = mission.barrier_safety(am, {"gust_peak": 2.5, "wind_force": [0.6, 0.0, 0.0]}, None)[0]
    weak = mission.barrier_safety(am, {}, None)[0]
    t, q_t, th_t, obs_wide = _gap_scene(w + 0.15)
    wide = envelope.barrier_preflight(am, strong, t, q_t, th_t, obs_wide)
    assert wide.ok and not wide.blocked, wide.message
    t, q_t, th_t, obs_narrow = _gap_scene(w + 0.03)
    tight = envelope.barrier_preflight(am, strong, t, q_t, th_t, obs_narrow)
    loose = envelope.barrier_preflight(am, weak, t, q_t, th_t, obs_narrow)
    assert tight.blocked and not tight.ok, tight.message
    assert tight.blocked_at_s is not None and 3.0 < tight.blocked_at_s < 7.0  # at the wall (x = 1.5 at t = 5 s)
    assert {p[1] for p in tight.blocked_pairs} == {0, 1}  # squeezed between the two wall pieces
    assert "cannot be kept on both sides" in tight.message
    assert loose.standoff_m < tight.standoff_m
    assert not loose.blocked, loose.message  # the floor envelope's standoff fits the 3 cm per side
    assert 0.02 < tight.standoff_m < 0.15


def _wall_flight(am, governor, duration=14.0, safety=None):
    """Targets straight through a wall (faces at x = 1.5 and 1.7): the barrier holds the vehicle in front of it."""
    wall = [_box([1.6, 0.0, 1.0], [0.1, 2.0, 2.0])]
    q0 = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]

    def q_t(t):
        return np.r_[min(t / 8.0, 1.0) * 3.0, 0.0, 1.0, 0.0, 0.0, 0.0]

    def v_t(t):
        return np.r_[3.0 / 8.0 if t < 8.0 else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

    log = simulate_controlled(am, duration=duration, q_t=q_t, q_dot_t=v_t, theta_t=np.zeros(3), obstacles=wall,
                              q0=q0, governor=governor, safety=safety)
    return log, wall


def test_governor_on_track_changes_nothing(am):
    def q_t(t):
        x = np.clip(t / 4.0, 0.0, 1.0)
        return np.r_[0.3 * x * x * x * (10 - 15 * x + 6 * x * x), 0.0, 1.0, 0.0, 0.0, 0.0]

    def v_t(t):
        x = np.clip(t / 4.0, 0.0, 1.0)
        return np.r_[0.3 * 30 * x * x * (1 - x) ** 2 / 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]

    kw = dict(duration=5.0, q_t=q_t, q_dot_t=v_t, theta_t=np.zeros(3), q0=np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    a = simulate_controlled(am, **kw)
    b = simulate_controlled(am, **kw, governor=(0.05, 0.25, 3.0))
    assert np.max(np.linalg.norm(a["q"][:, :3] - a["q_t"][:, :3], axis=1)) < 0.05  # on track throughout
    np.testing.assert_array_equal(b["target_time"], np.arange(len(a["t"])) * 1e-3)  # tau = k exactly
    for k in ("q", "q_dot", "theta", "T", "T_cmd", "h_min", "status", "q_t"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_governor_waits_behind_a_wall_and_the_supervisor_stops_without_it(am):
    free, wall = _wall_flight(am, None, safety={"loc_target_error": 0.5})  # the mission's setting
    gov, _ = _wall_flight(am, (0.05, 0.25, 4.0), safety={"loc_target_error": 0.5})
    # without the governor the target runs through the wall and away: the supervisor stops, 'blocked'
    modes = np.asarray(free["mode"])
    assert modes[:, 0].max() == 1
    k_hold = int(np.argmax(modes[:, 0] == 1))
    assert mission.HOLD_REASONS[int(modes[k_hold, 1])] == "blocked"
    err_free = np.linalg.norm(free["q"][:, :3] - free["q_t"][:, :3], axis=1)
    assert 0.5 < err_free[k_hold] < 0.6
    # with it the targets wait: the error stays near error_stop, the clock stops, no Hold
    err_gov = np.linalg.norm(gov["q"][:, :3] - gov["q_t"][:, :3], axis=1)
    assert err_gov.max() < 0.3
    assert np.asarray(gov["mode"])[:, 0].max() == 0
    tau = gov["target_time"]
    assert len(tau) == int(round(18.0 / 1e-3))  # ran out of extra time: the timed targets never finished
    assert tau[-1] < 8.0  # the timed targets (3 m in 8 s) never finished
    assert gov["q_t"][-1, 0] < 1.5  # they wait in front of the wall's face (x = 1.5), not beyond it
    assert np.linalg.norm(gov["q"][-1, :3] - gov["q_t"][-1, :3]) <= 0.25 + 0.02
    assert np.all(np.diff(tau) >= 0) and np.all(np.diff(tau) <= 1e-3 + 1e-12)
    for log in (free, gov):  # the barrier held in both (independent closest-point check)
        assert collision_depth(am, log, wall, every=50)["min_distance"] > 0
        assert np.min(log["h_min"]) > 0


def test_governor_validation(am):
    with pytest.raises(ValueError, match="error_stop"):
        simulate_controlled(am, duration=0.01, q_t=np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], governor=(0.3, 0.2, 1.0))
    with pytest.raises(ValueError, match="extra_s"):
        simulate_controlled(am, duration=0.01, q_t=np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], governor=(0.05, 0.2, -1.0))
    with pytest.raises(ValueError, match="governor_stop_m"):
        mission.mission_options({"governor_full_m": 0.3, "governor_stop_m": 0.2})


def test_mission_refuses_a_blocked_plan_before_flying(monkeypatch):
    """The refusal path: a pre-flight verdict 'blocked' stops mission.run before the closed loop
    (which would take seconds; here it must not run at all) and a sweep row records 'refused'."""
    calls = {"fly": 0}

    def blocked(*a, **k):
        return envelope.BarrierPreflight(False, True, 0.07, 0.05, 5.0, [0, 1], 5.0, [[0, 0], [1, 1]], 1, "squeezed")

    def fly(*a, **k):
        calls["fly"] += 1
        raise AssertionError("flown")

    monkeypatch.setattr(envelope, "barrier_preflight", blocked)
    monkeypatch.setattr(mission.flight, "simulate_controlled", fly)  # where mission.run looks it up
    with pytest.raises(mission.PreflightRefused, match="squeezed") as exc:
        mission.run("lab", refuse_blocked=True)
    assert exc.value.report["blocked"] and calls["fly"] == 0
    from sqam_tools import sweep

    raw, ranges, _ = sweep.prepare("lab")
    job = sweep.jobs_for(raw, ranges, 1, [0])[0]
    job["refuse_blocked"] = True
    row = sweep.run_one(job)
    assert row["outcome"] == "refused" and "squeezed" in row["message"]
