"""3D whole-body planning (issue 19; docs/planner.md "3D whole-body planning"): the 3D local
planner's kinematics and potential, the window reach, over a low wall and under a beam, prismatic
scenes against the planar planner, the timing and the mission on 3D plans.

Collision-freedom is checked independently of the planner's closest-point proxies: dense points
on the surfaces of the robot's eight 3D SQs (eq. 4 samples through the C++ pose of each SQ) must
lie outside every obstacle SQ of the scene (inside test F >= 0, eq. 3), and the C++ set_clearance
distance (the mission's independent check) must be positive."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import sqam_tools as st
from sqam_tools.mission import clearance_history
from sqam_tools.planner import plan
from sqam_tools.planner.plan3d import attracting_poses_3d, is_prismatic, target_height
from sqam_tools.planner.whole_body import Chain, WholeBodyPotential, xi_of
from sqam_tools import timing as tm
from sqam_tools.scenario import load_scenario, scenario_dict
from sqam_tools.timing import WholeBodyPath

SCENES_3D = ("window", "hurdle", "beam")
FOOTPRINT = 0.278 + 0.1143  # rotor distance + disc radius [m]


def _surface_points(sq, n: int = 24) -> np.ndarray:
    g1, g2 = np.meshgrid(np.linspace(-np.pi / 2, np.pi / 2, n // 2), np.linspace(-np.pi, np.pi, n))
    return np.asarray(sq.surface(np.c_[g1.ravel(), g2.ravel()]), float)


def _independent_min_F(p, n_t: int = 240) -> float:
    """min over n_t targets (eq. 11 of the plan) of F_obstacle at dense surface points of every robot SQ."""
    am = st.AerialManipulator(str(p.scenario.robot))
    robot = am.robot_superquadrics()
    pts = [_surface_points(sq) for sq in robot]
    q, th = p.targets(np.linspace(0.0, p.duration, n_t))
    worst = np.inf
    obst = [(o.sq3(), o.pose3()) for o in p.scenario.obstacles]
    for k in range(n_t):
        P = np.asarray(am.body_poses(q[k], th[k]), float)
        W = np.vstack([pp @ T[:3, :3].T + T[:3, 3] for pp, T in zip(pts, P)])
        for sq, T in obst:
            worst = min(worst, float(sq.F(W, T).min()))
    return worst


def _clearance(p, n_t: int = 400) -> float:
    """The mission's independent 3D check (C++ set_clearance) along the plan's eq. 11 targets."""
    am = st.AerialManipulator(str(p.scenario.robot))
    q, th = p.targets(np.linspace(0.0, p.duration, n_t))
    obstacles = [(o.sq3(), o.pose3()) for o in p.scenario.obstacles]
    _, dist, _ = clearance_history(am, {"q": q, "theta": th}, obstacles, every=1)
    return float(dist.min()) if len(dist) else np.inf


def _eef3(p) -> np.ndarray:
    am = st.AerialManipulator(str(p.scenario.robot))
    xi = p.whole_body()
    return np.array([am.eef_pose(x[:6], x[6:])[:3, 3] for x in xi])


@pytest.fixture(scope="module")
def plans3d():
    return {n: plan(n, planner="3d") for n in SCENES_3D}


# ------------------------------------------------------------------ kinematics and potential
def test_chain_matches_the_cpp_model_and_its_jacobians_are_exact():
    am = st.AerialManipulator()
    ch = Chain(am.config)
    rng = np.random.default_rng(3)
    for _ in range(20):
        z = rng.uniform(-1.0, 1.0, 7)
        z[2] += 1.2
        q, th = xi_of(z)
        assert np.allclose(ch.eef(z)[:3], am.eef_pose(q, th)[:3, 3], atol=1e-12)
        P = np.asarray(am.body_poses(q, th), float)
        for i, frame in ((2, 0), (6, 1), (7, 2)):
            r = rng.normal(size=3) * 0.02

            def point(zz, i=i, r=r):
                qq, tt = xi_of(zz)
                T = np.asarray(am.body_poses(qq, tt), float)[i]
                return T[:3, 3] + T[:3, :3] @ r

            J = ch.point_jacobians(z, (P[i, :3, 3] + P[i, :3, :3] @ r)[None], np.array([frame]))[0]
            Jn = np.array([(point(z + 1e-6 * e) - point(z - 1e-6 * e)) / 2e-6 for e in np.eye(7)]).T
            assert np.abs(J - Jn).max() < 1e-8
        Je = ch.eef_jacobian(z)
        Jn = np.array([(ch.eef(z + 1e-6 * e) - ch.eef(z - 1e-6 * e)) / 2e-6 for e in np.eye(7)]).T
        assert np.abs(Je - Jn).max() < 1e-8


def test_frozen_proxy_gradient_is_the_gradient_of_w_with_resolved_proxies():
    """Envelope theorem (as in 2D): d_z W with frozen proxies equals the finite difference of W
    with the proxies re-solved, near a wall inside the margin band."""
    sc = load_scenario("window")
    am = st.AerialManipulator(str(sc.robot))
    from sqam_tools.planner.local import local_settings

    s = local_settings(am.config, margin=0.1, d0=0.02)  # a smooth stiffness: finite differences resolve it
    pot = WholeBodyPotential(am, s, [(o.sq3(), o.pose3()) for o in sc.obstacles])
    z = np.array([-0.50, 0.05, 1.22, 0.1, -0.1, 0.05, 0.1])
    u = np.array([0.10, 0.0, 1.08, 0.0])
    _, g, _, _, dmin = pot.evaluate(z, u, pot.proxies(z))
    assert 0.0 < dmin < s.margin  # inside the margin band: W_px is active
    gn = np.zeros(7)
    for c in range(7):
        e = np.zeros(7)
        e[c] = 1e-6
        Wp = pot.evaluate(z + e, u, pot.proxies(z + e), 0)[0]
        Wm = pot.evaluate(z - e, u, pot.proxies(z - e), 0)[0]
        gn[c] = (Wp - Wm) / 2e-6
    assert np.allclose(g, gn, rtol=1e-4, atol=1e-4 * np.abs(g).max())


def test_via_points_hold_the_heading_across_vertical_segments():
    pts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.4], [1.0, 0.0, 1.4], [1.0, 1.0, 1.4], [1.0, 1.0, 1.1]])
    u, s = attracting_poses_3d(pts, np.array([0.0, 0.0, 1.0, 0.0]), np.array([1.0, 1.0, 1.1, np.pi / 2]), 0.4)
    assert np.all(np.diff(s) > 0) and s[0] == 0.0 and s[-1] == 1.0
    assert np.allclose(u[0], [0, 0, 1.0, 0]) and np.allclose(u[-1], [1, 1, 1.1, np.pi / 2])
    rising = (u[:, 0] < 1e-9) & (u[:, 2] < 1.4 - 1e-9)
    assert np.allclose(u[rising, 3], 0.0)  # the start's vertical segment keeps the start heading
    assert np.all(np.isfinite(u))


# ------------------------------------------------------------------------ the bundled 3D scenes
@pytest.mark.parametrize("name", SCENES_3D)
def test_3d_scenes_plan_reach_and_are_collision_free_by_an_independent_check(plans3d, name):
    p = plans3d[name]
    assert p.planner == "3d" and p.info["status"] == "solved"
    assert p.metrics["reached"], p.metrics
    assert p.metrics["min_distance_m"] > 0.0
    assert _clearance(p) > 0.0
    assert _independent_min_F(p) > 0.0
    # the whole-body samples carry the planned height and theta2 (not the altitude and 0)
    xi = p.whole_body()
    assert np.array_equal(xi[:, 2], p.height) and np.array_equal(xi[:, 7], p.theta2)
    e = _eef3(p)
    assert np.linalg.norm(e[-1] - [*p.scenario.target[:2], target_height(p.scenario, st.load_config(p.scenario.robot))]) < 0.01


def test_window_reach_arm_through_the_opening_vehicle_outside_the_wall(plans3d):
    p = plans3d["window"]
    sc = p.scenario
    wall = [o for o in sc.obstacles if o.name in ("post_left", "post_right", "sill", "lintel")]
    front = min(o.position[0] - o.a[0] for o in wall)
    back = max(o.position[0] + o.a[0] for o in wall)
    opening = 2 * min(o.a[1] for o in wall if o.name == "sill")
    assert opening < 2 * FOOTPRINT   # the opening (0.30 m) is smaller than the vehicle
    q, th = p.targets(np.linspace(0.0, p.duration, 400))
    assert np.max(q[:, 0]) + FOOTPRINT < front  # every propeller disc stays in front of the wall
    e = _eef3(p)
    assert e[-1, 0] > back  # the end-effector ends behind the wall, at the ring
    ring = sc.ring
    assert np.linalg.norm(e[-1] - ring.center) < 0.01
    assert p.info["route_kind"] == "reach"
    # the planar planner cannot do it: in the plane the wall is solid
    with pytest.raises(ValueError, match="out of the arm's reach"):
        plan("window", planner="2d")


def test_hurdle_climbs_over_the_low_wall_and_beam_passes_under(plans3d):
    hurdle, beam = plans3d["hurdle"], plans3d["beam"]
    wall = next(o for o in hurdle.scenario.obstacles if o.name == "low_wall")
    top = wall.position[2] + wall.a[2]
    am = st.AerialManipulator(str(hurdle.scenario.robot))
    # the lowest robot point while above the wall's footprint clears its top
    q, th = hurdle.targets(np.linspace(0.0, hurdle.duration, 600))
    over = np.abs(q[:, 0] - wall.position[0]) < wall.a[0] + 0.05
    assert over.any()
    lows = [np.asarray(am.body_poses(q[k], th[k]))[:, 2, 3].min() for k in np.nonzero(over)[0]]
    assert min(lows) > top
    assert hurdle.height.max() > hurdle.scenario.altitude + 0.2
    b = next(o for o in beam.scenario.obstacles if o.name == "beam")
    bottom = b.position[2] - b.a[2]
    q, th = beam.targets(np.linspace(0.0, beam.duration, 600))
    under = np.abs(q[:, 0] - b.position[0]) < b.a[0] + 0.05
    assert under.any()
    highs = [np.asarray(am.body_poses(q[k], th[k]))[:6, 2, 3].max() for k in np.nonzero(under)[0]]
    assert max(highs) < bottom
    assert beam.height.min() < beam.scenario.altitude - 0.05
    # the planar planner has no route in either (the wall / beam closes the plane)
    for name in ("hurdle", "beam"):
        try:
            p2 = plan(name, planner="2d")
        except ValueError:
            continue
        assert not p2.metrics["reached"] or p2.metrics["min_distance_m"] <= 0.0 or _clearance(p2) <= 0.0


def test_planner_selection_key_auto_and_errors():
    assert load_scenario("window").planner == "3d"
    am = st.AerialManipulator()
    assert not is_prismatic(load_scenario("window"), am)
    assert is_prismatic(load_scenario("pillars"), am)
    assert plan("pillars", planner="auto", compute_metrics=False).planner == "2d"
    with pytest.raises(ValueError, match="planner = 'x' must be one of 2d, 3d, auto"):
        plan("lab", planner="x")
    raw = scenario_dict(load_scenario("window"))
    raw["planner"] = "4d"
    with pytest.raises(ValueError, match=r"planner = '4d' must be one of 2d, 3d, auto"):
        load_scenario(raw)
    raw["planner"] = "3d"
    raw["target_height"] = 1.1
    sc = load_scenario(raw)
    assert sc.target_height == 1.1 and target_height(sc, am.config) == 1.1
    back = load_scenario(scenario_dict(sc))
    assert back.planner == "3d" and back.target_height == 1.1


# --------------------------------------------------------- prismatic scenes: 3D vs the planar plan
def _generated():
    from sqam_tools.scenes import generate

    return [generate(k, s) for k, s in (("cluttered", 11), ("narrow_gap", 12), ("forest", 13), ("stand", 14))]


@pytest.mark.parametrize("source", ["lab", "tree", "pillars", *range(4)])
def test_on_prismatic_scenes_the_3d_path_is_at_least_as_good_as_the_2d_one(source):
    sc = _generated()[source] if isinstance(source, int) else load_scenario(source)
    p2 = plan(sc, planner="2d")
    p3 = plan(sc, planner="3d")
    assert p3.metrics["reached"] or not p2.metrics["reached"]
    c2, c3 = _clearance(p2), _clearance(p3)
    L2 = float(np.linalg.norm(np.diff(_eef3(p2), axis=0), axis=1).sum())
    L3 = float(np.linalg.norm(np.diff(_eef3(p3), axis=0), axis=1).sum())
    assert c3 >= c2 - 1e-3, (c2, c3)          # 3D clearance of both plans, the same independent check
    assert L3 <= 1.02 * L2 + 0.02, (L2, L3)    # 3D end-effector path lengths


# -------------------------------------------------------------------- timing and the mission
def test_timing_of_a_3d_plan_follows_its_height_and_theta2(plans3d):
    p = plans3d["hurdle"]
    lim = tm.TimingLimits.from_config(st.load_config(p.scenario.robot))
    wb = WholeBodyPath.from_plan(p, "cubic", lim)
    xi = wb(np.linspace(0.0, 1.0, 200))
    assert xi[:, 2].max() > p.scenario.altitude + 0.2    # the climb is in the timed path
    assert wb.deviation["position_m"] < 0.02
    lin = WholeBodyPath.from_plan(p, "linear")
    assert np.allclose(lin.xi[:, 2], p.height) and np.allclose(lin.xi[:, 7], p.theta2)
    res = tm.time_path(st.AerialManipulator(str(p.scenario.robot)), wb, lim)
    chk = tm.check(st.AerialManipulator(str(p.scenario.robot)), *tm.sample(wb, res.progress,
                          np.linspace(0.0, res.progress.duration, 400)), lim)
    assert chk["vertical_speed"] <= lim.vertical_speed_max * 1.05


@pytest.mark.parametrize("name", ["window", "hurdle", "beam"])
def test_mission_flies_the_3d_plans(name):
    from sqam_tools.mission import run

    res = run(name, planner="3d")
    s = res.summary
    assert s.safe and s.returned and s.min_distance_m > 0.0, s.to_dict()
    assert s.ring_passed, s.to_dict()
    assert res.plan.planner == "3d"
