"""The clearance-dependent base speed cap of the timing (robot file timing: near_clearance,
near_speed_max; timing.path_clearance): checked from the sampled timed trajectory with an
independent distance computation (closest_points at the sampled poses, no culling), and a
no-op where no obstacle comes within near_clearance."""
from __future__ import annotations

import numpy as np

from sqam_tools import scenes, timing as tm
from sqam_tools.geometry import closest_points
from sqam_tools.model import AerialManipulator
from sqam_tools.planner import plan


def _timed(sc, cap: bool):
    am = AerialManipulator(sc.robot)
    p = plan(sc)
    lim = tm.TimingLimits.from_config(am.config)
    path = tm.WholeBodyPath.from_plan(p, "cubic", lim)
    obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    res = tm.time_path(am, path, lim, clearance=tm.path_clearance(am, path, obstacles) if cap else None)
    return am, path, res, lim, obstacles


def test_speed_is_capped_near_the_scene_checked_independently():
    sc = scenes.generate("narrow_gap", 301)
    am, path, res, lim, obstacles = _timed(sc, True)
    _, _, free, _, _ = _timed(sc, False)
    assert res.progress.duration > free.progress.duration  # the cap slowed the gap
    tau = np.linspace(0.0, res.progress.duration, 1500)
    xi, xd, _ = tm.sample(path, res.progress, tau)
    robot = am.robot_superquadrics()
    near = 0
    for k in range(len(tau)):
        poses = am.body_poses(xi[k, :6], xi[k, 6:])
        d = min(closest_points(robot[i], poses[i], sq, T).distance for i in range(8) for sq, T in obstacles)
        v = float(np.hypot(xd[k, 0], xd[k, 1]))
        assert v <= lim.base_speed_max * (1 + 1e-6)
        if d < lim.near_clearance - 0.01:  # away from the cap's edge by the grid's resolution
            near += 1
            assert v <= lim.near_speed_max * (1 + 1e-3), (tau[k], d, v)
    assert near > 50  # the gap was passed within near_clearance (the check is not vacuous)


def test_no_obstacle_within_near_clearance_changes_nothing():
    sc = scenes.generate("stand", 300)  # its closest approach stays beyond 0.15 m (measured 0.151 m in flight)
    _, _, capped, lim, _ = _timed(sc, True)
    _, _, free, _, _ = _timed(sc, False)
    np.testing.assert_allclose(capped.progress.duration, free.progress.duration, rtol=1e-12)


def test_model_clearance_is_the_brute_force_minimum():
    """AerialManipulator.clearance (C++ set_clearance, branch and bound) against closest_points on
    all 8 x m pairs: exact where <= exact_below, a lower bound above it; bad input named."""
    import pytest

    sc = scenes.generate("cluttered", 303)
    am = AerialManipulator(sc.robot)
    obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    robot = am.robot_superquadrics()
    rng = np.random.default_rng(7)
    lo = np.array([o.pose3()[:3, 3] for o in sc.obstacles]).min(axis=0) - 0.5
    hi = np.array([o.pose3()[:3, 3] for o in sc.obstacles]).max(axis=0) + 0.5
    N = 60
    q = np.c_[rng.uniform(lo[:2], hi[:2], (N, 2)), rng.uniform(0.5, 1.5, N), rng.uniform(-0.2, 0.2, (N, 2)),
              rng.uniform(-3, 3, N)]
    theta = rng.uniform(-1.5, 1.5, (N, 3))
    exact, pair = am.clearance(q, theta, obstacles, exact_below=np.inf)
    cut, _ = am.clearance(q, theta, obstacles, exact_below=0.1)
    n_hit = n_cut = 0
    for k in range(N):
        poses = am.body_poses(q[k], theta[k])
        d = np.array([[closest_points(robot[i], poses[i], sq, T).distance for sq, T in obstacles] for i in range(8)])
        assert exact[k] == d.min()  # the same closest_points call on the same pair
        assert tuple(pair[k]) == np.unravel_index(np.argmin(d), d.shape)
        n_hit += d.min() < 0
        if d.min() <= 0.1:
            assert cut[k] == d.min()
        else:
            assert 0.1 < cut[k] <= d.min() + 1e-12
            n_cut += 1
    assert n_hit > 0 and n_cut > 0  # both intersecting and culled frames were exercised
    with pytest.raises(ValueError, match="exact_below"):
        am.clearance(q[:1], theta[:1], obstacles, exact_below=float("nan"))
    with pytest.raises(ValueError, match="theta"):
        am.clearance(q[:2], theta[:1], obstacles)
    q_bad = q[:1].copy()
    q_bad[0, 2] = np.nan
    with pytest.raises(ValueError, match="q"):
        am.clearance(q_bad, theta[:1], obstacles)
