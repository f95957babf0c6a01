"""Property / fuzz tests of the input validators (robot config, scenario, sweep ranges).

Hypothesis mutates the bundled, valid files one key at a time (deleted, wrong type, NaN/inf,
zero, negative, huge, eps at and just beyond [EPS_MIN, EPS_MAX]) or feeds malformed YAML text.
What must hold: the validators either accept (and then every number they return is finite and
in range) or raise ValueError whose message names the offending key path (and the value); no
other exception, no crash, no NaN passed on.
"""
from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sqam_tools import _core
from sqam_tools.config import SCHEMA, STRUCT_SECTIONS, default_config_path, load_config, to_settings
from sqam_tools.scenario import config_dir, load_scenario
from sqam_tools.sweep import default_ranges_path, load_ranges

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

EPS_EDGES = [_core.EPS_MIN, _core.EPS_MAX, np.nextafter(_core.EPS_MIN, 0.0), np.nextafter(_core.EPS_MAX, 3.0),
             0.0999, 2.0001, 0.0, -0.1]
BAD_VALUES = st.one_of(  # one branch per kind of bad input, so each is drawn often
    st.sampled_from([10**400, -10**400, 2**1100, 2**63]),  # ints beyond the double range / int64
    st.sampled_from([float("nan"), float("inf"), float("-inf")]),
    st.sampled_from([0, 0.0, -0.0, -1, -1e-300, 1e-300, 1e308, -1e308]),
    st.sampled_from(EPS_EDGES).map(float),
    st.sampled_from([True, False, None, "", "1.0", "nan", [], {}, [1.0], {"a": 1}, [float("nan")] * 3,
                     [0.0] * 6, [1e308] * 6]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**30, max_value=10**30),
    st.text(max_size=5),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=7),
)


def _paths(node, prefix=()):
    """Every key path into a nested dict/list (the node itself first)."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _label(path):
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _mutate(doc, path, value, delete):
    d = copy.deepcopy(doc)
    node = d
    for p in path[:-1]:
        node = node[p]
    if delete and isinstance(node, dict):
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


def _finite_numbers(node):
    if isinstance(node, dict):
        return all(_finite_numbers(v) for v in node.values())
    if isinstance(node, (list, tuple)):
        return all(_finite_numbers(v) for v in node)
    if isinstance(node, (int, float, np.floating)) and not isinstance(node, bool):
        return math.isfinite(float(node))
    return True


def _has_nan(node):
    if isinstance(node, dict):
        return any(_has_nan(v) for v in node.values())
    if isinstance(node, (list, tuple)):
        return any(_has_nan(v) for v in node)
    return isinstance(node, float) and math.isnan(node)


def _names_the_path(msg: str, path) -> bool:
    """The message names the mutated key, or (for a mutation a cross-check catches) a path that
    shares its section and key name; the container's path counts when a whole list was replaced."""
    lab = _label(path)
    candidates = {lab, re.sub(r"\[\d+\]$", "", lab)}
    return any(c and c in msg for c in candidates)


ROBOT = yaml.safe_load(default_config_path().read_text())
ROBOT_PATHS = [p for p in _paths(ROBOT) if len(p) >= 2]
LAB = yaml.safe_load((config_dir() / "scenarios" / "lab.yaml").read_text())
LAB_PATHS = [p for p in _paths(LAB) if len(p) >= 1 and p != ("robot",)]
RANGES = yaml.safe_load(default_ranges_path("lab").read_text())
RANGE_PATHS = [p for p in _paths(RANGES) if len(p) >= 1]


@FUZZ
@given(path=st.sampled_from(ROBOT_PATHS), value=BAD_VALUES, delete=st.booleans())
def test_robot_config_mutations_are_accepted_finite_or_rejected_naming_the_field(path, value, delete):
    doc = _mutate(ROBOT, path, value, delete)
    try:
        cfg = load_config(doc)
    except ValueError as exc:
        assert _names_the_path(str(exc), path), (path, value, str(exc))
        return
    # the struct sections (safety:, local_planner:) may hold +inf where the C++ validate() takes it
    # as "off" (e.g. safety.loc_target_error); NaN never passes
    assert _finite_numbers({k: v for k, v in cfg.items() if k not in STRUCT_SECTIONS}), (path, value)
    assert not _has_nan({k: cfg[k] for k in STRUCT_SECTIONS}), (path, value)
    for f in SCHEMA:
        if f.check == "eps":
            assert all(_core.EPS_MIN <= e <= _core.EPS_MAX for e in cfg[f.section][f.key])
    try:  # the C++ side validates the same numbers: it may add constraints, never crash
        to_settings(cfg)
    except ValueError:
        pass


@FUZZ
@given(path=st.sampled_from(LAB_PATHS), value=BAD_VALUES, delete=st.booleans())
def test_scenario_mutations_are_accepted_finite_or_rejected_naming_the_field(path, value, delete):
    doc = _mutate(LAB, path, value, delete)
    try:
        sc = load_scenario(doc)
    except ValueError as exc:
        msg = str(exc)
        assert _names_the_path(msg, path) or (path[0] in ("start", "target") and "workspace" in msg) \
            or (path[0] == "obstacles" and path[-1] == "name" and "obstacles[].name" in msg), (path, value, msg)
        return
    for arr in (sc.workspace, sc.start, sc.target, sc.obstacle_shapes3(), sc.obstacle_poses3()):
        assert np.all(np.isfinite(arr)), (path, value)
    assert math.isfinite(sc.altitude) and sc.altitude > 0 and math.isfinite(sc.duration) and sc.duration > 0
    for o in sc.obstacles:
        assert np.all(o.a > 0) and np.all((o.eps >= _core.EPS_MIN) & (o.eps <= _core.EPS_MAX))
    s = sc.simulation
    assert np.all(np.isfinite(s.wind)) and s.position_noise_std >= 0 and s.attitude_noise_std >= 0


@FUZZ
@given(path=st.sampled_from(RANGE_PATHS), value=BAD_VALUES, delete=st.booleans())
def test_sweep_range_mutations_are_accepted_finite_or_rejected_naming_the_field(path, value, delete):
    doc = _mutate(RANGES, path, value, delete)
    try:
        r = load_ranges(doc)
    except ValueError as exc:
        assert _names_the_path(str(exc), path), (path, value, str(exc))
        return
    assert _finite_numbers(r)


@pytest.mark.parametrize("path, value", [
    (("vehicle", "mass"), 10**400), (("arm", "link_eps", 0), np.nextafter(_core.EPS_MAX, 3.0)),
    (("propellers", "eps", 1), 0.0999), (("arm", "eef_mass"), 100.0),
])
def test_robot_config_messages_name_field_and_value(path, value):
    doc = _mutate(ROBOT, path, value, False)
    with pytest.raises(ValueError) as e:
        load_config(doc)
    msg = str(e.value)
    assert _label(path) in msg or _label(path[:2]) in msg
    assert repr(value) in msg or repr(float(value)) in msg or str(value) in msg


def test_dob_condition_with_a_huge_a1_is_a_named_error_not_an_overflow():
    doc = _mutate(ROBOT, ("controller", "dob_strict_conditions"), True, False)
    doc["controller"]["dob_a0"] = [1.0] * 6
    doc["controller"]["dob_a1"] = [1.0] * 6  # a0/a1^2 = 1 > 1/2 holds (eq. 15) ...
    doc = _mutate(doc, ("controller", "dob_a1", 2), 1e200, False)  # ... except here, where a1^2 overflows
    with pytest.raises(ValueError) as e:
        load_config(doc)
    assert "controller.dob_a0[2]" in str(e.value) and "controller.dob_a1[2] = 1e+200" in str(e.value)


@pytest.mark.parametrize("value", [0, [], "", False])
def test_a_non_mapping_noise_block_is_an_error_not_silently_no_noise(value):
    doc = _mutate(LAB, ("simulation", "noise"), value, False)
    with pytest.raises(ValueError, match=r"simulation\.noise = .* must be a mapping"):
        load_scenario(doc)


def test_eps_range_ends_are_accepted_and_beyond_rejected():
    for e, ok in ((_core.EPS_MIN, True), (_core.EPS_MAX, True), (np.nextafter(_core.EPS_MIN, 0), False),
                  (np.nextafter(_core.EPS_MAX, 3), False)):
        doc = _mutate(LAB, ("obstacles", 0, "eps", 0), float(e), False)
        if ok:
            assert load_scenario(doc).obstacles[0].eps[0] == e
        else:
            with pytest.raises(ValueError, match=r"obstacles\[0\]\.eps\[0\]"):
                load_scenario(doc)


YAML_JUNK = st.one_of(
    st.text(max_size=200),
    st.sampled_from(["vehicle: [", "{{", "a: b: c", "- - -\n  x", "\t\tvehicle:\n mass: 1", "name: lab\n  bad: indent",
                     "*alias", "!!python/object:os.system 'true'", "%YAML 9.9\n---\n", "? [a]\n: b", "", "null",
                     "[]", "42", "vehicle:\n  mass: .nan", "obstacles: !!binary AAAA"]),
)


@FUZZ
@given(text=YAML_JUNK)
def test_malformed_yaml_text_gives_a_value_error(text, tmp_path_factory):
    d = tmp_path_factory.mktemp("yaml")
    for loader, name in ((load_config, "am_fuzz.yaml"), (load_scenario, "sc_fuzz.yaml"), (load_ranges, "rg_fuzz.yaml")):
        p = d / name
        p.write_text(text, encoding="utf-8")
        with pytest.raises(ValueError) as e:
            loader(p)
        assert name in str(e.value)


def test_fuzzed_config_still_builds_the_nominal_settings():
    # the unmutated files pass (the fuzz tests' starting point is valid)
    to_settings(load_config(copy.deepcopy(ROBOT)))
    load_scenario(copy.deepcopy(LAB))
    load_ranges(copy.deepcopy(RANGES))


def test_scenario_altitude_and_duration_default_to_the_robot_files_planner_section(tmp_path):
    """A scene without `altitude` / `duration` flies at the robot file's planner.hover_height and
    lasts its planner.T_d (eq. 11's h_t and T_d): those keys are read, not only validated."""
    doc = copy.deepcopy(LAB)
    del doc["altitude"], doc["duration"]
    sc = load_scenario(doc)
    robot = load_config(sc.robot)["planner"]
    assert (sc.altitude, sc.duration) == (robot["hover_height"], robot["T_d"]) == (1.0, 30.0)
    raw = copy.deepcopy(ROBOT)
    raw["planner"]["hover_height"], raw["planner"]["T_d"] = 1.3, 20.0
    (tmp_path / "am_high.yaml").write_text(yaml.safe_dump(raw))
    doc["robot"] = str(tmp_path / "am_high.yaml")
    sc = load_scenario(doc)
    assert (sc.altitude, sc.duration) == (1.3, 20.0)
    doc["altitude"], doc["duration"] = 0.9, 25.0          # the scene's own values win
    sc = load_scenario(doc)
    assert (sc.altitude, sc.duration) == (0.9, 25.0)
