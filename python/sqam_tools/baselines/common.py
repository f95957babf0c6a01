"""What every benchmark method shares (paper sec. 4, Table 1): the problem (scenario, robot
geometry, true obstacle SQs, the C++ whole-body collision check), the result of one run (a
z_sys path over s in [0, 1]) and its evaluation with the one metrics implementation
(:mod:`sqam_tools.metrics`) against the *true* obstacle SQs, whatever geometry the method used.

Success = the final end-effector reaches the target (``metrics.reached``: 1 cm, 0.05 rad) and
the minimum signed robot-obstacle distance along the path is > 0.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _core, metrics
from ..model import AerialManipulator
from ..planner.kinematics import PlanarKinematics
from ..scenario import Scenario, load_scenario


@dataclass
class Problem:
    scenario: Scenario
    am: AerialManipulator
    cfg: dict
    geom: PlanarKinematics
    body_shapes: np.ndarray        # (8, 3) robot 2D SQs (a1, a2, eps)
    obstacle_shapes: np.ndarray    # (m, 3) true obstacle 2D SQs
    obstacle_poses: np.ndarray     # (m, 3, 3)
    checker: object                # _core.PlanarCollisionChecker on the true obstacles
    joint_lo: np.ndarray           # (2,) theta1, theta3 lower limits [rad]
    joint_hi: np.ndarray           # (2,) upper limits [rad]

    @property
    def target(self) -> np.ndarray:
        return np.asarray(self.scenario.target, float)

    @property
    def start(self) -> np.ndarray:
        return np.asarray(self.scenario.start, float)


def make_problem(scenario) -> Problem:
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    am = AerialManipulator(str(sc.robot))
    cfg = am.config
    sqs = am.robot_superquadrics(planar=True)
    body_shapes = np.array([[q.a[0], q.a[1], q.eps[0]] for q in sqs])
    shapes, poses = sc.obstacle_shapes2(), sc.obstacle_poses2()
    checker = _core.PlanarCollisionChecker(am.core, shapes, poses)
    lo = np.deg2rad(np.asarray(cfg["arm"]["joint_min_deg"], float))[[0, 2]]
    hi = np.deg2rad(np.asarray(cfg["arm"]["joint_max_deg"], float))[[0, 2]]
    return Problem(sc, am, cfg, PlanarKinematics.from_config(cfg), body_shapes, shapes, poses, checker, lo, hi)


@dataclass
class Result:
    """One run of one method. z_sys has psi unwrapped (continuous), s is non-decreasing in [0, 1]."""
    method: str
    seed: int | None
    s: np.ndarray | None
    z_sys: np.ndarray | None
    planning_time_s: float
    info: dict = field(default_factory=dict)
    error: str | None = None
    metrics: dict = field(default_factory=dict)

    def z_at(self, s):
        s = np.clip(np.asarray(s, float), self.s[0], self.s[-1])
        return np.stack([np.interp(s, self.s, self.z_sys[:, c]) for c in range(5)], axis=-1)


def s_by_distance(z: np.ndarray, weights=(1.0, 1.0, 0.5, 0.5, 0.5)) -> np.ndarray:
    """Path parameter proportional to the weighted z_sys distance travelled (constant speed in
    the configuration space over T_d); used for the baselines' piecewise-linear paths."""
    dz = np.diff(np.asarray(z, float), axis=0)
    w = np.asarray(weights)
    seg = np.linalg.norm(dz[:, :2], axis=1) + np.abs(dz[:, 2:]) @ w[2:]
    c = np.r_[0.0, np.cumsum(seg)]
    return c / c[-1] if c[-1] > 0 else np.linspace(0.0, 1.0, len(c))


def evaluate(problem: Problem, result: Result) -> dict:
    """Table-1 metrics of a result against the true obstacle SQs (adds 'success')."""
    if result.error is not None or result.z_sys is None:
        m = {"planning_time_s": float(result.planning_time_s), "min_distance_m": float("nan"),
             "arc_length_m": float("nan"), "jerkiness": float("nan"), "reached": False, "success": False}
        result.metrics = m
        return m
    sc, g = problem.scenario, problem.geom
    eef = g.eef_many(result.z_sys)
    m = metrics.compute(result.s, eef, lambda su: g.sq_poses_many(result.z_at(su)), problem.body_shapes,
                        problem.obstacle_poses, problem.obstacle_shapes, sc.target, result.planning_time_s,
                        sc.duration)
    m["success"] = bool(m["reached"] and m["min_distance_m"] > 0.0)
    result.metrics = m
    return m
