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


def test_cli_bench_on_held_out_generated_scenes(tmp_path, capsys):
    """`sqam bench --generated N --seed S`: N seeded scenes (numbered as `sqam sweep generated`),
    a held-out Table 1 and the share of scenes where each of the paper's orderings holds; the
    shares are recomputed here from the per-scene medians in the JSON."""
    from sqam_tools.sweep import generated_scene

    out = tmp_path / "held.json"
    rc = main(["bench", "--generated", "2", "--seed", "11", "--seeds", "1", "--methods", "proposed,ellipse,mppi",
               "--mppi-steps", "60", "--json", str(out), "--quiet"])
    assert rc == 0
    assert "held-out scenes" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    g = doc["generated"]
    assert g["scenes"] == 2 and g["seed"] == 11
    names = [s["scenario"] for s in doc["scenarios"]]
    assert names == [generated_scene(("cluttered", "narrow_gap", "forest", "stand"), 11, i)["name"] for i in range(2)]
    h = g["held_out"]

    def med(sc, m, k):
        v = sc["methods"][m]["summary"][k]
        return None if v is None else v["median"]

    def succeeded(sc, m):
        return sc["methods"][m]["summary"]["successes"] > 0

    for name, check in (
            ("ellipse_closer", lambda sc: med(sc, "ellipse", "min_distance_m") < med(sc, "proposed", "min_distance_m") - 1e-6),
            ("proposed_largest_clearance", lambda sc: all(med(sc, "proposed", "min_distance_m") >= med(sc, m, "min_distance_m") - 1e-6
                                                          for m in ("ellipse", "mppi")
                                                          if med(sc, m, "min_distance_m") is not None and succeeded(sc, m))),
            ("mppi_slower_and_longer", lambda sc: med(sc, "mppi", "planning_time_s") > med(sc, "proposed", "planning_time_s")
             and med(sc, "mppi", "arc_length_m") > med(sc, "proposed", "arc_length_m"))):
        defined = [sc for sc in doc["scenarios"] if all(med(sc, m, "min_distance_m") is not None for m in ("proposed",))
                   and (name != "ellipse_closer" or med(sc, "ellipse", "min_distance_m") is not None)
                   and (name != "proposed_largest_clearance" or any(
                       med(sc, m, "min_distance_m") is not None and succeeded(sc, m) for m in ("ellipse", "mppi")))
                   and (name != "mppi_slower_and_longer" or (med(sc, "mppi", "arc_length_m") is not None
                                                             and succeeded(sc, "mppi")))]
        assert h["orderings"][name]["of"] == len(defined), name
        assert h["orderings"][name]["holds"] == sum(bool(check(sc)) for sc in defined), name
    assert h["orderings"]["rrt_first_100x_slower"]["of"] == 0          # RRT* not run
    props = [med(sc, "proposed", "planning_time_s") for sc in doc["scenarios"]]
    assert h["methods"]["proposed"]["planning_time_s"] == pytest.approx(float(np.median(props)))
    assert main(["bench"]) == 2                                          # neither scenarios nor --generated
    assert main(["bench", "--generated", "1", "--kinds", "swamp"]) == 2


# --- RRT*'s C++ motion validator (one C++ call per motion) --------------------------------------

def _ompl_space(problem, resolution=0.005):
    from ompl import base as ob

    from sqam_tools.baselines.rrt_star import motion_steps, state_space

    space, se2, joints = state_space(problem, 0.5)
    si = ob.SpaceInformation(space)
    checked = []

    def valid(st):   # records every state OMPL's own discrete motion validator checks
        z = np.array([st[0].getX(), st[0].getY(), st[0].getYaw(), st[1][0], st[1][1]])
        checked.append(z)
        return bool(problem.checker.is_free(z, 0.0))

    si.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    si.setup()
    return space, si, checked, motion_steps(space, se2, joints)


def _random_segments(problem, rng, n):
    """n segments from free states near the obstacles, up to ~0.7 m / 0.8 rad long (both outcomes
    occur), every fourth across the psi = +-pi seam."""
    out = []
    centers = problem.obstacle_poses[:, :2, 2]
    while len(out) < n:
        c = centers[len(out) % len(centers)]
        za = np.r_[c + rng.uniform(-0.9, 0.9, 2), rng.uniform(-np.pi, np.pi), rng.uniform(problem.joint_lo, problem.joint_hi)]
        if not problem.checker.is_free(za, 0.0):
            continue   # the validators assume a valid start
        zb = za + rng.uniform(-1.0, 1.0, 5) * np.array([0.5, 0.5, 0.8, 0.8, 0.8])
        if len(out) % 4 == 0:
            zb[2] = za[2] + rng.choice([-1.0, 1.0]) * rng.uniform(2.8, 3.4)
        zb[3:] = np.clip(zb[3:], problem.joint_lo, problem.joint_hi)
        zb[2] = np.remainder(zb[2] + np.pi, 2 * np.pi) - np.pi
        out.append((za, zb))
    return out


def test_cpp_motion_check_is_omplss_discrete_motion_validator(problem, rng):
    """check_motion gives OMPL's DiscreteMotionValidator's answer and, on free motions, checks
    exactly the states OMPL checks (same segment count, same interpolation across the psi seam)."""
    from sqam_tools.baselines.rrt_star import set_z

    space, si, checked, (sxy, syaw, sq) = _ompl_space(problem)
    a, b = space.allocState(), space.allocState()
    outcomes = {True: 0, False: 0}
    for za, zb in _random_segments(problem, rng, 40):
        set_z(a, za); set_z(b, zb)
        checked.clear()
        ref = bool(si.checkMotion(a, b))
        free, n = problem.checker.check_motion(za, zb, 0.0, sxy, syaw, sq)
        assert free == ref
        outcomes[free] += 1
        assert n >= 1
        if free:
            assert n == len(checked) == space.validSegmentCount(a, b)
            # ours: the end state and the states k / n along the shorter psi arc
            dz = zb - za
            dz[2] = np.remainder(dz[2] + np.pi, 2 * np.pi) - np.pi
            mine = za + np.arange(1, n + 1)[:, None] / n * dz
            theirs = np.asarray(checked, float)
            theirs[:, 2] = za[2] + np.remainder(theirs[:, 2] - za[2] + np.pi, 2 * np.pi) - np.pi   # psi next to za's
            theirs = theirs[np.argsort((theirs - za) @ dz)]    # along the segment
            np.testing.assert_allclose(theirs, mine, rtol=0, atol=1e-9)
    assert outcomes[True] >= 5 and outcomes[False] >= 5, outcomes


def test_cpp_motion_check_agrees_with_dense_is_free_sampling(problem, rng):
    """A motion check with clearance c >= half the robot-point motion between its checked states
    is free only if every state of a 10x denser sampling is free (the distance is 1-Lipschitz in
    the robot-point motion); a blocked motion (clearance 0) has a dense state in collision."""
    steps = (0.004, 0.003, 0.003)
    outcomes = {True: 0, False: 0, "free with clearance": 0}
    for za, zb in _random_segments(problem, rng, 60):
        dz = zb - za
        dz[2] = np.remainder(dz[2] + np.pi, 2 * np.pi) - np.pi
        n = int(max(np.ceil(np.hypot(*dz[:2]) / steps[0]), np.ceil(abs(dz[2]) / steps[1]),
                    np.ceil(np.hypot(*dz[3:]) / steps[2]), 1))
        half_step_motion = 0.5 * problem.checker.point_motion_bound(dz / n)
        dense = za + np.linspace(0.0, 1.0, 10 * n + 1)[:, None] * dz
        dense_free = problem.checker.min_distances(dense, 0.0) > 0.0
        free_c, _ = problem.checker.check_motion(za, zb, half_step_motion + 1e-9, *steps)
        if free_c:
            assert dense_free.all()
        free0, _ = problem.checker.check_motion(za, zb, 0.0, *steps)
        if not free0:
            assert not dense_free.all()
        if free_c:
            assert free0
            outcomes["free with clearance"] += 1
        outcomes[free0] += 1
    assert outcomes[True] >= 5 and outcomes[False] >= 5 and outcomes["free with clearance"] >= 5, outcomes


WALL = {   # a wall between the start and the target: the straight motion collides
    "name": "wall",
    "workspace": [-2.0, 2.0, -2.0, 2.0],
    "altitude": 1.0,
    "obstacles": [{"name": "wall", "a": [0.1, 0.6, 0.5], "eps": [0.1, 0.1], "position": [0.0, 0.0, 0.5]}],
    "start": [-1.2, 0.0, 0.0, 0.0, 0.0],
    "target": [1.4, 0.0, 0.0],
}


def test_rrt_star_path_is_collision_free_by_dense_polygon_recheck():
    """RRT* with the C++ motion validator (clearance 1 cm): the returned path, re-sampled to <= 2 mm
    of robot-point motion, is collision-free by the numpy polygon distances of sqam_tools.metrics
    (not the validator), while the straight start -> end motion is not."""
    problem = make_problem(WALL)
    r = run_method("rrt_star", problem, 0, {"rrt_star": {"budget_s": None, "max_iterations": 1500, "clearance": 0.01}})
    assert r.error is None, r.error
    assert r.info["motion_validator"] == "cpp" and r.info["motion_checks"] > 0
    z = r.z_sys
    ok, _, _ = metrics.reached(problem.geom.eef_many(z)[-1], problem.target)
    assert ok

    def dense(path, max_motion):
        rows = [path[:1]]
        for a, b in zip(path[:-1], path[1:]):
            k = max(1, int(np.ceil(problem.checker.point_motion_bound(b - a) / max_motion)))
            rows.append(a + np.arange(1, k + 1)[:, None] / k * (b - a))
        return np.vstack(rows)

    def polygon_min(zs):
        # numpy pre-filter (a lower bound: each robot SQ's bounding circle against the obstacle's
        # a1 x a2 box), then the polygon distances of the states that come within 2 cm
        P = problem.geom.sq_poses_many(zs)                                   # (N, 8, 3, 3)
        T = problem.obstacle_poses[0]
        c = np.einsum("ba,nib->nia", T[:2, :2], P[:, :, :2, 2] - T[:2, 2])   # centres in the obstacle frame
        gap = np.linalg.norm(np.maximum(np.abs(c) - problem.obstacle_shapes[0, :2], 0.0), axis=2)
        lb = (gap - np.hypot(problem.body_shapes[:, 0], problem.body_shapes[:, 1])).min(axis=1)
        near = lb < 0.02
        if not near.any():
            return float(lb.min())
        D = metrics.signed_distances(P[near], problem.body_shapes, problem.obstacle_poses, problem.obstacle_shapes,
                                     n_boundary=128, near=0.05)
        return float(D.min())

    zs = dense(z, 0.003)   # psi is unwrapped in the result: plain interpolation is the shorter arc
    assert polygon_min(zs) > 0.0
    assert polygon_min(dense(z[[0, -1]], 0.003)) < 0.0


def test_cost_curve_and_convergence_times(doc):
    from sqam_tools.baselines.rrt_star import convergence_times

    info = doc["methods"]["rrt_star"]["runs"][0]["info"]
    c = np.asarray(info["cost_curve"], float)
    assert len(c) >= 1 and np.all(np.diff(c[:, 0]) >= 0) and np.all(np.diff(c[:, 2]) < 0)
    assert c[0, 0] == info["time_to_first_s"] and c[-1, 2] == pytest.approx(info["final_cost"], rel=1e-9)
    assert info["time_to_first_s"] <= info["time_to_within_10pct_s"] <= info["time_to_within_1pct_s"]
    assert info["time_to_within_1pct_s"] <= doc["methods"]["rrt_star"]["runs"][0]["metrics"]["planning_time_s"]
    t = convergence_times([[0.1, 5, 12.0], [0.2, 9, 10.5], [0.5, 20, 10.05], [2.0, 80, 10.0]])
    assert (t["time_to_within_10pct_s"], t["time_to_within_1pct_s"]) == (0.2, 0.5)
    assert (t["iterations_to_within_10pct"], t["iterations_to_within_1pct"]) == (9, 20)
    assert convergence_times([])["time_to_within_1pct_s"] is None
    r = doc["speed_ratios"]["rrt_star_over_proposed"]
    prop = doc["methods"]["proposed"]["summary"]["planning_time_s"]["median"]
    assert r["first_solution"] == pytest.approx(info["time_to_first_s"] / prop)
    assert r["budget"] >= r["within_1pct"] >= r["within_10pct"] >= r["first_solution"] > 0


def test_check_motion_rejects_bad_input(problem):
    z = problem.start
    with pytest.raises(ValueError, match="z_b"):
        problem.checker.check_motion(z, np.r_[z[:4], np.nan])
    with pytest.raises(ValueError, match="resolution.yaw"):
        problem.checker.check_motion(z, z, 0.0, 0.005, 0.0, 0.005)
    with pytest.raises(TypeError):
        problem.checker.check_motion(z, z[:4])
    with pytest.raises(ValueError, match="motion_validator"):
        run_method("rrt_star", problem, 0, {"rrt_star": {"max_iterations": 10, "motion_validator": "python"}})
    with pytest.raises(ValueError, match="unknown option"):
        run_method("rrt_star", problem, 0, {"rrt_star": {"max_iterations": 10, "iterations": 5}})


def test_ellipse_ablation_cuts_the_corners_of_the_bundled_corners_scene():
    """Paper sec. 4, Table 1 row "Ellipse": with each crate replaced by its inscribed ellipse the
    planner flies into the 0.70 m corner slot (it sees 1.03 m) and its plan's true minimum distance
    is negative; the SQ planner goes round through the wide passage with positive clearance. The
    minimum is computed twice, independently: the polygonized metrics and the C++ whole-body
    checker on the true SQs."""
    problem = make_problem("corners")
    res = {m: run_method(m, problem, 0) for m in ("proposed", "ellipse", "ellipse_circumscribed")}
    met = {m: evaluate(problem, r) for m, r in res.items()}
    for m, r in res.items():
        z = np.asarray(r.z_sys, float)
        cpp = float(problem.checker.min_distances(z, 1.0).min())
        # the same poses polygonized (512 boundary samples, on the true boundaries): the samples'
        # distance is never below the true one and exceeds it by at most half a sample spacing on each
        # body (measured: 1e-5 m; the Table's 400 resampled poses read 0.08201 vs 0.07893 here)
        n_b = 512
        poly = float(metrics.signed_distances(problem.geom.sq_poses_many(z), problem.body_shapes,
                                              problem.obstacle_poses, problem.obstacle_shapes, n_b).min())
        spacing = max(float(np.linalg.norm(np.diff(np.vstack([b, b[:1]]), axis=0), axis=1).max())
                      for b in (metrics.boundary(sh, n_b) for sh in [*problem.body_shapes, *problem.obstacle_shapes]))
        assert -1e-9 <= poly - cpp <= spacing, (m, poly, cpp, spacing)
    assert met["proposed"]["success"] and met["proposed"]["min_distance_m"] > 0.03
    assert met["ellipse"]["reached"] and met["ellipse"]["min_distance_m"] < -0.01   # into the corners
    assert not met["ellipse"]["success"]
    # the ellipse's path is the straight one through the slot, the SQ planner's the way round
    assert np.abs(np.asarray(res["ellipse"].z_sys)[:, 1]).max() < 0.5
    assert np.asarray(res["proposed"].z_sys)[:, 1].max() > 1.8
    assert met["ellipse"]["arc_length_m"] < met["proposed"]["arc_length_m"]
    # the conservative variant (circumscribed ellipses, ours) does not collide
    assert met["ellipse_circumscribed"]["min_distance_m"] > 0.0 or res["ellipse_circumscribed"].error is not None
