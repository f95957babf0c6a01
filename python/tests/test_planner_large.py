"""Large scenes (issue 21, the local planners): no obstacle capacity, culling by the spatial index.

* The culled result equals the all-obstacle one to the bit (``spatial_index = False`` visits every
  obstacle and applies the same pair rule): whole runs and evaluations of ``PlanarPlanner`` (metric
  potential; the paper's with eq. 10c) and ``WholeBodyPlanner`` on 60-SQ scenes.
* Plans on 100 and 400 SQs (lattice and field) reach the target with positive clearance
  by ``sqam_tools.metrics`` (polygon distances, independent of the planner's proxies).
Scenes: python/tests/large_scenes.py.
"""
from __future__ import annotations

import numpy as np
import pytest

import sqam_tools as st
from sqam_tools import _core
from sqam_tools.planner import plan
from sqam_tools.planner.flight_level import planar_obstacles
from sqam_tools.planner.local import local_settings
from sqam_tools.planner.whole_body import whole_body_settings
from sqam_tools.scenario import load_scenario

from large_scenes import scene


@pytest.fixture(scope="module")
def field60():
    sc = load_scenario(scene("field", 60, seed=3))
    return sc, plan(sc)


def _planar(sc, am, spatial_index, **settings):
    po = planar_obstacles(sc, am)
    pl = _core.PlanarPlanner(am.core, local_settings(am.config, **settings), po.shapes, po.poses)
    pl.spatial_index = spatial_index
    return pl


def _same_eval(a: dict, b: dict):
    for k in a:
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k


def _same_run(a, b):
    for x, y in zip(a[:3], b[:3]):
        assert np.array_equal(x, y)
    assert {k: v for k, v in a[3].items() if k != "solve_time_s"} == {k: v for k, v in b[3].items() if k != "solve_time_s"}


@pytest.mark.parametrize("settings", [{}, {"paper_potential": True, "proxy_flow": True, "margin": 0.5, "k_post": 0.0}],
                         ids=["metric", "paper-flow"])
def test_planar_culled_run_equals_the_all_obstacle_run(field60, settings):
    sc, p = field60
    am = st.AerialManipulator(str(sc.robot))
    settings = {"margin": p.info["margin_m"], **settings}
    runs = []
    for on in (True, False):
        pl = _planar(sc, am, on, **settings)
        assert pl.spatial_index is on and pl.obstacle_count == len(sc.obstacles)
        runs.append(pl.run(sc.start, p.u_via, p.s_via))
    _same_run(*runs)
    assert runs[0][3]["steps"] > 100


def test_planar_culled_evaluations_equal_and_visit_few_obstacles(field60):
    sc, p = field60
    am = st.AerialManipulator(str(sc.robot))
    on, off = (_planar(sc, am, f, margin=p.info["margin_m"]) for f in (True, False))
    rng = np.random.default_rng(21)
    visited, active = [], 0
    for k in rng.integers(0, len(p.z_sys), 80):
        z = p.z_sys[k] + rng.normal(size=5) * [0.05, 0.05, 0.1, 0.1, 0.1]
        u = p.u[k] + rng.normal(size=3) * 0.05
        for order in (0, 2):
            a, b = on.evaluate(z, u, order), off.evaluate(z, u, order)
            _same_eval(a, b)
        _same_eval(on.pairs(), off.pairs())
        visited.append(on.visited_obstacles)
        active += a["active_pairs"]
        assert off.visited_obstacles == len(sc.obstacles)
    assert active > 0
    assert max(visited) <= 20 < len(sc.obstacles)  # the grid visits the neighbourhood only


def test_whole_body_culled_equals_the_all_obstacle_planner(field60):
    sc, p = field60
    am = st.AerialManipulator(str(sc.robot))
    s = local_settings(am.config, margin=p.info["margin_m"])
    obs = [(o.sq3().core, o.pose3()) for o in sc.obstacles]
    on, off = (_core.WholeBodyPlanner(am.core, s, whole_body_settings(), obs) for _ in range(2))
    off.spatial_index = False
    h = sc.altitude + float(am.config["arm"]["mount"][2])
    u_via = np.c_[p.u_via[:, :2], np.full(len(p.u_via), h), p.u_via[:, 2]]
    z0 = np.array([*sc.start[:2], sc.altitude, sc.start[2], sc.start[3], 0.0, sc.start[4]])
    ra, rb = on.run(z0, u_via, p.s_via), off.run(z0, u_via, p.s_via)
    _same_run(ra, rb)
    assert ra[3]["steps"] > 100
    rng = np.random.default_rng(5)
    for z in ra[1][rng.integers(0, len(ra[1]), 40)]:
        z = z + rng.normal(size=7) * 0.05
        u = np.r_[z[:3] + rng.normal(size=3) * 0.3, 0.2]
        _same_eval(on.evaluate(z, u), off.evaluate(z, u))
        for x, y in zip(on.pairs(), off.pairs()):
            assert np.array_equal(x, y)
        assert on.visited_obstacles <= 20 and off.visited_obstacles == len(obs)


def _reaches_clear(sc):
    p = plan(sc)
    assert p.metrics["reached"], p.metrics
    assert p.metrics["min_distance_m"] > 0.0, p.metrics
    return p


@pytest.mark.parametrize("kind", ["lattice", "field"])
def test_a_plan_on_100_sqs_reaches_the_target_with_clearance(kind):
    p = _reaches_clear(load_scenario(scene(kind, 100)))
    assert len(p.obstacle_shapes) == 100


@pytest.mark.parametrize("kind", ["lattice", "field"])
def test_a_plan_on_400_sqs_reaches_the_target_with_clearance(kind):
    p = _reaches_clear(load_scenario(scene(kind, 400)))
    assert len(p.obstacle_shapes) == 400


def test_the_indexed_body_cost_clearance_equals_the_full_table():
    """plan.ObstacleClearance (k-d trees per radius class, K nearest centres) against the same class
    visiting every obstacle (K >= n: the table of every point against every obstacle), to the bit,
    with one long wall among the trunks (its own radius class), with K = 2 alone (the bound fails
    near clutter: those points take the full table) and with K = 16 alone (one pass, not 2 then 16)."""
    from sqam_tools.planner.plan import ObstacleClearance
    from sqam_tools.model import AerialManipulator
    from sqam_tools.planner.plan import footprint_radius

    sc = load_scenario(scene("field", 200, seed=7))
    po = planar_obstacles(sc, AerialManipulator(str(sc.robot)))
    shapes = np.vstack([po.shapes, [[6.0, 0.1, 0.1]]])
    poses = np.concatenate([po.poses, np.array([[[1.0, 0.0, 10.0], [0.0, 1.0, 10.0], [0.0, 0.0, 1.0]]])])
    r = footprint_radius(AerialManipulator(str(sc.robot)).config)
    fast, few, full = (ObstacleClearance(shapes, poses, r) for _ in range(3))
    few.KS, full.KS = (2,), (len(shapes),)  # few: the K-nearest bound fails near clutter (those points take the table)
    one = ObstacleClearance(shapes, poses, r)
    one.KS = (16,)  # one pass of 16 (before the passes 2, 16)
    rng = np.random.default_rng(2)
    lo, hi = np.array(sc.workspace[::2]), np.array(sc.workspace[1::2])
    pts = np.vstack([rng.uniform(lo, hi, (3000, 2)), poses[:, :2, 2] + rng.normal(size=(len(poses), 2)) * 0.2])
    a, b = fast.clearance(pts), full.clearance(pts)
    assert np.array_equal(a, b) and np.array_equal(few.clearance(pts), b) and np.array_equal(one.clearance(pts), b)
    assert (a < 0).any() and (a < r).any() and (a >= r).any()
    assert np.array_equal(fast.inside(pts), b < 0)
    assert fast.clearance(np.empty((0, 2))).shape == (0,) and not fast.inside(np.empty((0, 2))).any()


def test_batched_boundaries_and_band_scales_equal_the_one_by_one_values():
    """metrics.boundaries (the body cost's polygons of many SQs in one batch) and the array
    band_scale of planar_obstacles give the values of the one-shape calls, bit for bit (the plans
    do not move), on random shapes with the exponents' ends included."""
    from sqam_tools import metrics
    from sqam_tools.planner.flight_level import band_scale

    rng = np.random.default_rng(4)
    sh = np.c_[rng.uniform(0.05, 2.0, 300), rng.uniform(0.05, 2.0, 300), rng.uniform(0.1, 2.0, 300)]
    sh[:3, 2] = [0.1, 1.0, 2.0]
    for n in (32, 128):
        B = metrics.boundaries(sh, n)
        for k in range(len(sh)):
            assert np.array_equal(B[k], metrics.boundary(sh[k], n)), (n, k)
    a3, e1, zc = rng.uniform(0.05, 2.0, 300), rng.uniform(0.1, 2.0, 300), rng.uniform(-1.0, 4.0, 300)
    S = band_scale(a3, e1, zc, 0.7, 1.3)
    assert np.array_equal(S, [float(band_scale(a3[k], e1[k], zc[k], 0.7, 1.3)) for k in range(300)])
    assert (S == 0).any() and (S == 1).any() and ((S > 0) & (S < 1)).any()
