"""Scenes as people model them (issue 19): no obstacle, one obstacle, unions of touching SQs,
obstacles above / below the flight level, YAML numbers without a dot (docs/planner.md)."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

import sqam_tools as st
from sqam_tools import geometry
from sqam_tools.config import load_config, parse_yaml
from sqam_tools.mission import clearance_history
from sqam_tools.planner import plan
from sqam_tools.planner.flight_level import FlightLevel, band_scale, planar_obstacles, robot_band, section_scale
from sqam_tools.planner.voronoi import TOUCH_TOLERANCE, build_voronoi
from sqam_tools.scenario import config_dir, load_scenario

UNION_SCENES = ["table", "shelf", "window"]


def _raw(name):
    raw = yaml.safe_load((config_dir() / "scenarios" / f"{name}.yaml").read_text())
    if name == "window":
        # The bundled window is a 3D scene (the arm reaches the ring through the opening; the
        # planar planner cannot: test_planner3d.py). The union and wall tests here fly its wall
        # with the planar planner to a target behind it, reached round the wall's end.
        raw.update(planner="2d", target=[0.55, 0.0, float(np.pi)], ring=None)
    return raw


def _box(name, a, pos, eps=(0.1, 0.1), yaw=0.0):
    return {"name": name, "a": list(map(float, a)), "eps": list(eps), "position": list(map(float, pos)), "yaw": yaw}


def _scene(obstacles, start=(-1.4, -0.6, 0.0, 0.0, 0.0), target=(0.6, 0.3, 0.0), ws=(-2.0, 1.6, -1.6, 1.6)):
    return {"name": "gen", "workspace": list(ws), "altitude": 1.0, "obstacles": obstacles,
            "start": list(start), "target": list(target)}


def _check_3d(p):
    """Independent 3D check of a plan: closest_points between the robot's eight 3D SQs at the
    planned (q, theta) of eq. 11 and every obstacle SQ of the scenario (in the plane or not)."""
    am = st.AerialManipulator(str(p.scenario.robot))
    t = np.linspace(0.0, p.duration, 200)
    q, th = p.targets(t)
    obstacles = [(o.sq3(), o.pose3()) for o in p.scenario.obstacles]
    _, dist, _ = clearance_history(am, {"q": q, "theta": th}, obstacles, every=1)
    return float(dist.min()) if len(dist) else np.inf


# ------------------------------------------------------------------------------ YAML numbers
def test_yaml_reads_exponent_numbers_without_a_dot_and_keeps_quoted_strings():
    d = parse_yaml("a: [1e308, 1e-3, -2E+5, 1.5e3, 7, 1_0e2]\nb: '1e3'\nc: 3e\n")
    assert d["a"] == [1e308, 1e-3, -2e5, 1500.0, 7, 1000.0]
    assert all(isinstance(v, float) for v in d["a"][:4])
    assert d["b"] == "1e3" and d["c"] == "3e"


def test_scenario_and_config_files_accept_exponent_numbers(tmp_path):
    raw = _raw("lab")
    text = yaml.safe_dump(raw).replace("altitude: 1.0", "altitude: 1e0").replace("duration: 30.0", "duration: 3e1")
    assert "altitude: 1e0" in text and "duration: 3e1" in text
    (tmp_path / "s.yaml").write_text(text)
    sc = load_scenario(tmp_path / "s.yaml")
    assert sc.altitude == 1.0 and sc.duration == 30.0
    cfg_text = (config_dir() / "am.yaml").read_text().replace("gimbal_cos_min: 1.0e-3", "gimbal_cos_min: 1e-3")
    assert "gimbal_cos_min: 1e-3" in cfg_text
    (tmp_path / "am.yaml").write_text(cfg_text)
    assert load_config(tmp_path / "am.yaml")["vehicle"]["gimbal_cos_min"] == 1e-3


@pytest.mark.parametrize("text, message", [
    ("altitude: 1e400", "altitude = inf must be finite"),
    ("altitude: .nan", "altitude = nan must be finite"),
    ("altitude: '1e3'", "altitude = '1e3' must be a number"),
])
def test_non_finite_or_quoted_numbers_are_rejected_naming_field_and_value(tmp_path, text, message):
    body = yaml.safe_dump(_raw("lab")).replace("altitude: 1.0", text)
    (tmp_path / "s.yaml").write_text(body)
    with pytest.raises(ValueError, match="s.yaml: " + message.replace(".", r"\.")):
        load_scenario(tmp_path / "s.yaml")


def test_config_rejects_non_finite_exponent_number(tmp_path):
    cfg_text = (config_dir() / "am.yaml").read_text().replace("mass: 3.5", "mass: 1e999")
    (tmp_path / "am.yaml").write_text(cfg_text)
    with pytest.raises(ValueError, match=r"vehicle\.mass = inf must be finite"):
        load_config(tmp_path / "am.yaml")


# ------------------------------------------------------------------------------ simple scenes
def test_scene_without_obstacles_plans_a_straight_line_to_the_target():
    eef0 = np.asarray(st.AerialManipulator().planar_eef(np.array([-1.4, -0.6, 0.0, 0.0, 0.0])))[:2]
    goal = np.array([0.6, 0.3])
    d = goal - eef0
    heading = float(np.arctan2(d[1], d[0]))  # along the line: the straight approach is on it too
    p = plan(_scene([], target=(*goal, heading)))
    assert p.metrics["reached"]
    pts = p.path.points
    assert len(pts) == 2
    assert np.allclose(pts[0], eef0) and np.allclose(pts[-1], goal)
    # the end-effector stays near the straight line from its start to the target
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    off = np.abs((p.eef[:, :2] - eef0) @ n)
    assert off.max() < 0.05
    assert p.metrics["min_distance_m"] == np.inf


def test_empty_obstacle_list_is_valid_but_not_a_missing_or_wrong_type():
    assert load_scenario(_scene([])).obstacles == ()
    with pytest.raises(ValueError, match=r"obstacles = \{\} must be a list"):
        load_scenario({**_scene([]), "obstacles": {}})


def test_single_obstacle_off_the_straight_line_leaves_it_straight():
    p = plan(_scene([_box("box", [0.3, 0.3, 1.0], [-0.2, 1.0, 1.0])], start=(-1.6, 0.0, 0.0, 0.0, 0.0),
                    target=(1.2, 0.0, 0.0)))
    assert p.metrics["reached"] and p.metrics["min_distance_m"] > 0.3
    assert p.path.length == pytest.approx(np.linalg.norm(p.path.points[-1] - p.path.points[0]))


def test_single_obstacle_between_start_and_target_is_flown_around():
    sc = _scene([_box("box", [0.3, 0.3, 1.0], [0.0, 0.0, 1.0])], start=(-1.6, 0.1, 0.0, 0.0, 0.0),
                target=(1.45, 0.0, 0.0))
    p = plan(sc)
    assert p.metrics["reached"] and p.metrics["min_distance_m"] > 0.0
    # the ring of edges around the lone site: the path keeps the footprint radius off the box
    # except within the arm zone of the target
    box = geometry.Superquadric([0.3, 0.3], [0.1])
    T = p.obstacle_poses[0]
    assert np.all(box.F(p.path.points, T) > 0.0)
    assert _check_3d(p) > 0.0


# ------------------------------------------------------------------------------ unions
def test_touching_obstacles_form_one_group_with_bisectors_only_between_groups():
    shapes = [geometry.Superquadric([0.3, 0.1], [0.1]), geometry.Superquadric([0.1, 0.3], [0.1]),
              geometry.Superquadric([0.2, 0.2], [1.0]), geometry.Superquadric([0.2, 0.2], [1.0])]
    poses = [geometry.pose2(0.0, 0.0, 0.0), geometry.pose2(0.35, 0.15, 0.0),        # overlapping
             geometry.pose2(-1.0, 0.0, 0.0), geometry.pose2(-1.0, 0.4 + 0.5 * TOUCH_TOLERANCE, 0.0)]  # 5 mm apart
    d = build_voronoi(shapes, poses, [-2, 2, -2, 2], geometry)
    assert d.groups == [[0, 1], [2, 3]]
    gid = {k: g for g, mem in enumerate(d.groups) for k in mem}
    assert d.inner.any() and not d.inner.all()
    for (p, q), (i, j), inner in zip(d.edges, d.edge_cells, d.inner):
        assert inner == (j >= 0 and gid[i] == gid[j])
        assert (i, j) not in d.proxies and (j, i) not in d.proxies if inner else True
        if j >= 0 and not inner:  # equidistant from the two members' proxies
            pa, pb = d.proxies[(min(i, j), max(i, j))]
            x = 0.5 * (p + q)
            assert abs(np.linalg.norm(x - pa) - np.linalg.norm(x - pb)) < 1e-9


@pytest.fixture(scope="module")
def union_plans():
    return {n: plan(_raw(n)) for n in UNION_SCENES}


@pytest.mark.parametrize("name", UNION_SCENES)
def test_bundled_union_scenes_plan_reach_and_keep_3d_clearance(union_plans, name):
    p = union_plans[name]
    assert p.metrics["reached"], name
    assert p.metrics["min_distance_m"] > 0.0
    assert _check_3d(p) > 0.0
    assert any(len(g) > 1 for g in p.info["groups"]), p.info["groups"]  # a real union in the plane


def test_table_top_and_legs_are_below_the_band_and_the_shelf_boards_outside_it(union_plans):
    assert set(union_plans["table"].info["obstacles_out_of_plane"]) == {"slab", "leg_1", "leg_2", "leg_3", "leg_4"}
    assert set(union_plans["shelf"].info["obstacles_out_of_plane"]) == {"board_low", "board_middle", "board_top"}
    assert union_plans["window"].info["obstacles_out_of_plane"] == ()
    assert ("post_left", "post_right", "sill", "lintel") in union_plans["window"].info["groups"]


def test_start_inside_a_union_names_the_member_and_its_group():
    raw = _raw("window")
    raw["start"] = [0.0, -0.5, 0.0, 0.0, 0.0]  # inside post_left
    with pytest.raises(ValueError, match=r"start .* penetrates obstacle 'post_left' \(one obstacle with 'post_right', "
                                         r"'sill', 'lintel'\)"):
        plan(raw)


def test_target_inside_a_union_member_is_rejected_naming_it():
    raw = _raw("shelf")
    raw["target"] = [0.99, 0.3, 0.0]  # inside the back panel
    with pytest.raises(ValueError, match=r"target .* inside obstacle 'back_panel' \(one obstacle with 'upright_left', "
                                         r"'upright_right'\)"):
        plan(raw)


def _cluster_scene(rng):
    """A seeded scene of 2-3 clusters of 2-3 boxes / cylinders that touch or overlap."""
    obstacles = []
    centres = [np.array([-0.4, 0.9]), np.array([-0.4, -1.0]), np.array([0.5, 1.0])]
    for c, centre in enumerate(centres[: rng.integers(2, 4)]):
        p = centre + rng.uniform(-0.1, 0.1, 2)
        a_prev = None
        for k in range(rng.integers(2, 4)):
            a = np.r_[rng.uniform(0.08, 0.22, 2), rng.uniform(0.4, 1.0)]
            eps = [0.1, float(rng.choice([0.1, 1.0]))]
            if a_prev is not None:  # next member along x, overlapping by 0..3 cm
                p = p + np.array([a_prev[0] + a[0] - rng.uniform(0.0, 0.03), rng.uniform(-0.05, 0.05)])
            obstacles.append(_box(f"c{c}_{k}", a, [p[0], p[1], a[2]], eps))
            a_prev = a
    return _scene(obstacles, start=(-1.5, 0.0, 0.0, 0.0, 0.0), target=(0.9, -0.2, 0.0))


@pytest.mark.parametrize("seed", range(6))
def test_generated_scenes_of_touching_sqs_plan_and_keep_3d_clearance(seed):
    p = plan(_cluster_scene(np.random.default_rng(seed)))
    assert any(len(g) > 1 for g in p.info["groups"])
    assert p.metrics["reached"], seed
    assert p.metrics["min_distance_m"] > 0.0
    assert _check_3d(p) > 0.0


# ------------------------------------------------------------------------------ flight level
def test_section_of_a_3d_sq_at_a_height_matches_dense_sampling(rng):
    """The 2D SQ (s a1, s a2, eps2) against the inside test of the 3D SQ (C++ eq. 3 kernel) on a
    dense grid in the plane z = const: they agree everywhere except within a thin band along
    the boundary (grid resolution)."""
    for _ in range(40):
        a = rng.uniform(0.1, 1.0, 3)
        eps = rng.uniform(0.1, 2.0, 2)
        sq3 = geometry.Superquadric(a, eps)
        z = rng.uniform(-0.98, 0.98) * a[2]
        s = float(section_scale(a[2], eps[0], z))
        g = np.stack(np.meshgrid(np.linspace(-1.05 * a[0], 1.05 * a[0], 161),
                                 np.linspace(-1.05 * a[1], 1.05 * a[1], 161)), -1).reshape(-1, 2)
        inside3 = sq3.F(np.c_[g, np.full(len(g), z)]) < 0.0
        if s * min(a[:2]) < 1e-3:
            assert inside3.mean() < 1e-3
            continue
        sq2 = geometry.Superquadric(s * a[:2], [eps[1]])
        inside2 = sq2.F(g) < 0.0
        near = np.abs(sq2.F(g)) < 0.05 * (1 + 1 / eps[1])  # boundary band of the grid
        assert np.array_equal(inside2[~near], inside3[~near]), (a, eps, z)
        assert inside3.sum() > 0 and inside2.sum() > 0


def test_band_scale_is_the_largest_section_inside_the_band(rng):
    for _ in range(100):
        a3, e1 = rng.uniform(0.1, 1.0), rng.uniform(0.1, 2.0)
        zc = rng.uniform(-2.0, 2.0)
        lo = rng.uniform(-1.0, 0.5)
        hi = lo + rng.uniform(0.05, 1.0)
        zs = np.linspace(lo, hi, 2001)
        dense = section_scale(a3, e1, zs - zc).max()
        assert abs(float(band_scale(a3, e1, zc, lo, hi)) - dense) <= 2e-3 + 1e-9


def test_robot_band_contains_every_robot_sq_at_hover_with_tilt():
    """Dense surface points of the eight 3D robot SQs, for the vehicle tilted by up to the
    allowance in roll and pitch, stay inside the band."""
    am = st.AerialManipulator()
    lvl = FlightLevel(clearance=0.0, rise=0.0)
    lo, hi = robot_band(am, 1.0, lvl)
    from sqam_tools.mission import sq_surface_points

    zmin, zmax = np.inf, -np.inf
    for roll in (-lvl.tilt, 0.0, lvl.tilt):
        for pitch in (-lvl.tilt, 0.0, lvl.tilt):
            poses = am.body_poses(np.array([0.0, 0.0, 1.0, roll, pitch, 0.3]), np.zeros(3))
            for sq, T in zip(am.robot_superquadrics(), poses):
                P = sq_surface_points(sq.a, sq.eps, 13, 24) @ T[:3, :3].T + T[:3, 3]
                zmin, zmax = min(zmin, P[:, 2].min()), max(zmax, P[:, 2].max())
    assert lo <= zmin and zmax <= hi
    assert hi - lo < 0.6  # and it is not vacuous: ~0.2 m of robot plus the tilt allowance


def test_obstacles_above_or_below_the_band_are_not_in_the_plane_and_crossing_ones_are_sections():
    am = st.AerialManipulator()
    raw = _scene([_box("beam_above", [0.2, 1.0, 0.1], [0.0, 0.0, 2.0]),
                  _box("low_box", [0.3, 0.3, 0.2], [0.0, -1.0, 0.2]),
                  _box("cone_top", [0.3, 0.3, 0.5], [0.0, 1.0, 0.3], eps=(1.0, 1.0))])
    sc = load_scenario(raw)
    po = planar_obstacles(sc, am)
    lo, hi = po.band
    assert lo > 0.4 and hi < 1.9
    assert po.dropped == ("beam_above", "low_box")
    assert po.names == ("cone_top",)
    s = float(po.scale[0])  # the ellipsoid's largest section in the band: at its lower end
    assert s == pytest.approx(np.sqrt(1 - ((lo - 0.3) / 0.5) ** 2))
    assert po.shapes[0][:2] == pytest.approx([0.3 * s, 0.3 * s])
    # the beam the old centre-section planner saw as a 2 m wall across the plane is gone: the
    # straight line is the path
    p = plan({**raw, "obstacles": raw["obstacles"][:1]})
    assert len(p.path.points) == 2 and p.metrics["reached"]


def _path_min_F(p):
    """Smallest inside-outside value of the planar obstacles along the global path (dense)."""
    pts = p.path.points
    dense = np.vstack([a + np.linspace(0.0, 1.0, 50)[:, None] * (b - a) for a, b in zip(pts[:-1], pts[1:])])
    return min(float(geometry.Superquadric(sh[:2], [sh[2]]).F(dense, T).min())
               for sh, T in zip(p.obstacle_shapes, p.obstacle_poses))


def test_start_behind_a_wall_joins_the_graph_without_crossing_it(monkeypatch):
    """The window scene without its column: the start's nearest edge is the bisector between
    the wall and the ring stand, behind the wall; its straight connector would cross the wall
    (checked: with every connector declared free and the start joined to its nearest edge only,
    attach_reach = 0, the path does), so the start joins the graph at the nearest free
    connectors instead."""
    raw = _raw("window")
    raw["obstacles"] = [o for o in raw["obstacles"] if o["name"] != "column"]
    p = plan(raw)
    assert _path_min_F(p) > 0.0
    assert p.metrics["reached"] and p.metrics["min_distance_m"] > 0.0
    from sqam_tools.planner import voronoi

    monkeypatch.setattr(voronoi, "_connector_check", lambda cost, step=0.02: (lambda x, foot: True))
    assert _path_min_F(plan(raw, compute_metrics=False, global_options={"attach_reach": 0.0})) < 0.0


def test_target_midway_between_two_edges_joins_both(union_plans):
    """shelf: the target is midway between the two edges of the shelf's opening; the route does
    not detour round the workspace border (< 1.5 x the straight distance) and stays outside
    every obstacle."""
    p = union_plans["shelf"]
    assert _path_min_F(p) > 0.0
    assert p.path.length < 1.5 * np.linalg.norm(p.path.points[-1] - p.path.points[0])
