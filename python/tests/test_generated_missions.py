"""Issue 13's bar on generated scenes that no setting was tuned on: full missions (plan, timing,
the safety-critical closed loop, the independent 3D check) on one scene per family of
sqam_tools.scenes, seeds 2100 + i (drawn fresh for this test, never used to choose a setting),
flown without and with the generator's disturbance block (side gust up to 2 N, wind, mass and
inertia error, sensor noise, 10 ms latency).

Bar: the mission completes, control is never lost, h >= 0 and the independent minimum distance
> 0 throughout; max tracking error against the timed plan <= 5 cm without disturbances and
<= 15 cm with them; without disturbances no rotor within 10 % of the thrust range of either
limit; with them no rotor touches a limit (the campaign's measure: within 0.1 % of the range).

A draw the generator rejects as unflyable (a passage narrower than the robot plus the robust
standoff on both sides, sqam_tools.scenes) is flown too: the mission refuses it when asked to, and
flown anyway it stops in front of the passage and holds safely.
"""
from __future__ import annotations

import pytest

from sqam_tools import mission, scenes
from sqam_tools.config import load_config

_V = load_config()["vehicle"]
T_MIN, T_MAX = _V["thrust_min"], _V["thrust_max"]
RANGE_N = T_MAX - T_MIN
CASES = [("cluttered", False), ("narrow_gap", False), ("stand", False),
         ("cluttered", True), ("narrow_gap", True), ("stand", True), ("forest", True)]
SEEDS = {k: 2100 + i for i, k in enumerate(scenes.KINDS)}


@pytest.mark.parametrize("kind,disturbed", CASES)
def test_generated_mission_meets_the_bar(kind, disturbed):
    sc = scenes.generate(kind, SEEDS[kind], disturbance=disturbed)
    s = mission.run(sc, settle=1.0).summary
    assert s.control_lost_at_s is None
    assert s.min_h >= 0.0 and s.min_distance_m > 0.0 and s.safe
    if not s.task_completed:  # never a flyaway: a mission that does not complete stops and holds safely
        assert s.stopped and s.hold.reason is not None and s.hold.held_safely, s.hold
    assert s.task_completed, (s.ring_passed, s.returned, s.governor)
    margin = min(s.thrust_min_N - T_MIN, T_MAX - s.thrust_max_N)
    if disturbed:
        assert s.max_tracking_error_m <= 0.15
        assert margin > 1e-3 * RANGE_N
    else:
        assert s.max_tracking_error_m <= 0.05
        assert margin >= 0.1 * RANGE_N


def test_an_unflyable_draw_is_refused_or_stopped_safely():
    """forest 2102's first draw (disturbed), which the generator redraws: a trunk and a crate
    0.775 m apart squeeze the robot (0.71 m across its rotors) from both sides. refuse_blocked
    refuses it before flight; flown, the barrier keeps h >= 0 (independent distance > 0), the
    vehicle is held off the plan, the targets' clock stalls and the mission stops (reason
    blocked) and holds safely; control is never lost."""
    d = scenes.generate_dict("forest", 2102, disturbance=True, validate=False)
    with pytest.raises(mission.PreflightRefused, match="cannot be kept on both sides"):
        mission.run(d, settle=1.0, refuse_blocked=True)
    s = mission.run(d, settle=1.0).summary
    assert s.control_lost_at_s is None
    assert s.min_h >= 0.0 and s.min_distance_m > 0.0 and s.safe
    assert not s.task_completed and s.stopped
    assert s.hold.reason == "blocked" and s.hold.held_safely, s.hold
