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
    for k, v in {**cfg["local_planner"], **{k: cfg["planner"][k] for k in ("d0", "k_min", "k_max", "K_tgt", "alpha")}}.items():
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


# ------------------------------------------------------------------------------ the paper variant (issue 18)
def _paper_planner(am, sc, **kw):
    s = local_settings(am.config, paper_potential=True, **kw)
    return _core.PlanarPlanner(am.core, s, sc.obstacle_shapes2(), sc.obstacle_poses2()), s


def _pair_F(sc, pairs):
    """F_j at each active pair's robot proxy (the C++ SQ kernel): (8, m), inf where inactive."""
    shapes, poses = sc.obstacle_shapes2(), sc.obstacle_poses2()
    F = np.full(pairs["active"].shape, np.inf)
    for i, j in zip(*np.nonzero(pairs["active"])):
        F[i, j] = float(st.Superquadric(shapes[j][:2], [shapes[j][2]]).F(pairs["p_robot"][i, j], poses[j]))
    return F


def test_paper_potential_matches_finite_differences_and_the_numpy_reference(plans, am):
    """W_px = sum 1/2 k(F_j(p_i) - d') |p_i - p_j|^2 (paper sec. 3.4 (1)): the C++ gradient and
    Hessians with frozen proxies against central differences and the numpy reference, with the
    closest pair inside k's transition (e = F - d' = 0.5 d0, F's units)."""
    p = plans["lab"]
    sc = p.scenario
    z = _near_state(p) + np.array([0.003, -0.002, 0.01, 0.02, -0.03])
    u = p.u[len(p.u) // 2] + np.array([0.05, -0.03, 0.1])
    probe, _ = _paper_planner(am, sc, margin=5.0)  # a wide margin: every near pair evaluated
    probe.evaluate(z, u)
    F = _pair_F(sc, probe.pairs())
    pl, s = _paper_planner(am, sc, margin=float(F.min() - 0.5e-3))
    ev = pl.evaluate(z, u)
    pairs = pl.pairs()
    assert pairs["active"].sum() >= 3
    k = _core.proxy_stiffness(s, 0.5e-3)
    assert 0.2 * s.k_max < k[0] < 0.8 * s.k_max   # the transition

    def W(zz, uu):
        return pl.evaluate(zz, uu, 0, update_proxies=False)["W"]

    def grad(zz, uu):
        return pl.evaluate(zz, uu, 1, update_proxies=False)["grad"]

    E5, E3 = np.eye(5), np.eye(3)
    h1, h2 = 1e-8, 1e-9  # k changes over d0 / |grad F| ~ 1e-5 m here
    g_fd = np.array([(W(z + h1 * e, u) - W(z - h1 * e, u)) / (2 * h1) for e in E5])
    H_fd = np.array([(grad(z + h2 * e, u) - grad(z - h2 * e, u)) / (2 * h2) for e in E5])
    Hzu_fd = np.array([(grad(z, u + h1 * e) - grad(z, u - h1 * e)) / (2 * h1) for e in E3]).T
    sg, sH = np.abs(ev["grad"]).max(), np.abs(ev["hess"]).max()
    assert np.abs(g_fd - ev["grad"]).max() <= 1e-5 * sg
    assert np.abs(H_fd - ev["hess"]).max() <= 1e-5 * sH
    assert np.abs(Hzu_fd - ev["hess_zu"]).max() <= 1e-6 * np.abs(ev["hess_zu"]).max()
    assert np.allclose(ev["hess"], ev["hess"].T, atol=1e-9 * sH)
    ref = rp.potential(rp.Geometry.from_config(am.config), reference_settings(s), z, u, pairs,
                       obstacles=(sc.obstacle_shapes2(), sc.obstacle_poses2()))
    assert abs(ref["W"] - ev["W"]) <= 1e-9 * abs(ev["W"])
    assert np.abs(ref["grad"] - ev["grad"]).max() <= 1e-9 * sg
    assert np.abs(ref["hess"] - ev["hess"]).max() <= 1e-9 * sH
    assert np.abs(ref["hess_zu"] - ev["hess_zu"]).max() <= 1e-9 * np.abs(ev["hess_zu"]).max()
    with pytest.raises(ValueError, match="needs obstacles"):
        rp.potential(rp.Geometry.from_config(am.config), reference_settings(s), z, u, pairs)


def _reference_backend(am, sc):
    geom = rp.Geometry.from_config(am.config)
    robot = [st.Superquadric(a[:2], [a[2]]) for a in geom.shapes]
    obst = [st.Superquadric(a[:2], [a[2]]) for a in sc.obstacle_shapes2()]
    return geom, robot, obst, sc.obstacle_poses2()


def test_proxy_flow_of_eq_10c_matches_the_numpy_reference(plans, am):
    """eq. 10c, dGamma/ds = -alpha d_gamma W: Gamma(0) at the closest points of a state near the
    lab's gap, then the robot moved (the proxies are no longer stationary) and the C++ flow over
    several steps of s at the new state against the reference's (same closest-point kernel for
    Gamma(0)); the flow is a descent of W_px in Gamma at z held."""
    p = plans["lab"]
    sc = p.scenario
    z = _near_state(p)
    u = p.u[len(p.u) // 2]
    probe, _ = _paper_planner(am, sc, margin=1e3)
    probe.evaluate(z, u)
    F = _pair_F(sc, probe.pairs())
    # d' above every near pair's F: k ~ k_max, the springs pull the proxies (a band wider than any plan's)
    pl, s = _paper_planner(am, sc, proxy_flow=True, margin=float(F[np.isfinite(F)].max() + 1.0))
    pl.init_proxies(z)
    pr0 = pl.pairs()
    geom, robot, obst, poses = _reference_backend(am, sc)
    rs = reference_settings(s)
    pairs = rp.Pairs(len(obst))
    rp.init_pairs(geom, rs, z, robot, obst, poses, st.closest_points, pairs)
    act = pr0["active"]
    assert act.sum() >= 3 and np.array_equal(act, pairs.active)
    np.testing.assert_allclose(pairs.gamma_robot[act], pr0["gamma_robot"][act], atol=1e-12)
    np.testing.assert_allclose(pairs.gamma_obstacle[act], pr0["gamma_obstacle"][act], atol=1e-12)
    z = z + np.array([0.01, -0.01, 0.05, 0.08, -0.08])
    pl.evaluate(z, u, 0)                                       # the proxies placed at the moved state
    rp.update_pairs(geom, rs, z, robot, obst, poses, st.closest_points, pairs)
    W = [pl.evaluate(z, u, 0, update_proxies=False)["W_px"]]
    moved = 0.0
    for _ in range(3):
        n_c, capped_c = pl.flow_proxies(z, 2e-3)
        n_r, capped_r = rp.flow_pairs(geom, rs, z, robot, obst, poses, st.closest_points, pairs, 2e-3)
        pr = pl.pairs()
        assert (n_c, capped_c) == (n_r, capped_r) and n_c > 0
        # ~450 explicit-Euler sub-steps per call: where a sub-step's descent safeguard decides at
        # round-off (C++ and numpy pow differ in the last ulp) one call ends ~4e-8 rad apart, and a
        # proxy near a link's end (eps = 0.2, gamma ~ -pi/2: ~0.55 m/rad) keeps the difference over
        # the next calls (measured: 9.0e-7 rad, 4.8e-7 m after three calls on the lab's near state).
        # The gammas are held to the points' 1e-6 m through that stretch, the points to 1e-6 m.
        np.testing.assert_allclose(pairs.gamma_robot[act], pr["gamma_robot"][act], rtol=0, atol=2e-6)
        np.testing.assert_allclose(pairs.gamma_obstacle[act], pr["gamma_obstacle"][act], rtol=0, atol=2e-6)
        # the signed power maps a 1e-10 rad difference to ~1e-8 m near a box's face centre (eps = 0.1)
        np.testing.assert_allclose(pairs.p_robot[act], pr["p_robot"][act], atol=1e-6)
        W.append(pl.evaluate(z, u, 0, update_proxies=False)["W_px"])
        moved = max(moved, float(np.abs(pr["gamma_robot"] - pr0["gamma_robot"])[act].max()))
    assert moved > 1e-6                                  # the proxies did flow
    assert np.all(np.diff(W) <= 1e-12 * (1.0 + abs(W[0])))  # and W_px did not increase


def test_paper_local_planner_runs_the_same_algorithm_as_the_reference(plans, am):
    """The C++ run() with the paper's W_px and eq. 10c against the numpy reference's loop on 40
    via points of the lab plan before its closest approach (same closest-point kernel), started
    from the default plan's state there."""
    from parity import run_local_numpy

    p = plans["lab"]
    sc = p.scenario
    _, s = _paper_planner(am, sc, proxy_flow=True, k_post=0.0, settle_max_steps=10, margin=2.0)
    s_close = p.metrics["min_distance_at"]["s"] / 0.95          # the path phase is s in [0, 0.95]
    k0 = max(0, int(np.searchsorted(p.s_via, s_close)) - 30)
    k1 = k0 + 40
    z0 = p.z_at(p.s_via[k0] * 0.95)
    args = (am, am.config, sc.obstacle_shapes2(), sc.obstacle_poses2(), z0, p.u_via[k0:k1],
            p.s_via[k0:k1] - p.s_via[k0], s)
    s1, z1, u1, i1 = run_local(*args)
    s2, z2, u2, i2 = run_local_numpy(*args, proximity="cpp")
    assert i1["proxy_substeps"] == i2["proxy_substeps"] > 0
    n = min(len(s1), len(s2))
    assert n > 20 and abs(len(s1) - len(s2)) <= 2
    assert np.abs(z1[:n // 2] - z2[:n // 2]).max() < 1e-6


def test_paper_local_planner_stalls_on_pillars_as_the_reference_does(am):
    """The paper's W_px lets the target pull the robot into a pillar: every halving of
    the step then penetrates, s stops advancing and run() stops (info['stalled'], status
    iteration_limit, no settling) instead of filling its buffer with copies of one state; the
    numpy reference stops at the same step and state."""
    from parity import run_local_numpy

    pp = plan("pillars", variant="paper")
    assert pp.info["stalled"] and pp.info["status"] == "iteration_limit" and not pp.metrics["reached"]
    sc = pp.scenario
    s = local_settings(am.config, paper_potential=True, proxy_flow=True, k_post=0.0, margin=pp.info["margin_m"])
    args = (am, am.config, sc.obstacle_shapes2(), sc.obstacle_poses2(), pp.z_sys[0], pp.u_via, pp.s_via, s)
    s1, z1, _, i1 = run_local(*args)
    s2, z2, _, i2 = run_local_numpy(*args, proximity="cpp")
    assert i1["stalled"] and i2["stalled"] and i1["status"] == i2["status"] == "iteration_limit"
    assert i1["steps"] == i2["steps"] and i1["settle_steps"] == i2["settle_steps"] == 0
    # 143 steps: the two implementations' rounding drifts apart by ~4e-10 in s (1e-12 held on the
    # planar window scene of before issue 19, which stalled after fewer steps)
    assert len(s1) == len(s2) == i1["steps"] + 1 < 200 and s1[-1] == pytest.approx(s2[-1], abs=1e-8)
    assert s1[-1] < 0.9 and np.abs(z1 - z2).max() < 1e-6


def test_paper_settings_are_validated(am):
    sc = load_scenario("lab")
    with pytest.raises(ValueError, match="proxy_flow"):   # eq. 10c needs the paper's W_px
        _core.PlanarPlanner(am.core, local_settings(am.config, proxy_flow=True), sc.obstacle_shapes2(),
                            sc.obstacle_poses2())
    for key, bad in (("alpha", 0.0), ("proxy_point_step", -1.0), ("proxy_substeps", 0)):
        with pytest.raises(ValueError, match=key):
            _core.PlanarPlanner(am.core, local_settings(am.config, paper_potential=True, **{key: bad}),
                                sc.obstacle_shapes2(), sc.obstacle_poses2())
    assert local_settings(am.config).alpha == am.config["planner"]["alpha"] == 20.0   # Table 2, now read


def test_paper_variant_plans_every_bundled_scene_with_the_paper_settings():
    """plan(variant='paper') is the same planner with the paper's settings: eq. 10c with alpha,
    the paper's W_px, no posture term, fixed d', Euclidean graph search, one route; the plan
    reports what it reverted and, where it reaches the target, the independent metrics are finite."""
    from sqam_tools import variant

    for name in ("lab", "tree"):
        pp = plan(name, variant="paper")
        assert pp.info["variant"] == "paper" and pp.info["reverted"] == variant.KEYS
        assert pp.info["route_tries"] == 1 and not pp.info["straight_approach"]
        assert pp.info["margin_m"] == 0.04 and pp.info["proxy_substeps"] > 0
        assert np.isfinite(pp.metrics["min_distance_m"]) and np.all(np.isfinite(pp.z_sys))
    with pytest.raises(ValueError, match="variant"):
        plan("lab", variant="papr")
    with pytest.raises(ValueError, match="unknown deviation"):
        plan("lab", revert=("margine",))


# ------------------------------------------------------------------- fast paths (issue 19's 2D speed item)
# The planar planner's hot paths are vectorized / cached; each must give the bits of the
# straightforward code it replaced (kept here as the reference), so the plans are unchanged.
def _holders_loop(p, d, feet, extra):
    out = []
    for f in np.asarray(extra, float).reshape(-1, 2):
        off = np.linalg.norm(p + np.clip(np.einsum("ka,ka->k", f - p, d) / np.maximum(
            np.einsum("ka,ka->k", d, d), 1e-300), 0.0, 1.0)[:, None] * d - f, axis=1)
        hold = [int(kk) for kk in np.nonzero(off <= 1e-7)[0] if np.linalg.norm(feet[kk] - f) <= 1e-6]
        out.append(hold[0] if hold else -1)
    return out


def _split_loop(nodes, segs, piece, flags):
    S = np.asarray(segs)
    N = np.asarray(nodes)
    p, q = N[S[:, 0]], N[S[:, 1]]
    k = np.maximum(1, np.ceil(np.linalg.norm(q - p, axis=1) / piece).astype(int))
    out, base, new = [], len(nodes), []
    for e in range(len(S)):
        if k[e] == 1:
            out.append((int(S[e, 0]), int(S[e, 1])))
            continue
        new.append(p[e] + np.arange(1, k[e])[:, None] / k[e] * (q[e] - p[e]))
        chain = [int(S[e, 0]), *range(base, base + k[e] - 1), int(S[e, 1])]
        base += k[e] - 1
        out += list(zip(chain[:-1], chain[1:]))
    if new:
        nodes.extend(np.vstack(new))
    return out, np.repeat(np.asarray(flags, bool), k)


def _shared_edges_loop(cells, sides, ws, tol=1e-9):
    wscale = max(1.0, np.abs(ws).max())
    ps, qs, labels = [np.zeros((0, 2))], [np.zeros((0, 2))], [np.zeros((0, 2), int)]
    for i, poly in enumerate(cells):
        if not len(poly):
            continue
        nxt = np.concatenate((poly[1:], poly[:1]))
        other = np.full(len(poly), -1)
        if sides[i]:
            N = np.array([n for _, n, _ in sides[i]])
            C = np.array([c for _, _, c in sides[i]])
            scale = np.maximum(np.linalg.norm(N, axis=1), 1e-300) * wscale
            on = np.abs(N[:, :1] * poly[:, 0] + N[:, 1:] * poly[:, 1] - C[:, None]) <= (tol * scale)[:, None]
            hit = on & np.concatenate((on[:, 1:], on[:, :1]), axis=1)
            first = np.argmax(hit, axis=0)
            other = np.where(hit[first, np.arange(len(poly))], np.array([o for o, _, _ in sides[i]])[first], -1)
        d = nxt - poly
        keep = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) >= 1e-12
        ps.append(poly[keep])
        qs.append(nxt[keep])
        labels.append(np.c_[np.full(int(keep.sum()), i), other[keep]])
    return np.stack([np.concatenate(ps), np.concatenate(qs)], axis=1), np.concatenate(labels).astype(int)


def _random_scene(rng, n):
    from sqam_tools.geometry import Superquadric
    from sqam_tools.poses import pose2

    shapes = [Superquadric(rng.uniform(0.05, 0.5, 2), [rng.uniform(0.2, 1.5)]) for _ in range(n)]
    poses = [pose2(*rng.uniform(-6.0, 6.0, 2), rng.uniform(-np.pi, np.pi)) for _ in range(n)]
    return shapes, np.array(poses)


def test_voronoi_fast_paths_match_the_loops(plans, monkeypatch):
    """Cell sides, node merging, T-junction splits, pieces, the start / goal attachments' holder
    search and the search graph's cache: the bits of the per-cell / per-point loops and of the
    k-d tree paths they replace, on the bundled diagrams and on larger random scenes."""
    import importlib

    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from sqam_tools import geometry

    V = importlib.import_module("sqam_tools.planner.voronoi")
    rng = np.random.default_rng(7)
    diagrams = [p.path.diagram for p in plans.values()]
    diagrams += [V.build_voronoi(*_random_scene(rng, n), [-7.0, 7.0, -7.0, 7.0], geometry) for n in (12, 40)]
    for d in diagrams:
        walls = [(k, *d.halfplanes[(0, k)]) for k in (-2, -3, -4, -5) if (0, k) in d.halfplanes]
        sides = [[(j, *d.halfplanes[(min(i, j), max(i, j))]) for j in range(len(d.cells)) if j != i] + walls
                 for i in range(len(d.cells))]
        for a, b in zip(V._shared_edges(d.cells, sides, d.workspace), _shared_edges_loop(d.cells, sides, d.workspace)):
            assert a.dtype == b.dtype and np.array_equal(a, b)
        X = np.asarray(d.edges, float).reshape(-1, 2)
        of, nodes = V._merge_points(X, 1e-7)
        pairs = V.cKDTree(X).query_pairs(2e-7, output_type="ndarray")
        pairs = pairs[np.hypot(*(X[pairs[:, 0]] - X[pairs[:, 1]]).T) <= 1e-7]
        k, label = connected_components(coo_matrix((np.ones(len(pairs)), tuple(pairs.T)), shape=(len(X),) * 2))
        first = np.full(k, len(X))
        np.minimum.at(first, label, np.arange(len(X)))
        rank = np.empty(k, int)
        rank[np.argsort(first)] = np.arange(k)
        assert np.array_equal(of, rank[label]) and np.array_equal(np.array(nodes), X[np.sort(first)])
        for border in (False, True):
            a = V._graph(d, border)
            monkeypatch.setattr(V, "SPLIT_ALL_PAIRS", -1)  # the k-d tree candidates
            b = V._graph(d, border)
            monkeypatch.undo()
            assert np.array_equal(np.array(a[0]), np.array(b[0])) and a[1] == b[1] and np.array_equal(a[2], b[2])
        nodes, segs, inner = V._graph(d, True)
        n2 = list(nodes)
        for x, y in zip(V._split(nodes, list(segs), 0.1, inner), _split_loop(n2, list(segs), 0.1, inner)):
            assert np.array_equal(np.asarray(x), np.asarray(y))
        assert np.array_equal(np.array(nodes), np.array(n2))
        S = np.asarray(segs)
        N = np.asarray(nodes)
        p, dd = N[S[:, 0]], N[S[:, 1]] - N[S[:, 0]]
        x = rng.uniform(d.workspace[0], d.workspace[1], 2)
        t = np.clip(np.einsum("ka,ka->k", x - p, dd) / np.maximum(np.einsum("ka,ka->k", dd, dd), 1e-300), 0.0, 1.0)
        feet = p + t[:, None] * dd
        extra = np.r_[feet[rng.choice(len(feet), 12)], rng.uniform(-1.0, 1.0, (5, 2))]
        assert V._holders(p, dd, feet, extra) == _holders_loop(p, dd, feet, extra)


def test_search_graph_cache_gives_the_same_paths():
    """plan()'s route attempts share the search graph (voronoi.PathSearch `graphs`): the same
    path as a fresh search, for both attachment options and a repair disc."""
    import importlib

    P = importlib.import_module("sqam_tools.planner.plan")
    V = importlib.import_module("sqam_tools.planner.voronoi")
    p = plan("corners", compute_metrics=False)
    d, cfg = p.path.diagram, st.AerialManipulator(str(p.scenario.robot)).config
    start, goal = p.path.points[0], p.scenario.target[:2]
    graphs = {}
    for opts in ({}, {"attach_reach": 0.0}, {"avoid": [(*p.path.points[len(p.path.points) // 2], 0.6)]}):
        cost = P.body_path_cost(cfg, p.obstacle_shapes, p.obstacle_poses, **opts)
        a, b = V.shortest_path(d, start, goal, cost, graphs=graphs), V.shortest_path(d, start, goal, cost)
        assert np.array_equal(a.points, b.points) and a.length == b.length
    assert list(graphs) == [0.1]


def test_planner_fast_kernels_match_the_per_point_code(plans):
    """The route cost's clearance / inside tests (all obstacles at once, in blocks of points),
    the approach check's body poses and the end-effector poses: the bits of the code they replace."""
    import importlib

    from sqam_tools.geometry import Superquadric

    P = importlib.import_module("sqam_tools.planner.plan")
    rng = np.random.default_rng(3)
    for p in plans.values():
        cfg = st.AerialManipulator(str(p.scenario.robot)).config
        sh, po = p.obstacle_shapes, p.obstacle_poses
        cost = P.body_path_cost(cfg, sh, po, avoid=[(0.5, 0.5, 0.6)])
        ws = p.scenario.workspace
        pts = np.c_[rng.uniform(ws[0], ws[1], 3000), rng.uniform(ws[2], ws[3], 3000)]
        pts[:50] = np.resize(po[:, :2, 2], (50, 2)) + rng.normal(0.0, 0.05, (50, 2))  # inside some
        r_body, ref, ins = P.footprint_radius(cfg), np.full(len(pts), np.inf), np.zeros(len(pts), bool)
        for s, T in zip(sh, po):
            b = metrics.boundary(s, 32) @ T[:2, :2].T + T[:2, 2]
            sq = Superquadric(s[:2], [s[2]])
            lb = np.linalg.norm(pts - T[:2, 2], axis=1) - np.hypot(s[0], s[1])
            near = lb < r_body
            ref = np.minimum(ref, np.where(near, np.inf, lb))
            dd = np.sqrt(((pts[near, None, :] - b[None]) ** 2).sum(-1).min(axis=1))
            inner = lb[near] < 0.0
            if inner.any():
                dd[inner] = np.where(sq.F(pts[near][inner], T) < 0.0, -1.0, dd[inner])
            ref[near] = np.minimum(ref[near], dd)
            if (lb < 0.0).any():
                ins[lb < 0.0] |= sq.F(pts[lb < 0.0], T) < 0.0
        inside = np.hypot(pts[:, 0] - 0.5, pts[:, 1] - 0.5) < 0.6
        ref[inside] = np.minimum(ref[inside], 0.5 * r_body)
        assert np.array_equal(cost.clearance(pts), ref) and np.array_equal(cost.inside(pts), ins) and ins.any()
        z = p.z_sys
        Z = P.body_poses_for_eef(cfg, pts[:40], p.scenario.target[2], z[-1, 3], z[-1, 4])
        Zr = np.array([P.body_pose_for_eef(cfg, [x, y, p.scenario.target[2]], z[-1, 3], z[-1, 4]) for x, y in pts[:40]])
        assert np.array_equal(Z, Zr)
        g = PlanarKinematics.from_config(cfg)
        Pz = g.sq_poses_many(z)
        assert np.array_equal(g.eef_many(z), np.c_[Pz[:, 7, :2, 2] + 0.5 * g.lengths[1] * Pz[:, 7, :2, 0],
                                                  z[:, 2] + z[:, 3] + z[:, 4]])


def test_path_search_interior_mask_matches_its_segments():
    """PathSearch's `interior` mask (the pieces the goal may join: not on the workspace border,
    not inner) is the mask of its own segment list after the start joined the graph, for starts
    that join one segment (the split pops it from the middle of the list) and several."""
    import importlib

    P = importlib.import_module("sqam_tools.planner.plan")
    V = importlib.import_module("sqam_tools.planner.voronoi")
    p = plan("pillars", compute_metrics=False)
    d, cfg = p.path.diagram, st.AerialManipulator(str(p.scenario.robot)).config
    rng = np.random.default_rng(5)
    ws = d.workspace
    single = 0
    for opts in ({}, {"attach_reach": 0.0}):
        cost = P.body_path_cost(cfg, p.obstacle_shapes, p.obstacle_poses, **opts)
        g = V._search_graph(d, cost.piece)
        n_pieces = len(g[1])
        inner_set = g[6]
        for _ in range(40):
            x = rng.uniform([ws[0], ws[2]], [ws[1], ws[3]])  # workspace [xmin, xmax, ymin, ymax]
            try:
                ps = V.PathSearch(d, x, cost, graphs={cost.piece: g})
            except ValueError:
                continue  # inside an obstacle / no free connector
            single += len(ps.segs) == n_pieces + 2
            Pn = np.asarray(ps.nodes)
            S = np.array(ps.segs)
            want = ~V._on_border(Pn, S[:, 0], S[:, 1], ws) & ~np.array([sg in inner_set for sg in ps.segs])
            assert np.array_equal(ps.interior, want)
    assert single > 0  # the one-segment join was exercised
