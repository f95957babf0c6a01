"""Whole-body plan of a scenario: global Voronoi path (sec. 3.2) + equilibrium-manifold local
planner (sec. 3.3-3.5), the controller targets of eq. 11 and the Table-1 metrics.

    from sqam_tools.planner import plan
    p = plan("lab")                 # bundled name, path or Scenario
    q_t, theta_t = p.targets(t)     # eq. 11, vectorized over t

Errors (ValueError naming what and where): start in collision, target inside an obstacle,
target out of the arm's reach from every collision-free body pose, no path.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import _core, geometry, metrics
from ..geometry import Superquadric
from ..model import AerialManipulator
from ..scenario import Scenario, load_scenario
from .flight_level import FlightLevel, PlanarObstacles, planar_obstacles
from .kinematics import PlanarKinematics
from .local import ViaOptions, approach_splice, attracting_poses, local_settings, run_local
from .voronoi import GlobalPath, PathCost, build_voronoi, shortest_path

ROBOT_SQ_NAMES = ("propeller_0", "propeller_1", "propeller_2", "propeller_3", "propeller_4", "propeller_5",
                  "link_1", "link_2")


@dataclass
class Plan:
    scenario: Scenario
    s: np.ndarray              # (N,) path parameter
    z_sys: np.ndarray          # (N, 5) [x, y, psi, theta1, theta3]
    eef: np.ndarray            # (N, 3) end-effector [x, y, heading]
    u: np.ndarray              # (N, 3) attracting pose
    body_poses: np.ndarray     # (N, 8, 3, 3) planar poses of the robot SQs
    body_shapes: np.ndarray    # (8, 3) a1, a2, eps
    obstacle_poses: np.ndarray  # (m, 3, 3)
    obstacle_shapes: np.ndarray  # (m, 3)
    path: GlobalPath
    u_via: np.ndarray
    s_via: np.ndarray
    info: dict
    timing: dict
    metrics: dict = field(default_factory=dict)
    altitude: float = 1.0
    duration: float = 30.0

    def z_at(self, s):
        """z_sys at path parameters s (linear interpolation of the samples)."""
        s = np.clip(np.asarray(s, float), 0.0, 1.0)
        return np.stack([np.interp(s, self.s, self.z_sys[:, c]) for c in range(5)], axis=-1)

    def targets(self, t):
        """eq. 11: q_t = [z1; z2; h_t; 0; 0; z3], theta_t = [z4; 0; z5] at s = t / T_d (clipped)."""
        z = self.z_at(np.asarray(t, float) / self.duration)
        zero = np.zeros(z.shape[:-1])
        q = np.stack([z[..., 0], z[..., 1], np.full(z.shape[:-1], self.altitude), zero, zero, z[..., 2]], axis=-1)
        th = np.stack([z[..., 3], zero, z[..., 4]], axis=-1)
        return q, th


def _robot(am: AerialManipulator) -> tuple[list, np.ndarray]:
    sqs = am.robot_superquadrics(planar=True)
    return sqs, np.array([[q.a[0], q.a[1], q.eps[0]] for q in sqs])


def _group_note(po: PlanarObstacles, groups, j: int) -> str:
    """' (one obstacle with a, b, c)' when planar obstacle j is part of a union, else ''.
    groups: a callable returning the groups (built only when a message needs them)."""
    for g in (groups() if groups else ()):
        if j in g and len(g) > 1:
            return f" (one obstacle with {', '.join(repr(po.names[k]) for k in g if k != j)})"
    return ""


def _check_start(sc, planner, po: PlanarObstacles, groups=None):
    """Every (robot SQ, obstacle) pair must be apart at the start (the planner's closest points;
    culled pairs are farther apart than the cull distance)."""
    if len(po.index) == 0:
        return
    planner.evaluate(sc.start, np.zeros(3), 0)
    pr = planner.pairs()
    d = np.where(pr["active"], pr["distance"], np.inf)
    planner.reset()
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    if d[i, j] <= 0.0:
        raise ValueError(
            f"{sc.source}: start z_sys = {np.round(sc.start, 4).tolist()} is in collision: robot "
            f"{ROBOT_SQ_NAMES[i]} at {np.round(pr['p_robot'][i, j], 3).tolist()} penetrates obstacle "
            f"'{po.names[j]}'{_group_note(po, groups, j)} by {-d[i, j]:.4f} m")


def _check_target(sc, obst, obst_poses, po: PlanarObstacles, groups=None):
    x = np.asarray(sc.target[:2], float)
    for j, o in enumerate(obst):
        if o.F(x, obst_poses[j]) < 0.0:
            ob = sc.obstacles[po.index[j]]
            raise ValueError(f"{sc.source}: target end-effector position {x.tolist()} lies inside obstacle "
                             f"'{ob.name}'{_group_note(po, groups, j)} at {ob.position[:2].tolist()}")


def body_pose_for_eef(cfg, eef, theta1, theta3):
    """z_sys that puts the end-effector at eef = [x, y, heading] with the given joint angles."""
    arm = cfg["arm"]
    l1, l2 = arm["link_lengths"]
    m = np.asarray(arm["mount"], float)[:2]
    h = eef[2]
    o2 = np.asarray(eef[:2]) - l2 * np.array([np.cos(h), np.sin(h)])
    h1 = h - theta3
    o1 = o2 - l1 * np.array([np.cos(h1), np.sin(h1)])
    psi = h1 - theta1
    c, s = np.cos(psi), np.sin(psi)
    base = o1 - np.array([c * m[0] - s * m[1], s * m[0] + c * m[1]])
    return np.array([base[0], base[1], psi, theta1, theta3])


def reach_pose(cfg, target, is_free, grid: int = 13):
    """The first body pose z_sys with the end-effector on `target` for which is_free(z) holds,
    over a grid x grid set of (theta1, theta3) within the joint limits, smallest |theta| first;
    None if there is none. Shared by the planner's reach check and the MPPI baseline's goal."""
    lo, hi = np.deg2rad(cfg["arm"]["joint_min_deg"]), np.deg2rad(cfg["arm"]["joint_max_deg"])
    t1 = np.linspace(lo[0], hi[0], grid)
    t3 = np.linspace(lo[2], hi[2], grid)
    cand = sorted(((a, b) for a in t1 for b in t3), key=lambda ab: ab[0] ** 2 + ab[1] ** 2)
    for a, b in cand:
        z = body_pose_for_eef(cfg, target, a, b)
        if is_free(z):
            return z
    return None


def _check_reach(sc, cfg, planner, grid: int = 13):
    """Some collision-free body pose must put the end-effector on the target (joint-angle grid,
    smallest |theta| first; stops at the first free pose, which it returns)."""
    z = reach_pose(cfg, sc.target, lambda zz: planner.evaluate(zz, sc.target, 0)["min_distance"] > 0.0, grid)
    planner.reset()
    if z is None:
        raise ValueError(f"{sc.source}: target {np.round(sc.target, 4).tolist()} is out of the arm's reach from any "
                         f"collision-free body pose (checked a {grid}x{grid} grid of (theta1, theta3) within the joint limits)")
    return z


def footprint_radius(cfg) -> float:
    """The vehicle's footprint radius [m]: rotor distance + propeller-disc semi-axis."""
    v, pr = cfg["vehicle"], cfg["propellers"]
    return float(v["arm_length"] + max(pr["semi_axes"][:2]))


@dataclass(frozen=True)
class AdaptiveMargin:
    """The margin d' of W_px (eq. 7) from the clearance the target allows (docs/planner.md).

    Every path ends with the end-effector on the target, so no plan can keep more whole-body
    clearance than the target pose allows. The target clearance c_t is the whole-body distance
    (C++ ``PlanarCollisionChecker``, true obstacle SQs of the scenario) of the reach check's pose:
    the free target pose with the smallest joint angles, the one W_post pulls the settled
    state towards. The planner then uses d' = clip(c_t - buffer, floor, cap): where the scene
    leaves room, W_px keeps the robot further out than the fixed floor margin, and at the target
    the settled state stays `buffer` outside the margin band, so W_px does not fight W_tgt there.
    An explicit ``settings={"margin": ...}`` in ``plan`` fixes d' instead.
    """

    floor: float | None = None          # [m] never less; None: the config's local_planner.margin (0.04 m)
    cap: float = 0.08                   # [m] never more (2 x floor; a floor above it wins)
    buffer: float = 0.0075              # [m] kept between the target clearance and d' (7.5 d0)
    #: True when `floor` was left unset: :func:`plan` then uses the config's local_planner.margin
    #: (``floor`` shows the C++ default until then).
    floor_from_config: bool = field(init=False, default=False)

    def __post_init__(self):
        if self.floor is None:
            object.__setattr__(self, "floor_from_config", True)
            object.__setattr__(self, "floor", float(_core.LocalPlannerSettings().margin))
        for k in ("floor", "cap", "buffer"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"AdaptiveMargin.{k} must be finite and >= 0, got {v!r}")
        if self.cap < self.floor:
            raise ValueError(f"AdaptiveMargin.cap ({self.cap}) must be >= floor ({self.floor})")

    def margin(self, target_clearance: float, floor: float | None = None) -> float:
        """d' for a target clearance; `floor` (plan: the config's local_planner.margin) replaces
        an unset ``self.floor``. A floor above `cap` wins (d' is never below it)."""
        lo = floor if (self.floor_from_config and floor is not None) else self.floor
        return float(np.clip(target_clearance - self.buffer, lo, max(self.cap, lo)))


def target_clearance(chk, z_target, cutoff: float = 1.0) -> float:
    """Whole-body clearance [m] of the body pose z_target (chk: _core.PlanarCollisionChecker on
    the true obstacle SQs)."""
    return float(chk.min_distances(np.asarray(z_target, float)[None], cutoff)[0])


def body_path_cost(cfg, obst_shapes, obst_poses, arm_zone: float | None = None, penalty: float = 100.0,
                   border_factor: float = 1.5, n_boundary: int = 32, attach_reach: float = 1.5, avoid=()) -> PathCost:
    """The global search's body-aware cost (voronoi.PathCost): min clearance = the vehicle's
    footprint radius (rotor distance + disc radius), arm zone = 1.2 x arm reach (graph distance
    to the target within which only the arm has to enter), clearance from polygonized obstacle
    boundaries; start and goal join every Voronoi edge within `attach_reach` [m] by a free
    connector (0: their nearest edge only). avoid: discs (x, y, r) [m] whose graph pieces cost as
    if the body did not fit there (:func:`plan`'s route repair round a place where the local
    planner stalled)."""
    if not (np.isfinite(attach_reach) and attach_reach >= 0.0):
        raise ValueError(f"global_options.attach_reach = {attach_reach!r}: expected a finite distance >= 0 [m]")
    avoid = np.asarray(list(avoid), float).reshape(-1, 3)
    if not np.all(np.isfinite(avoid)) or np.any(avoid[:, 2] <= 0):
        raise ValueError(f"global_options.avoid = {avoid.tolist()!r}: expected discs (x, y, r) [m] with r > 0")
    r_body = footprint_radius(cfg)
    if arm_zone is None:
        arm_zone = 1.2 * float(sum(cfg["arm"]["link_lengths"]))
    bnd = [metrics.boundary(sh, n_boundary) @ T[:2, :2].T + T[:2, 2] for sh, T in zip(obst_shapes, obst_poses)]
    sqs = [Superquadric(sh[:2], [sh[2]]) for sh in np.asarray(obst_shapes).reshape(-1, 3)]
    centres = np.asarray(obst_poses).reshape(-1, 3, 3)[:, :2, 2]
    radii = np.hypot(np.asarray(obst_shapes).reshape(-1, 3)[:, 0], np.asarray(obst_shapes).reshape(-1, 3)[:, 1])

    def clearance(mid):
        """Distance to the nearest obstacle where it is below r_body (else a lower bound >= r_body);
        -1 inside an obstacle (a bisector between unions of SQs can cross a member: the global
        search drops such pieces)."""
        mid = np.asarray(mid, float)
        out = np.full(len(mid), np.inf)
        for c, r, b, sq, T in zip(centres, radii, bnd, sqs, obst_poses):
            lb = np.linalg.norm(mid - c, axis=1) - r   # bounding-circle lower bound
            near = lb < r_body
            out = np.minimum(out, np.where(near, np.inf, lb))
            if near.any():
                d = np.sqrt(((mid[near, None, :] - b[None]) ** 2).sum(-1).min(axis=1))
                inner = lb[near] < 0.0  # only points inside the bounding circle can be inside
                if inner.any():
                    d[inner] = np.where(sq.F(mid[near][inner], T) < 0.0, -1.0, d[inner])
                out[near] = np.minimum(out[near], d)
        for x, y, r in avoid:  # below the footprint (penalized), never negative (not dropped)
            inside = np.hypot(mid[:, 0] - x, mid[:, 1] - y) < r
            out[inside] = np.minimum(out[inside], 0.5 * r_body)
        return out

    return PathCost(clearance, r_body, arm_zone, penalty, border_factor, attach_reach=float(attach_reach))


ROUTE_REPAIRS = 2          # re-routes round a place where the local planner stalled
ROUTE_REPAIR_RADIUS = 0.6  # [m] radius of the disc whose graph pieces a repair costs as blocked


class _Attempt:
    """A route and the local planner's run along it, ranked by :meth:`rank`."""

    def __init__(self, opts, path, approach, u_via, s_via, s, z, u, info, geom, target, margin):
        self.opts, self.path, self.approach, self.u_via, self.s_via = opts, path, approach, u_via, s_via
        self.s, self.z, self.u, self.info = s, z, u, info
        eef = geom.eef_many(z)
        self.end = eef[-1]
        ok, self.end_error, _ = metrics.reached(self.end, target)
        self.min_distance = float(info["min_distance"])
        self.ok = bool(ok and str(info["status"]) == "solved" and self.min_distance > 0.0)
        self.clear = self.ok and self.min_distance >= margin
        self._margin = margin
        self.length = float(np.linalg.norm(np.diff(eef[:, :2], axis=0), axis=1).sum())

    def rank(self):
        """Reaching collision-free first, then the local planner's min distance up to d', then
        the shorter end-effector path; failed attempts by how near the target they end."""
        if self.ok:
            return (1, min(self.min_distance, self._margin), -self.length)
        return (0, -self.end_error, 0.0)


def _route(sc, cfg, diagram, eef0, obst_shapes, obst_poses, opts, vo, body_ok):
    """The global route (body-aware Dijkstra on the Voronoi graph, global_options `opts`), its
    straight approach and the via points of eq. 10a."""
    cost = body_path_cost(cfg, obst_shapes, obst_poses, **opts)
    try:
        path = shortest_path(diagram, eef0[:2], sc.target[:2], cost=cost)
    except ValueError as exc:
        raise ValueError(f"{sc.source}: no path from the start end-effector position {np.round(eef0[:2], 3).tolist()} "
                         f"to the target {np.round(sc.target[:2], 3).tolist()}: {exc}") from None
    points, approach = approach_splice(path.points, sc.target, vo.approach_length, cost.clearance, body_ok, 0.04)
    u_via, s_via = attracting_poses(points, eef0, sc.target, vo)
    return path, approach, u_via, s_via


def plan(scenario, local_planner=None, via: ViaOptions | None = None, settings: dict | None = None,
         compute_metrics: bool = True, global_options: dict | None = None, settle_fraction: float = 0.05,
         adaptive_margin: AdaptiveMargin | None = AdaptiveMargin(),
         flight_level: FlightLevel = FlightLevel()) -> Plan:
    """Plan a scenario (bundled name, path, dict or Scenario).

    local_planner: the integration of eq. 10a-b, a callable with :func:`~.local.run_local`'s
    signature (None: run_local, the C++ planner); the tests and benchmarks/bench_planner.py pass
    the numpy reference's loop through it (python/tests/parity.py).

    adaptive_margin: d' from the target clearance (:class:`AdaptiveMargin`); None, or an explicit
    ``settings={"margin": ...}``, keeps a fixed d'. flight_level: the robot's vertical band
    (:class:`FlightLevel`); the planner sees each obstacle's largest section inside it.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    am = AerialManipulator(str(sc.robot))
    cfg = am.config
    _, body_shapes = _robot(am)
    po = planar_obstacles(sc, am, flight_level)
    obst, obst_shapes, obst_poses = po.superquadrics(), po.shapes, po.poses
    st = local_settings(cfg, **(settings or {}))

    t0, c0 = time.perf_counter(), time.thread_time()
    planner = _core.PlanarPlanner(am.core, st, obst_shapes, obst_poses)

    def groups():
        return build_voronoi(obst, obst_poses, sc.workspace, geometry).groups

    _check_start(sc, planner, po, groups)
    _check_target(sc, obst, obst_poses, po, groups)
    z_reach = _check_reach(sc, cfg, planner)
    chk = _core.PlanarCollisionChecker(am.core, obst_shapes, obst_poses)
    c_t = target_clearance(chk, z_reach)
    if adaptive_margin is not None and "margin" not in (settings or {}):
        st = local_settings(cfg, **{**(settings or {}), "margin": adaptive_margin.margin(c_t, cfg["local_planner"]["margin"])})
        planner = _core.PlanarPlanner(am.core, st, obst_shapes, obst_poses)
    t_check = time.perf_counter()
    diagram = build_voronoi(obst, obst_poses, sc.workspace, geometry)  # C++ proximity kernels
    eef0 = np.asarray(am.planar_eef(sc.start), float)
    vo = via or ViaOptions()
    geom = PlanarKinematics.from_config(cfg)

    def body_ok(pts):
        """The robot in the reach check's posture, end-effector on pts with the target heading, keeps d'."""
        Z = np.array([body_pose_for_eef(cfg, [x, y, sc.target[2]], z_reach[3], z_reach[4]) for x, y in pts])
        return bool(chk.min_distances(Z, 2.0 * st.margin).min() >= st.margin)

    spent = [0.0, 0.0]  # wall time of the global routes and of the local planner runs [s]

    def attempt(opts):
        """One global route (global_options `opts`) and the local planner along it."""
        ta = time.perf_counter()
        path, approach, u_via, s_via = _route(sc, cfg, diagram, eef0, obst_shapes, obst_poses, opts, vo, body_ok)
        tb = time.perf_counter()
        s, z, u, info = (local_planner or run_local)(am, cfg, obst_shapes, obst_poses, sc.start, u_via, s_via, st,
                                                     planner)
        spent[0] += tb - ta
        spent[1] += time.perf_counter() - tb
        return _Attempt(opts, path, approach, u_via, s_via, np.array(s), np.array(z), np.array(u), info, geom,
                        sc.target, float(st.margin))

    # Candidate routes (docs/planner.md "Route selection"): start and goal joined to every edge
    # near them (the default) and, unless that plan reaches the target keeping d', joined to their
    # nearest edge only; the better plan wins (reaching the target collision-free first, then
    # clearance up to d', then the shorter end-effector path). Where neither reaches the target
    # because the local planner stalls away from it, the graph pieces round the stall are costed
    # as blocked and the search runs again (route repair, up to ROUTE_REPAIRS times).
    base = dict(global_options or {})
    best = attempt(base)
    tries = 1
    if not best.clear and base.get("attach_reach", 1.0) > 0.0:
        best = max(best, attempt({**base, "attach_reach": 0.0}), key=_Attempt.rank)
        tries += 1
    for _ in range(ROUTE_REPAIRS):
        if best.ok or best.end_error <= ROUTE_REPAIR_RADIUS:
            break
        stall = (float(best.end[0]), float(best.end[1]), ROUTE_REPAIR_RADIUS)
        best = max(best, attempt({**best.opts, "avoid": [*best.opts.get("avoid", ()), stall]}), key=_Attempt.rank)
        tries += 1
    path, approach, u_via, s_via, s, z, u, info = (best.path, best.approach, best.u_via, best.s_via, best.s, best.z,
                                                   best.u, best.info)
    t_global = t_check + spent[0]
    t_local = t_global + spent[1]
    c_local = time.thread_time()

    # The settling samples (all at s = 1 from the integrator) get the last `settle_fraction` of
    # s, uniformly, so the controller's targets move continuously into the settled state; the
    # path phase is compressed to [0, 1 - settle_fraction]. settle_shift_m: base motion while settling.
    n_settle = int(info["settle_steps"])
    n_path = len(s) - n_settle
    settle_shift = float(np.linalg.norm(z[-1, :2] - z[n_path - 1, :2]))
    s_out = np.asarray(s, float).copy()
    if info["status"] == "solved":
        s_out[n_path - 1] = 1.0  # the path phase ends at s = 1 (exactly, not to rounding)
    if n_settle > 0:
        s_out[:n_path] *= 1.0 - settle_fraction
        s_out[n_path:] = 1.0 - settle_fraction + settle_fraction * np.arange(1, n_settle + 1) / n_settle
    z_out, u_out = z, u
    eef = geom.eef_many(z_out)
    poses = geom.sq_poses_many(z_out)
    timing = {"checks_s": t_check - t0, "global_s": t_global - t_check, "local_s": t_local - t_global,
              "planning_s": t_local - t0, "planning_cpu_s": c_local - c0}
    info = dict(info)
    info["settle_shift_m"] = settle_shift
    info["margin_m"] = float(st.margin)
    info["straight_approach"] = bool(approach)
    info["route_options"] = {k: v for k, v in best.opts.items() if k in ("attach_reach", "avoid")}
    info["route_tries"] = tries
    info["target_clearance_m"] = c_t
    info["flight_band_m"] = po.band
    info["obstacles_in_plane"] = po.names
    info["obstacles_out_of_plane"] = po.dropped
    info["groups"] = tuple(tuple(po.names[k] for k in g) for g in diagram.groups)
    p = Plan(sc, s_out, z_out, eef, u_out, poses, body_shapes, obst_poses, obst_shapes, path, u_via, s_via, info,
             timing, altitude=sc.altitude, duration=sc.duration)
    if compute_metrics:
        p.metrics = metrics.compute(
            s_out, eef, lambda su: geom.sq_poses_many(p.z_at(su)), body_shapes, obst_poses,
            obst_shapes, sc.target, timing["planning_s"], sc.duration)
    return p
