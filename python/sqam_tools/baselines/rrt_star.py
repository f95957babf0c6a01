"""RRT* baseline (paper sec. 4: "RRT* is sampled in z_sys with geometric collision checking";
Karaman & Frazzoli 2011) with OMPL's own ``geometric.RRTstar`` (the ``ompl`` wheel).

* State space: SE(2) for (x, y, psi) (OMPL's SE2StateSpace: R^2 in the scenario's workspace,
  SO(2) yaw; its distance is |dxy| + 0.5 |dpsi|) x R^2 for (theta1, theta3) within the arm's
  joint limits (subspace weight 0.5, so one unit of distance moves a robot point by at most
  ~2 m).
* Validity: the whole-body SQ check in C++ (``_core.PlanarCollisionChecker``: every
  (robot SQ, obstacle SQ) pair farther apart than ``clearance``, default 0). Motions are checked
  as OMPL's discrete motion validator checks them with the checking fraction ``resolution`` /
  the space's maximum extent (default 5 mm): OMPL's compound space applies that fraction to
  each component's own extent (:func:`motion_steps`), so the steps are finer than 5 mm of the
  compound distance, e.g. on the bundled tree 2.7 mm of |dxy|, 1.4 mrad of yaw, 3.3 mrad of
  |dtheta| (``info['motion_steps']``). ``motion_validator="cpp"`` (default): a MotionValidator whose checkMotion
  makes one call per motion into ``PlanarCollisionChecker.check_motion``, which walks the
  segment in C++ with the semantics of OMPL's DiscreteMotionValidator (same states, same
  metric; tested against it). ``"ompl"``: OMPL's DiscreteMotionValidator calling a Python
  state-validity callback per state (one Python crossing per 5 mm; kept to measure the
  difference). The wheel's bindings (nanobind) take validity only as Python callables or
  Python subclasses, so one crossing per motion is the least Python the wheel allows.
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
  iterations, path cost at the first solution and at the end, the cost-vs-time curve
  (``cost_curve``: [t, iteration, cost] at every improvement of the best cost, polled in the
  termination condition, which OMPL evaluates once per iteration) and from it
  ``time_to_within_10pct_s`` / ``time_to_within_1pct_s``: the first time the best cost was
  within 10 % / 1 % of the cost at the end of the run (relative to the budget's cost, so they
  depend on the budget).
"""
from __future__ import annotations

import math
import time

import numpy as np

from .common import Problem, Result, make_problem, s_by_distance

DEFAULTS = {"budget_s": 10.0, "max_iterations": None, "step_range": 0.3, "goal_bias": 0.05, "clearance": 0.0,
            "resolution": 0.005, "joint_weight": 0.5, "motion_validator": "cpp"}
MOTION_VALIDATORS = ("cpp", "ompl")


def _wrap(a):
    return math.remainder(a, 2.0 * math.pi)


def state_space(problem: Problem, joint_weight: float = 0.5):
    """OMPL state space of z_sys: SE(2) (workspace bounds) x R^2 (joint limits, subspace weight
    joint_weight). Returns (compound, se2, joints)."""
    from ompl import base as ob

    ws = np.asarray(problem.scenario.workspace, float)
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
    return space, se2, joints


def motion_steps(space, se2, joints) -> list:
    """The steps [xy m, yaw rad, joints rad] at which OMPL's discrete motion validator checks a
    motion in this space: OMPL's compound space splits a motion into the largest, over its
    components (R^2, SO(2), the joints' R^2), of ceil(component distance / (the component's
    maximum extent x the validity-checking fraction)) segments; the subspace weights do not
    enter (so ``resolution`` = 5 mm of the compound extent is a finer step per component)."""
    frac = float(space.getLongestValidSegmentFraction())
    steps = [se2.getSubspace(0).getMaximumExtent() * frac, se2.getSubspace(1).getMaximumExtent() * frac,
             joints.getMaximumExtent() * frac]
    if not all(x > 0.0 and math.isfinite(x) for x in steps):
        raise RuntimeError(f"RRT*: OMPL's motion steps {steps!r} (call after setting the resolution)")
    return steps


def to_z(st) -> np.ndarray:
    """z_sys of a state of :func:`state_space`."""
    return np.array([st[0].getX(), st[0].getY(), st[0].getYaw(), st[1][0], st[1][1]])


def set_z(st, z):
    """Write z_sys into a state of :func:`state_space` (psi wrapped to [-pi, pi])."""
    st[0].setXY(float(z[0]), float(z[1])); st[0].setYaw(_wrap(float(z[2])))
    st[1][0] = float(z[3]); st[1][1] = float(z[4])


def _check_solve_args(budget_s, max_iterations, motion_validator, resolution, joint_weight) -> None:
    if budget_s is None and max_iterations is None:
        raise ValueError("RRT*: give budget_s and/or max_iterations")
    if motion_validator not in MOTION_VALIDATORS:
        raise ValueError(f"RRT*: motion_validator {motion_validator!r} (known: {', '.join(MOTION_VALIDATORS)})")
    if not (resolution > 0.0 and math.isfinite(resolution)):
        raise ValueError(f"RRT*: resolution must be finite and > 0, got {resolution!r}")
    if not (joint_weight > 0.0 and math.isfinite(joint_weight)):
        raise ValueError(f"RRT*: joint_weight must be finite and > 0, got {joint_weight!r}")


class _Validity:
    """State and motion validity of :func:`solve` on a SpaceInformation, with their counts.
    ``motion_validator`` (kept referenced here for as long as OMPL uses it) is the C++ walk
    (``"cpp"``) or None (OMPL's DiscreteMotionValidator over ``valid``)."""

    def __init__(self, problem: Problem, si, space, clearance: float, resolution: float, motion_validator: str):
        from ompl import base as ob

        chk = problem.checker
        ws = np.asarray(problem.scenario.workspace, float)
        self.n_checks = [0]
        self.n_motions = [0]
        self.steps = [math.nan] * 3   # xy [m], yaw [rad], joints [rad]; set after si.setup()
        n_checks, n_motions, steps = self.n_checks, self.n_motions, self.steps

        def valid(st):
            n_checks[0] += 1
            return bool(si.satisfiesBounds(st)) and chk.is_free(to_z(st), clearance)

        self.valid = valid
        si.setStateValidityChecker(valid)
        si.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
        lo = (ws[0], ws[2], float(problem.joint_lo[0]), float(problem.joint_lo[1]))
        hi = (ws[1], ws[3], float(problem.joint_hi[0]), float(problem.joint_hi[1]))
        check_motion = chk.check_motion

        class CppMotionValidator(ob.MotionValidator):
            """checkMotion(s1, s2): one C++ call per motion (s1 is assumed valid, as in OMPL)."""

            def checkMotion(self, s1, s2):
                xy_step, yaw_step, joint_step = steps
                a0, a1 = s1[0], s1[1]
                b0, b1 = s2[0], s2[1]
                zb = (b0.getX(), b0.getY(), b0.getYaw(), b1[0], b1[1])
                n_motions[0] += 1
                # the bounds part of OMPL's isValid(s2) (interior states of a motion between in-bound
                # states are in bounds: the bounds are a box, yaw is SO(2))
                if not (lo[0] <= zb[0] <= hi[0] and lo[1] <= zb[1] <= hi[1] and lo[2] <= zb[3] <= hi[2]
                        and lo[3] <= zb[4] <= hi[3]):
                    n_checks[0] += 1
                    return False
                ok, n = check_motion((a0.getX(), a0.getY(), a0.getYaw(), a1[0], a1[1]), zb, clearance, xy_step,
                                     yaw_step, joint_step)
                n_checks[0] += n
                return ok

        self.motion_validator = None
        if motion_validator == "cpp":
            self.motion_validator = CppMotionValidator(si)
            si.setMotionValidator(self.motion_validator)


def _eef_goal(si, problem: Problem, rng, clearance: float, pos_tol: float, heading_tol: float):
    """The goal region of :func:`solve`: end-effector within pos_tol / heading_tol of the target,
    sampled by inverse kinematics (module doc)."""
    from ompl import base as ob

    from ..planner.plan import body_pose_for_eef

    chk, am, cfg, target = problem.checker, problem.am, problem.cfg, problem.target
    ws = np.asarray(problem.scenario.workspace, float)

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

    return EefGoal(si)


def _solve_to_budget(planner, budget_s, max_iterations):
    """planner.solve until the budget, polling the best cost once per iteration (OMPL's RRT*
    evaluates the termination condition once per iteration). Returns (status, cost curve
    [[t, iteration, best cost]] at every improvement, wall clock [s], process CPU time [s])."""
    from ompl import base as ob

    curve = []   # [t, iteration, best cost] at every improvement
    best = [math.inf]
    t0 = time.perf_counter()
    best_cost, num_iterations = planner.bestCost, planner.numIterations

    def stop():
        now = time.perf_counter() - t0
        c = best_cost().value()   # infinite until the tree reaches the goal region
        it = num_iterations()
        if c < best[0]:
            best[0] = c
            curve.append([now, int(it), float(c)])
        if max_iterations is not None and it >= max_iterations:
            return True
        return budget_s is not None and now >= budget_s

    cpu0 = time.process_time()
    status = planner.solve(ob.PlannerTerminationCondition(stop))
    elapsed = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    stop()  # a solution found in the last iteration
    return status, curve, elapsed, cpu


def solve(problem: Problem, seed: int = 0, budget_s: float | None = 10.0, max_iterations: int | None = None,
          step_range: float = 0.3, goal_bias: float = 0.05, clearance: float = 0.0, resolution: float = 0.005,
          joint_weight: float = 0.5, pos_tol: float | None = None, heading_tol: float | None = None,
          motion_validator: str = "cpp") -> Result:
    """Run OMPL's RRT* in this process (seed with ompl.util.RNG.setSeed before any OMPL sampling)."""
    from ompl import base as ob, geometric as og, util as ou

    from .. import metrics

    _check_solve_args(budget_s, max_iterations, motion_validator, resolution, joint_weight)
    pos_tol = metrics.POS_TOL if pos_tol is None else pos_tol
    heading_tol = metrics.HEADING_TOL if heading_tol is None else heading_tol
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(int(seed) + 1)   # OMPL rejects seed 0
    rng = np.random.default_rng(seed)
    sc = problem.scenario

    space, se2, joints = state_space(problem, joint_weight)
    si = ob.SpaceInformation(space)
    vd = _Validity(problem, si, space, clearance, resolution, motion_validator)
    si.setup()
    # OMPL's compound space splits a motion into max over its components (R^2, SO(2), joints' R^2)
    # of ceil(component distance / (component's maximum extent x the checking fraction)) segments
    # (the subspace weights do not enter): the same steps for the C++ walk
    steps = vd.steps
    steps[:] = motion_steps(space, se2, joints)

    start = space.allocState()
    set_z(start, problem.start)
    if not vd.valid(start):
        raise ValueError(f"{sc.source}: RRT*: the start z_sys is in collision or out of bounds")
    pdef = ob.ProblemDefinition(si)
    pdef.addStartState(start)
    goal = _eef_goal(si, problem, rng, clearance, pos_tol, heading_tol)
    pdef.setGoal(goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.RRTstar(si)
    planner.setProblemDefinition(pdef)
    planner.setRange(float(step_range))
    planner.setGoalBias(float(goal_bias))
    planner.setup()

    vd.n_checks[0] = 0
    status, curve, elapsed, cpu = _solve_to_budget(planner, budget_s, max_iterations)
    first = curve[0] if curve else [None, None, None]
    info = {"status": str(status), "iterations": int(planner.numIterations()), "state_checks": int(vd.n_checks[0]),
            "motion_checks": int(vd.n_motions[0]) if motion_validator == "cpp" else None,
            "iterations_per_s": float(planner.numIterations()) / elapsed if elapsed > 0 else None,
            "solve_cpu_s": cpu,   # process CPU time of the solve (less sensitive to other load than the wall clock)
            "time_to_first_s": first[0], "iterations_to_first": first[1], "first_cost": first[2],
            "cost_curve": curve, "motion_validator": motion_validator,
            "budget_s": budget_s, "max_iterations": max_iterations, "step_range": step_range, "goal_bias": goal_bias,
            "clearance": clearance, "resolution": resolution,
            "motion_steps": {"xy_m": steps[0], "yaw_rad": steps[1], "joints_rad": steps[2]}}
    info.update(convergence_times(curve))
    if not pdef.hasExactSolution():
        return Result("rrt_star", seed, None, None, elapsed, info=info,
                      error=f"RRT*: no exact solution within the budget ({info['iterations']} iterations)")
    path = pdef.getSolutionPath()
    info["final_cost"] = float(path.length())   # = the curve's last cost (path-length objective)
    # densify at the validity resolution so the path is evaluated where it was checked
    path.interpolate(max(path.getStateCount(), int(math.ceil(path.length() / resolution)) + 1))
    z = np.array([to_z(path.getState(k)) for k in range(path.getStateCount())])
    z[:, 2] = np.unwrap(z[:, 2])
    return Result("rrt_star", seed, s_by_distance(z), z, elapsed, info=info)



def convergence_times(curve) -> dict:
    """From a cost curve [[t, iteration, cost], ...] (non-increasing cost): the first time (and
    iteration) at which the best cost was within 10 % and 1 % of the final cost."""
    out = {}
    for name, frac in (("10pct", 0.10), ("1pct", 0.01)):
        t = it = None
        if curve:
            final = curve[-1][2]
            for tk, ik, ck in curve:
                if ck <= (1.0 + frac) * final:
                    t, it = tk, ik
                    break
        out[f"time_to_within_{name}_s"], out[f"iterations_to_within_{name}"] = t, it
    return out


def _worker(scenario_source, seed, options):
    r = solve(make_problem(scenario_source), seed, **options)
    return r


def run_rrt_star(problem: Problem, seed: int = 0, in_process: bool = False, **options) -> Result:
    """RRT* run. in_process=False (default) runs it in a fresh spawned process so that
    ompl.util.RNG.setSeed takes effect (reproducible with max_iterations)."""
    opts = {k: v for k, v in DEFAULTS.items()}
    unknown = sorted(k for k in options if k not in DEFAULTS and k not in ("pos_tol", "heading_tol"))
    if unknown:
        raise ValueError(f"RRT*: unknown option(s) {', '.join(unknown)} (known: {', '.join(sorted(DEFAULTS))}, pos_tol, heading_tol)")
    opts.update(options)
    if in_process:
        return solve(problem, seed, **opts)
    import concurrent.futures as cf
    import multiprocessing as mp

    with cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as ex:
        return ex.submit(_worker, problem.scenario, seed, opts).result()
