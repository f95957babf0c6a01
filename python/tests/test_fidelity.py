"""The paper variant and ``sqam fidelity`` (issue 18; sqam_tools/variant.py, sqam_tools/fidelity.py,
docs/fidelity.md): the variant reverts every deviation through settings of the one code base,
docs/fidelity.md is the render of docs/fidelity.json, and a re-flown subset reproduces its figures."""
from __future__ import annotations

import math

import pytest

from sqam_tools import _core, variant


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
