"""3D whole-body planning (``plan(scenario, planner="3d")``; docs/planner.md "3D whole-body planning").

Global route: **layers of the 2D diagram** joined vertically, plus a **reach edge**.

* A *layer* is the planar planner's world at one vehicle altitude h: the obstacles' largest
  sections inside the robot's vertical band at h (``flight_level.planar_obstacles``), their
  SQ-proxy Voronoi graph and the body-aware cost (``plan.body_path_cost``). The candidate
  altitudes are the scenario's altitude, the target's (end-effector on the target with the arm
  level), and for every obstacle the altitude whose band just clears its top (fly over it) or its
  bottom (pass under it), within the floor and the ceiling of :class:`Route3Options`; layers
  that see the same set of obstacles are one layer (the one with the least vertical travel).
* A route climbs or descends *vertically* at its two ends where the column is free (the robot's
  3D clearance at the start pose, resp. the reach posture, over the height change keeps d'),
  flies the layer's Dijkstra route at constant height between, and ends either at the target
  (the planar planner's route with its straight approach) or at a stand-off point followed by a
  **reach edge**: the end-effector straight along the target heading over
  ``Route3Options.reach_length`` in the reach posture, kept where the robot's 3D clearance along
  it keeps d'. Only the arm enters an opening there (the window); the layers do not see the
  opening at all (in the vehicle's band the wall is solid).
* The routes are ranked by length (vertical travel counted, body-aware penalty applied), the
  3D local planner (C++ ``WholeBodyPlanner``; its Python reference :mod:`.whole_body`) runs on
  the best, and on the next ones (up to ``max_candidates``) unless it reaches the target keeping
  d'; the best run wins (the planar planner's rank: reaching collision-free, then clearance up to
  d', then the shorter path). One :class:`.voronoi.PathSearch` per layer serves all its ends.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .. import geometry, metrics
from ..model import AerialManipulator
from ..scenario import Scenario
from .flight_level import FlightLevel, planar_obstacles, robot_band
from .kinematics import PlanarKinematics
from .local import ViaOptions, _smooth, _smoothstep, approach_splice, local_settings, settle_schedule
from .voronoi import PathSearch, build_voronoi
from .whole_body import CppWholeBody, WholeBodyOptions, wrap, xi_of


@dataclass(frozen=True)
class Route3Options:
    """The 3D route's choices (docs/planner.md; all chosen)."""

    #: [m] lengths of the reach edge tried (each a candidate): arm reach 0.65 m + 0.15 m (the
    #: vehicle starts the reach in front of an opening) and the planar straight approach's 0.4 m
    reach_lengths: tuple = (0.8, 0.4)
    floor: float = 0.05            # [m] lowest point of the robot's band above the ground (z = 0)
    ceiling: float = 2.6           # [m] highest point of the robot's band
    layer_gap: float = 0.03        # [m] a layer's band clears the obstacle it passes over / under by this
    vertical_factor: float = 1.5   # cost of a metre of climb or descent in metres of level flight
    column_step: float = 0.04      # [m] sampling of the column and reach checks
    max_candidates: int = 3        # local-planner runs at most


def target_height(sc: Scenario, cfg: dict) -> float:
    """The end-effector's target height [m]: the scenario's ``target_height``, else the ring's
    centre, else the flight level's (altitude + the arm mount's z, arm level)."""
    th = getattr(sc, "target_height", None)
    if th is not None:
        return float(th)
    if sc.ring is not None:
        return float(sc.ring.center[2])
    return float(sc.altitude + cfg["arm"]["mount"][2])


def is_prismatic(sc: Scenario, am, level: FlightLevel = FlightLevel()) -> bool:
    """True when the planar planner sees the scene exactly: every obstacle crosses the robot's band
    with its central section (the band lies within its vertical extent) and the target is at the
    flight level (the 2D planner's fast path)."""
    lo, hi = robot_band(am, sc.altitude, level)
    for o in sc.obstacles:
        if not (o.position[2] - o.a[2] <= lo and o.position[2] + o.a[2] >= hi):
            return False
    return abs(target_height(sc, am.config) - (sc.altitude + am.config["arm"]["mount"][2])) < 1e-6


@dataclass
class Layer:
    altitude: float
    names: tuple            # obstacles in the plane
    obstacles: object       # flight_level.PlanarObstacles
    diagram: object
    cost: object            # voronoi.PathCost
    search: object = None   # voronoi.PathSearch from the start (Planner3D._search), or its ValueError


@dataclass
class Route3:
    points: np.ndarray      # (K, 3) end-effector polyline
    entry: float            # [m] arc length where the route leaves the start's column and connector
    cost: float
    layer: float            # the layer's altitude [m]
    kind: str               # 'target' (layer route to the target) or 'reach' (stand-off + reach edge)
    approach: bool          # the planar straight approach was spliced in ('target' routes)
    info: dict


def _layer_altitudes(sc, am, level, ro: Route3Options, h_target: float):
    lo0, hi0 = robot_band(am, sc.altitude, level)
    off_lo, off_hi = sc.altitude - lo0, hi0 - sc.altitude
    hs = [sc.altitude, h_target]
    for o in sc.obstacles:
        top, bot = o.position[2] + o.a[2], o.position[2] - o.a[2]
        hs += [top + off_lo + ro.layer_gap, bot - off_hi - ro.layer_gap]
    ok = [h for h in hs if h - off_lo >= ro.floor - 1e-9 and h + off_hi <= ro.ceiling + 1e-9]
    return sorted(set(round(h, 6) for h in ok), key=lambda h: abs(h - sc.altitude) + abs(h - h_target))


def route_cost(points, cost, goal_zone: float) -> float:
    """Length of an end-effector polyline (K, 3) under the body-aware rule: 10 cm pieces whose
    horizontal clearance (the layer's) is below the footprint radius cost `penalty` x their
    length farther than `goal_zone` from the end."""
    P = np.asarray(points, float)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if not len(seg):
        return 0.0
    n = np.maximum(1, np.ceil(seg / cost.piece).astype(int))
    rest = np.r_[np.cumsum(seg[::-1])[::-1][1:], 0.0]
    # piece i of segment (a, b) with k pieces: midpoint at t = (i + 0.5) / k, length L / k, to go
    # r + (1 - t) L (all segments at once)
    t = (np.arange(n.sum()) - np.repeat(np.r_[0, np.cumsum(n)[:-1]], n) + 0.5) / np.repeat(n, n)
    a = np.repeat(P[:-1], n, axis=0)
    M = a + t[:, None] * (np.repeat(P[1:], n, axis=0) - a)
    Ls = np.repeat(seg / n, n)
    G = np.repeat(rest, n) + (1.0 - t) * np.repeat(seg, n)
    clear = np.asarray(cost.clearance(M[:, :2]))
    blocked = (clear < cost.min_clearance) & (G > goal_zone)
    return float(np.sum(Ls * np.where(blocked, cost.penalty, 1.0)))


def attracting_poses_3d(points, eef_start, target, entry: float, options: ViaOptions | None = None):
    """Via points u_i = [x, y, z, heading] (n, 4) and their path parameters s_i (3D arc-length
    fraction) from an end-effector polyline (K, 3): the planar rule (heading along the horizontal
    path direction, held at the start heading up to `entry` [m] and blended into the target
    heading over the last blend_length) with the heading held across vertical segments."""
    o = options or ViaOptions()
    P = np.asarray(points, float)
    keep = np.r_[True, np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-12]
    P = P[keep]
    if len(P) < 2:
        P = np.vstack([P, P])
    sig = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    L = float(sig[-1])
    if L <= 1e-9:
        return np.array([eef_start, target], float), np.array([0.0, 1.0])
    n = max(2, int(np.ceil(L / o.spacing)) + 1)
    sg = np.linspace(0.0, L, n)

    def at(x):
        x = np.clip(x, 0.0, L)
        return np.stack([np.interp(x, sig, P[:, c]) for c in range(3)], axis=-1)

    xyz = at(sg)
    chord = (at(sg + o.heading_window) - at(sg - o.heading_window))[:, :2]
    flat = np.hypot(chord[:, 0], chord[:, 1]) > 0.2 * o.heading_window  # vertical parts carry no heading
    if not flat.any():
        th = np.full(n, float(target[3]))
    else:
        raw = np.unwrap(np.arctan2(chord[flat, 1], chord[flat, 0]))
        th = np.interp(sg, sg[flat], raw)  # held across vertical segments
        th = _smooth(th, o.heading_smoothing / (sg[1] - sg[0]))
    lb = min(o.blend_length, 0.5 * L)
    entry = float(np.clip(entry, 0.0, max(0.0, L - 2.0 * lb))) if o.hold_start_heading else 0.0
    th_e = float(np.interp(entry, sg, th))
    h0 = th_e + float(wrap(eef_start[3] - th_e))
    h1 = th[-1] + float(wrap(target[3] - th[-1]))
    w0 = 1.0 - _smoothstep((sg - entry) / lb)
    w1 = _smoothstep((sg - (L - lb)) / lb)
    heading = th + w0 * (h0 - th) + w1 * (h1 - th)
    u = np.c_[xyz, heading]
    u[0] = [*eef_start[:3], h0]
    u[-1] = [*target[:3], h1]
    return u, sg / L


@dataclass
class Attempt3:
    route: Route3
    run: object
    eef: np.ndarray
    ok: bool
    clear: bool
    end_error: float
    length: float
    min_distance: float
    margin: float

    def rank(self):
        if self.ok:
            return (1, min(self.min_distance, self.margin), -self.length)
        return (0, -self.end_error, 0.0)


class Planner3D:
    """The pieces of one 3D plan (module doc): checks, layers, routes, local-planner runs."""

    def __init__(self, sc: Scenario, am: AerialManipulator, st, level: FlightLevel, ro: Route3Options,
                 via: ViaOptions, wb: WholeBodyOptions, body_cost, body_pose_for_eef, reach_pose):
        self.sc, self.am, self.cfg, self.st, self.level, self.ro, self.via, self.wb = sc, am, am.config, st, level, ro, via, wb
        self.body_cost = body_cost
        self.obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
        self.z_t = target_height(sc, self.cfg)
        self.mount_z = float(self.cfg["arm"]["mount"][2])
        self.target4 = np.array([sc.target[0], sc.target[1], self.z_t, sc.target[2]])
        self._body_pose_for_eef = body_pose_for_eef
        self._reach_pose = reach_pose
        self.layers_built = []
        self._seen, self._po = set(), {}

    # -- 3D clearance (the robot's eight SQs against the scene's obstacle SQs, C++ set_clearance)
    def clearance(self, Z, cutoff: float = 0.5):
        Z = np.atleast_2d(np.asarray(Z, float))
        if not self.obstacles:
            return np.full(len(Z), np.inf), np.full((len(Z), 2), -1)
        q = np.c_[Z[:, :3], np.zeros((len(Z), 2)), Z[:, 3]]
        return self.am.clearance(q, Z[:, 4:7], self.obstacles, cutoff)

    def z_of_eef(self, eef4, theta1, theta3):
        """The 3D state with the end-effector at eef4 = [x, y, z, heading], the given planar joint
        angles and theta2 = 0."""
        zs = self._body_pose_for_eef(self.cfg, [eef4[0], eef4[1], eef4[3]], theta1, theta3)
        return np.array([zs[0], zs[1], eef4[2] - self.mount_z, zs[2], zs[3], 0.0, zs[4]])

    def check_start(self):
        z0 = self.start_state()
        d, pair = self.clearance(z0[None])
        if d[0] <= 0.0:
            i, j = (int(v) for v in pair[0])
            names = ("propeller_0", "propeller_1", "propeller_2", "propeller_3", "propeller_4", "propeller_5",
                     "link_1", "link_2")
            raise ValueError(f"{self.sc.source}: start z_sys = {np.round(self.sc.start, 4).tolist()} at altitude "
                             f"{self.sc.altitude} is in collision: robot {names[i]} penetrates obstacle "
                             f"'{self.sc.obstacles[j].name}' by {-d[0]:.4f} m (3D)")

    def check_target(self):
        x = self.target4[:3]
        for (sq, T), o in zip(self.obstacles, self.sc.obstacles):
            if sq.F(x, T) < 0.0:
                raise ValueError(f"{self.sc.source}: target end-effector position {np.round(x, 4).tolist()} lies "
                                 f"inside obstacle '{o.name}' at {o.position.tolist()}")

    def check_reach(self, grid: int = 13):
        """The first free 3D pose (theta2 = 0) with the end-effector on the target (planar grid of (theta1, theta3))."""
        found = {}

        def free(zs):
            z = np.array([zs[0], zs[1], self.z_t - self.mount_z, zs[2], zs[3], 0.0, zs[4]])
            ok = self.clearance(z[None])[0][0] > 0.0
            if ok:
                found["z"] = z
            return ok

        if self._reach_pose(self.cfg, self.sc.target, free, grid) is None:
            raise ValueError(f"{self.sc.source}: target {np.round(self.target4, 4).tolist()} is out of the arm's reach "
                             f"from any collision-free body pose (3D; checked a {grid}x{grid} grid of (theta1, theta3) "
                             f"within the joint limits, theta2 = 0)")
        return found["z"]

    def start_state(self):
        s = np.asarray(self.sc.start, float)
        return np.array([s[0], s[1], self.sc.altitude, s[2], s[3], 0.0, s[4]])

    # -- routes
    def _column_free(self, Z0, dz):
        """The robot at Z0 moved vertically by 0..dz keeps d' (3D)."""
        n = max(2, int(np.ceil(abs(dz) / self.ro.column_step)) + 1)
        Z = np.repeat(np.asarray(Z0, float)[None], n, axis=0)
        Z[:, 2] += np.linspace(0.0, dz, n)
        return bool(self.clearance(Z, 2.0 * self.st.margin)[0].min() >= self.st.margin)

    def _reach_free(self, a4, b4, t1, t3):
        """The robot in the reach posture with the end-effector on the segment a4 -> b4 keeps d'."""
        n = max(2, int(np.ceil(np.linalg.norm(b4[:3] - a4[:3]) / self.ro.column_step)) + 1)
        Z = np.array([self.z_of_eef(a4 + w * (b4 - a4), t1, t3) for w in np.linspace(0.0, 1.0, n)])
        return bool(self.clearance(Z, 2.0 * self.st.margin)[0].min() >= self.st.margin)

    def _layer_needed(self, h) -> bool:
        """False when a layer seeing the same obstacles was built already."""
        po = planar_obstacles(dataclasses.replace(self.sc, altitude=h), self.am, self.level)
        key = frozenset(po.names)
        if key in self._seen:
            return False
        self._seen.add(key)
        self._po[h] = po
        return True

    def _layer(self, h) -> Layer:
        po = self._po[h]
        diagram = build_voronoi(po.superquadrics(), po.poses, self.sc.workspace, geometry)
        return Layer(h, po.names, po, diagram, self.body_cost(po.shapes, po.poses))

    def _search(self, lay: Layer, start) -> PathSearch:
        """The layer's body-aware search from the start (voronoi.PathSearch: its graph, pieces and
        start attachment made once for all the layer's ends); its ValueError again for every end."""
        if lay.search is None:
            try:
                lay.search = PathSearch(lay.diagram, start, lay.cost)
            except ValueError as exc:
                lay.search = exc
        if isinstance(lay.search, ValueError):
            raise lay.search
        return lay.search

    def routes(self, z_reach) -> list[Route3]:
        sc, ro = self.sc, self.ro
        z0 = self.start_state()
        e0 = self.am.eef_pose(*xi_of(z0))[:3, 3]
        t1, t3 = float(z_reach[4]), float(z_reach[6])
        h_t = self.z_t - self.mount_z
        arm_zone = 1.2 * float(sum(self.cfg["arm"]["link_lengths"]))
        tgt = self.target4
        hd = np.array([np.cos(tgt[3]), np.sin(tgt[3]), 0.0, 0.0])
        stands = [(L, tgt - L * hd) for L in ro.reach_lengths]
        stands = [(L, a) for L, a in stands if self._reach_free(a, tgt, t1, t3)]
        out = []
        straight = float(np.linalg.norm(tgt[:2] - e0[:2]))
        for h in _layer_altitudes(sc, self.am, self.level, ro, h_t):
            # lower bound of any route in the layer at h: its vertical travel + the straight distance
            lb = ro.vertical_factor * (abs(h - sc.altitude) + abs(h - h_t)) + straight
            if out and lb >= min(r.cost for r in out):
                break
            if not self._layer_needed(h):
                continue
            lay = self._layer(h)
            self.layers_built.append(lay)
            ze = h + self.mount_z
            up = h - sc.altitude
            if abs(up) > 1e-9 and not self._column_free(z0, up):
                continue
            head = [e0] + ([np.array([e0[0], e0[1], ze])] if abs(up) > 1e-9 else [])
            vert0 = abs(up)
            ends = [("target", tgt, 0.0)] + [("reach", a, L) for L, a in stands]
            for kind, g, L_reach in ends:
                down = self.z_t - ze
                if abs(down) > 1e-9 and not self._column_free(self.z_of_eef(np.r_[g[:2], ze, tgt[3]], t1, t3), down):
                    continue
                try:
                    path = self._search(lay, e0[:2]).to(g[:2])
                except ValueError:
                    continue
                pts2 = path.points
                approach = False
                if kind == "target" and abs(down) <= 1e-9:
                    def body_ok(pts, ze=ze):
                        Z = np.array([self.z_of_eef([x, y, ze, tgt[3]], t1, t3) for x, y in pts])
                        return bool(self.clearance(Z, 2.0 * self.st.margin)[0].min() >= self.st.margin)

                    pts2, approach = approach_splice(pts2, sc.target, self.via.approach_length, lay.cost.clearance,
                                                     body_ok, 0.04)
                layer_pts = np.c_[pts2, np.full(len(pts2), ze)]
                pts = np.vstack(head + [layer_pts[1:]] if len(layer_pts) > 1 else head)
                if abs(down) > 1e-9:
                    pts = np.vstack([pts, [g[0], g[1], self.z_t]])
                if kind == "reach":
                    pts = np.vstack([pts, tgt[:3]])
                entry = vert0 + (float(np.linalg.norm(pts2[1] - pts2[0])) if len(pts2) > 2 else 0.0)
                c = route_cost(layer_pts, lay.cost, arm_zone if kind == "target" else 0.0)
                c += ro.vertical_factor * (abs(up) + abs(down)) + L_reach
                out.append(Route3(pts, entry, c, h, kind, approach,
                                  {"layer_altitude_m": h, "layer_obstacles": lay.names, "climb_m": up,
                                   "final_height_change_m": down, "kind": kind, "reach_length_m": L_reach}))
        return sorted(out, key=lambda r: r.cost)

    def attempt(self, route: Route3, local) -> Attempt3:
        """The local planner `local` (``run``, ``eef_many``: whole_body.CppWholeBody or
        PythonWholeBody) along `route`."""
        z0 = self.start_state()
        e0 = self.am.eef_pose(*xi_of(z0))[:3, 3]
        eef_start = np.r_[e0, z0[3] + z0[4] + z0[6]]
        u_via, s_via = attracting_poses_3d(route.points, eef_start, self.target4, route.entry, self.via)
        r = local.run(z0, u_via, s_via)
        eef = local.eef_many(r.z)
        err = float(np.linalg.norm(eef[-1, :3] - self.target4[:3]))
        dh = float(abs(wrap(eef[-1, 3] - self.target4[3])))
        ok = err <= metrics.POS_TOL and dh <= metrics.HEADING_TOL and r.info["status"] == "solved" \
            and r.info["min_distance"] > 0.0
        length = float(np.linalg.norm(np.diff(eef[:, :3], axis=0), axis=1).sum())
        r.info["u_via"], r.info["s_via"] = u_via, s_via
        return Attempt3(route, r, eef, ok, ok and r.info["min_distance"] >= self.st.margin, err, length,
                        float(r.info["min_distance"]), float(self.st.margin))


def metrics_3d(s, z7, eef4, clearance, target4, planning_time_s: float, duration: float, n_samples: int = 400) -> dict:
    """Table-1 metrics of a 3D plan: min distance of the robot's eight 3D SQs to the scene's 3D
    obstacle SQs at `n_samples` uniform s (``clearance(Z) -> (d, pair)``: C++ set_clearance, not
    the planner's proxies), end-effector arc length and jerkiness in 3D, reached in 3D."""
    su = np.linspace(float(np.min(s)), float(np.max(s)), n_samples)
    keep = np.r_[np.diff(s) > 0, True]
    Z = np.stack([np.interp(su, s[keep], z7[keep, c]) for c in range(7)], axis=-1)
    d, pair = clearance(Z, np.inf)
    k = int(np.argmin(d))
    e = np.asarray(eef4, float)
    dp = float(np.linalg.norm(e[-1, :3] - target4[:3]))
    dh = float(abs(wrap(e[-1, 3] - target4[3])))
    _, p3 = metrics.resample_uniform(s, e[:, :3], 201)
    hstep = (su[1] - su[0]) * duration * (n_samples - 1) / 200.0
    j = np.diff(p3, 3, axis=0) / hstep ** 3 if hstep > 0 else np.zeros((1, 3))
    return {
        "planning_time_s": float(planning_time_s),
        "min_distance_m": float(d[k]),
        "min_distance_at": {"s": float(su[k]), "robot_sq": int(pair[k][0]), "obstacle": int(pair[k][1])},
        "arc_length_m": float(np.linalg.norm(np.diff(e[:, :3], axis=0), axis=1).sum()),
        "jerkiness": float(np.mean(np.sum(j * j, axis=1))),
        "reached": bool(dp <= metrics.POS_TOL and dh <= metrics.HEADING_TOL),
        "final_position_error_m": dp,
        "final_heading_error_rad": dh,
    }


def plan_3d(sc: Scenario, via: ViaOptions | None = None, settings: dict | None = None, compute_metrics: bool = True,
            settle_fraction: float = 0.05, adaptive_margin=None, flight_level: FlightLevel = FlightLevel(),
            route: Route3Options = Route3Options(), whole_body: WholeBodyOptions = WholeBodyOptions(),
            local_planner=None):
    """The 3D plan of a loaded scenario (module doc); returns a planner.Plan whose samples carry
    the height and theta2 (``Plan.height``, ``Plan.theta2``).

    local_planner: the 3D local planner, a factory ``(am, settings, obstacles, whole_body) ->``
    an object with ``run(z0, u_via, s_via) -> whole_body.WholeBodyRun`` and ``eef_many(Z)``;
    None: :class:`.whole_body.CppWholeBody` (C++). :class:`.whole_body.PythonWholeBody` is the
    Python implementation it is tested against (tests, benchmarks/bench_planner3d.py)."""
    from .plan import Plan, body_path_cost, body_pose_for_eef, reach_pose

    am = AerialManipulator(str(sc.robot))
    cfg = am.config
    vo = via or ViaOptions()
    st = local_settings(cfg, **(settings or {}))
    t0, c0 = time.perf_counter(), time.thread_time()
    pl = Planner3D(sc, am, st, flight_level, route, vo, whole_body,
                   lambda shapes, poses: body_path_cost(cfg, shapes, poses), body_pose_for_eef, reach_pose)
    pl.check_start()
    pl.check_target()
    z_reach = pl.check_reach()
    c_t = float(pl.clearance(z_reach[None], 1.0)[0][0])
    if adaptive_margin is not None and "margin" not in (settings or {}):
        st = local_settings(cfg, **{**(settings or {}), "margin": adaptive_margin.margin(c_t, cfg["local_planner"]["margin"])})
        pl.st = st
    t_check = time.perf_counter()
    cands = pl.routes(z_reach)
    lays = pl.layers_built
    if not cands:
        raise ValueError(f"{sc.source}: no 3D route from the start to the target (layers at "
                         f"{[round(l.altitude, 3) for l in lays]} m; no free column or layer path)")
    t_global = time.perf_counter()
    local = (local_planner or CppWholeBody)(am, st, pl.obstacles, whole_body)
    best, tries = None, 0
    for r in cands[:route.max_candidates]:
        a = pl.attempt(r, local)
        tries += 1
        best = a if best is None or a.rank() > best.rank() else best
        if best.clear:
            break
    t_local = time.perf_counter()
    run = best.run
    z7, info = run.z, dict(run.info)
    n_path = int(info["path_samples"])
    s_out = settle_schedule(run.s, n_path, info["status"] == "solved", settle_fraction)
    z_sys = z7[:, [0, 1, 3, 4, 6]]
    geom = PlanarKinematics.from_config(cfg)
    eef4 = best.eef
    timing = {"checks_s": t_check - t0, "global_s": t_global - t_check, "local_s": t_local - t_global,
              "planning_s": t_local - t0, "planning_cpu_s": time.thread_time() - c0}
    u_via, s_via = info.pop("u_via"), info.pop("s_via")
    info.update({"planner": "3d", "margin_m": float(st.margin), "target_clearance_m": c_t,
                 "target_height_m": pl.z_t, "route_kind": best.route.kind, "route_tries": tries,
                 "layer_altitude_m": best.route.layer, "layers_m": [l.altitude for l in lays],
                 "straight_approach": best.route.approach, "routes": len(cands),
                 "settle_shift_m": float(np.linalg.norm(z7[-1, :3] - z7[n_path - 1, :3])),
                 "route_info": best.route.info,
                 "flight_band_m": robot_band(am, sc.altitude, flight_level),
                 "obstacles_in_plane": best.route.info["layer_obstacles"],
                 "obstacles_out_of_plane": tuple(o.name for o in sc.obstacles
                                                 if o.name not in best.route.info["layer_obstacles"]),
                 "groups": ()})
    from .voronoi import GlobalPath

    path = GlobalPath(best.route.points[:, :2], float(np.linalg.norm(np.diff(best.route.points, axis=0), axis=1).sum()),
                      next(l.diagram for l in lays if l.altitude == best.route.layer), False)
    p = Plan(sc, s_out, z_sys, np.c_[eef4[:, :2], eef4[:, 3]], run.u, geom.sq_poses_many(z_sys),
             np.array([[q.a[0], q.a[1], q.eps[0]] for q in am.robot_superquadrics(planar=True)]),
             sc.obstacle_poses2(), sc.obstacle_shapes2(), path, u_via, s_via, info, timing,
             altitude=sc.altitude, duration=sc.duration, height=z7[:, 2].copy(), theta2=z7[:, 5].copy(),
             eef_height=eef4[:, 2].copy(), planner="3d", route3=best.route.points)
    if compute_metrics:
        p.metrics = metrics_3d(s_out, z7, eef4, pl.clearance, pl.target4, timing["planning_s"], sc.duration)
    return p


__all__ = ["Route3Options", "attracting_poses_3d", "is_prismatic", "metrics_3d", "plan_3d", "target_height"]
