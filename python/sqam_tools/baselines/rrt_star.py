"""RRT* baseline (paper sec. 4: "RRT* is sampled in z_sys with geometric collision checking";
Karaman & Frazzoli 2011) with OMPL's own ``geometric.RRTstar`` (the ``ompl`` wheel).

* State space: SE(2) for (x, y, psi) (OMPL's SE2StateSpace: R^2 in the scenario's workspace,
  SO(2) yaw; its distance is |dxy| + 0.5 |dpsi|) x R^2 for (theta1, theta3) within the arm's
  joint limits (subspace weight 0.5, so one unit of distance moves a robot point by at most
  ~2 m).
* Validity: the whole-body SQ check in C++ (``_core.PlanarCollisionChecker.is_free``: every
  (robot SQ, obstacle SQ) pair farther apart than ``clearance``, default 0) and motions checked
  by OMPL's discrete motion validator every ``resolution`` of state distance (default 5 mm, i.e.
  <= ~1 cm of robot-point motion between checks).
* Goal: the set of z_sys whose end-effector is within the planner's tolerance of the target
  (the metrics' ``reached``: 1 cm, 0.05 rad), a GoalSampleableRegion: distanceGoal =
  max(dp, dh * pos_tol / heading_tol) with threshold pos_tol, and goal samples from inverse
  kinematics (end-effector exactly on the target, joint angles uniform within the limits,
  collision-free ones only).
* Objective: path length (OMPL's PathLengthOptimizationObjective, in the state metric).
* Budget: ``budget_s`` wall clock and/or ``max_iterations`` (the iteration budget makes a
  seeded run reproducible; a wall-clock budget does not, because the iteration count depends on
  the machine). Seeded through ``ompl.util.RNG.setSeed`` in a fresh process (OMPL seeds its
  generators once per process; ``run_rrt_star`` runs the planner in a spawned worker unless
  ``in_process=True``) and numpy's generator for the goal samples.
* Reported: planning_time_s = the wall clock of the whole solve (to the budget: RRT* is anytime
  and its final path is the one evaluated), time_to_first_s (first exact solution),
  iterations, path cost at the first solution and at the end.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .common import Problem, Result, make_problem, s_by_distance

DEFAULTS = {"budget_s": 10.0, "max_iterations": None, "step_range": 0.3, "goal_bias": 0.05, "clearance": 0.0,
            "resolution": 0.005, "joint_weight": 0.5}


def _wrap(a):
    return math.remainder(a, 2.0 * math.pi)


def solve(problem: Problem, seed: int = 0, budget_s: float | None = 10.0, max_iterations: int | None = None,
          step_range: float = 0.3, goal_bias: float = 0.05, clearance: float = 0.0, resolution: float = 0.005,
          joint_weight: float = 0.5, pos_tol: float | None = None, heading_tol: float | None = None) -> Result:
    """Run OMPL's RRT* in this process (seed with ompl.util.RNG.setSeed before any OMPL sampling)."""
    from ompl import base as ob, geometric as og, util as ou

    from .. import metrics
    from ..planner.plan import body_pose_for_eef

    if budget_s is None and max_iterations is None:
        raise ValueError("RRT*: give budget_s and/or max_iterations")
    pos_tol = metrics.POS_TOL if pos_tol is None else pos_tol
    heading_tol = metrics.HEADING_TOL if heading_tol is None else heading_tol
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(int(seed) + 1)   # OMPL rejects seed 0
    rng = np.random.default_rng(seed)
    sc, chk, am, cfg = problem.scenario, problem.checker, problem.am, problem.cfg
    ws = np.asarray(sc.workspace, float)
    target = problem.target

    space = ob.CompoundStateSpace()
    se2 = ob.SE2StateSpace()
    b = ob.RealVectorBounds(2)
    b.setLow(0, ws[0]); b.setHigh(0, ws[1]); b.setLow(1, ws[2]); b.setHigh(1, ws[3])
    se2.setBounds(b)
    joints = ob.RealVectorStateSpace(2)
    bj = ob.RealVectorBounds(2)
    for k in range(2):
        bj.setLow(k, float(problem.joint_lo[k])); bj.setHigh(k, float(problem.joint_hi[k]))
    joints.setBounds(bj)
    space.addSubspace(se2, 1.0)
    space.addSubspace(joints, float(joint_weight))
    si = ob.SpaceInformation(space)

    def to_z(st):
        return np.array([st[0].getX(), st[0].getY(), st[0].getYaw(), st[1][0], st[1][1]])

    def set_z(st, z):
        st[0].setXY(float(z[0]), float(z[1])); st[0].setYaw(_wrap(float(z[2])))
        st[1][0] = float(z[3]); st[1][1] = float(z[4])

    n_checks = [0]

    def valid(st):
        n_checks[0] += 1
        return bool(si.satisfiesBounds(st)) and chk.is_free(to_z(st), clearance)

    si.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    si.setup()

    def eef_error(z):
        e = np.asarray(am.planar_eef(z), float)
        dp = math.hypot(e[0] - target[0], e[1] - target[1])
        dh = abs(_wrap(e[2] - target[2]))
        return dp, dh

    class EefGoal(ob.GoalSampleableRegion):
        def __init__(self, si_):
            super().__init__(si_)
            self.setThreshold(pos_tol)

        def distanceGoal(self, st):
            dp, dh = eef_error(to_z(st))
            return max(dp, dh * pos_tol / heading_tol)

        def sampleGoal(self, st):
            for _ in range(200):
                t1 = rng.uniform(problem.joint_lo[0], problem.joint_hi[0])
                t3 = rng.uniform(problem.joint_lo[1], problem.joint_hi[1])
                z = body_pose_for_eef(cfg, target, t1, t3)
                if ws[0] <= z[0] <= ws[1] and ws[2] <= z[1] <= ws[3] and chk.is_free(z, clearance):
                    break
            set_z(st, z)

        def maxSampleCount(self):
            return 1 << 30

    start = space.allocState()
    set_z(start, problem.start)
    if not valid(start):
        raise ValueError(f"{sc.source}: RRT*: the start z_sys is in collision or out of bounds")
    pdef = ob.ProblemDefinition(si)
    pdef.addStartState(start)
    goal = EefGoal(si)
    pdef.setGoal(goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.RRTstar(si)
    planner.setProblemDefinition(pdef)
    planner.setRange(float(step_range))
    planner.setGoalBias(float(goal_bias))
    planner.setup()

    first = {"t": None, "cost": None, "iter": None}
    t0 = time.perf_counter()

    def stop():
        now = time.perf_counter() - t0
        if first["t"] is None:
            c = float(planner.bestCost().value())   # infinite until the tree reaches the goal region
            if math.isfinite(c):
                first["t"], first["iter"], first["cost"] = now, int(planner.numIterations()), c
        if max_iterations is not None and planner.numIterations() >= max_iterations:
            return True
        return budget_s is not None and now >= budget_s

    status = planner.solve(ob.PlannerTerminationCondition(stop))
    elapsed = time.perf_counter() - t0
    stop()  # a solution found in the last iteration
    info = {"status": str(status), "iterations": int(planner.numIterations()), "state_checks": int(n_checks[0]),
            "time_to_first_s": first["t"], "iterations_to_first": first["iter"], "first_cost": first["cost"],
            "budget_s": budget_s, "max_iterations": max_iterations, "step_range": step_range, "goal_bias": goal_bias,
            "clearance": clearance, "resolution": resolution}
    if not pdef.hasExactSolution():
        return Result("rrt_star", seed, None, None, elapsed, info=info,
                      error=f"RRT*: no exact solution within the budget ({info['iterations']} iterations)")
    path = pdef.getSolutionPath()
    info["final_cost"] = float(path.length())
    # densify at the validity resolution so the path is evaluated where it was checked
    path.interpolate(max(path.getStateCount(), int(math.ceil(path.length() / resolution)) + 1))
    z = np.array([to_z(path.getState(k)) for k in range(path.getStateCount())])
    z[:, 2] = np.unwrap(z[:, 2])
    return Result("rrt_star", seed, s_by_distance(z), z, elapsed, info=info)



def _worker(scenario_source, seed, options):
    r = solve(make_problem(scenario_source), seed, **options)
    return r


def run_rrt_star(problem: Problem, seed: int = 0, in_process: bool = False, **options) -> Result:
    """RRT* run. in_process=False (default) runs it in a fresh spawned process so that
    ompl.util.RNG.setSeed takes effect (reproducible with max_iterations)."""
    opts = {k: v for k, v in DEFAULTS.items()}
    opts.update({k: v for k, v in options.items() if k in DEFAULTS or k in ("pos_tol", "heading_tol")})
    if in_process:
        return solve(problem, seed, **opts)
    import concurrent.futures as cf
    import multiprocessing as mp

    with cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as ex:
        return ex.submit(_worker, problem.scenario, seed, opts).result()
