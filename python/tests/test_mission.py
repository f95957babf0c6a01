"""The mission end to end on the bundled lab scenario: plan, fly, check independently."""
from __future__ import annotations

import json

import numpy as np
import pytest

from sqam_tools.geometry import Superquadric, closest_points
from sqam_tools.mission import run, save


@pytest.fixture(scope="module")
def lab_run():
    return run("lab", settle=3.0)


def test_lab_mission_is_safe_under_gust_wind_mismatch_and_noise(lab_run):
    s = lab_run.summary
    assert s["min_h"] > 0.0
    lo, hi = s["thrust_limits_N"]
    assert lo <= s["thrust_min_N"] and s["thrust_max_N"] <= hi
    assert s["min_distance_m"] > 0.0
    assert s["safe"]
    assert s["plan_reached"]


def test_end_effector_reaches_the_ring(lab_run):
    sc = lab_run.scenario
    log = lab_run.log
    from sqam_tools.model import AerialManipulator

    am = AerialManipulator(sc.robot)
    k = np.searchsorted(log["t"], sc.duration)  # end of the planned motion
    eef = np.array([am.eef_pose(log["q"][j], log["theta"][j])[:3, 3] for j in range(k, len(log["t"]), 50)])
    d = np.linalg.norm(eef[:, :2] - sc.ring.center[:2], axis=1)
    assert d.min() < sc.ring.radius


def test_saved_trajectory_supports_an_independent_collision_check(lab_run, tmp_path):
    files = save(lab_run, tmp_path, every=200)
    data = np.load(files["npz"])
    assert data["body_poses"].shape[1:] == (8, 4, 4)
    assert data["body_shapes"].shape == (8, 5) and data["obstacle_shapes"].shape[1] == 5
    worst = np.inf
    for poses in data["body_poses"]:
        for T, shape in zip(poses, data["body_shapes"]):
            for To, so in zip(data["obstacle_poses"], data["obstacle_shapes"]):
                r = closest_points(Superquadric(shape[:3], shape[3:]), T, Superquadric(so[:3], so[3:]), To)
                worst = min(worst, r.distance)
    assert worst > 0.0
    summary = json.loads(open(files["json"]).read())
    assert summary["min_distance_m"] <= worst + 1e-9  # the run's own check is denser
