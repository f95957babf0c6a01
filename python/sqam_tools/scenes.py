"""Seeded scene generator: families of scenarios no planner setting was tuned on.

    from sqam_tools import scenes
    sc = scenes.generate("forest", seed=3, disturbance=True)   # a validated Scenario
    scenes.to_yaml(sc, "forest_3.yaml")                         # fly it with `sqam run forest_3.yaml`

Every scene starts the vehicle at the origin (heading +x, arm out) and puts the target, the
end-effector pose [x, y, heading] with a ring at the arm's height, in front of a thin stand about
5 m away (the lab scene's target object, scaled to the distance). Between them:

==============  ================================================================================
``cluttered``   4-7 boxes and cylinders, random sizes and yaw, at least ``gap`` (1 m) apart
                (bounding circles, so the true gaps are wider), scattered over the corridor.
``narrow_gap``  a wall across the line of flight (two long boxes) with one gap 0.95-1.25 m
                wide (the vehicle is 0.78 m across its propeller discs), offset sideways, plus
                1-2 cylinders before or after it.
``forest``      two staggered rows of trunks (cylinders) and rotated crates (boxes) across the
                line of flight, the items of a row closer than the vehicle is wide, each row
                with one opening on alternating sides and reaching the workspace's edges: the
                path has to turn sharply twice.
``stand``       the target on its stand in open space with 1-3 obstacles, the target heading
                up to 1.2 rad off the line of flight (the approach turns at the end).
==============  ================================================================================

All obstacles are pairwise disjoint (bounding circles apart), reach from the ground to above the
flight band, and keep clear of the start pose and of the target's approach. A scene counts as
valid when the planner accepts it and its plan reaches the target collision-free
(:func:`sqam_tools.planner.plan`: start free, target free and within the arm's reach, a path
found, ``metrics['reached']`` and ``metrics['min_distance_m'] > 0``) and the mission can be
flown: the pre-flight check of the robust barrier (:func:`sqam_tools.mission.preflight`, the
mission's timed targets under :data:`FLIGHT_ENVELOPE`, the largest disturbance of these families
and of ``config/sweeps/generated.yaml``) finds no passage *blocked*, i.e. narrower than the robot
plus the barrier's standoff on both sides (a forest's channel between its rows can be: seed 2102's
first draw leaves 0.775 m between a trunk and a crate for a robot 0.71 m across its rotor discs and
a 5 cm standoff each side; the controller would stop in front of it and hold, as
``python/tests/test_generated_missions.py`` shows). An invalid draw is redrawn from the next
derived seed ``(seed, kind, attempt)``, so a seed always gives the same scene, with and without
the disturbance.

``disturbance=True`` adds a ``simulation:`` block (MissionOptions-independent, mission time):
a side gust perpendicular to the line of flight of 1-2 N peak, a constant horizontal wind up to
0.5 N, a mass error within +-5 % and an inertia error within +-10 %, position / attitude noise
2 mm / 2 mrad and a 10 ms sensor latency. It is drawn from its own stream, so a seed's geometry
is the same with and without it.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .scenario import Scenario, config_dir, load_scenario, scenario_dict  # noqa: F401 (scenario_dict: re-exported)

KINDS = ("cluttered", "narrow_gap", "forest", "stand")
#: The disturbance a generated scene must be flyable under (plant terms, mission.preflight's
#: `envelope`): the largest side gust and wind that ``disturbance=True`` draws (and the maxima of
#: config/sweeps/generated.yaml, tested).
FLIGHT_ENVELOPE = {"gust_peak": 2.0, "wind_force": [0.5, 0.0, 0.0]}

ALTITUDE = 1.0          # [m] h_t of every generated scene (the bundled scenes' value)
STAND_OFFSET = 0.25     # [m] stand centre behind the target along the target heading (the lab scene's)
STAND_RADIUS = 0.06     # [m]
RING_RADIUS = 0.06      # [m]
KEEP_START = 1.0        # [m] obstacle bounding circles stay this far from the start base position
KEEP_TARGET = 1.1       # [m] ... and from the point 0.4 m before the target along its heading
MAX_ATTEMPTS = 25

_BOX = (0.1, 0.1)       # eps of a box (flat faces, sharp-ish edges)
_CYL = (0.1, 1.0)       # eps of a vertical cylinder


def _obstacle(name, a_xy, eps, xy, yaw, rng, top=(1.5, 2.2)):
    h = float(rng.uniform(*top))
    return {"name": name, "a": [float(a_xy[0]), float(a_xy[1]), h / 2], "eps": list(eps),
            "position": [float(xy[0]), float(xy[1]), h / 2], "yaw": float(yaw)}


def _radius(o) -> float:
    """Bounding-circle radius of an obstacle's top view."""
    return float(math.hypot(o["a"][0], o["a"][1]))


class _Layout:
    """The frame of one scene: start at the origin, target at distance D along direction beta."""

    def __init__(self, rng, heading_spread=0.6, beta_max=0.3):
        self.D = float(rng.uniform(4.6, 5.4))
        self.beta = float(rng.uniform(-beta_max, beta_max))
        self.e = np.array([math.cos(self.beta), math.sin(self.beta)])   # along the line of flight
        self.n = np.array([-self.e[1], self.e[0]])                      # to its left
        self.target_xy = self.D * self.e
        self.heading = self.beta + float(rng.uniform(-heading_spread, heading_spread))
        self.h = np.array([math.cos(self.heading), math.sin(self.heading)])
        self.obstacles: list[dict] = []
        self.lateral: float | None = None   # |y| bound of the workspace (rows reaching its edges), or None

    def point(self, along, side):
        return along * self.e + side * self.n

    def free(self, xy, r, gap) -> bool:
        xy = np.asarray(xy, float)
        if np.linalg.norm(xy) < KEEP_START + r:
            return False
        if np.linalg.norm(xy - (self.target_xy - 0.4 * self.h)) < KEEP_TARGET + r:
            return False
        return all(np.linalg.norm(xy - np.asarray(o["position"][:2])) >= r + _radius(o) + gap for o in self.obstacles)

    def stand(self, rng):
        xy = self.target_xy + STAND_OFFSET * self.h
        return {"name": "stand", "a": [STAND_RADIUS, STAND_RADIUS, 0.45], "eps": list(_CYL),
                "position": [float(xy[0]), float(xy[1]), 0.45], "yaw": 0.0}

    def scatter(self, rng, count, gap, along=(1.0, None), side=2.0, kinds=("box", "cylinder"), tries=400):
        hi = along[1] if along[1] is not None else self.D - 0.8
        placed = 0
        for _ in range(tries):
            if placed == count:
                break
            kind = kinds[int(rng.integers(len(kinds)))]
            if kind == "box":
                a_xy = rng.uniform(0.15, 0.4, 2)
                eps, yaw = _BOX, float(rng.uniform(-math.pi, math.pi))
            else:
                a_xy = np.full(2, rng.uniform(0.12, 0.3))
                eps, yaw = _CYL, 0.0
            xy = self.point(rng.uniform(along[0], hi), rng.uniform(-side, side))
            if self.free(xy, math.hypot(*a_xy), gap):
                self.obstacles.append(_obstacle(f"{kind}_{len(self.obstacles)}", a_xy, eps, xy, yaw, rng))
                placed += 1
        return placed

    def row(self, rng, along, opening_side, opening, side=2.6, spacing=(0.25, 0.5), prefix="row"):
        """Items across the line of flight at `along`, closer than the vehicle is wide, leaving one
        opening `opening` m wide centred at lateral offset `opening_side`."""
        lo, hi = opening_side - opening / 2, opening_side + opening / 2
        for direction, start in ((-1.0, lo), (1.0, hi)):
            edge = start
            while abs(edge) < side:
                if rng.uniform() < 0.5:
                    r = float(rng.uniform(0.1, 0.18))
                    a_xy, eps, yaw, name = (r, r), _CYL, 0.0, "trunk"
                else:
                    a_xy = rng.uniform(0.18, 0.28, 2)
                    eps, yaw, name = _BOX, float(rng.uniform(-math.pi, math.pi)), "crate"
                r = math.hypot(*a_xy)
                c = edge + direction * r
                xy = self.point(along + rng.uniform(-0.15, 0.15), c)
                self.obstacles.append(_obstacle(f"{prefix}_{name}_{len(self.obstacles)}", a_xy, eps, xy, yaw, rng))
                edge = c + direction * (r + rng.uniform(*spacing))

    def scenario(self, name, kind, seed):
        tgt = [float(self.target_xy[0]), float(self.target_xy[1]), float(self.heading)]
        xs = [0.0, tgt[0]] + [o["position"][0] for o in self.obstacles]
        ys = [0.0, tgt[1]] + [o["position"][1] for o in self.obstacles]
        ws = [min(xs) - 1.5, max(xs) + 1.5, min(ys) - 1.5, max(ys) + 1.5]
        if self.lateral is not None:  # the rows span the workspace: no way round their ends
            ws[2], ws[3] = -self.lateral, self.lateral
        return {
            "name": name,
            "robot": "am.yaml",
            "workspace": [round(v, 3) for v in ws],
            "altitude": ALTITUDE,
            "duration": 30.0,
            "obstacles": self.obstacles,
            "start": [0.0, 0.0, 0.0, 0.0, 0.0],
            "target": tgt,
            "ring": {"center": [tgt[0], tgt[1], None], "radius": RING_RADIUS, "axis_yaw": tgt[2]},
        }


def _cluttered(rng, L: _Layout, gap: float):
    n = int(rng.integers(4, 8))
    L.scatter(rng, n, gap)
    return len(L.obstacles) >= 4


def _narrow_gap(rng, L: _Layout, gap: float):
    width = float(rng.uniform(0.95, 1.25))
    off = float(rng.uniform(-0.6, 0.6))
    along = float(rng.uniform(0.45, 0.55)) * L.D
    thick = float(rng.uniform(0.08, 0.15))
    half = 2.6
    for k, (a, b) in enumerate(((-half - 1.0, off - width / 2), (off + width / 2, half + 1.0))):
        mid, length = 0.5 * (a + b), 0.5 * (b - a)
        # a wall piece: a1 across the line (along n), a2 its thickness along the line
        L.obstacles.append(_obstacle(f"wall_{k}", (length, thick), _BOX, L.point(along, mid),
                                     L.beta + math.pi / 2, rng))
    L.scatter(rng, int(rng.integers(1, 3)), gap, kinds=("cylinder",), side=1.8)
    return True


def _forest(rng, L: _Layout, gap: float):
    side = 1.2 * (1.0 if rng.uniform() < 0.5 else -1.0)
    for k, frac in enumerate((0.33, 0.62)):
        L.row(rng, frac * L.D, side * (1 if k == 0 else -1), float(rng.uniform(1.05, 1.3)), prefix=f"row{k}")
    # the workspace ends at the outermost items' centres: less room than the vehicle's width
    # between a row's end and the border, so the openings are the only ways through
    L.lateral = max(abs(o["position"][1]) for o in L.obstacles)
    return True


def _stand(rng, L: _Layout, gap: float):
    L.scatter(rng, int(rng.integers(1, 4)), gap)
    return True


#: kind -> (builder, target heading spread [rad], max angle of the line of flight [rad])
_BUILDERS = {"cluttered": (_cluttered, 0.6, 0.3), "narrow_gap": (_narrow_gap, 0.5, 0.3), "forest": (_forest, 0.5, 0.0),
             "stand": (_stand, 1.2, 0.3)}


def _disturbance(seed: int, kind: str, L: _Layout) -> dict:
    rng = np.random.default_rng([int(seed), KINDS.index(kind), 7919])
    side = L.n * (1.0 if rng.uniform() < 0.5 else -1.0)
    peak = float(rng.uniform(1.0, 2.0)) * side
    w_dir = rng.uniform(-math.pi, math.pi)
    w = float(rng.uniform(0.0, 0.5)) * np.array([math.cos(w_dir), math.sin(w_dir)])
    return {
        "mass_error": round(float(rng.uniform(-0.05, 0.05)), 4),
        "inertia_error": round(float(rng.uniform(-0.1, 0.1)), 4),
        "wind": [round(float(w[0]), 4), round(float(w[1]), 4), 0.0],
        "gust": {"start": round(float(rng.uniform(8.0, 25.0)), 2), "duration": round(float(rng.uniform(2.0, 6.0)), 2),
                 "peak": [round(float(peak[0]), 4), round(float(peak[1]), 4), 0.0]},
        "noise": {"position_std": 0.002, "attitude_std": 0.002},
        "measurement_delay": 0.01,
    }


def _valid(sc: Scenario) -> bool:
    """The plan reaches the target collision-free and no passage is blocked for the robust
    barrier under FLIGHT_ENVELOPE (module doc)."""
    from .mission import preflight
    from .planner import plan

    try:
        p = plan(sc)
    except ValueError:
        return False
    if not (bool(p.metrics["reached"]) and float(p.metrics["min_distance_m"]) > 0.0):
        return False
    return preflight(sc, envelope=FLIGHT_ENVELOPE, plan=p, thrust=False).flyable


def generate_dict(kind: str, seed: int, gap: float = 1.0, disturbance: bool = False, validate: bool = True) -> dict:
    """The scenario dict of :func:`generate` (same arguments)."""
    if kind not in _BUILDERS:
        raise ValueError(f"scenes: kind = {kind!r} is not a known family (known: {', '.join(KINDS)})")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"scenes: seed = {seed!r} must be an integer >= 0")
    if not (isinstance(gap, (int, float)) and math.isfinite(gap) and gap > 0):
        raise ValueError(f"scenes: gap = {gap!r} must be a number > 0 [m]")
    build, spread, beta_max = _BUILDERS[kind]
    from .config import load_config

    mount_z = float(load_config(config_dir() / "am.yaml")["arm"]["mount"][2])
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([int(seed), KINDS.index(kind), attempt])
        L = _Layout(rng, spread, beta_max)
        if not build(rng, L, gap):
            continue
        L.obstacles.append(L.stand(rng))
        d = L.scenario(f"{kind}_{seed}", kind, seed)
        d["ring"]["center"][2] = ALTITUDE + mount_z  # the arm's height (as on the bundled scenes)
        if disturbance:
            d["simulation"] = _disturbance(seed, kind, L)
        if not validate or _valid(load_scenario(d)):
            return d
    raise RuntimeError(f"scenes: no valid {kind} scene for seed {seed} in {MAX_ATTEMPTS} attempts")


def generate(kind: str, seed: int, gap: float = 1.0, disturbance: bool = False, validate: bool = True) -> Scenario:
    """A validated scenario of family `kind` (see the module doc) for `seed` (deterministic).

    gap: minimum distance [m] between the obstacles' bounding circles (cluttered, stand, and the
    extra cylinders of narrow_gap). disturbance: add the simulation block. validate: False skips
    the planner and pre-flight checks and returns the first draw (it may then be infeasible or
    unflyable; for tests of the generator and of the mission's refusals).
    """
    return load_scenario(generate_dict(kind, seed, gap, disturbance, validate))


def orchard_dict(seed: int, rows: int = 10, per_row: int = 20, row_spacing: float = 3.0,
                 tree_spacing: tuple = (1.6, 2.2), cross: bool | None = None) -> dict:
    """A large scene (issue 21): an orchard of ``rows`` x ``per_row`` trees, each a trunk (a vertical
    cylinder, radius 0.08-0.15 m, 1.6-2.4 m high) under a canopy (an ellipsoid from 1.9 m up), i.e.
    2 rows per_row SQs (400 by default). Rows run along x, ``row_spacing`` apart, trees
    ``tree_spacing`` apart along a row with jitter; the vehicle starts at the origin in the aisle
    between the middle rows and puts its end effector 4.6-5.4 m down the aisle, or (``cross``, by
    default drawn from the seed) in the next aisle, passing between two trees of a row. The
    workspace spans the whole orchard. Deterministic in ``seed``; not validated (a plan is the
    caller's to make: at 400 SQs it is the scaling test itself)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"scenes: seed = {seed!r} must be an integer >= 0")
    for key, v, lo in (("rows", rows, 2), ("per_row", per_row, 2)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"scenes: {key} = {v!r} must be an integer >= {lo}")
    rng = np.random.default_rng([int(seed), 4243])
    cross = bool(rng.uniform() < 0.5) if cross is None else bool(cross)
    D = float(rng.uniform(4.6, 5.4))
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    y0 = -(rows // 2 - 0.5) * row_spacing          # the middle aisle at y = 0
    x0 = -float(rng.uniform(0.2, 1.0)) * tree_spacing[1] * min(4, per_row // 2)
    obstacles = []
    for r in range(rows):
        x = x0 + float(rng.uniform(0.0, tree_spacing[0]))
        for t in range(per_row):
            y = y0 + r * row_spacing + float(rng.uniform(-0.1, 0.1))
            rt, h = float(rng.uniform(0.08, 0.15)), float(rng.uniform(1.6, 2.4))
            obstacles.append({"name": f"trunk_{r}_{t}", "a": [rt, rt, h / 2], "eps": list(_CYL),
                              "position": [round(x, 4), round(y, 4), h / 2], "yaw": 0.0})
            ca, cz = float(rng.uniform(0.5, 0.75)), float(rng.uniform(0.45, 0.7))
            obstacles.append({"name": f"canopy_{r}_{t}", "a": [ca, ca, cz], "eps": [1.0, 1.0],
                              "position": [round(x, 4), round(y, 4), round(1.9 + cz, 4)], "yaw": 0.0})
            x += float(rng.uniform(*tree_spacing))
    heading = float(rng.uniform(-0.3, 0.3))
    tgt = [round(D, 4), round(side * row_spacing if cross else float(rng.uniform(-0.3, 0.3)), 4), round(heading, 4)]
    xs = [o["position"][0] for o in obstacles]
    ys = [o["position"][1] for o in obstacles]
    ws = [min(xs + [0.0]) - 1.5, max(xs + [tgt[0]]) + 1.5, min(ys) - 1.5, max(ys) + 1.5]
    from .config import load_config

    mount_z = float(load_config(config_dir() / "am.yaml")["arm"]["mount"][2])
    return {"name": f"orchard_{seed}", "robot": "am.yaml", "workspace": [round(v, 3) for v in ws],
            "altitude": ALTITUDE, "duration": 30.0, "obstacles": obstacles, "start": [0.0, 0.0, 0.0, 0.0, 0.0],
            "target": tgt, "ring": {"center": [tgt[0], tgt[1], ALTITUDE + mount_z], "radius": RING_RADIUS,
                                    "axis_yaw": tgt[2]}}


def to_yaml(sc: Scenario | dict, path: str | Path | None = None) -> str:
    """YAML text of a scenario (a Scenario or its dict); written to `path` when given. The file
    loads with :func:`sqam_tools.scenario.load_scenario` and flies with ``sqam run file.yaml``."""
    import yaml

    d = dict(sc) if isinstance(sc, dict) else scenario_dict(sc)
    text = f"# generated by sqam_tools.scenes ({d['name']})\n" + yaml.safe_dump(d, sort_keys=False, default_flow_style=None)
    if path is not None:
        Path(path).write_text(text)
    return text
