"""MPPI baseline (sqam_tools.baselines.mppi; docs/benchmark.md): the cost-to-go map against
independent geometric bounds, the tuned controller passing an obstacle the plain one stalls at,
and option validation. Runs without OMPL (test_baselines.py needs it)."""
from __future__ import annotations

import numpy as np
import pytest

from sqam_tools.baselines.common import evaluate, make_problem
from sqam_tools.baselines.mppi import DEFAULTS, CostToGo, goal_pose, run_mppi

# A wall between the start and a target behind it, to be reached from the far side: the
# straight-line pull of the target leads into the wall.
WALL = {"name": "wall", "workspace": [-2.2, 2.2, -2.2, 2.2], "altitude": 1.0,
        "obstacles": [{"name": "wall", "a": [0.1, 0.9, 0.5], "eps": [0.1, 0.1], "position": [0.0, 0.0, 0.5],
                       "yaw": 0.0}],
        "start": [-1.3, 0.0, 0.0, 0.0, 0.0], "target": [0.4, 0.0, np.pi]}
PLAIN = {"cost_to_go": False, "noise_corr": 0.0, "anneal_min": 1.0, "smooth_window": 1}


@pytest.fixture(scope="module")
def problem():
    return make_problem(WALL)


def test_goal_pose_puts_the_end_effector_on_the_target_collision_free(problem):
    z = goal_pose(problem)
    e = problem.geom.eef_many(z[None])[0]
    assert np.allclose(e[:2], problem.target[:2], atol=1e-9)
    assert abs(np.remainder(e[2] - problem.target[2] + np.pi, 2 * np.pi) - np.pi) < 1e-9
    assert problem.checker.min_distance(z) > 0.0


def test_cost_to_go_is_a_geodesic_distance(problem):
    """G(goal) = 0; G >= the straight-line distance (a geodesic is never shorter); in the open
    G <= 8-connected-grid bound x straight line; behind the wall G >= the detour around the
    wall's inflated end."""
    zg = goal_pose(problem)
    r = 0.3
    c = CostToGo(problem, zg[:2], 0.04, r)
    assert c.radius == pytest.approx(r)
    assert c(zg[None, :2])[0] < 0.04
    nx, ny = c.G.shape
    X, Y = np.meshgrid(c.x0 + c.h * np.arange(nx), c.y0 + c.h * np.arange(ny), indexing="ij")
    P = np.c_[X.ravel(), Y.ravel()]
    G = c(P)
    eu = np.linalg.norm(P - zg[:2], axis=1)
    free = c.clear.ravel() >= r
    assert np.all(G[free] >= eu[free] - 0.03)                     # grid snapping of the goal
    # in the open on the goal's side (x > 0.5): every straight line to the goal is free
    open_side = free & (P[:, 0] > 0.5)
    assert np.all(G[open_side] <= eu[open_side] / np.cos(np.pi / 8) + 0.06)
    # behind the wall (x = -1.3, y = 0): around the end (0, +-(0.9 + r)) at least
    q = np.array([-1.3, 0.0])
    corner = np.array([0.0, 0.9 + r])
    detour = np.linalg.norm(q - corner) + np.linalg.norm(corner - zg[:2])
    assert c(q[None])[0] >= detour - 0.05
    assert c(q[None])[0] > np.linalg.norm(q - zg[:2]) + 0.5


def test_tuned_mppi_goes_around_the_wall_where_the_plain_one_stalls(problem):
    r = run_mppi(problem, 0, max_steps=400)
    m = evaluate(problem, r)
    assert r.info["status"] == "reached" and m["success"], (r.info["status"], m)
    dz = np.diff(r.z_sys, axis=0)
    assert np.all(np.abs(dz) <= np.asarray(DEFAULTS["v_max"]) + 1e-12)        # increments bounded
    assert r.info["distance_queries"] == 50 * DEFAULTS["horizon"] * r.info["steps"]
    plain = run_mppi(problem, 0, max_steps=150, **PLAIN)
    e = problem.geom.eef_many(plain.z_sys[-1:])[0]
    assert plain.info["status"] == "max_steps"
    assert np.linalg.norm(e[:2] - problem.target[:2]) > 0.2                    # stuck in front of the wall


def test_options_are_validated(problem):
    with pytest.raises(ValueError, match=r"mppi: unknown option\(s\) \['sigmaa'\]"):
        run_mppi(problem, 0, sigmaa=0.1)
    with pytest.raises(ValueError, match="smooth_window must be an odd integer >= 1, got 4"):
        run_mppi(problem, 0, smooth_window=4)
    with pytest.raises(ValueError, match=r"noise_corr must be in \[0, 1\), got 1.0"):
        run_mppi(problem, 0, noise_corr=1.0)
