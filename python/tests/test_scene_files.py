"""Scene files that include others (issue 21, sqam_tools/scenario.py): the placement of the included
obstacles against an independent transform, nesting, the bundled warehouse (eight rack files) and
every error naming the file chain, the key path and the value."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from sqam_tools.scenario import config_dir, load_scenario

RACK = config_dir() / "scenes" / "rack.yaml"


def _write(path, data):
    path.write_text(yaml.safe_dump(data))
    return path


def _scenario(obstacles, **kw):
    d = {"name": "t", "workspace": [-10, 10, -10, 10], "obstacles": obstacles, "start": [0, 0, 0, 0, 0],
         "target": [1, 0, 0]}
    d.update(kw)
    return d


def _world_corners(o):
    """The 8 corners of an obstacle's bounding box in the world, from its own fields (independent of
    scenario.py's transform)."""
    c, s = math.cos(o.yaw), math.sin(o.yaw)
    pts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                x, y, z = sx * o.a[0], sy * o.a[1], sz * o.a[2]
                pts.append((o.position[0] + c * x - s * y, o.position[1] + s * x + c * y, o.position[2] + z))
    return np.array(pts)


def test_an_include_places_the_files_obstacles_by_yaw_then_position(tmp_path):
    """Each included obstacle's box corners are those of the file's obstacle mapped by the entry's
    transform x -> Rz(yaw) x + p (computed here point by point), names prefixed, order kept."""
    part = _write(tmp_path / "part.yaml", {"obstacles": [
        {"name": "a", "a": [0.3, 0.1, 0.2], "eps": [0.1, 0.1], "position": [1.0, 0.5, 0.2], "yaw": 0.3},
        {"name": "b", "a": [0.1, 0.1, 0.5], "eps": [1.0, 0.5], "position": [-0.4, 0.0, 0.5]}]})
    p, yaw = np.array([2.0, -1.0, 0.1]), 0.7
    sc = load_scenario(_write(tmp_path / "s.yaml", _scenario([
        {"name": "solo", "a": [0.2, 0.2, 0.2], "eps": [1, 1], "position": [5, 5, 0.2]},
        {"include": "part.yaml", "prefix": "p1", "position": p.tolist(), "yaw": yaw},
        {"include": str(part)}])))                       # absolute path, default prefix: stem_index
    names = [o.name for o in sc.obstacles]
    assert names == ["solo", "p1/a", "p1/b", "part_2/a", "part_2/b"]
    ref = load_scenario(_write(tmp_path / "r.yaml", _scenario(yaml.safe_load(part.read_text())["obstacles"])))
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    for got, base in zip(sc.obstacles[1:3], ref.obstacles):
        np.testing.assert_allclose(_world_corners(got), _world_corners(base) @ R.T + p, atol=1e-12)
        assert np.array_equal(got.a, base.a) and np.array_equal(got.eps, base.eps)
    for got, base in zip(sc.obstacles[3:], ref.obstacles):  # no transform: the file's own obstacles
        assert np.array_equal(got.position, base.position) and got.yaw == base.yaw


def test_includes_nest_and_compose(tmp_path):
    """A file including a file: the transforms compose (inner first), the prefixes join."""
    _write(tmp_path / "leaf.yaml", {"obstacles": [{"name": "x", "a": [0.1, 0.2, 0.3], "eps": [0.1, 0.1],
                                                   "position": [1.0, 0.0, 0.0]}]})
    _write(tmp_path / "mid.yaml", {"name": "mid", "obstacles": [{"include": "leaf.yaml", "prefix": "in",
                                                                 "position": [0, 1, 0], "yaw": math.pi / 2}]})
    sc = load_scenario(_write(tmp_path / "s.yaml", _scenario([{"include": "mid.yaml", "prefix": "out",
                                                              "position": [3, 0, 0.5], "yaw": math.pi / 2}])))
    (o,) = sc.obstacles
    assert o.name == "out/in/x"
    # leaf (1, 0, 0) -> mid: Rz(90) -> (0, 1, 0) + (0, 1, 0) = (0, 2, 0) -> out: Rz(90) -> (-2, 0, 0) + (3, 0, 0.5)
    np.testing.assert_allclose(o.position, [1.0, 0.0, 0.5], atol=1e-12)
    assert o.yaw == pytest.approx(math.pi)


def test_the_bundled_warehouse_is_eight_rack_files_and_a_pallet():
    sc = load_scenario(config_dir() / "scenes" / "warehouse.yaml")
    rack = load_scenario(_scenario(yaml.safe_load(RACK.read_text())["obstacles"]))
    assert len(sc.obstacles) == 8 * len(rack.obstacles) + 1
    assert sc.obstacles[-1].name == "pallet"
    # the right row is turned by pi: its racks' own frames mirror the left row's across the aisle
    left = [o for o in sc.obstacles if o.name.startswith("left_0/")]
    right = [o for o in sc.obstacles if o.name.startswith("right_0/")]
    for lo, ro in zip(left, right):
        assert lo.name.split("/")[1] == ro.name.split("/")[1]
        np.testing.assert_allclose(ro.position[1], -lo.position[1], atol=1e-12)
        np.testing.assert_allclose(ro.position[0] - 1.45, -(lo.position[0] - 1.45), atol=1e-12)


@pytest.mark.parametrize("entry, files, match", [
    ({"include": "nope.yaml"}, {}, r"s\.yaml: obstacles\[0\]\.include = 'nope\.yaml' is not a file"),
    ({"include": "p.yaml", "scale": 2}, {"p.yaml": {"obstacles": []}}, r"obstacles\[0\]\.scale = 2 is not a known key"),
    ({"include": "p.yaml", "yaw": "x"}, {"p.yaml": {"obstacles": []}}, r"obstacles\[0\]\.yaw = 'x' must be a number"),
    ({"include": "p.yaml"}, {"p.yaml": {"name": "p"}}, r"obstacles\[0\]\.include p\.yaml: <top> = \['name'\] must be a mapping with an 'obstacles' list"),
    ({"include": "p.yaml"}, {"p.yaml": {"obstacles": [{"a": [-1, 1, 1], "eps": [1, 1], "position": [0, 0, 0]}]}},
     r"s\.yaml: obstacles\[0\]\.include p\.yaml: obstacles\[0\]\.a\[0\] = -1 must be > 0"),
    ({"include": "p.yaml"}, {"p.yaml": {"obstacles": [{"include": "s.yaml"}]}}, r"includes itself \(through s\.yaml -> p\.yaml\)"),
    ({"include": "p.yaml", "prefix": "solo"}, {"p.yaml": {"obstacles": [{"name": "x", "a": [1, 1, 1], "eps": [1, 1],
                                                                         "position": [3, 3, 0]}]}}, None),
])
def test_include_errors_name_the_file_chain_the_key_and_the_value(tmp_path, entry, files, match):
    for name, data in files.items():
        _write(tmp_path / name, data)
    obstacles = [entry]
    if match is None:  # two entries giving the same name: the uniqueness check sees the expanded names
        obstacles = [entry, dict(entry)]
        match = r"obstacles\[\]\.name = \['solo/x'\] must be unique"
    with pytest.raises(ValueError, match=match):
        load_scenario(_write(tmp_path / "s.yaml", _scenario(obstacles)))
