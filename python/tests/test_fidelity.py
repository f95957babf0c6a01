"""The paper variant and ``sqam fidelity`` (issue 18; sqam_tools/variant.py, sqam_tools/fidelity.py,
docs/fidelity.md): the variant reverts every deviation through settings of the one code base,
docs/fidelity.md is the render of docs/fidelity.json, and a re-flown subset reproduces its figures."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from sqam_tools import _core, fidelity, variant


def test_the_paper_variant_reverts_every_deviation_through_settings():
    assert variant.reverted("paper") == variant.KEYS and variant.reverted("default") == ()
    assert variant.reverted("default", ("timing", "margin")) == ("margin", "timing")   # DEVIATIONS order
    o = variant.run_options("paper")
    assert o["plan"]["settings"] == {"paper_potential": True, "proxy_flow": True, "k_post": 0.0}
    assert o["plan"]["adaptive_margin"] is None and not o["plan"]["body_aware"] and not o["plan"]["route_selection"]
    v = o["plan"]["via"]
    assert (v.approach_length, v.hold_start_heading, v.heading_smoothing) == (0.0, False, 0.0)
    s = o["safety"]
    assert s["barrier_hard"] and not s["supervisor_enabled"] and not s["arm_weight_feedforward"]
    assert math.isinf(s["ref_speed_max"]) and math.isinf(s["ref_rate_max"]) and math.isinf(s["attitude_rate_band"])
    assert s["disturbance_range_trans"] == s["dob_initial_error_rot"] == s["disturbance_bound"] == 0.0
    assert o["timing"] == "paper" and o["mission"] == {"governor": False, "ramp_s": 0.0, "dob_start": "zero"}
    assert not o["feedforward"] and not o["barrier_pieces"]
    assert variant.run_options("default") == {"plan": {}, "safety": {}, "mission": {}, "timing": None,
                                              "feedforward": True, "barrier_pieces": True}
    # every override names a real setting
    for d in variant.DEVIATIONS:
        assert set(d.revert) <= set(variant.LAYERS), d.key
        assert set(d.revert.get("safety", {})) <= set(_core.SafetySettings._fields), d.key
        assert set(d.revert.get("local_planner", {})) <= set(_core.LocalPlannerSettings._fields), d.key
    c = _core.SafetySettings()
    for k, val in s.items():
        setattr(c, k, val)
    c.validate()                                                 # the paper's settings are valid ones
    with pytest.raises(ValueError, match="unknown deviation 'x'"):
        variant.reverted("default", ("x",))
    with pytest.raises(ValueError, match="variant = 'p'"):
        variant.run_options("p")


# -- docs/fidelity.json / docs/fidelity.md (sqam fidelity) -----------------------------------------
ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "fidelity.json"


def _doc() -> dict:
    return json.loads(DOC.read_text())


def test_fidelity_md_is_the_render_of_fidelity_json():
    assert (ROOT / "docs" / "fidelity.md").read_text() == fidelity.markdown(_doc())


def test_fidelity_json_flies_its_configurations_on_every_scene():
    """The scenes are the bundled ones and the generated family of the recorded command; every
    configuration (paper, default, each deviation of variant.DEVIATIONS reverted) is flown on every
    scene or named on the page as not flown yet (an interrupted study resumes; docs/fidelity.md)."""
    doc = _doc()
    g = doc["generated"]
    labels = [label for label, _ in fidelity.scenes(g["count"], g["seed"])]
    assert sorted(doc["scenes"]) == sorted(labels) and g["count"] >= fidelity.GENERATED_COUNT
    names = [n for n, _, _ in fidelity.configurations()]
    assert len(names) == 2 + len(variant.DEVIATIONS)
    assert {k.split("|", 1)[1] for k in doc["flights"]} <= set(names)
    assert {k.split("|", 1)[0] for k in doc["flights"]} == set(labels)
    flown = [n for n in names if all(f"{s}|{n}" in doc["flights"] for s in labels)]
    assert flown[:2] == ["paper", "default"]
    md = (ROOT / "docs" / "fidelity.md").read_text()
    for n, k in fidelity.unflown(doc):
        assert f"`{n}` ({k}/{len(labels)} scenes)" in md
    assert doc["command"].startswith("sqam fidelity")


#: Re-flown records: the paper variant where it collides (corners, stand_9100) and where it completes
#: (table), the default, and single reverts that change the clearance (corners) or the outcome (forest_9100).
REFLOWN = ("corners|paper", "table|paper", "lab|default", "corners|revert:potential", "stand_9100|paper",
           "forest_9100|revert:potential")


@pytest.mark.parametrize("key", REFLOWN)
def test_a_reflown_flight_reproduces_its_record_in_fidelity_json(key):
    doc = _doc()
    label, name = key.split("|", 1)
    scene = dict(fidelity.scenes(doc["generated"]["count"], doc["generated"]["seed"]))[label]
    var, rev = {n: (v, r) for n, v, r in fidelity.configurations()}[name]
    rec = fidelity.fly(scene, var, rev)
    assert fidelity.differences(rec, doc["flights"][key]) == []


def test_differences_compare_to_the_tables_last_digit():
    a = {"success": True, "safe": True, "min_distance_m": 0.10004, "min_h": 1.0, "max_tracking_error_m": 0.01,
         "planning_time_s": 0.01, "plan_min_distance_m": 0.1, "plan_reached": True, "fallback_steps": 0}
    assert fidelity.differences(dict(a, planning_time_s=9.0, min_distance_m=0.10010), a) == []  # wall clock, 1e-4
    assert fidelity.differences(dict(a, min_distance_m=0.1003), a) == ["min_distance_m: 0.1003 != 0.10004"]
    assert fidelity.differences(dict(a, success=False), a) == ["success: False != True"]


def test_planner_side_deviations_do_not_apply_to_scenes_planned_in_3d():
    """window is planned in 3D (issue 19): plan() refuses a planner-side variant there (naming the way
    out), the study records such a revert as not applicable without flying it, and the paper variant
    flies the planar planner of sec. 3 on it, whose refusal is the recorded result."""
    from sqam_tools.planner import plan

    with pytest.raises(ValueError, match=r"variant = 'paper'.*planned in 3D.*planner='2d'"):
        plan("window", variant="paper")
    with pytest.raises(ValueError, match=r"reverted: potential"):
        plan("window", revert=("potential",))
    rec = fidelity.fly("window", "default", ("potential",))
    assert rec["applicable"] is False and rec["success"] is None
    assert fidelity._verdict(rec) == "n/a"
    doc = {"scenes": ["window"], "flights": {"window|revert:potential": rec}}
    assert fidelity.aggregate(doc, "revert:potential", ["window"])["n"] == 0
    paper = fidelity.fly("window", "paper")
    assert paper["success"] is False and paper.get("applicable", True)
    assert paper["error"] and "window" in paper["error"]
