"""Long thin obstacles as the controller's barrier sees them (geometry.barrier_pieces,
mission.barrier_obstacles; docs/controller.md "Elongated obstacles", issue 13).

- the pieces cover the obstacle (random points inside it, by the C++ G, lie inside some piece),
  keep its end faces, end pieces no longer than max_aspect x the short semi-axis, and inflate the
  cross-section by at most 5 % (eps <= 0.2) / 10 %; short or round-section SQs stay whole;
- on a generated narrow-gap scene, the timed plan's passage through the gap, flown under the
  robust margin of a 2 N gust envelope (no governor, so any lag shows): with the pieces it stays
  within 5 cm of the plan, the thrusts outside the 10 % band and clear of the scene's own obstacles
  (independent closest_points); with the whole walls the margin's standoff at the wall's end holds
  the robot back by decimetres (the defect this fixes).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sqam_tools import mission, scenes
from sqam_tools.control import collision_depth, simulate_controlled
from sqam_tools.geometry import Superquadric, barrier_pieces
from sqam_tools.model import AerialManipulator
from sqam_tools.planner import plan


@pytest.mark.parametrize("a,eps,aspect", [([1.7, 0.1, 0.9], [0.1, 0.1], 3.0), ([0.4, 0.035, 0.25], [0.2, 0.2], 3.0),
                                          ([0.01, 0.62, 0.8], [0.1, 0.1], 3.0), ([0.5, 0.1, 0.9], [0.1, 0.1], 3.0),
                                          ([1.2, 0.15, 0.3], [0.3, 0.15], 2.0)])
def test_barrier_pieces_cover_the_obstacle(a, eps, aspect):
    a = np.asarray(a, float)
    pieces = barrier_pieces(a, eps, aspect)
    i = int(np.argmax(a[:2]))
    assert len(pieces) in (2, 3)
    whole = Superquadric(a, eps)
    rng = np.random.default_rng(3)
    P = rng.uniform(-1.0, 1.0, (60000, 3)) * a
    P = np.r_[P, P * (1.0 - 1e-9) / np.maximum(whole.G(P), 1.0)[:, None] ** (eps[0] / 2.0)]  # + points near the surface
    inside = whole.G(P) <= 1.0
    assert inside.sum() > 30000
    G_pieces = np.min([Superquadric(ap, eps).G(P - c) for ap, c in pieces], axis=0)
    assert np.all(G_pieces[inside] <= 1.0 + 1e-12), "a point of the obstacle lies outside every piece"
    ends = [(ap, c) for ap, c in pieces if abs(c[i]) > 0]
    assert max(abs(c[i]) + ap[i] for ap, c in pieces) == pytest.approx(a[i], rel=1e-12)  # its end faces stay
    grow = 1.05 if max(eps) <= 0.2 else 1.1   # cross-section inflated by <= 5 % (box-like), 10 % (rounder)
    for ap, c in pieces:
        assert a[1 - i] <= ap[1 - i] <= grow * a[1 - i]
        assert a[2] <= ap[2] <= grow * a[2]
    for ap, _ in ends:
        assert ap[i] <= aspect * a[1 - i] * (1.0 + 1e-12) or len(pieces) == 2


def test_barrier_pieces_keep_short_and_round_obstacles_whole():
    for a, eps in (([0.3, 0.1, 0.9], [0.1, 0.1]), ([1.7, 0.1, 0.9], [0.1, 1.0]), ([0.2, 0.155, 0.5], [0.1, 0.1])):
        (ap, c), = barrier_pieces(a, eps, 3.0)
        assert np.array_equal(ap, a) and not c.any()
    (ap, _), = barrier_pieces([1.7, 0.1, 0.9], [0.1, 0.1], math.inf)
    assert ap[0] == 1.7
    for bad in (0.5, float("nan"), True, "3"):
        with pytest.raises(ValueError, match="max_aspect"):
            barrier_pieces([1.7, 0.1, 0.9], [0.1, 0.1], bad)


def test_generated_gap_is_flown_on_plan_under_the_gust_margin():
    # a seed no setting was chosen on; its first draw is valid, so validate=False (one planner run
    # less) gives the same scene, and the plan below checks it anyway
    sc = scenes.generate("narrow_gap", 7, validate=False)
    p = plan(sc)
    assert p.metrics["reached"] and p.metrics["min_distance_m"] > 0.0
    am = AerialManipulator(sc.robot)
    dt = 1.0 / float(am.config["controller"]["rate_hz"])
    tg = mission.mission_targets(p, sc, mission.mission_options(None), dt, 0.0, "feasible", am)
    ph = next(x for x in tg.phases if x["name"] == "approach")
    T = next(o for o in sc.obstacles if o.name == "wall_0").pose3()
    d = (tg.q[:, :2] - T[:2, 3]) @ T[:2, 1]   # signed distance of the base target from the wall's plane
    ka, kb = int(round(ph["t0"] / dt)), int(round(ph["t1"] / dt))
    near = np.nonzero(np.abs(d[ka:kb]) < 0.6)[0] + ka
    k0, k1 = max(ka, near[0] - 1500), near[-1]
    safety, _ = mission.barrier_safety(am, {"gust_peak": 2.0}, None)   # the family's largest gust
    scene_obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    seg = slice(k0, k1)
    out = {}
    for aspect in (float(am.config["barrier"]["obstacle_max_aspect"]), math.inf):
        log = simulate_controlled(am, duration=(k1 - k0) * dt, q_t=tg.q[seg], theta_t=tg.theta[seg],
                                  obstacles=mission.barrier_obstacles(sc, aspect), safety=safety,
                                  q_dot_t=tg.q_dot[seg], q_ddot_t=tg.q_ddot[seg], theta_dot_t=tg.theta_dot[seg],
                                  theta_ddot_t=tg.theta_ddot[seg])
        err = np.linalg.norm(log["q"][:, :3] - log["q_t"][:, :3], axis=1)
        out[aspect] = (float(err.max()), log)
    err, log = out[float(am.config["barrier"]["obstacle_max_aspect"])]
    assert err <= 0.05
    v = am.config["vehicle"]
    band = 0.1 * (v["thrust_max"] - v["thrust_min"])
    assert log["T"].min() >= v["thrust_min"] + band and log["T"].max() <= v["thrust_max"] - band
    assert collision_depth(am, log, scene_obstacles, every=100)["min_distance"] > 0.0
    assert out[math.inf][0] > 0.2   # the whole walls: held back at the wall's end (the defect)


def test_obstacle_max_aspect_is_validated():
    import copy

    from sqam_tools.config import load_config

    cfg = copy.deepcopy(load_config())
    cfg["barrier"]["obstacle_max_aspect"] = 0.5
    with pytest.raises(ValueError, match=r"barrier.obstacle_max_aspect = 0.5 must be >= 1"):
        load_config(cfg)
    del cfg["barrier"]["obstacle_max_aspect"]
    with pytest.raises(ValueError, match="missing key barrier.obstacle_max_aspect"):
        load_config(cfg)
