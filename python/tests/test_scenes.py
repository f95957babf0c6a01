"""The seeded scene generator: deterministic, valid, obstacles disjoint (independent check), and
its YAML round trip."""
import numpy as np
import pytest

from sqam_tools import closest_points, scenes
from sqam_tools.scenario import load_scenario


def _same(a, b):
    assert scenes.scenario_dict(a) == scenes.scenario_dict(b)


@pytest.fixture(scope="module")
def valid():
    """One planner-validated scene per family."""
    return {k: scenes.generate(k, 11) for k in scenes.KINDS}


@pytest.mark.parametrize("kind", scenes.KINDS)
def test_deterministic(kind, valid):
    if kind == "forest":  # the validated path (redraws included) once
        _same(valid[kind], scenes.generate(kind, 11))
    a = scenes.generate(kind, 12, validate=False)
    _same(a, scenes.generate(kind, 12, validate=False))
    assert scenes.scenario_dict(a) != scenes.scenario_dict(scenes.generate(kind, 13, validate=False))


@pytest.mark.parametrize("kind", scenes.KINDS)
def test_valid_and_disjoint(kind, valid):
    a = valid[kind]
    obs = a.obstacles
    # independent check: closest_points between every pair of obstacle SQs (3D), not the
    # generator's bounding circles
    for i in range(len(obs)):
        for j in range(i + 1, len(obs)):
            d = closest_points(obs[i].sq3(), obs[i].pose3(), obs[j].sq3(), obs[j].pose3()).distance
            assert d > 0.0, (kind, obs[i].name, obs[j].name, d)
    # start and target end-effector position outside every obstacle (inside-outside function)
    for o in obs:
        assert o.sq2().F(a.target[:2], o.pose2()) > 0.0
        assert o.sq2().F(a.start[:2], o.pose2()) > 0.0
    dist = np.linalg.norm(a.target[:2] - a.start[:2])
    assert 4.0 < dist < 6.0
    assert a.ring is not None and np.allclose(a.ring.center[:2], a.target[:2])


def test_families_differ():
    counts = {k: len(scenes.generate(k, 3, validate=False).obstacles) for k in scenes.KINDS}
    assert 5 <= counts["cluttered"] <= 8      # 4-7 + the stand
    assert counts["forest"] >= 10             # two rows of trunks and crates
    names = [o.name for o in scenes.generate("narrow_gap", 3, validate=False).obstacles]
    assert "wall_0" in names and "wall_1" in names


def test_disturbance_keeps_geometry(tmp_path, valid):
    a = valid["stand"]
    b = scenes.generate("stand", 11, disturbance=True)
    da, db = scenes.scenario_dict(a), scenes.scenario_dict(b)
    assert "simulation" not in da
    sim = db.pop("simulation")
    assert da == db
    g = np.asarray(sim["gust"]["peak"])
    assert 1.0 <= np.linalg.norm(g) <= 2.0 + 1e-9
    line = a.target[:2] - a.start[:2]
    assert abs(g[:2] @ line) < 1e-3 * np.linalg.norm(line)   # a side gust
    assert b.simulation.measurement_delay == pytest.approx(0.01)
    p = tmp_path / "s.yaml"
    scenes.to_yaml(b, p)
    _same(load_scenario(p), b)


def test_validation_names_the_argument():
    with pytest.raises(ValueError, match="kind = 'maze'"):
        scenes.generate("maze", 1)
    with pytest.raises(ValueError, match="seed = -1"):
        scenes.generate("forest", -1)
    with pytest.raises(ValueError, match="gap = 0"):
        scenes.generate("forest", 1, gap=0)


def test_flight_envelope_covers_every_disturbance_draw():
    """FLIGHT_ENVELOPE (what a generated scene must be flyable under) is the largest gust and
    wind of the disturbance draws and of the generated campaign's ranges."""
    from sqam_tools.sweep import campaign_envelope, default_ranges_path, load_ranges

    env = scenes.FLIGHT_ENVELOPE
    assert campaign_envelope(load_ranges(default_ranges_path("generated"))) == env
    for seed in range(40):
        sim = scenes.generate_dict(scenes.KINDS[seed % 4], seed, disturbance=True, validate=False)["simulation"]
        assert np.linalg.norm(sim["gust"]["peak"]) <= env["gust_peak"] + 1e-9
        assert np.linalg.norm(sim["wind"]) <= np.linalg.norm(env["wind_force"]) + 1e-9


def test_a_passage_narrower_than_robot_and_standoff_is_redrawn():
    """forest 2102's first draw leaves a trunk and a crate of its rows closer than the robot plus
    the robust standoff on both sides: the pre-flight check finds it blocked (an independent 2D
    closest-point distance confirms the passage is that narrow), so the generator redraws; the
    scene it returns is flyable under the same envelope."""
    from sqam_tools import mission

    first = scenes.generate_dict("forest", 2102, validate=False)
    pre = mission.preflight(first, envelope=scenes.FLIGHT_ENVELOPE, thrust=False)
    assert not pre.flyable and pre.barrier.blocked
    sc = load_scenario(first)
    (_, j), (_, k) = pre.barrier.blocked_pairs   # the obstacles squeezing the robot from both sides
    a, b = sc.obstacles[j], sc.obstacles[k]
    gap = closest_points(a.sq2(), a.pose2(), b.sq2(), b.pose2()).distance
    # the rotor discs span 2 (L cos 30 deg + r) = 0.71 m across the hexagon's flats
    assert 0.0 < gap < 0.71 + 2 * pre.barrier.standoff_m, (a.name, b.name, gap)
    kept = scenes.generate_dict("forest", 2102)
    assert kept["obstacles"] != first["obstacles"]
    assert mission.preflight(kept, envelope=scenes.FLIGHT_ENVELOPE, thrust=False).flyable
