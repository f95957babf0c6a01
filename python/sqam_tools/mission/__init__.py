"""The mission end to end: plan, fly the safety-critical closed loop, check it, show it.

``run(scenario)`` plans the whole-body path (sec. 3), builds the targets of the paper's
object-picking experiment (sec. 6) around it, flies them with the C++ ``Controller::step`` on
the simulator plant with the scenario's model mismatch, wind, fan gust and noise (sec. 5) in ONE
call (``simulate_controlled``), then checks the flight independently and returns the logs and a
summary. ``sqam run`` is its CLI; ``sqam_tools.run`` is the same function.

Task sequence (sec. 6: "takes off and deploys the robot arm to its fully extended configuration,
... follows the generated trajectory, guides the end-effector through the ring affixed to the
target, ascends to grasp it, and returns to the initial position"), as phases of the log:

==========  ==========================================================================================
takeoff     vertical rise from ``start_drop`` m below h_t to h_t at the plan's start (x, y, psi), the
            arm stowed (theta = ``stowed``: link 2 folded back under the body in the horizontal
            plane, inside the propeller footprint). There is no ground model: the plant starts
            hovering at rest at the low point (chosen).
deploy      arm from the stowed pose to the plan's start joint angles (theta = 0 on the bundled
            scenarios), vehicle holding.
approach    the plan's q_t(t), theta_t(t) (eq. 11) with s(t) = t / T_d between two cosine speed
            ramps of ``ramp_s`` s (the target speed rises from and falls to zero; the middle is
            eq. 11's s = t / T_d exactly, so the phase lasts T_d + ramp_s).
insert      the end-effector pushed ``insert_depth`` m along the ring axis past the plan's end, so
            the end-effector passes through the ring's disc (the plan ends with it at the centre).
ascend      vertical rise of ``grasp_rise`` m with the end-effector in the ring (grasp).
withdraw    back out by ``insert_depth`` along the axis, keeping the raised altitude.
return      the plan reversed (s from 1 to 0, same ramps; the plan is collision-free, so is its
            reverse), the grasp rise blended out over the leg: it ends at the start hover pose.
hold        hold the start hover pose for ``settle`` s.
==========  ==========================================================================================

Every blend between phases is a minimum-jerk polynomial (10 x^3 - 15 x^4 + 6 x^5) or the cosine
ramp, so targets and their first two derivatives are continuous: the controller is not kicked.

Checks: ``min_distance_m`` by ``closest_points`` between the eight robot SQs at the logged true
(q, theta) and every obstacle SQ; ``ring_passed``: the logged end-effector path crosses the
ring's disc plane inside its radius (segment-plane intersection, :func:`ring_crossings`);
``returned``: the final position is within ``return_tolerance_m`` of the start hover point.

The package, one module per job: :mod:`.options` (MissionOptions), :mod:`.targets` (the timed
targets), :mod:`.flight` (``run`` and its phases, the plant and barrier set-up, the pre-flight
checks), :mod:`.checks` (the independent checks, the supervisor's stop, loss of control),
:mod:`.summary` (the typed :class:`MissionSummary`), :mod:`.io` (``save``), :mod:`.plots` (the
figures and the animation) and :mod:`.ablation` (the HOCBF / DOB ablations).
"""
from __future__ import annotations

from .ablation import ABLATION_FIELDS, ABLATIONS, ablate, save_ablation
from .checks import (HOLD_RADIUS_M, HOLD_REASONS, LOST_ERROR_M, LOST_TILT_RAD, GovernorReport, HoldReport,
                     clearance_history, eef_positions, governor_report, hold_report, lost_control_at,
                     ring_crossings)
from .flight import (LOC_TARGET_ERROR_M, MissionResult, PreflightRefused, PreflightResult, barrier_obstacles,
                     barrier_safety, plant_scenario, preflight, preflight_check, run)
from .io import save
from .options import MissionOptions, mission_options
from .plots import animate_mission, plot_histories, plot_top_view, sq_surface_points
from .summary import (TIMING_FIELDS, ClosestApproach, MissionSummary, StepTimes, summarize_run,
                      summary_without_timing, timing_summary)
from .targets import MissionTargets, min_jerk, mission_targets, ramped_progress

__all__ = [
    "ABLATIONS", "ABLATION_FIELDS", "ClosestApproach", "GovernorReport", "HOLD_RADIUS_M", "HOLD_REASONS",
    "HoldReport", "LOC_TARGET_ERROR_M", "LOST_ERROR_M", "LOST_TILT_RAD", "MissionOptions", "MissionResult",
    "MissionSummary", "MissionTargets", "PreflightRefused", "PreflightResult", "StepTimes", "TIMING_FIELDS", "ablate",
    "animate_mission", "barrier_obstacles", "barrier_safety", "clearance_history", "eef_positions",
    "governor_report", "hold_report", "lost_control_at", "min_jerk", "mission_options", "mission_targets",
    "plant_scenario", "plot_histories", "plot_top_view", "preflight", "preflight_check", "ramped_progress", "ring_crossings",
    "run", "save", "save_ablation", "sq_surface_points", "summarize_run", "summary_without_timing",
    "timing_summary",
]
