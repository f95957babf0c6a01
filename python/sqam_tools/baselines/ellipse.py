"""The proposed planner (sec. 3) and its ellipse ablation (sec. 4, Table 1 row "Ellipse").

* ``proposed``: ``sqam_tools.planner.plan`` on the scenario as it is.
* ``ellipse`` (the paper's ablation): every obstacle SQ replaced by the ellipse(-oid) with the
  same semi-axes, eps = 1; everything else (planner settings, start, target) unchanged. For a
  box-like SQ this ellipse is *inscribed*: its corners stick out, so the plan may cut them.
* ``ellipse_circumscribed`` (conservative variant, ours): the smallest ellipse with the same
  axis ratio that contains the SQ's planar section: semi-axes scaled by
  c = sqrt(max(1, 2^(1 - eps2))) (the maximum of (x/a1)^2 + (y/a2)^2 = |cos t|^(2 eps) +
  |sin t|^(2 eps) on the SQ boundary, reached at t = pi/4 for eps < 1). Inflated ellipses can
  overlap each other, the start or the target; the planner's checks then fail and the run counts
  as not successful (the error is reported).

Planning time = the planner's own wall clock (checks + global + local: ``Plan.timing``), the
path is evaluated against the true SQ obstacles by :func:`common.evaluate`.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..scenario import Scenario
from .common import Problem, Result


def circumscribe_factor(eps2: float) -> float:
    """Scale of the semi-axes that makes the same-ratio ellipse contain the 2D SQ of exponent eps2."""
    return float(np.sqrt(max(1.0, 2.0 ** (1.0 - float(eps2)))))


def ellipse_scenario(sc: Scenario, variant: str = "same_axes") -> Scenario:
    """The scenario with each obstacle SQ replaced by an ellipsoid (eps = 1, 1): 'same_axes' or 'circumscribed'."""
    if variant not in ("same_axes", "circumscribed"):
        raise ValueError(f"ellipse variant {variant!r}: expected 'same_axes' or 'circumscribed'")
    obs = []
    for o in sc.obstacles:
        a = np.asarray(o.a, float).copy()
        if variant == "circumscribed":
            a[:2] *= circumscribe_factor(o.eps[1])
        obs.append(dataclasses.replace(o, a=a, eps=np.array([1.0, 1.0])))
    return dataclasses.replace(sc, obstacles=tuple(obs), name=f"{sc.name} ({variant} ellipses)")


def _run_plan(problem: Problem, sc: Scenario, method: str, seed) -> Result:
    from ..planner import plan

    t0 = time.perf_counter()
    try:
        p = plan(sc, compute_metrics=False)
    except ValueError as exc:
        return Result(method, seed, None, None, time.perf_counter() - t0, error=str(exc))
    z = np.asarray(p.z_sys, float).copy()
    info = {"status": str(p.info.get("status")), "samples": int(len(p.s)), "timing": dict(p.timing)}
    return Result(method, seed, np.asarray(p.s, float), z, float(p.timing["planning_s"]), info=info)


def run_proposed(problem: Problem, seed=None, **_) -> Result:
    """The proposed SQ planner (deterministic: the seed only labels the repetition)."""
    return _run_plan(problem, problem.scenario, "proposed", seed)


def run_ellipse(problem: Problem, seed=None, variant: str = "same_axes", **_) -> Result:
    """The planner on ellipse obstacles (the ablation); evaluated later against the true SQs."""
    name = "ellipse" if variant == "same_axes" else "ellipse_circumscribed"
    r = _run_plan(problem, ellipse_scenario(problem.scenario, variant), name, seed)
    r.info["variant"] = variant
    return r
