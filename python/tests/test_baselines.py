"""Benchmark baselines (paper sec. 4, Table 1): every method runs for real on a small scenario,
seeded runs reproduce, and the reported metrics agree with an independent recomputation from
the saved trajectories (C++ kinematics and closest points instead of the numpy forward
kinematics and polygonized boundaries of sqam_tools.metrics)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from sqam_tools import metrics
from sqam_tools.baselines.bench import METHODS, bench_scenario, run_method
from sqam_tools.baselines.common import evaluate, make_problem
from sqam_tools.baselines.ellipse import circumscribe_factor, ellipse_scenario
from sqam_tools.cli import main

pytest.importorskip("ompl")

# Two obstacles, the arm reaches between them; 0.9 m of end-effector travel.
SMALL = {
    "name": "small",
    "workspace": [-1.6, 1.4, -1.5, 1.5],
    "altitude": 1.0,
    "obstacles": [
        {"name": "box", "a": [0.2, 0.15, 0.5], "eps": [0.1, 0.1], "position": [0.35, 0.5, 0.5], "yaw": 0.3},
        {"name": "cyl", "a": [0.2, 0.2, 0.5], "eps": [0.1, 1.0], "position": [0.35, -0.45, 0.5]},
    ],
    "start": [-1.0, 0.0, 0.0, 0.0, 0.0],
    "target": [0.55, 0.0, 0.0],
}
RRT = {"budget_s": None, "max_iterations": 400}
MPPI = {"max_steps": 300}
OPTIONS = {"rrt_star": RRT, "mppi": MPPI}


@pytest.fixture(scope="module")
def problem():
    return make_problem(SMALL)


@pytest.fixture(scope="module")
def doc():
    return bench_scenario(SMALL, seeds=1, methods=METHODS, options=OPTIONS, keep_results=True)


def _independent_metrics(problem, s, z, duration):
    """Arc length with the C++ forward kinematics, jerkiness from its formula, min distance from
    the C++ closest points at the metrics' 400 uniform s."""
    e = np.array([problem.am.planar_eef(zi) for zi in z])
    arc = float(np.sum(np.hypot(*np.diff(e[:, :2], axis=0).T)))
    su = np.linspace(s[0], s[-1], 201)
    keep = np.r_[np.diff(s) > 0, True]
    p = np.stack([np.interp(su, s[keep], e[keep, c]) for c in range(2)], axis=1)
    h = (su[1] - su[0]) * duration
    jerk = float(np.mean(np.sum((np.diff(p, 3, axis=0) / h**3) ** 2, axis=1)))
    s400 = np.linspace(s[0], s[-1], 400)
    zs = np.stack([np.interp(s400, s[keep], z[keep, c]) for c in range(5)], axis=1)
    dmin = float(problem.checker.min_distances(zs).min())
    return arc, jerk, dmin, e[-1]


def test_every_method_runs_and_metrics_match_an_independent_recomputation(doc):
    problem = doc["_problem"]
    assert set(doc["methods"]) == set(METHODS)
    for m, entry in doc["methods"].items():
        run = entry["runs"][0]
        mt = run["metrics"]
        if m == "proposed":
            assert mt["success"], run
        if "trajectory" not in run:
            assert run["error"], m
            continue
        s = np.asarray(run["trajectory"]["s"], float)
        z = np.asarray(run["trajectory"]["z_sys"], float)
        assert s[0] == 0.0 and s[-1] == pytest.approx(1.0) and np.all(np.diff(s) >= 0), m
        arc, jerk, dmin, eef_end = _independent_metrics(problem, s, z, problem.scenario.duration)
        assert mt["arc_length_m"] == pytest.approx(arc, rel=1e-9), m
        assert mt["jerkiness"] == pytest.approx(jerk, rel=1e-6, abs=1e-12), m
        # polygonized boundaries (128 points) vs Newton closest points: a few mm apart (the
        # metrics solve pairs nearer than 0.3 m; farther ones get a bounding-circle lower bound)
        if dmin < 0.25:
            assert mt["min_distance_m"] == pytest.approx(dmin, abs=4e-3), m
        else:
            assert 0.25 <= mt["min_distance_m"] <= dmin + 4e-3, m
        ok, _, _ = metrics.reached(eef_end, problem.target)
        assert mt["reached"] == ok, m
        assert mt["success"] == (ok and mt["min_distance_m"] > 0), m


def test_baselines_run_for_real(doc):
    rrt = doc["methods"]["rrt_star"]["runs"][0]
    assert rrt["info"]["iterations"] >= RRT["max_iterations"]
    assert rrt["info"]["state_checks"] > rrt["info"]["iterations"]
    assert "solution" in rrt["info"]["status"].lower()
    assert rrt["info"]["time_to_first_s"] <= rrt["metrics"]["planning_time_s"]
    assert rrt["metrics"]["success"]
    mp = doc["methods"]["mppi"]["runs"][0]
    assert mp["info"]["rollouts"] == 50
    assert mp["info"]["distance_queries"] == 50 * mp["info"]["horizon"] * mp["info"]["steps"]


def test_seeded_runs_reproduce(problem):
    a = run_method("rrt_star", problem, 3, OPTIONS)
    b = run_method("rrt_star", problem, 3, OPTIONS)
    assert a.info["iterations"] == b.info["iterations"]
    np.testing.assert_array_equal(a.z_sys, b.z_sys)
    c = run_method("mppi", problem, 5, {"mppi": {"max_steps": 40}})
    d = run_method("mppi", problem, 5, {"mppi": {"max_steps": 40}})
    e = run_method("mppi", problem, 6, {"mppi": {"max_steps": 40}})
    np.testing.assert_array_equal(c.z_sys, d.z_sys)
    assert not np.array_equal(c.z_sys, e.z_sys)


def test_checker_matches_polygonized_distances(problem, rng):
    """C++ whole-body check vs the metrics' polygonized distances (and the cutoff's lower bound)."""
    ws = problem.scenario.workspace
    for _ in range(40):
        z = np.r_[rng.uniform(ws[0], ws[1]), rng.uniform(ws[2], ws[3]), rng.uniform(-np.pi, np.pi),
                  rng.uniform(problem.joint_lo, problem.joint_hi)]
        P = problem.geom.sq_poses_many(z[None])
        D = metrics.signed_distances(P, problem.body_shapes, problem.obstacle_poses, problem.obstacle_shapes,
                                     n_boundary=256, near=10.0)
        d = problem.checker.min_distance(z)
        if D.min() > 3e-3:      # apart: the same distance
            assert d == pytest.approx(D.min(), abs=3e-3)
        elif D.min() < -3e-3:   # overlapping: both say so (their depth measures differ: radial vs boundary)
            assert d < 0.0
        cut = problem.checker.min_distance(z, 0.05)
        assert (cut == pytest.approx(d, abs=1e-12)) if d <= 0.05 else (cut > 0.05 and cut <= d + 1e-12)
        assert problem.checker.is_free(z, 0.0) == (d > 0.0)


def test_batched_signed_distance_matches_pairwise_for_rotated_bodies(problem, rng):
    """The batched signed distance (k-d tree nearest neighbours, all-pairs only where bodies
    overlap) equals the all-pairs polygon distance of metrics.pair_distance, apart and
    overlapping, over more poses than one chunk. Regression too: its B-in-A test once used R
    instead of R^T."""
    Z = np.array([np.r_[0.35 + rng.uniform(-0.6, 0.6), 0.5 + rng.uniform(-0.6, 0.6), rng.uniform(-np.pi, np.pi),
                        rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)] for _ in range(80)])
    P = problem.geom.sq_poses_many(Z)
    D = metrics.signed_distances(P, problem.body_shapes, problem.obstacle_poses[:1], problem.obstacle_shapes[:1],
                                 near=10.0)
    for k in range(len(Z)):
        for i in range(8):
            ref = metrics.pair_distance(problem.body_shapes[i], P[k, i], problem.obstacle_shapes[0],
                                        problem.obstacle_poses[0], 128)
            assert D[k, i, 0] == pytest.approx(ref, abs=1e-12)
    assert (D < 0).sum() >= 5 and (D > 0).sum() >= 5   # both branches exercised


@pytest.mark.parametrize("eps", [0.1, 0.2, 0.5, 1.0, 1.5])
def test_circumscribed_ellipse_contains_the_sq(eps):
    a = np.array([0.3, 0.12])
    b = metrics.boundary((a[0], a[1], eps), 512)
    c = circumscribe_factor(eps)
    r2 = (b[:, 0] / (c * a[0])) ** 2 + (b[:, 1] / (c * a[1])) ** 2
    assert r2.max() <= 1.0 + 1e-9
    assert r2.max() >= 1.0 - 2e-3   # and it is the smallest such ellipse (touches)


def test_ellipse_scenario_keeps_everything_but_the_shapes():
    from sqam_tools.scenario import load_scenario

    sc = load_scenario(SMALL)
    e = ellipse_scenario(sc, "same_axes")
    assert all(np.array_equal(o.eps, [1.0, 1.0]) for o in e.obstacles)
    assert all(np.array_equal(o.a, p.a) and np.array_equal(o.position, p.position) for o, p in zip(e.obstacles, sc.obstacles))
    np.testing.assert_array_equal(e.start, sc.start)
    with pytest.raises(ValueError, match="variant"):
        ellipse_scenario(sc, "inscribed")


def test_cli_bench_writes_table_json_and_plot(tmp_path, capsys):
    import yaml

    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(SMALL))
    out = tmp_path / "bench"
    rc = main(["bench", str(path), "--seeds", "2", "--methods", "proposed,ellipse,mppi", "--mppi-steps", "60",
               "--json", str(out) + ".json", "--plot", str(out) + ".png", "--quiet"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "Proposed" in text and "(0.128)" in text
    doc = json.loads((tmp_path / "bench.json").read_text())
    assert set(doc["methods"]) == {"proposed", "ellipse", "mppi"}
    assert len(doc["methods"]["proposed"]["runs"]) == 2
    assert doc["methods"]["proposed"]["summary"]["min_distance_m"]["median"] is not None
    assert (tmp_path / "bench.png").stat().st_size > 10_000
    assert main(["bench", str(path), "--methods", "nope"]) == 2
