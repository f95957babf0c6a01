"""Large scenes (issue 21): a 400-SQ orchard (sqam_tools.scenes.orchard_dict: 200 trees, a trunk and
a canopy each) planned and flown end to end: plan, timing, the closed loop with the whole orchard
as the controller's scene (the nearby SQs selected each step), the independent 3D check.

Bar (issue 13's, as test_generated_missions): the mission completes, control is never lost, h >= 0
and the independent minimum distance > 0 throughout, max tracking error against the timed plan
<= 5 cm, no rotor within 10 % of the thrust range of either limit; and the controller's slots never
overflowed (every SQ that could matter had its rows)."""
from __future__ import annotations

import numpy as np
import pytest

from sqam_tools import mission, scenes
from sqam_tools.config import load_config
from sqam_tools.scenario import load_scenario

_V = load_config()["vehicle"]
T_MIN, T_MAX = _V["thrust_min"], _V["thrust_max"]
RANGE_N = T_MAX - T_MIN


def test_the_orchard_generator_is_deterministic_and_starts_in_an_aisle():
    d = scenes.orchard_dict(3)
    assert d == scenes.orchard_dict(3) and d != scenes.orchard_dict(4)
    sc = load_scenario(d)
    assert len(sc.obstacles) == 400
    trunks = np.array([o.position[:2] for o in sc.obstacles if o.name.startswith("trunk")])
    r = np.array([o.a[0] for o in sc.obstacles if o.name.startswith("trunk")])
    # the start (origin) and the target are clear of every trunk by more than the robot's half width
    for p in (np.zeros(2), np.asarray(sc.target[:2])):
        assert (np.linalg.norm(trunks - p, axis=1) - r).min() > 0.6
    with pytest.raises(ValueError, match="rows = 1 must be an integer >= 2"):
        scenes.orchard_dict(0, rows=1)


@pytest.mark.parametrize("seed, cross", [(5, False), (6, True)])
def test_a_mission_through_a_400_sq_orchard_meets_the_bar(seed, cross):
    sc = load_scenario(scenes.orchard_dict(seed, cross=cross))
    res = mission.run(sc, settle=1.0)
    s = res.summary
    assert s.control_lost_at_s is None
    assert s.min_h >= 0.0 and s.min_distance_m > 0.0 and s.safe
    assert s.task_completed, (s.ring_passed, s.returned, s.governor)
    assert s.scene_overflow_steps == 0
    margin = min(s.thrust_min_N - T_MIN, T_MAX - s.thrust_max_N)
    assert s.max_tracking_error_m <= 0.05
    assert margin >= 0.1 * RANGE_N


def test_the_warehouse_flies_with_every_near_sq_in_the_slots():
    """config/scenes/warehouse.yaml (eight rack files, 41 SQs: boards 2.5 m long, 6 cm thick) flown
    end to end with the racks as the controller's scene: the selection by bounding boxes keeps the
    candidates within the 30 slots on every step (by bounding balls it overflowed on 26,072 of the
    mission's steps), and the mission meets the bar."""
    from sqam_tools.scenario import config_dir

    s = mission.run(load_scenario(config_dir() / "scenes" / "warehouse.yaml"), settle=1.0).summary
    assert s.scene_overflow_steps == 0
    assert s.control_lost_at_s is None and s.safe and s.task_completed
    assert s.min_h >= 0.0 and s.min_distance_m > 0.0
    assert s.max_tracking_error_m <= 0.05
    assert min(s.thrust_min_N - T_MIN, T_MAX - s.thrust_max_N) >= 0.1 * RANGE_N
