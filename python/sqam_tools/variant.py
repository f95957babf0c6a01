"""The ``paper`` variant (issue 18): the published method as written, as settings of the one code
base, and the list of every way the default deviates from it (docs/fidelity.md).

A run is the default with a set of deviations *reverted*; the paper variant reverts them all:

    from sqam_tools import variant
    variant.plan_options("paper")                   # plan() keyword arguments
    variant.run_options("default", revert=("margin",))   # mission.run's, one deviation reverted

Every :class:`Deviation` says what the default does, what the paper does (equation numbers) and
how to get the paper's behaviour back: settings of the C++ local planner (``local_planner``,
planar_planner.hpp LocalPlannerSettings) or of the controller (``safety``, controller.hpp
SafetySettings), :func:`sqam_tools.planner.plan` arguments (``plan``, ``via``), mission options
(``mission``) or :func:`sqam_tools.mission.run` arguments (``run``). No second copy of any
algorithm: the paper variant is the same C++ planner and controller with other settings.

Where the paper is ambiguous the variant takes the most literal reading (``note``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Selectable variants (``--variant`` on sqam plan / run / sweep, ``variant=`` in Python).
VARIANTS = ("default", "paper")

#: Layers a deviation's revert may set (see the module docstring).
LAYERS = ("local_planner", "plan", "via", "safety", "mission", "run")


@dataclass(frozen=True)
class Deviation:
    key: str            #: short name (``--revert`` of sqam fidelity, the table's rows)
    part: str           #: 'planner' or 'controller' / 'mission'
    default: str        #: what the default does
    paper: str          #: what the paper does (with its equation)
    revert: dict = field(default_factory=dict)  #: layer -> overrides that restore the paper's behaviour
    note: str = ""      #: the reading taken where the paper is ambiguous, or why a revert needs another


#: Every deviation of the default from the paper, planner first (docs/fidelity.md lists them in this order).
DEVIATIONS: tuple[Deviation, ...] = (
    Deviation(
        "proxy_flow", "planner",
        "proxies re-solved as the closest points of each pair at every evaluation (the alpha -> inf limit)",
        "eq. 10c: dGamma/ds = -alpha d_gamma W with Table 2's alpha = 20 (W the paper's W_px)",
        {"local_planner": {"paper_potential": True, "proxy_flow": True}},
        "eq. 10c is the gradient of the paper's W_px (below), so reverting it reverts W_px too: its row "
        "compares the paper's W_px with flowing proxies against the same W_px with closest points. "
        "Literal: the full d_gamma W (with the k'(d) term, which MATH.md 7 warns pushes a proxy off the "
        "closest point), Gamma(0) = the closest points of every pair at the start, z held while Gamma "
        "flows over the same step of s."),
    Deviation(
        "potential", "planner",
        "W_px = sum 1/2 k(e) e^2 with e the metric distance minus d' (a margin-shifted anchor)",
        "sec. 3.4 (1): W_px = sum 1/2 k(d_ij - d') |p(gamma_i) - p(gamma_j)|^2, d_ij = F_j(^j p(gamma_i))",
        {"local_planner": {"paper_potential": True}},
        "d_ij from F is dimensionless: d0 = 1.0 mm and d' are read as the numbers 1e-3 and 0.04 in F's "
        "units (the paper gives d' no value; 0.04 is the default's metric margin)."),
    Deviation(
        "posture", "planner",
        "posture potential W_post = 1/2 k_post (theta1^2 + theta3^2), k_post = 2 N m/rad",
        "W = W_px + W_tgt (no W_post)",
        {"local_planner": {"k_post": 0.0}},
        "the Levenberg floor mu_min stays: without any regularization (d2_zz W)^-1 of eq. 10b does not "
        "exist where the target fixes 3 of the 5 DOF (MATH.md 7)."),
    Deviation(
        "margin", "planner",
        "adaptive d' = clip(c_t - 7.5 mm, 0.04, 0.08) from the target clearance (buffer picked on the bundled scenes)",
        "one fixed safety margin d'",
        {"plan": {"adaptive_margin": None}}),
    Deviation(
        "approach", "planner",
        "the last 0.4 m are a straight approach along the target heading (picked on the bundled scenes)",
        "the attracting pose follows E_sol to the target (eq. 10a)",
        {"via": {"approach_length": 0.0}}),
    Deviation(
        "start_heading", "planner",
        "u_theta held along the start connector, then blended into the path direction",
        "u_theta aligned with the Voronoi edge",
        {"via": {"hold_start_heading": False}},
        "both variants lay the arm along the edge (its direction, the bisector's normal turned by "
        "90 deg), MATH.md 7's decision for 'aligns its orientation with the Voronoi-edge normal'."),
    Deviation(
        "heading_smoothing", "planner",
        "the path direction is Gaussian-smoothed (0.25 m) before it becomes u_theta",
        "u_theta from the edge direction itself",
        {"via": {"heading_smoothing": 0.0}}),
    Deviation(
        "global_cost", "planner",
        "body-aware graph weights (100 x where the vehicle does not fit), workspace-border edges at 1.5 x, "
        "start and goal joined to every edge within 1.5 m",
        "sec. 3.2: graph search on the Voronoi boundaries with Euclidean edge weights",
        {"plan": {"body_aware": False}},
        "start and goal join their nearest boundary segment; border segments only if the Voronoi "
        "edges alone do not connect them (voronoi.shortest_path without a cost)."),
    Deviation(
        "route_selection", "planner",
        "up to two candidate routes and two repairs round a stall; the better plan is kept",
        "one graph search, one local plan",
        {"plan": {"route_selection": False}}),
    Deviation(
        "timing", "mission",
        "TOPP-RA timing within the timing: limits (MATH.md 10)",
        "eq. 11: s(t) = t / T_d",
        {"run": {"timing": "paper"}, "mission": {"ramp_s": 0.0}},
        "literal: no speed ramps at the ends of the approach and return legs (mission.ramp_s = 0; the "
        "timing 'paper' of sqam_tools.timing ramps over 2 s by default). The other legs (take-off, "
        "deploy, insert, grasp) are the paper's task sequence, not timed by it."),
    Deviation(
        "governor", "mission",
        "time governor: the targets' clock slows / stops while the vehicle lags its target",
        "eq. 11: s(t) = t / T_d whatever the tracking",
        {"mission": {"governor": False}}),
    Deviation(
        "dob_start", "mission",
        "the DOB's filters start converged on the plant's hold wrench at the start pose (mission.dob_start)",
        "eq. 15's filters from rest: d^ = 0 at t = 0",
        {"mission": {"dob_start": "zero"}},
        "the paper does not say how its simulations start the observer; a filter's literal initial "
        "state is zero (docs/model.md 'Stability of the DOB loop')."),
    Deviation(
        "feedforward", "controller",
        "the timed target's rates and accelerations fed forward (eq. 22's reference and eq. 15)",
        "eq. 22: q_dot_d,ref = Gamma_q (q_t - q_d); eq. 15 without q_ddot_t",
        {"run": {"feedforward": False}}),
    Deviation(
        "robust_margin", "controller",
        "HOCBF margin sigma = max(sigma_co, sum |g_i| b_i) from the DOB's error bound (MATH.md 11)",
        "eq. 21: sigma_co = 1 (Table 2)",
        {"safety": {"disturbance_bound": 0.0, "disturbance_rate_trans": 0.0, "disturbance_range_trans": 0.0,
                    "dob_initial_error_trans": 0.0, "disturbance_rate_rot": 0.0, "disturbance_range_rot": 0.0,
                    "dob_initial_error_rot": 0.0}}),
    Deviation(
        "soft_barrier", "controller",
        "soft HOCBF rows (slack penalties 1e4 / 1e5)",
        "eq. 22 subject to eq. 21: hard rows",
        {"safety": {"barrier_hard": True}},
        "the paper says nothing of an infeasible QP: the step then solves the thrust-only QP and "
        "reports status infeasible (controller.hpp barrier_hard)."),
    Deviation(
        "bounded_reference", "controller",
        "eq. 22's correction capped at 0.3 m/s and 1 rad/s, target tilt within 0.35 rad",
        "eq. 22: q_dot_d,ref = Gamma_q (q_t - q_d), unbounded",
        {"safety": {"ref_speed_max": math.inf, "ref_rate_max": math.inf, "tilt_max": 1.5}},
        "tilt_max = 1.5 rad is its largest valid value; eq. 11's targets are level, so it only sets "
        "the outside_envelope flag."),
    Deviation(
        "rate_bands", "controller",
        "roll, pitch and z of q_dot_d within x_ref +- 0.1 (hard bounds of the QP)",
        "eq. 22: x free apart from eq. 18 and 21",
        {"safety": {"attitude_rate_band": math.inf, "altitude_rate_band": math.inf}}),
    Deviation(
        "arm_feedforward", "controller",
        "the arm's weight wrench fed forward and out of the DOB's input",
        "eq. 15 as printed (the DOB carries the arm's weight)",
        {"safety": {"arm_weight_feedforward": False}}),
    Deviation(
        "supervisor", "controller",
        "loss-of-control supervisor (Hold on saturation, tracking error, tilt, blocked)",
        "no supervisor",
        {"safety": {"supervisor_enabled": False}}),
    Deviation(
        "barrier_pieces", "controller",
        "long thin obstacles given to the HOCBF as three pieces (barrier.obstacle_max_aspect = 3)",
        "one HOCBF row per (robot SQ, obstacle SQ) pair of the scene",
        {"run": {"barrier_pieces": False}}),
)

#: Differences that are not reverted: no alternative is implemented, or they do not change the method.
NOT_REVERTED: tuple[tuple[str, str], ...] = (
    ("controller proxy", "the HOCBF's proxy is the critical proxy (min G_j over SQ i's surface, MATH.md 5) where "
                         "the paper says closest point; h >= 0 at it is equivalent to no penetration"),
    ("pair skipping, proxy refresh, cold-solve budget", "work bounds that leave the commands unchanged to 1e-6 "
                                                        "(tests in docs/controller.md, docs/firmware.md)"),
    ("settling", "the local planner ends with Newton steps at the final u (eq. 10b with du = 0) until "
                 "|d_z W| <= 1e-4; the paper does not say how the integration ends"),
    ("Levenberg floor", "mu_min = 1e-6 on d2_zz W (see 'posture')"),
    ("DOB Q-filter", "Table 2's a0 = 1, a1 = 2 are used although they violate the stated a0/a1^2 > 1/2 "
                     "(MATH.md 4; config dob_strict_conditions)"),
)

KEYS = tuple(d.key for d in DEVIATIONS)


def deviation(key: str) -> Deviation:
    for d in DEVIATIONS:
        if d.key == key:
            return d
    raise ValueError(f"unknown deviation {key!r} (known: {', '.join(KEYS)})")


def _check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise ValueError(f"variant = {variant!r}: expected one of {', '.join(VARIANTS)}")


def reverted(variant: str = "default", revert=()) -> tuple[str, ...]:
    """The deviation keys reverted by `variant` plus `revert` (validated), in DEVIATIONS order."""
    _check_variant(variant)
    want = set(KEYS) if variant == "paper" else set()
    for k in revert or ():
        deviation(k)
        want.add(k)
    return tuple(k for k in KEYS if k in want)


def overrides(variant: str = "default", revert=()) -> dict:
    """layer -> merged overrides of the reverted deviations (see LAYERS)."""
    out = {layer: {} for layer in LAYERS}
    for k in reverted(variant, revert):
        for layer, values in deviation(k).revert.items():
            out[layer].update(values)
    return out


def plan_options(variant: str = "default", revert=()) -> dict:
    """:func:`sqam_tools.planner.plan` keyword arguments of a variant (``settings``, ``via``,
    ``adaptive_margin``, ``body_aware``, ``route_selection``); {} for the default."""
    from .planner.local import ViaOptions

    o = overrides(variant, revert)
    out = dict(o["plan"])
    if o["local_planner"]:
        out["settings"] = dict(o["local_planner"])
    if o["via"]:
        out["via"] = ViaOptions(**o["via"])
    return out


def run_options(variant: str = "default", revert=()) -> dict:
    """What :func:`sqam_tools.mission.run` changes for a variant: ``plan`` (plan_options),
    ``safety``, ``mission``, ``timing``, ``feedforward``, ``barrier_pieces``."""
    o = overrides(variant, revert)
    return {"plan": plan_options(variant, revert), "safety": dict(o["safety"]), "mission": dict(o["mission"]),
            "timing": o["run"].get("timing"), "feedforward": o["run"].get("feedforward", True),
            "barrier_pieces": o["run"].get("barrier_pieces", True)}


__all__ = ["DEVIATIONS", "Deviation", "KEYS", "LAYERS", "NOT_REVERTED", "VARIANTS", "deviation", "overrides",
           "plan_options", "reverted", "run_options"]
