"""Scenario files: obstacles, workspace, start, target (and simulation settings).

``load_scenario(source)`` takes a path, a bundled name (``"lab"``, ``"tree"``, ``"pillars"``) or
a dict and returns a validated :class:`Scenario`. Every error is a ``ValueError`` naming the
file, the key path and the value, e.g. ``lab.yaml: obstacles[1].a[2] = -0.1 must be > 0``.

Scenario keys (YAML):

* ``name`` (str), ``robot`` (robot file; default the bundled ``am.yaml``; relative paths are
  resolved next to the scenario, then in the bundled config directory)
* ``workspace: [xmin, xmax, ymin, ymax]`` [m], ``altitude`` (h_t [m], eq. 11; default the robot
  file's ``planner.hover_height``), ``duration`` (T_d [s]; default its ``planner.T_d``, 30 s)
* ``obstacles``: list of ``{name, a: [a1, a2, a3], eps: [eps1, eps2], position: [x, y, z], yaw}``;
  an entry may instead include the obstacles of another file, ``{include: shelf.yaml, position:
  [x, y, z], yaw, prefix}``: the file's ``obstacles`` (an obstacle file holding only ``obstacles``
  and optionally ``name``, or a scenario, whose other keys are not read) moved by the rotation
  ``yaw`` about z and then the translation ``position`` (both default 0), each named
  ``prefix/name`` (``prefix`` defaults to ``name`` of the entry, else the file's stem and the
  entry's index). Paths resolve next to the including file, then in the bundled ``scenes/``
  directory; included files may include others (a cycle is an error). So a warehouse is a list of
  shelf files.
* ``start: [x, y, psi, theta1, theta3]``, ``target: [x, y, heading]`` (end-effector, SE(2))
* ``timing`` (optional): ``feasible`` (default: the fastest timing within the robot file's
  ``timing:`` limits, :mod:`sqam_tools.timing`) or ``paper`` (eq. 11's s = t / T_d)
* ``ring`` (optional): ``{center: [x, y, z], radius, axis_yaw}``
* ``planner`` (optional): ``2d`` (default: the planar planner of sec. 3), ``3d`` (the 3D
  whole-body planner: vehicle height and the arm's pitch joint, docs/planner.md) or ``auto``
  (3D unless the scene is prismatic); ``sqam plan/run --planner`` overrides it
* ``target_height`` (optional): the end-effector's target height [m] for the 3D planner
  (default: the ring's centre, else altitude + the arm mount's z)
* ``simulation`` (optional): ``mass_error``, ``inertia_error``, ``wind: [fx, fy, fz]``,
  ``gust: {start, duration, peak: [fx, fy, fz]}``, ``noise: {position_std, attitude_std}``,
  ``measurement_delay`` (sensor latency [s], rounded to whole control periods by the plant)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import load_config, read_yaml
from .geometry import EPS_MAX, EPS_MIN, Superquadric, pose2, pose3

_HERE = Path(__file__).resolve().parent
#: Timing of the planned path: the fastest within the limits (sqam_tools.timing) or eq. 11's s = t / T_d.
TIMING_MODES = ("feasible", "paper")
#: The planners a scenario may ask for (sqam_tools.planner.plan).
PLANNER_MODES = ("2d", "3d", "auto")
_CANDIDATE_CONFIG_DIRS = (_HERE / "data", _HERE.parents[1] / "config")


def config_dir() -> Path:
    """The bundled configuration directory (installed copy, else the source checkout's)."""
    for d in _CANDIDATE_CONFIG_DIRS:
        if (d / "scenarios").is_dir():
            return d
    raise FileNotFoundError("sqam: bundled config directory not found (looked in %s)" % ", ".join(map(str, _CANDIDATE_CONFIG_DIRS)))


def bundled_scenarios() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml"))


def scenario_path(source: str | Path) -> Path:
    """The file of a scenario given as a path, or as a bundled name without suffix ("lab")."""
    p = Path(source)
    if not p.suffix and not p.exists():
        p = config_dir() / "scenarios" / f"{source}.yaml"
    return p


@dataclass(frozen=True)
class Obstacle:
    name: str
    a: np.ndarray          # semi-axes [m]
    eps: np.ndarray        # (eps1, eps2)
    position: np.ndarray   # centre in F_W [m]
    yaw: float             # [rad]

    def sq3(self) -> Superquadric:
        return Superquadric(self.a, self.eps)

    def sq2(self) -> Superquadric:
        """Top-view section through the centre: (a1, a2, eps2)."""
        return Superquadric(self.a[:2], [self.eps[1]])

    def pose3(self) -> np.ndarray:
        return pose3(self.position, (0.0, 0.0, self.yaw))

    def pose2(self) -> np.ndarray:
        return pose2(self.position[0], self.position[1], self.yaw)


@dataclass(frozen=True)
class Ring:
    center: np.ndarray
    radius: float
    axis_yaw: float


@dataclass(frozen=True)
class Gust:
    start: float
    duration: float
    peak: np.ndarray


@dataclass(frozen=True)
class Simulation:
    mass_error: float = 0.0
    inertia_error: float = 0.0
    wind: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gust: Gust | None = None
    position_noise_std: float = 0.0
    attitude_noise_std: float = 0.0
    measurement_delay: float = 0.0  # [s]


@dataclass(frozen=True)
class Scenario:
    name: str
    robot: Path
    workspace: np.ndarray      # [xmin, xmax, ymin, ymax]
    altitude: float
    duration: float
    obstacles: tuple[Obstacle, ...]
    start: np.ndarray          # z_sys
    target: np.ndarray         # EEF [x, y, heading]
    ring: Ring | None
    simulation: Simulation
    source: str = "<dict>"
    timing: str = "feasible"   # 'feasible' (sqam_tools.timing) or 'paper' (s = t / T_d, eq. 11)
    planner: str = "2d"        # '2d', '3d' or 'auto' (sqam_tools.planner.plan)
    target_height: float | None = None  # [m] end-effector target height (3D planner; None: ring centre / flight level)

    def obstacle_shapes2(self) -> np.ndarray:
        return np.array([[o.a[0], o.a[1], o.eps[1]] for o in self.obstacles]).reshape(-1, 3)

    def obstacle_poses2(self) -> np.ndarray:
        return np.array([o.pose2() for o in self.obstacles]).reshape(-1, 3, 3)

    def obstacle_shapes3(self) -> np.ndarray:
        return np.array([[*o.a, *o.eps] for o in self.obstacles]).reshape(-1, 5)

    def obstacle_poses3(self) -> np.ndarray:
        return np.array([o.pose3() for o in self.obstacles]).reshape(-1, 4, 4)


class _Checker:
    """Type and range checks that name the file, the key path and the value."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, value: Any, why: str):
        raise ValueError(f"{self.source}: {path} = {value!r} {why}")

    def mapping(self, d: Any, path: str, allowed: set[str], required: set[str]) -> dict:
        if not isinstance(d, dict):
            self.fail(path or "<top>", d, "must be a mapping")
        for k in d:
            if k not in allowed:
                self.fail(f"{path + '.' if path else ''}{k}", d[k], f"is not a known key (known: {', '.join(sorted(allowed))})")
        for k in sorted(required):
            if k not in d:
                raise ValueError(f"{self.source}: {path + '.' if path else ''}{k} is missing")
        return d

    def number(self, v: Any, path: str, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(path, v, "must be a number")
        try:
            x = float(v)
        except OverflowError:  # an int beyond the double range
            self.fail(path, v, "must be finite")
        if not math.isfinite(x):
            self.fail(path, v, "must be finite")
        if lo is not None and (x < lo or (lo_open and x == lo)):
            self.fail(path, v, f"must be {'>' if lo_open else '>='} {lo}")
        if hi is not None and x > hi:
            self.fail(path, v, f"must be <= {hi}")
        return x

    def vector(self, v: Any, path: str, n: int, **kw) -> np.ndarray:
        if not isinstance(v, (list, tuple)) or len(v) != n:
            self.fail(path, v, f"must be a list of {n} numbers")
        return np.array([self.number(x, f"{path}[{i}]", **kw) for i, x in enumerate(v)])

    def string(self, v: Any, path: str) -> str:
        if not isinstance(v, str) or not v:
            self.fail(path, v, "must be a non-empty string")
        return v


def _resolve_robot(value: str, base: Path | None) -> Path:
    p = Path(value)
    candidates = [p] if p.is_absolute() else ([base / p] if base else []) + [config_dir() / p]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    raise FileNotFoundError(f"robot file {value!r} not found (looked in {', '.join(map(str, candidates))})")


def _obstacle_list(c: _Checker, entries: Any, base: Path | None, chain: tuple) -> list[Obstacle]:
    """The validated obstacles of an ``obstacles`` list, includes expanded (``chain``: the files
    being read, outermost first, for the cycle check)."""
    if not isinstance(entries, list):
        c.fail("obstacles", entries, "must be a list (may be empty: [])")
    out = []
    for i, o in enumerate(entries):
        path = f"obstacles[{i}]"
        if isinstance(o, dict) and "include" in o:
            out.extend(_included(c, o, path, i, base, chain))
            continue
        o = c.mapping(o, path, {"name", "a", "eps", "position", "yaw"}, {"a", "eps", "position"})
        out.append(Obstacle(
            name=c.string(o.get("name", f"obstacle_{i}"), f"{path}.name"),
            a=c.vector(o["a"], f"{path}.a", 3, lo=0.0, lo_open=True),
            eps=c.vector(o["eps"], f"{path}.eps", 2, lo=EPS_MIN, hi=EPS_MAX),
            position=c.vector(o["position"], f"{path}.position", 3),
            yaw=c.number(o.get("yaw", 0.0), f"{path}.yaw"),
        ))
    return out


def _included(c: _Checker, o: dict, path: str, i: int, base: Path | None, chain: tuple) -> list[Obstacle]:
    """The obstacles of one ``{include, position, yaw, prefix, name}`` entry, placed and renamed."""
    o = c.mapping(o, path, {"include", "position", "yaw", "prefix", "name"}, {"include"})
    ref = c.string(o["include"], f"{path}.include")
    p = Path(ref)
    candidates = [p] if p.is_absolute() else ([base / p] if base else []) + [config_dir() / "scenes" / p]
    f = next((q.resolve() for q in candidates if q.is_file()), None)
    if f is None:
        c.fail(f"{path}.include", ref, f"is not a file (looked in {', '.join(map(str, candidates))})")
    if str(f) in chain:
        c.fail(f"{path}.include", ref, f"includes itself (through {' -> '.join(Path(x).name for x in chain)})")
    offset = c.vector(o.get("position", [0.0, 0.0, 0.0]), f"{path}.position", 3)
    yaw = c.number(o.get("yaw", 0.0), f"{path}.yaw")
    prefix = c.string(o.get("prefix", o.get("name", f"{f.stem}_{i}")), f"{path}.prefix")
    raw = read_yaml(f)
    inner = _Checker(f"{c.source}: {path}.include {f.name}")
    if not isinstance(raw, dict) or "obstacles" not in raw:
        inner.fail("<top>", raw if not isinstance(raw, dict) else sorted(raw), "must be a mapping with an 'obstacles' list")
    cz, sz = math.cos(yaw), math.sin(yaw)
    R = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return [Obstacle(name=f"{prefix}/{ob.name}", a=ob.a, eps=ob.eps, position=R @ ob.position + offset, yaw=ob.yaw + yaw)
            for ob in _obstacle_list(inner, raw["obstacles"], f.parent, chain + (str(f),))]


def load_scenario(source: str | Path | dict) -> Scenario:
    """Load and validate a scenario (path, bundled name or dict)."""
    base: Path | None = None
    chain_root = "<dict>"
    if isinstance(source, dict):
        raw, label = source, "<dict>"
    else:
        p = scenario_path(source)
        if not p.is_file():
            raise FileNotFoundError(f"scenario {str(source)!r} not found (bundled: {', '.join(bundled_scenarios())})")
        label, base = p.name, p.parent
        chain_root = str(p.resolve())
        raw = read_yaml(p)
    c = _Checker(label)
    top = c.mapping(raw, "", {"name", "robot", "workspace", "altitude", "duration", "obstacles", "start",
                              "target", "ring", "simulation", "timing", "planner", "target_height"}, {"name", "workspace", "obstacles", "start", "target"})
    robot = _resolve_robot(c.string(top.get("robot", "am.yaml"), "robot"), base)
    planner_cfg = load_config(robot)["planner"]  # altitude and duration default to the robot's h_t and T_d
    name = c.string(top["name"], "name")
    ws = c.vector(top["workspace"], "workspace", 4)
    if not (ws[0] < ws[1] and ws[2] < ws[3]):
        c.fail("workspace", top["workspace"], "must be [xmin, xmax, ymin, ymax] with xmin < xmax and ymin < ymax")
    altitude = c.number(top.get("altitude", planner_cfg["hover_height"]), "altitude", lo=0.0, lo_open=True)
    duration = c.number(top.get("duration", planner_cfg["T_d"]), "duration", lo=0.0, lo_open=True)
    obstacles = _obstacle_list(c, top["obstacles"], base, (chain_root,))
    names = [o.name for o in obstacles]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        c.fail("obstacles[].name", sorted(dup), "must be unique")
    start = c.vector(top["start"], "start", 5)
    target = c.vector(top["target"], "target", 3)
    for key, xy in (("start", start[:2]), ("target", target[:2])):
        if not (ws[0] <= xy[0] <= ws[1] and ws[2] <= xy[1] <= ws[3]):
            c.fail(key, top[key], f"lies outside the workspace {ws.tolist()}")
    ring = None
    if top.get("ring") is not None:
        r = c.mapping(top["ring"], "ring", {"center", "radius", "axis_yaw"}, {"center", "radius"})
        ring = Ring(c.vector(r["center"], "ring.center", 3), c.number(r["radius"], "ring.radius", lo=0.0, lo_open=True),
                    c.number(r.get("axis_yaw", 0.0), "ring.axis_yaw"))
    sim = Simulation()
    if top.get("simulation") is not None:
        s = c.mapping(top["simulation"], "simulation", {"mass_error", "inertia_error", "wind", "gust", "noise",
                                                        "measurement_delay"}, set())
        gust = None
        if s.get("gust") is not None:
            g = c.mapping(s["gust"], "simulation.gust", {"start", "duration", "peak"}, {"start", "duration", "peak"})
            gust = Gust(c.number(g["start"], "simulation.gust.start", lo=0.0),
                        c.number(g["duration"], "simulation.gust.duration", lo=0.0, lo_open=True),
                        c.vector(g["peak"], "simulation.gust.peak", 3))
        noise = c.mapping({} if s.get("noise") is None else s["noise"], "simulation.noise", {"position_std", "attitude_std"}, set())
        sim = Simulation(
            mass_error=c.number(s.get("mass_error", 0.0), "simulation.mass_error", lo=-0.5, hi=0.5),
            inertia_error=c.number(s.get("inertia_error", 0.0), "simulation.inertia_error", lo=-0.5, hi=0.5),
            wind=c.vector(s.get("wind", [0.0, 0.0, 0.0]), "simulation.wind", 3),
            gust=gust,
            position_noise_std=c.number(noise.get("position_std", 0.0), "simulation.noise.position_std", lo=0.0),
            attitude_noise_std=c.number(noise.get("attitude_std", 0.0), "simulation.noise.attitude_std", lo=0.0),
            measurement_delay=c.number(s.get("measurement_delay", 0.0), "simulation.measurement_delay", lo=0.0, hi=1.0),
        )
    timing = top.get("timing", "feasible")
    if timing not in TIMING_MODES:
        c.fail("timing", timing, f"must be one of {', '.join(TIMING_MODES)}")
    planner = top.get("planner", "2d")
    if planner not in PLANNER_MODES:
        c.fail("planner", planner, f"must be one of {', '.join(PLANNER_MODES)}")
    t_height = None if top.get("target_height") is None else c.number(top["target_height"], "target_height", lo=0.0)
    return Scenario(name, robot, ws, altitude, duration, tuple(obstacles), start, target, ring, sim, label, timing,
                    planner, t_height)


def scenario_dict(sc: Scenario) -> dict:
    """A Scenario as the plain dict of its YAML keys (load_scenario(scenario_dict(sc)) == sc)."""
    robot = Path(sc.robot)
    bundled = (config_dir() / robot.name).resolve()
    d = {
        "name": sc.name,
        "robot": robot.name if bundled == robot.resolve() else str(robot),
        "workspace": [float(v) for v in sc.workspace],
        "altitude": float(sc.altitude),
        "duration": float(sc.duration),
        "obstacles": [{"name": o.name, "a": [float(v) for v in o.a], "eps": [float(v) for v in o.eps],
                       "position": [float(v) for v in o.position], "yaw": float(o.yaw)} for o in sc.obstacles],
        "start": [float(v) for v in sc.start],
        "target": [float(v) for v in sc.target],
    }
    if sc.timing != "feasible":
        d["timing"] = sc.timing
    if sc.planner != "2d":
        d["planner"] = sc.planner
    if sc.target_height is not None:
        d["target_height"] = float(sc.target_height)
    if sc.ring is not None:
        d["ring"] = {"center": [float(v) for v in sc.ring.center], "radius": float(sc.ring.radius),
                     "axis_yaw": float(sc.ring.axis_yaw)}
    s = sc.simulation
    sim = {}
    if s.mass_error:
        sim["mass_error"] = float(s.mass_error)
    if s.inertia_error:
        sim["inertia_error"] = float(s.inertia_error)
    if np.any(np.asarray(s.wind) != 0):
        sim["wind"] = [float(v) for v in s.wind]
    if s.gust is not None:
        sim["gust"] = {"start": float(s.gust.start), "duration": float(s.gust.duration),
                       "peak": [float(v) for v in s.gust.peak]}
    if s.position_noise_std or s.attitude_noise_std:
        sim["noise"] = {"position_std": float(s.position_noise_std), "attitude_std": float(s.attitude_noise_std)}
    if s.measurement_delay:
        sim["measurement_delay"] = float(s.measurement_delay)
    if sim:
        d["simulation"] = sim
    return d
