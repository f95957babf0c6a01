"""Scenes beyond the controller's 30 slots through the Python API (issue 21; docs/controller.md
"Scenes: selecting the nearby SQs"): a closed loop among 400 SQs gives the commands of a
controller given only the SQs near the flight (found here by brute force), the bindings report
the selection and refuse what a scene cannot do, and a mission with more than 30 barrier SQs flies
as a scene, as the same mission without the far SQs. The bit-for-bit comparison at the default
proxy refresh (whose stagger is keyed by the obstacle's id, which a Python obstacle list does not
set) and the 1,000-SQ field are cpp/tests/test_controller_scene.cpp's."""
import copy

import numpy as np
import pytest

import sqam_tools as st
from sqam_tools import _core, mission
from sqam_tools.config import read_yaml
from sqam_tools.scenario import load_scenario, scenario_path

CUBOID_A = [0.2, 0.155, 0.515]
GUST = {"gust_peak": 1.5, "gust_direction": [0, 1, 0], "gust_start": 3.0, "gust_duration": 3.0}


def _targets(t):
    return np.array([0.0, min(0.6, 0.25 * t), 1.0, 0, 0, 0])


def _arm(t):
    return np.array([-1.5 * min(1.0, t / 10.0), 0.0, 0.0])


def _field(n=400, seed=5):
    """test_controller.py's closed-loop boxes (beside rotor 2, in the arm's swing, 1.9 m ahead) at
    scene indices 50, 150, 250, among random SQs in a 40 x 40 x 8 m box whose balls stay 1.5 m off
    the flight's region (the segment from (0, 0, 1) to (0, 0.6, 1))."""
    rng = np.random.default_rng(seed)
    boxes = [(st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([0.0, 0.85, 1.0])),
             (st.Superquadric([0.24, 0.195, 0.635], [0.1, 0.1]), st.pose3([0.5, -0.68, 1.0])),
             (st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([1.9, 0.3, 1.0]))]
    out = []
    while len(out) < n:
        if len(out) in (50, 150, 250):
            out.append(boxes[(len(out) - 50) // 100])
            continue
        a = rng.uniform(0.08, 0.6, 3)
        c = np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-3, 5)])
        if _segment_distance(c) - np.linalg.norm(a) < 1.5:
            continue
        out.append((st.Superquadric(a, rng.uniform(0.1, 1.0, 2)), st.pose3(c, rng.uniform(-0.5, 0.5, 3))))
    return out


def _segment_distance(c):
    s = np.clip(c[1] / 0.6, 0.0, 1.0)
    return float(np.linalg.norm(c - np.array([0.0, 0.6 * s, 1.0])))


def _near(field, radius=4.0):
    """Indices of the SQs whose ball, inflated by d_h (skip_h_keep = 2: rho e^eps1), comes within
    `radius` of the flight region: by brute force, independently of the controller's selection."""
    return [j for j, (sq, T) in enumerate(field)
            if _segment_distance(np.asarray(T)[:3, 3]) - np.linalg.norm(sq.a) * np.exp(sq.eps[0]) < radius]


def test_a_400_sq_scene_flies_as_its_nearby_sqs(am):
    field = _field()
    near = _near(field)
    assert 3 <= len(near) <= _core.MAX_OBSTACLES, len(near)
    safety = {"proxy_refresh_period": 1}  # every proxy re-solved each step: the stagger's key does not matter
    scene = st.Controller(am, field, safety=safety)
    ref = st.Controller(am, [field[j] for j in near], safety=safety)
    assert scene.scene_mode and not ref.scene_mode and scene.num_obstacles == 400
    kw = dict(duration=10.0, q_t=_targets, theta_t=_arm, q0=[0, 0, 1, 0, 0, 0], scenario=GUST)
    a = st.simulate_controlled(am, controller=scene, **kw)
    b = st.simulate_controlled(am, controller=ref, **kw)
    cand, entered, overflow = a["scene"].T
    print(f"{len(near)} SQs near the flight; candidates per step <= {cand.max()}, entries {entered.sum()}, "
          f"overflow steps {overflow.sum()}; max |T_a - T_b| {np.abs(a['T_cmd'] - b['T_cmd']).max()}")
    assert np.array_equal(a["T_cmd"], b["T_cmd"])  # bit for bit
    assert np.array_equal(a["theta_d"], b["theta_d"]) and np.array_equal(a["h_min"], b["h_min"])
    assert np.array_equal(a["rows"], b["rows"])
    # the pair achieving h_min: a scene index in the scene, a list index in the reference
    hit = b["h_pair"][:, 1] >= 0
    assert np.array_equal(a["h_pair"][hit, 1], np.asarray(near)[b["h_pair"][hit, 1]])
    assert overflow.sum() == 0 and cand.max() >= 2 and entered.sum() >= 2
    assert not b["scene"].any()  # a list reports no selection
    assert a["h_min"].min() > 0.0  # the barrier held (rotor 2 beside box 50, the arm by box 150)


def test_the_bindings_report_the_selection_and_refuse_what_a_scene_cannot_do(am):
    field = _field(n=40)
    field[7] = (st.Superquadric(CUBOID_A, [0.1, 0.1]), st.pose3([0.0, 0.85, 1.0]))  # beside rotor 2
    c = st.Controller(am, field)
    assert c.scene_mode and c.num_obstacles == 40 and c.selected == []
    c.reset([0, 0, 1, 0, 0, 0])
    out = c.step([0, 0, 1, 0, 0, 0], np.zeros(6), np.zeros(3), np.zeros(3), [0, 0, 1, 0, 0, 0], np.zeros(3))
    info = out["info"]
    assert info["status"] == _core.Status.solved
    sel = c.selected
    assert sel == sorted(sel) and 7 in sel
    assert info["scene_candidates"] == len(sel) and info["scene_entered"] == len(sel) and not info["scene_overflow"]
    unselected = next(j for j in range(40) if j not in sel)
    assert c.pair(0, unselected)["evaluated"] is False
    rows = c.qp()
    assert 7 in rows["row_obstacle"][12:] and set(rows["row_obstacle"][12:]) <= set(sel)
    assert rows["row_obstacle"][:12] == [-1] * 12
    assert c.pair(0, 7)["evaluated"] or c.pair(1, 7)["evaluated"] or c.pair(2, 7)["evaluated"]
    with pytest.raises(IndexError):
        c.pair(0, 40)
    with pytest.raises(ValueError, match="not with a scene"):
        c.core.set_obstacle_enabled(0, False)
    with pytest.raises(ValueError, match="not with a scene"):
        c.step([0, 0, 1, 0, 0, 0], np.zeros(6), np.zeros(3), np.zeros(3), [0, 0, 1, 0, 0, 0], np.zeros(3),
               obstacle_poses=[np.eye(4)] * 40)
    with pytest.raises(ValueError, match="appear_times: not with a scene"):
        st.simulate_controlled(am, duration=0.01, q_t=[0, 0, 1, 0, 0, 0], controller=c, appear_times=np.zeros(40))
    bad = list(field)
    bad[33] = (bad[33][0], np.diag([2.0, 1.0, 1.0, 1.0]))  # not a rotation
    with pytest.raises(ValueError, match=r"obstacles\[33\]"):
        c.set_obstacles(bad)
    assert c.scene_mode and c.num_obstacles == 40  # unchanged after the refused scene
    c.set_obstacles(field[:30])  # 30: a list again, every obstacle in a slot
    assert not c.scene_mode and c.num_obstacles == 30 and c.selected == list(range(30))
    c.set_scene(field[:5])  # a scene of any size when asked for
    assert c.scene_mode and c.num_obstacles == 5


def _lab_with_far_posts(n_posts=30):
    """The lab scenario file (its simulation block included) with `n_posts` thin posts 6.5 m
    around it, beyond its workspace: 34 obstacles, i.e. more barrier SQs than the controller's 30
    slots, none of them ever near the flight. The lab obstacles keep their indices (ids)."""
    raw = copy.deepcopy(read_yaml(scenario_path("lab")))
    raw["name"] = "lab_posts"
    for k in range(n_posts):
        ang = 2 * np.pi * k / n_posts
        raw["obstacles"].append({"name": f"post_{k}", "a": [0.05, 0.05, 0.8], "eps": [0.1, 1.0],
                                 "position": [-0.4 + 6.5 * np.cos(ang), 6.5 * np.sin(ang), 0.8], "yaw": 0.0})
    return raw


def test_a_mission_with_more_than_30_barrier_sqs_flies_as_a_scene():
    sc = load_scenario(_lab_with_far_posts())
    pieces = mission.barrier_obstacles(sc, 3.0)
    assert len(pieces) > _core.MAX_OBSTACLES  # before issue 21: a ValueError
    res = mission.run(sc)
    s, log = res.summary, res.log
    print(f"lab + 30 far posts: safe {s.safe}, task completed {s.task_completed}, min h {s.min_h:.3f}, "
          f"min distance {s.min_distance_m:.4f} m, candidates <= {log['scene'][:, 0].max()}, "
          f"overflow steps {s.scene_overflow_steps}")
    assert s.safe and s.task_completed and s.scene_overflow_steps == 0
    assert log["scene"][:, 0].max() >= 1  # the selection ran (a list logs zeros)
    # The posts never come near: the flight is lab's, bit for bit (the planner gives the same timed
    # targets, the lab pieces keep their indices, hence their ids; should a planner change let the
    # far posts move the plan, this comparison must move to simulate_controlled on lab's targets).
    lab = mission.run("lab")
    assert res.targets.q.shape == lab.targets.q.shape and np.array_equal(res.targets.q, lab.targets.q)
    assert np.array_equal(log["T_cmd"], lab.log["T_cmd"]) and np.array_equal(log["h_pair"], lab.log["h_pair"])
    assert not lab.log["scene"].any() and lab.summary.scene_overflow_steps == 0
