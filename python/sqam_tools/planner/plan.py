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
from scipy.spatial import cKDTree

from .. import _core, geometry, metrics
from ..geometry import Superquadric
from ..model import AerialManipulator
from ..scenario import Scenario, load_scenario
from .flight_level import FlightLevel, PlanarObstacles, planar_obstacles
from .kinematics import PlanarKinematics
from .local import ViaOptions, approach_splice, attracting_poses, local_settings, run_local, settle_schedule
from .voronoi import GlobalPath, PathCost, build_voronoi, shortest_path

PLANNERS = ("2d", "3d", "auto")  # plan(planner=...), the scenario's planner key, sqam plan/run --planner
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
    #: The 3D planner's extra coordinates of each sample (planner="3d"; None for a planar plan,
    #: whose height is `altitude` and theta2 = 0 throughout, eq. 11): vehicle height [m], pitch
    #: joint theta2 [rad], end-effector height [m].
    height: np.ndarray | None = None
    theta2: np.ndarray | None = None
    eef_height: np.ndarray | None = None
    planner: str = "2d"
    route3: np.ndarray | None = None   # (K, 3) the 3D global route of the end-effector (3D plans)

    def z_at(self, s):
        """z_sys at path parameters s (linear interpolation of the samples)."""
        s = np.clip(np.asarray(s, float), 0.0, 1.0)
        return np.stack([np.interp(s, self.s, self.z_sys[:, c]) for c in range(5)], axis=-1)

    def whole_body(self) -> np.ndarray:
        """(N, 9) the samples as whole-body poses xi = [x, y, h, 0, 0, psi, theta1, theta2, theta3]
        (eq. 11's lift: h = the altitude and theta2 = 0 for a planar plan, the planned height and
        pitch joint for a 3D one)."""
        z = np.asarray(self.z_sys, float)
        n = len(z)
        h = np.full(n, self.altitude) if self.height is None else np.asarray(self.height, float)
        t2 = np.zeros(n) if self.theta2 is None else np.asarray(self.theta2, float)
        zero = np.zeros(n)
        return np.c_[z[:, 0], z[:, 1], h, zero, zero, z[:, 2], z[:, 3], t2, z[:, 4]]

    def targets(self, t):
        """eq. 11: q_t = [z1; z2; h_t; 0; 0; z3], theta_t = [z4; 0; z5] at s = t / T_d (clipped);
        a 3D plan's height and theta2 in place of h_t and 0."""
        s = np.clip(np.asarray(t, float) / self.duration, 0.0, 1.0)
        xi = self.whole_body()
        out = np.stack([np.interp(s, self.s, xi[:, c]) for c in range(9)], axis=-1)
        return out[..., :6], out[..., 6:]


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


def body_poses_for_eef(cfg, xy, heading, theta1, theta3) -> np.ndarray:
    """(n, 5) :func:`body_pose_for_eef` of the end-effector poses [x, y, heading] for the n points
    `xy` with one heading and joint angles: the same arithmetic, row by row."""
    arm = cfg["arm"]
    l1, l2 = arm["link_lengths"]
    m = np.asarray(arm["mount"], float)[:2]
    h = heading
    o2 = np.asarray(xy, float).reshape(-1, 2) - l2 * np.array([np.cos(h), np.sin(h)])
    h1 = h - theta3
    o1 = o2 - l1 * np.array([np.cos(h1), np.sin(h1)])
    psi = h1 - theta1
    c, s = np.cos(psi), np.sin(psi)
    base = o1 - np.array([c * m[0] - s * m[1], s * m[0] + c * m[1]])
    n = len(base)
    return np.c_[base, np.full(n, psi), np.full(n, theta1), np.full(n, theta3)]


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


class ObstacleClearance:
    """The body-aware cost's clearance of points to the obstacles (:func:`body_path_cost`), with a
    k-d tree of the obstacles' bounding-circle centres (issue 21: O(points log n), not a table of
    every point against every obstacle; the values to the bit of that table).

    clearance(pts): per point the smallest of the bounding-circle lower bounds lb_j = |p - c_j| - r_j
    (sqrt(dx dx + dy dy) - r_j) over the obstacles with lb_j >= r_near and of the polygonized
    boundary distances (-1 inside, F < 0) of those with lb_j < r_near. Per radius class (a factor
    2, one k-d tree each) the K nearest centres hold every such obstacle of the class and its
    smallest far lb when the K-th centre distance minus the class's largest radius (less 1e-9 m) is
    at least r_near and the smallest far lb found (K = 2, then K = 16 for the points that failed:
    ``KS``); a point where a class fails that in every pass is answered from every obstacle.
    Superquadrics are made on first use too. inside(pts): F < 0 for some obstacle whose bounding circle holds the point.
    Boundaries are polygonized on first use (``metrics.boundary``, ``n_boundary`` points).
    """

    #: nearest centres per point, pass after pass (issue 21: 2 answer almost every graph point of a
    #: 1,000-SQ scene and cost a fraction of 16; the few left take 16, then the full table)
    KS = (2, 16)

    def __init__(self, shapes, poses, r_near: float, n_boundary: int = 32):
        self.shapes = np.asarray(shapes, float).reshape(-1, 3)
        self.poses = np.asarray(poses, float).reshape(-1, 3, 3)
        self.r_near, self.n_boundary = float(r_near), int(n_boundary)
        self._sqs = {}  # Superquadric of obstacle j, made on first use (few are ever near a point)
        self.cx, self.cy = self.poses[:, 0, 2].copy(), self.poses[:, 1, 2].copy()
        self.radii = np.hypot(self.shapes[:, 0], self.shapes[:, 1])
        # one tree per radius class of a factor 2, so that one long wall does not weaken every bound
        cls = np.floor(np.log2(self.radii / self.radii.min())).astype(int) if len(self.radii) else np.zeros(0, int)
        self.classes = [(cKDTree(np.c_[self.cx[i], self.cy[i]]), i, float(self.radii[i].max()))
                        for i in (np.nonzero(cls == c)[0] for c in np.unique(cls))]
        self._bnd = {}

    def _sq(self, j: int) -> Superquadric:
        j = int(j)
        if j not in self._sqs:
            sh = self.shapes[j]
            self._sqs[j] = Superquadric(sh[:2], [sh[2]])
        return self._sqs[j]

    def _boundary(self, j: int):
        if j not in self._bnd:
            self._prefetch([j])
        return self._bnd[j]

    def _prefetch(self, js):
        """The world boundaries of obstacles js not polygonized yet, in one batch (metrics.boundaries)."""
        new = [int(j) for j in js if int(j) not in self._bnd]
        if not new:
            return
        for j, b in zip(new, metrics.boundaries(self.shapes[new], self.n_boundary)):
            T = self.poses[j]
            w = b @ T[:2, :2].T + T[:2, 2]
            self._bnd[j] = (w[:, 0].copy(), w[:, 1].copy())

    def _lb(self, px, py, idx):
        dx, dy = px[:, None] - self.cx[idx], py[:, None] - self.cy[idx]
        return np.sqrt(dx * dx + dy * dy) - self.radii[idx]

    def _knn(self, mid, K: int):
        """The K-nearest pass of :meth:`_pairs` on the points mid: (far, ok, rows, cols, lb), ok
        where every class's unvisited obstacles are proven far (lb >= r_near) and no nearer than
        far; the near pairs of every point (ok or not)."""
        n = len(mid)
        far, ok, bounds, rows, cols, lbs = np.full(n, np.inf), np.ones(n, bool), [], [], [], []
        for tree, members, r_max in self.classes:
            k = min(K, len(members))
            dist, loc = tree.query(mid, k=k)
            idx = members[loc.reshape(n, k)]
            lb = self._lb(mid[:, 0], mid[:, 1], idx)
            near = lb < self.r_near
            far = np.minimum(far, np.where(near, np.inf, lb).min(axis=1, initial=np.inf))
            if k < len(members):  # the class's unvisited obstacles: lb >= bound
                bounds.append(dist.reshape(n, k)[:, -1] - r_max - 1e-9)
                ok &= bounds[-1] >= self.r_near
            r, c = np.nonzero(near)
            rows.append(r), cols.append(idx[r, c]), lbs.append(lb[r, c])
        for bound in bounds:
            ok &= bound >= far
        return far, ok, np.concatenate(rows), np.concatenate(cols), np.concatenate(lbs)

    def _pairs(self, mid):
        """(far, rows, cols, lb): per point the smallest lb over the far obstacles, and the
        (point, obstacle, lb) of every near pair. The K-nearest passes of `KS` in turn, each on
        the points the previous ones could not answer (the same exact values: a pass answers a
        point only when its bound proves them), then the full table for the rest."""
        m = len(self.radii)
        far = np.full(len(mid), np.inf)
        rows, cols, lbs = [], [], []
        redo = np.arange(len(mid))
        for K in self.KS:
            if not len(redo):
                break
            f, ok, r, c, lb = self._knn(mid[redo], K)
            far[redo] = f
            keep = ok[r]
            rows.append(redo[r[keep]]), cols.append(c[keep]), lbs.append(lb[keep])
            redo = redo[~ok]
        every, step = np.arange(m), max(1, (1 << 17) // m)
        for a in range(0, len(redo), step):  # blocks of the full table
            r = redo[a:a + step]
            full = self._lb(mid[r, 0], mid[r, 1], every)
            nf = full < self.r_near
            far[r] = np.where(nf, np.inf, full).min(axis=1, initial=np.inf)
            rr, cc = np.nonzero(nf)
            rows.append(r[rr]), cols.append(cc), lbs.append(full[rr, cc])
        return far, np.concatenate(rows), np.concatenate(cols), np.concatenate(lbs)

    def clearance(self, mid):
        mid = np.asarray(mid, float).reshape(-1, 2)
        if not self.classes or len(mid) == 0:
            return np.full(len(mid), np.inf)
        out, rows, cols, lbs = self._pairs(mid)
        self._prefetch(np.unique(cols))
        for j in np.unique(cols):
            sel = cols == j
            nj, lbj = rows[sel], lbs[sel]
            bx, by = self._boundary(int(j))
            ex, ey = mid[nj, 0, None] - bx[None], mid[nj, 1, None] - by[None]
            d = np.sqrt((ex * ex + ey * ey).min(axis=1))
            inner = lbj < 0.0  # only points inside the bounding circle can be inside
            if inner.any():
                d[inner] = np.where(self._sq(j).F(mid[nj][inner], self.poses[j]) < 0.0, -1.0, d[inner])
            out[nj] = np.minimum(out[nj], d)
        return out

    def inside(self, pts):
        """clearance(pts) < 0 without the distances (the connector checks): inside an obstacle's
        bounding circle and F < 0 there."""
        pts = np.asarray(pts, float).reshape(-1, 2)
        out = np.zeros(len(pts), bool)
        if not self.classes or len(pts) == 0:
            return out
        rows, cols = [], []
        for tree, members, r_max in self.classes:  # every circle that can hold a point
            hits = tree.query_ball_point(pts, r_max + 1e-9)
            rows.append(np.repeat(np.arange(len(pts)), [len(h) for h in hits]))
            cols.append(members[np.fromiter((j for h in hits for j in h), int, len(rows[-1]))])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        dx, dy = pts[rows, 0] - self.cx[cols], pts[rows, 1] - self.cy[cols]
        cand = np.sqrt(dx * dx + dy * dy) - self.radii[cols] < 0.0
        rows, cols = rows[cand], cols[cand]
        for j in np.unique(cols):
            r = rows[cols == j]
            out[r] |= self._sq(j).F(pts[r], self.poses[j]) < 0.0
        return out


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
    index = ObstacleClearance(obst_shapes, obst_poses, r_body, n_boundary)

    def clearance(mid):
        """Distance to the nearest obstacle where it is below r_body (else a lower bound >= r_body);
        -1 inside an obstacle (a bisector between unions of SQs can cross a member: the global
        search drops such pieces). Point by point (:class:`ObstacleClearance`)."""
        mid = np.asarray(mid, float).reshape(-1, 2)
        out = index.clearance(mid)
        for x, y, r in avoid:  # below the footprint (penalized), never negative (not dropped)
            inside = np.hypot(mid[:, 0] - x, mid[:, 1] - y) < r
            out[inside] = np.minimum(out[inside], 0.5 * r_body)
        return out

    return PathCost(clearance, r_body, arm_zone, penalty, border_factor, attach_reach=float(attach_reach),
                    inside=index.inside)


ROUTE_REPAIRS = 2          # re-routes round a place where the local planner stalled
ROUTE_REPAIR_RADIUS = 0.6  # [m] radius of the disc whose graph pieces a repair costs as blocked


class _Attempt:
    """A route and the local planner's run along it, ranked by :meth:`rank`."""

    def __init__(self, opts, path, approach, u_via, s_via, s, z, u, info, geom, target, margin):
        self.opts, self.path, self.approach, self.u_via, self.s_via = opts, path, approach, u_via, s_via
        self.s, self.z, self.u, self.info = s, z, u, info
        self.eef = eef = geom.eef_many(z)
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


def _route(sc, cfg, diagram, eef0, obst_shapes, obst_poses, opts, vo, body_ok, body_aware=True, graphs=None):
    """The global route (body-aware Dijkstra on the Voronoi graph, global_options `opts`; with
    body_aware False the paper's search, Euclidean weights on the Voronoi boundaries), its
    straight approach and the via points of eq. 10a. graphs: the search graph's cache, shared
    by the attempts on one diagram (:class:`.voronoi.PathSearch`)."""
    cost = body_path_cost(cfg, obst_shapes, obst_poses, **opts)
    try:
        path = shortest_path(diagram, eef0[:2], sc.target[:2], cost=cost if body_aware else None, graphs=graphs)
    except ValueError as exc:
        raise ValueError(f"{sc.source}: no path from the start end-effector position {np.round(eef0[:2], 3).tolist()} "
                         f"to the target {np.round(sc.target[:2], 3).tolist()}: {exc}") from None
    points, approach = approach_splice(path.points, sc.target, vo.approach_length, cost.clearance, body_ok, 0.04)
    u_via, s_via = attracting_poses(points, eef0, sc.target, vo)
    return path, approach, u_via, s_via


def uses_3d(sc, planner=None, flight_level: FlightLevel = FlightLevel()) -> bool:
    """Whether plan() hands `sc` to the 3D planner: planner (or the scenario's ``planner`` key)
    '3d', or 'auto' on a scene that is not prismatic (:func:`.plan3d.is_prismatic`)."""
    which = planner if planner is not None else sc.planner
    if which not in PLANNERS:
        raise ValueError(f"planner = {which!r} must be one of {', '.join(PLANNERS)}")
    if which == "2d":
        return False
    from . import plan3d

    return which == "3d" or not plan3d.is_prismatic(sc, AerialManipulator(str(sc.robot)), flight_level)


def _settle_schedule(s, z, info, settle_fraction):
    """The planar plan's settling schedule (:func:`.local.settle_schedule`) and the base motion
    while settling [m]."""
    n_path = len(s) - int(info["settle_steps"])
    settle_shift = float(np.linalg.norm(z[-1, :2] - z[n_path - 1, :2]))
    return settle_schedule(s, n_path, info["status"] == "solved", settle_fraction), settle_shift


def _plan_3d(sc, planner, variant, revert, reverted, route=None, **kw) -> Plan:
    """plan() of a scene planned in 3D (:func:`.plan3d.plan_3d`); a variant that changes the
    planar planner of sec. 3 has no 3D counterpart and is refused, naming the way out."""
    from . import plan3d
    from .. import variant as variants

    if variants.plan_options(variant, revert):
        raise ValueError(f"variant = {variant!r} (reverted: {', '.join(reverted) or 'none'}) changes the planar "
                         f"planner of sec. 3, but scene {sc.name!r} is planned in 3D (planner "
                         f"{planner or sc.planner!r}): pass planner='2d' for the published method's planner")
    return plan3d.plan_3d(sc, route=route or plan3d.Route3Options(), **kw)


def plan(scenario, local_planner=None, via: ViaOptions | None = None, settings: dict | None = None,
         compute_metrics: bool = True, global_options: dict | None = None, settle_fraction: float = 0.05,
         adaptive_margin: AdaptiveMargin | None = AdaptiveMargin(),
         flight_level: FlightLevel = FlightLevel(), planner: str | None = None, route=None,
         body_aware: bool = True, route_selection: bool = True, variant: str = "default", revert=(),
         local_planner_3d=None) -> Plan:
    """Plan a scenario (bundled name, path, dict or Scenario).

    planner: '2d' (the planar planner of sec. 3), '3d' (:mod:`.plan3d`: vehicle height and the
    pitch joint in the state, layered route with a reach edge), 'auto' (3D unless the scene is
    prismatic, :func:`.plan3d.is_prismatic`) or None (the scenario's ``planner`` key, default
    '2d'). route, local_planner_3d: the 3D route's :class:`.plan3d.Route3Options`, local planner
    (plan_3d's ``local_planner``); the 3D planner ignores the planar-only `local_planner`, `global_options`.

    local_planner: the integration of eq. 10a-b, a callable with :func:`~.local.run_local`'s
    signature (None: run_local, the C++ planner); the tests and benchmarks/bench_planner.py pass
    the numpy reference's loop through it (python/tests/parity.py).

    adaptive_margin: d' from the target clearance (:class:`AdaptiveMargin`); None, or an explicit
    ``settings={"margin": ...}``, keeps a fixed d'. flight_level: the robot's vertical band
    (:class:`FlightLevel`); the planner sees each obstacle's largest section inside it.
    body_aware: False searches the Voronoi graph with Euclidean weights (sec. 3.2 as printed)
    instead of the body-aware cost; route_selection: False keeps the first route (no second
    candidate, no repair).

    variant: 'default' or 'paper' (the published method, :mod:`sqam_tools.variant`); revert:
    deviation keys of :data:`sqam_tools.variant.DEVIATIONS` reverted on top of it. Their options
    apply where the caller leaves the argument at its default (``settings`` are merged, the
    caller's keys winning).
    """
    reverted, settings, via, adaptive_margin, body_aware, route_selection = _variant_options(
        variant, revert, settings, via, adaptive_margin, body_aware, route_selection)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if uses_3d(sc, planner, flight_level):
        return _plan_3d(sc, planner, variant, revert, reverted, via=via, settings=settings,
                        compute_metrics=compute_metrics, settle_fraction=settle_fraction,
                        adaptive_margin=adaptive_margin, flight_level=flight_level, route=route,
                        local_planner=local_planner_3d)
    am = AerialManipulator(str(sc.robot))
    cfg = am.config
    _, body_shapes = _robot(am)
    po = planar_obstacles(sc, am, flight_level)
    obst, obst_shapes, obst_poses = po.superquadrics(), po.shapes, po.poses
    st = local_settings(cfg, **(settings or {}))

    t0, c0 = time.perf_counter(), time.thread_time()
    # The checks below evaluate the planner at unrelated states: with eq. 10c's flowing proxies
    # (state of the run) they use the closest points instead.
    planner = _core.PlanarPlanner(am.core, local_settings(cfg, **{**(settings or {}), "proxy_flow": False}),
                                  obst_shapes, obst_poses)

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
    elif st.proxy_flow:
        planner = _core.PlanarPlanner(am.core, st, obst_shapes, obst_poses)
    t_check = time.perf_counter()
    diagram = build_voronoi(obst, obst_poses, sc.workspace, geometry)  # C++ proximity kernels
    t_diagram = time.perf_counter()
    eef0 = np.asarray(am.planar_eef(sc.start), float)
    vo = via or ViaOptions()
    geom = PlanarKinematics.from_config(cfg)

    def body_ok(pts):
        """The robot in the reach check's posture, end-effector on pts with the target heading, keeps d'."""
        Z = body_poses_for_eef(cfg, pts, sc.target[2], z_reach[3], z_reach[4])
        return bool(chk.min_distances(Z, 2.0 * st.margin).min() >= st.margin)

    spent = [0.0, 0.0]  # wall time of the global routes and of the local planner runs [s]
    graphs = {}  # the search graph of the diagram, made by the first attempt (voronoi.PathSearch)

    def attempt(opts):
        """One global route (global_options `opts`) and the local planner along it."""
        ta = time.perf_counter()
        path, approach, u_via, s_via = _route(sc, cfg, diagram, eef0, obst_shapes, obst_poses, opts, vo, body_ok,
                                              body_aware, graphs)
        tb = time.perf_counter()
        s, z, u, info = (local_planner or run_local)(am, cfg, obst_shapes, obst_poses, sc.start, u_via, s_via, st,
                                                     planner)
        spent[0] += tb - ta
        spent[1] += time.perf_counter() - tb
        return _Attempt(opts, path, approach, u_via, s_via, np.array(s), np.array(z), np.array(u), info, geom,
                        sc.target, float(st.margin))

    best, tries = _select_route(attempt, dict(global_options or {}), route_selection and body_aware)
    t_global = t_diagram + spent[0]  # the diagram and the routes (the set-up between them is not timed)
    t_local = t_global + spent[1]
    timing = {"checks_s": t_check - t0, "global_s": t_global - t_check, "voronoi_s": t_diagram - t_check,
              "local_s": t_local - t_global, "planning_s": t_local - t0, "planning_cpu_s": time.thread_time() - c0}
    info = {"margin_m": float(st.margin), "route_tries": tries, "target_clearance_m": c_t, "flight_band_m": po.band,
            "obstacles_in_plane": po.names, "obstacles_out_of_plane": po.dropped,
            "groups": tuple(tuple(po.names[k] for k in g) for g in diagram.groups), "variant": variant,
            "reverted": reverted}
    p = _finish_plan(sc, best, geom, settle_fraction, timing, info, body_shapes, obst_poses, obst_shapes)
    if compute_metrics:
        p.metrics = metrics.compute(
            p.s, p.eef, lambda su: geom.sq_poses_many(p.z_at(su)), body_shapes, obst_poses,
            obst_shapes, sc.target, timing["planning_s"], sc.duration)
    return p


def _select_route(attempt, base: dict, select: bool):
    """(best attempt, attempts made) over the candidate routes (docs/planner.md "Route selection").

    Start and goal joined to every edge near them (the default) and, unless that plan reaches the
    target keeping d', joined to their nearest edge only; the better plan wins (reaching the target
    collision-free first, then clearance up to d', then the shorter end-effector path). Where neither
    reaches the target because the local planner stalls away from it, the graph pieces round the
    stall are costed as blocked and the search runs again (route repair, up to ROUTE_REPAIRS times).
    select: False keeps the first route.
    """
    best = attempt(base)
    tries = 1
    if select and not best.clear and base.get("attach_reach", 1.0) > 0.0:
        best = max(best, attempt({**base, "attach_reach": 0.0}), key=_Attempt.rank)
        tries += 1
    for _ in range(ROUTE_REPAIRS if select else 0):
        if best.ok or best.end_error <= ROUTE_REPAIR_RADIUS:
            break
        stall = (float(best.end[0]), float(best.end[1]), ROUTE_REPAIR_RADIUS)
        best = max(best, attempt({**best.opts, "avoid": [*best.opts.get("avoid", ()), stall]}), key=_Attempt.rank)
        tries += 1
    return best, tries


def _variant_options(variant, revert, settings, via, adaptive_margin, body_aware, route_selection):
    """plan()'s arguments with a variant's options (sqam_tools.variant) where the caller left the
    defaults; returns (reverted keys, settings, via, adaptive_margin, body_aware, route_selection)."""
    from .. import variant as variants

    reverted = variants.reverted(variant, revert)
    if reverted:
        vo = variants.plan_options(variant, revert)
        settings = {**vo.get("settings", {}), **(settings or {})}
        via = via or vo.get("via")
        if "adaptive_margin" in vo:
            adaptive_margin = None
        body_aware = body_aware and vo.get("body_aware", True)
        route_selection = route_selection and vo.get("route_selection", True)
    return reverted, settings, via, adaptive_margin, body_aware, route_selection


def _finish_plan(sc, best, geom, settle_fraction, timing, extra_info, body_shapes, obst_poses, obst_shapes) -> Plan:
    """The Plan of the winning attempt: settling samples spread over the last `settle_fraction` of s."""
    path, approach, u_via, s_via, s, z, u, info = (best.path, best.approach, best.u_via, best.s_via, best.s, best.z,
                                                   best.u, best.info)

    s_out, settle_shift = _settle_schedule(s, z, info, settle_fraction)
    eef = best.eef
    poses = geom.sq_poses_many(z)
    info = dict(info)
    info["settle_shift_m"] = settle_shift
    info["straight_approach"] = bool(approach)
    info["route_options"] = {k: v for k, v in best.opts.items() if k in ("attach_reach", "avoid")}
    info.update(extra_info)
    return Plan(sc, s_out, z, eef, u, poses, body_shapes, obst_poses, obst_shapes, path, u_via, s_via, info,
                timing, altitude=sc.altitude, duration=sc.duration)
