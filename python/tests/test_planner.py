"""Whole-body planner: Voronoi graph, potential derivatives, scenarios, failure cases (docs/planner.md)."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

import sqam_tools as st
from sqam_tools import _core, metrics
from sqam_tools.planner import ViaOptions, plan
from sqam_tools.planner.kinematics import PlanarKinematics
from sqam_tools.planner.local import local_settings, run_local
from sqam_tools.reference import planner as rp

from parity import reference_settings, run_local_numpy  # noqa: E402  (tests/ is on sys.path)
from sqam_tools.scenario import config_dir, load_scenario

SCENARIOS = ["lab", "tree", "pillars"]


@pytest.fixture(scope="module")
def plans():
    return {n: plan(n) for n in SCENARIOS}


def _raw(name):
    return yaml.safe_load((config_dir() / "scenarios" / f"{name}.yaml").read_text())


# ------------------------------------------------------------------------------ global planner
@pytest.mark.parametrize("name", SCENARIOS)
def test_voronoi_boundaries_are_equidistant_from_the_two_proxies(plans, name):
    d = plans[name].path.diagram
    checked = 0
    for (p, q), (i, j) in zip(d.edges, d.edge_cells):
        if j < 0:
            continue
        a, b = min(i, j), max(i, j)
        pa, pb = d.proxies[(a, b)]
        for t in np.linspace(0.0, 1.0, 5):
            x = p + t * (q - p)
            assert abs(np.linalg.norm(x - pa) - np.linalg.norm(x - pb)) <= 1e-9 * (1 + np.linalg.norm(x - pa))
            checked += 1
    assert checked > 0


@pytest.mark.parametrize("name", SCENARIOS)
def test_voronoi_cells_do_not_overlap_and_leave_only_small_gaps(plans, name):
    """Interior points of cell i are strictly on i's side of every bisector HP_ik, so no other
    cell contains them. Pairwise proxy bisectors are not concurrent, so the cells can leave small
    gaps at triple points: the uncovered area is measured and bounded."""
    d = plans[name].path.diagram
    rng = np.random.default_rng(1)
    for i, cell in enumerate(d.cells):
        if len(cell) < 3:
            continue
        c = cell.mean(axis=0)
        w = rng.dirichlet(np.ones(len(cell)), 200)
        pts = c + 0.98 * (w @ cell - c)
        for k in range(len(d.cells)):
            if k == i:
                continue
            n, cc = d.halfplanes[(min(i, k), max(i, k))]
            side = pts @ n - cc
            side = side if i < k else -side  # cell i is side <= 0
            assert np.all(side < 0), (name, i, k)
    ws = d.workspace
    g = np.stack(np.meshgrid(np.linspace(ws[0], ws[1], 120), np.linspace(ws[2], ws[3], 120)), -1).reshape(-1, 2)
    covered = np.zeros(len(g), int)
    for cell in d.cells:
        if len(cell) < 3:
            continue
        inside = np.ones(len(g), bool)
        for s in range(len(cell)):
            e = cell[(s + 1) % len(cell)] - cell[s]
            inside &= (e[0] * (g[:, 1] - cell[s, 1]) - e[1] * (g[:, 0] - cell[s, 0])) >= -1e-12
        covered += inside
    assert covered.max() <= 2            # grid points on shared boundaries count twice at most
    # triple-point gaps: measured 0.1 % (lab), 4.9 % (tree: the triangle between the bush's and
    # two branches' cells), 0.1 % (pillars) of the workspace
    assert np.mean(covered == 0) < 0.08


@pytest.mark.parametrize("name", SCENARIOS)
def test_graph_path_stays_in_free_space(plans, name):
    p = plans[name]
    P = p.path.points
    dense = np.vstack([P[k] + np.linspace(0, 1, 50)[:, None] * (P[k + 1] - P[k]) for k in range(len(P) - 1)])
    for o, T in zip(p.obstacle_shapes, p.obstacle_poses):
        sq = st.Superquadric(o[:2], [o[2]])
        assert np.all(sq.F(dense, T) > 0.0)


# ------------------------------------------------------------------------------ potential W
def _near_state(p):
    """The lab plan's state of smallest proxy distance (inside the gap)."""
    D = metrics.signed_distances(p.body_poses[::5], p.body_shapes, p.obstacle_poses, p.obstacle_shapes, 64)
    return p.z_sys[::5][int(np.argmin(D.min(axis=(1, 2))))]


def test_gradient_and_hessians_match_finite_differences_and_the_numpy_reference(plans, am):
    p = plans["lab"]
    z = _near_state(p) + np.array([0.003, -0.002, 0.01, 0.02, -0.03])
    u = p.u[len(p.u) // 2] + np.array([0.05, -0.03, 0.1])
    sc = p.scenario
    base = _core.PlanarPlanner(am.core, local_settings(am.config), sc.obstacle_shapes2(), sc.obstacle_poses2())
    base.evaluate(z, u)
    pr = base.pairs()
    dmin = pr["distance"][pr["active"]].min()
    # put the closest pair in the stiffness transition: e = d - d' = 0.5 d0
    cfg_st = local_settings(am.config, margin=float(dmin - 0.5e-3))
    pl = _core.PlanarPlanner(am.core, cfg_st, sc.obstacle_shapes2(), sc.obstacle_poses2())
    ev = pl.evaluate(z, u)
    pairs = pl.pairs()
    assert pairs["active"].sum() >= 3

    def W(zz, uu):
        return pl.evaluate(zz, uu, 0, update_proxies=False)["W"]

    def grad(zz, uu):
        return pl.evaluate(zz, uu, 1, update_proxies=False)["grad"]

    h = 1e-6
    E5, E3 = np.eye(5), np.eye(3)
    g_fd = np.array([(W(z + h * e, u) - W(z - h * e, u)) / (2 * h) for e in E5])
    H_fd = np.array([(grad(z + h * e, u) - grad(z - h * e, u)) / (2 * h) for e in E5])
    Hzu_fd = np.array([(grad(z, u + h * e) - grad(z, u - h * e)) / (2 * h) for e in E3]).T
    sg, sH = np.abs(ev["grad"]).max(), np.abs(ev["hess"]).max()
    assert np.abs(g_fd - ev["grad"]).max() <= 1e-6 * sg
    assert np.abs(H_fd - ev["hess"]).max() <= 1e-6 * sH
    assert np.abs(Hzu_fd - ev["hess_zu"]).max() <= 1e-6 * np.abs(ev["hess_zu"]).max()
    assert np.allclose(ev["hess"], ev["hess"].T, atol=1e-9 * sH)
    # numpy reference, same frozen proxies
    ref = rp.potential(rp.Geometry.from_config(am.config), reference_settings(cfg_st), z, u, pairs)
    assert abs(ref["W"] - ev["W"]) <= 1e-9 * abs(ev["W"])
    assert np.abs(ref["grad"] - ev["grad"]).max() <= 1e-9 * sg
    assert np.abs(ref["hess"] - ev["hess"]).max() <= 1e-9 * sH
    assert np.abs(ref["hess_zu"] - ev["hess_zu"]).max() <= 1e-9 * np.abs(ev["hess_zu"]).max()
    # With the proxies re-solved at every point (the alpha -> infinity limit), the frozen
    # gradient is the gradient of W itself (envelope theorem).
    def W_true(zz):
        return pl.evaluate(zz, u, 0, update_proxies=True)["W"]

    h2 = 1e-7
    g_true = np.array([(W_true(z + h2 * e) - W_true(z - h2 * e)) / (2 * h2) for e in E5])
    assert np.abs(g_true - ev["grad"]).max() <= 1e-5 * sg


def test_settings_are_validated(am):
    sc = load_scenario("lab")
    with pytest.raises(ValueError, match="margin"):
        _core.PlanarPlanner(am.core, local_settings(am.config, margin=-0.1), sc.obstacle_shapes2(), sc.obstacle_poses2())
    with pytest.raises(ValueError, match="unknown setting"):
        local_settings(am.config, margine=0.1)


def _ref_poses(geom, Z):
    """(N, 8, 3, 3) robot SQ poses from the numpy reference, one state at a time."""
    return np.stack([geom.sq_poses(z) for z in np.asarray(Z, float)])


def test_vectorized_planar_kinematics_match_the_model_and_the_reference(am):
    """PlanarKinematics (plan outputs, metrics, baselines) against the C++ model's planar_poses /
    planar_eef and the reference's chain of frames, on random states."""
    kin, geom = PlanarKinematics.from_config(am.config), rp.Geometry.from_config(am.config)
    rng = np.random.default_rng(7)
    Z = np.c_[rng.uniform(-3, 3, (40, 2)), rng.uniform(-np.pi, np.pi, 40), rng.uniform(-1.5, 1.5, (40, 2))]
    P, E = kin.sq_poses_many(Z), kin.eef_many(Z)
    assert P.shape == (40, 8, 3, 3) and E.shape == (40, 3)
    for z, Pk, Ek in zip(Z, P, E):
        np.testing.assert_allclose(Pk, am.planar_poses(z), atol=1e-12)
        np.testing.assert_allclose(Pk, geom.sq_poses(z), atol=1e-12)
        np.testing.assert_allclose(Ek[:2], am.planar_eef(z)[:2], atol=1e-12)
        np.testing.assert_allclose(Ek, geom.eef(z), atol=1e-12)
        assert np.isclose(np.cos(Ek[2] - am.planar_eef(z)[2]), 1.0, atol=1e-12)


# ------------------------------------------------------------------------------ scenarios
@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_reaches_the_target_without_collision(plans, name):
    p = plans[name]
    m = p.metrics
    assert m["reached"], (m["final_position_error_m"], m["final_heading_error_rad"])
    assert m["min_distance_m"] > 0.0          # 400 uniform-s samples, polygonized SQs
    assert p.info["min_distance"] > 0.0      # the planner's own proxies agree
    # denser still around the closest approach
    k = m["min_distance_at"]["s"]
    su = np.clip(np.linspace(k - 0.02, k + 0.02, 81), 0, 1)
    geom = rp.Geometry.from_config(st.AerialManipulator(str(p.scenario.robot)).config)
    D = metrics.signed_distances(_ref_poses(geom, p.z_at(su)), p.body_shapes, p.obstacle_poses, p.obstacle_shapes, 256)
    assert D.min() > 0.0
    assert np.all(np.diff(p.s) > 0) and p.s[0] == 0.0 and p.s[-1] == 1.0
    assert np.allclose(p.z_sys[0], p.scenario.start)


def test_targets_follow_eq_11(plans):
    p = plans["lab"]
    t = np.linspace(0.0, p.duration, 7)
    q, th = p.targets(t)
    assert q.shape == (7, 6) and th.shape == (7, 3)
    assert np.allclose(q[0, [0, 1, 5]], p.scenario.start[:3]) and np.allclose(th[0, [0, 2]], p.scenario.start[3:])
    assert np.allclose(q[-1, [0, 1, 5]], p.z_sys[-1, :3]) and np.allclose(th[-1, [0, 2]], p.z_sys[-1, 3:])
    assert np.allclose(q[:, 2], p.altitude) and np.allclose(q[:, 3:5], 0) and np.allclose(th[:, 1], 0)
    q1, th1 = p.targets(p.duration / 2)
    assert q1.shape == (6,) and th1.shape == (3,)


def test_numpy_kernels_run_the_same_algorithm(plans, am):
    p = plans["lab"]
    sc = p.scenario
    args = (am, am.config, sc.obstacle_shapes2(), sc.obstacle_poses2(), sc.start, p.u_via, p.s_via)
    s1, z1, u1, i1 = run_local(*args)
    s2, z2, u2, i2 = run_local_numpy(*args, proximity="cpp")  # same proximity kernel
    assert abs(len(s1) - len(s2)) <= 2
    assert np.abs(z1[-1] - z2[-1]).max() < 1e-6
    n = min(len(s1), len(s2)) // 2
    assert np.abs(z1[:n] - z2[:n]).max() < 1e-6


def test_adaptive_margin_follows_the_target_clearance(plans):
    """d' = clip(c_t - buffer, floor, cap) with c_t the whole-body clearance of the reach
    check's target pose; c_t agrees with the independent polygonized distance of that pose."""
    from sqam_tools.planner import AdaptiveMargin
    from sqam_tools.planner.plan import _check_reach

    am_ = AdaptiveMargin()
    for name in SCENARIOS:
        p = plans[name]
        c_t, d = p.info["target_clearance_m"], p.info["margin_m"]
        assert d == pytest.approx(min(max(c_t - am_.buffer, am_.floor), am_.cap), abs=1e-12)
        cfg = st.AerialManipulator(str(p.scenario.robot)).config
        pl = _core.PlanarPlanner(st.AerialManipulator(str(p.scenario.robot)).core, local_settings(cfg),
                                 p.obstacle_shapes, p.obstacle_poses)
        z_t = _check_reach(p.scenario, cfg, pl)
        geom = rp.Geometry.from_config(cfg)
        D = metrics.signed_distances(_ref_poses(geom, z_t[None]), p.body_shapes, p.obstacle_poses, p.obstacle_shapes, 512)
        assert c_t == pytest.approx(float(D.min()), abs=2e-3), name
        # the settled state keeps (nearly) the margin: the whole plan cannot exceed c_t
        assert p.metrics["min_distance_m"] <= c_t + 2e-3
    # pillars: the target leaves 6.5 cm, so d' rises above the fixed 4 cm
    assert plans["pillars"].info["margin_m"] > am_.floor + 0.01
    assert plans["lab"].info["margin_m"] == am_.floor          # lab's target clearance is 4.7 cm


def test_adaptive_margin_keeps_more_clearance_than_the_fixed_one(plans):
    """Pillars: the fixed d' = 4 cm keeps 3.9 cm, the adaptive one (5.76 cm) 5.7 cm; both reach.
    Compared without the heading smoothing (ViaOptions.heading_smoothing = 0): with it the fixed
    margin's plan keeps 6.5 cm as well, so the margin is no longer what binds there."""
    raw = ViaOptions(heading_smoothing=0.0)
    fixed = plan("pillars", adaptive_margin=None, via=raw)
    assert fixed.info["margin_m"] == 0.04
    pinned = plan("pillars", settings={"margin": 0.04})
    assert pinned.info["margin_m"] == 0.04              # an explicit margin is not adapted
    m_a, m_f = plan("pillars", via=raw).metrics, fixed.metrics
    assert m_a["reached"] and m_f["reached"]
    assert m_a["min_distance_m"] > m_f["min_distance_m"] + 0.008, (m_a["min_distance_m"], m_f["min_distance_m"])


def test_adaptive_margin_options_are_validated():
    from sqam_tools.planner import AdaptiveMargin

    with pytest.raises(ValueError, match=r"AdaptiveMargin.buffer must be finite and >= 0, got nan"):
        AdaptiveMargin(buffer=float("nan"))
    with pytest.raises(ValueError, match=r"AdaptiveMargin.cap \(0.03\) must be >= floor \(0.04\)"):
        AdaptiveMargin(cap=0.03)


def test_straight_approach_along_the_target_heading(plans):
    """The last approach_length metres of the via points lie on the line that ends at the target
    along its heading (an independent line check), and the approach keeps more clearance than
    the Voronoi end it replaces on pillars (0.046 -> 0.065 m) and no less on lab (the goal joined
    to every edge near it, its Voronoi end is already this line's clearance: 0.0467 m both)."""
    from sqam_tools.planner import ViaOptions

    L = ViaOptions().approach_length
    for name in SCENARIOS:
        p = plans[name]
        assert p.info["straight_approach"], name
        tgt = p.scenario.target
        dirn = np.array([np.cos(tgt[2]), np.sin(tgt[2])])
        rel = p.u_via[:, :2] - tgt[:2]
        back = np.r_[np.cumsum(np.linalg.norm(np.diff(rel[::-1], axis=0), axis=1))[::-1], 0.0]  # arc to the end
        on = back <= L - 1e-9
        along = rel @ dirn
        assert on.sum() >= int(L / ViaOptions().spacing) - 1, name
        cross = rel[on, 0] * dirn[1] - rel[on, 1] * dirn[0]
        assert np.abs(cross).max() < 1e-9, name                     # on the line
        assert np.all(along[on] <= 1e-9), name                      # behind the target
    for name, gain in (("lab", -1e-9), ("pillars", 0.004)):
        off = plan(name, via=ViaOptions(approach_length=0.0))
        assert not off.info["straight_approach"]
        assert plans[name].metrics["min_distance_m"] > off.metrics["min_distance_m"] + gain, name
        assert plans[name].metrics["reached"] and off.metrics["reached"]


def test_approach_splice_falls_back_to_the_voronoi_end():
    from sqam_tools.planner.local import approach_splice

    P = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5]])
    tgt = np.array([1.0, 0.5, np.pi / 2])
    far = lambda x: np.full(len(x), 1.0)  # noqa: E731
    out, used = approach_splice(P, tgt, 0.3, far, lambda pts: True)
    assert used and np.allclose(out[-2:], [[1.0, 0.2], [1.0, 0.5]]) and np.allclose(out[0], P[0])
    out, used = approach_splice(P, tgt, 0.3, far, lambda pts: False)      # the body would not keep d'
    assert not used and np.array_equal(out, P)
    out, used = approach_splice(P, tgt, 0.0, far, lambda pts: True)       # disabled
    assert not used and np.array_equal(out, P)
    with pytest.raises(ValueError, match=r"ViaOptions.approach_length must be finite and >= 0 \(0 = off\), got -0.1"):
        approach_splice(P, tgt, -0.1, far, lambda pts: True)
    # a connector passing closer to an obstacle than the part it replaces is refused
    tgt2 = np.array([1.0, 0.5, 0.0])                                      # approach from x = 0.7
    near_line = lambda x: np.where(np.abs(x[:, 1] - 0.1) < 0.05, 0.01, 1.0)  # noqa: E731
    out, used = approach_splice(P, tgt2, 0.3, near_line, lambda pts: True)
    assert not used


# ------------------------------------------------------------------------------ failures
def test_start_in_collision():
    raw = _raw("lab")
    raw["start"] = [0.0, 0.45, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"start z_sys = .* is in collision: robot .* obstacle 'cuboid_1'"):
        plan(raw)


def test_target_inside_an_obstacle():
    raw = _raw("lab")
    raw["target"] = [0.0, -0.54, 0.0]
    with pytest.raises(ValueError, match=r"target end-effector position .* lies inside obstacle 'cuboid_2'"):
        plan(raw)


def test_target_out_of_reach_from_every_collision_free_pose():
    raw = _raw("lab")
    # four walls around the target with 1 cm gaps: no arm link (>= 3 cm wide) fits through
    walls = [([0.0, 0.22], [0.21, 0.03]), ([0.0, -0.22], [0.21, 0.03]), ([0.22, 0.0], [0.03, 0.18]), ([-0.22, 0.0], [0.03, 0.18])]
    raw["obstacles"] = [{"name": f"wall_{k}", "a": [a[0], a[1], 0.5], "eps": [0.1, 0.1], "position": [1.0 + c[0], c[1], 0.5],
                         "yaw": 0.0} for k, (c, a) in enumerate(walls)]
    raw["target"] = [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="out of the arm's reach from any collision-free body pose"):
        plan(raw)


def test_no_path(monkeypatch):
    """The boundary graph with the workspace border is connected for every rectangle, so the
    no-path branch is exercised with a graph search that finds nothing."""

    def nothing(*a, **k):
        raise ValueError("no path: start and goal are not connected in the Voronoi graph")

    import importlib

    monkeypatch.setattr(importlib.import_module("sqam_tools.planner.plan"), "shortest_path", nothing)
    with pytest.raises(ValueError, match=r"no path from the start end-effector position .* to the target"):
        plan("lab")


def test_cli_plan_writes_json_npz_png(tmp_path):
    from sqam_tools.cli import main

    out = tmp_path / "lab"
    assert main(["plan", "lab", "--json", str(out) + ".json", "--npz", str(out) + ".npz", "--plot", str(out) + ".png"]) == 0
    import json

    doc = json.loads((tmp_path / "lab.json").read_text())
    for k in ("planning_time_s", "min_distance_m", "arc_length_m", "jerkiness", "reached", "definitions"):
        assert k in doc
    z = np.load(tmp_path / "lab.npz")
    N = len(z["s"])
    assert z["z_sys"].shape == (N, 5) and z["eef"].shape == (N, 3) and z["body_poses"].shape == (N, 8, 3, 3)
    assert z["body_shapes"].shape == (8, 3) and z["obstacle_shapes"].shape == (4, 3) and z["obstacle_poses"].shape == (4, 3, 3)
    assert (tmp_path / "lab.png").stat().st_size > 10000


def test_settings_defaults_agree_and_are_documented():
    """One list of fields (SQAM_LOCAL_PLANNER_FIELDS): C++ defaults, the numpy mirror, the
    bundled config/am.yaml (local_planner: beside planner:'s Table 2 fields) and the docs table agree."""
    from pathlib import Path

    from sqam_tools.config import load_config

    c, r = _core.LocalPlannerSettings(), rp.Settings()
    for f in _core.LocalPlannerSettings._fields:
        assert np.allclose(getattr(c, f), getattr(r, f)), f
    cfg = load_config()
    for k, v in {**cfg["local_planner"], **{k: cfg["planner"][k] for k in ("d0", "k_min", "k_max", "K_tgt")}}.items():
        assert np.allclose(getattr(c, k), v), k
    doc = Path(__file__).resolve().parents[2] / "docs" / "planner.md"
    if doc.exists():
        text = doc.read_text()
        for f in _core.LocalPlannerSettings._fields:
            assert f in text, f


def test_start_joins_every_nearby_edge_not_only_its_nearest():
    """forest 2102's first draw (issue 13): the start end-effector's nearest Voronoi edge is the
    bisector of two trunks 0.61 m apart (less than the vehicle), so with that edge alone
    (attach_reach = 0, the old join) the route went back behind the start and round the workspace
    border to the row's opening (12.2 m for a target 4.7 m away). Joined to every edge within
    1.5 m by a free connector, it heads for the opening. Checked: the route stays ahead of the
    start, is much shorter, and every point of it (connectors included) is outside every obstacle
    (inside-outside function, not the planner's clearance)."""
    from sqam_tools import scenes

    d = scenes.generate_dict("forest", 2102, validate=False)
    new, old = plan(d), plan(d, global_options={"attach_reach": 0.0})
    assert old.path.points[:, 0].min() < -1.0            # the old route: behind the start (x < 0)
    assert new.path.points[:, 0].min() > 0.0
    assert new.path.length < 0.75 * old.path.length
    assert new.metrics["reached"] and new.metrics["arc_length_m"] < old.metrics["arc_length_m"]
    P = new.path.points
    dense = np.vstack([P[k] + np.linspace(0, 1, 20)[:, None] * (P[k + 1] - P[k]) for k in range(len(P) - 1)])
    for o, T in zip(new.obstacle_shapes, new.obstacle_poses):
        assert np.all(st.Superquadric(o[:2], [o[2]]).F(dense, T) > 0.0)
    with pytest.raises(ValueError, match="attach_reach"):
        plan(d, global_options={"attach_reach": -1.0})
