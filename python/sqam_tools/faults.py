"""Fault survival: fly one hover-and-track closed loop under each injected fault over a range
of severities and report which flights the controller survives.

The flight (``flight``): the full controller (``simulate_controlled``: Controller::step on the
simulator plant at 1 kHz) starts hovering at p = (0, 0, 1) m, then tracks a lateral move of
``MOVE`` m along +y (a cosine-smoothed ramp from 0.5 s to 2.5 s) while the arm swings to
theta = ``ARM`` = (-1.0, 0.4, -0.4) rad, next to a 0.40 x 0.31 x 1.03 m box (the paper's cuboid) whose face is
``BOX_GAP`` m past the final position of the nearest rotor disc; then it holds. Faults
(sim/plant.hpp) start at ``FAULT_TIME`` s, during the move:

* rotor: rotor ``ROTOR`` produces efficiency e of its thrust, e = 1.0 ... 0.0;
* delay: every measurement arrives d = 0 ... 50 ms late;
* dropout: the measurement freezes for 0 ... 1 s (a lost link);
* servo: one joint sticks at several instants (0 s = before the swing starts);
* appear: a sphere of radius 0.1 m reaching ``SPHERE_DEPTH`` m into the final position of the
  nearest disc (the target is blocked) is seen by the controller only from t_a on
  (controller.hpp, set_obstacle_enabled); 0 s = known from the start.

Survival (every criterion over the whole flight; figures in the table):
``h > 0`` (min h over the evaluated pairs, eq. 14) and an independent closest-points distance
> 0 (``collision_depth``, every 10 periods), commanded thrusts in [T_min, T_max], tilt
``|roll|, |pitch| <= TILT_BOUND`` rad, position tracking error ``|p - p_t| <= TRACK_BOUND`` m
and at the end ``|p - p_t| <= SETTLE_BOUND`` m (mean over the last 0.5 s); the two tracking
criteria do not apply to the late sphere, which blocks the target on purpose. The rotor's actual
thrust under a fault is not limited (the plant's physics); the commands always are.

``sqam faults [--json OUT.json] [--quick]`` prints the table (docs/faults.md quotes it).
"""
from __future__ import annotations

import time

import numpy as np

from . import _core
from .control import collision_depth, simulate_controlled
from .geometry import Superquadric, pose3
from .model import AerialManipulator

DURATION = 5.0      # [s]
FAULT_TIME = 1.0    # [s] faults start here (mid-move)
MOVE = 0.35         # [m] lateral target move along +y
BOX_GAP = 0.12      # [m] face of the box past the nearest disc's rim at the final target (chosen)
ARM = np.array([-1.0, 0.4, -0.4])  # [rad] final joint targets of the swing
ROTOR = 2           # the rotor nearest the box side (+y): the worst case for the barrier
SPHERE_DEPTH = 0.05  # [m] how far the late sphere reaches into the final rim position
TRACK_BOUND = 0.25  # [m] max |p - p_t| over the flight (chosen: ~3x the fault-free transient)
SETTLE_BOUND = 0.05  # [m] |p - p_t| at the end
TILT_BOUND = 0.35   # [rad] max |roll|, |pitch| (20 deg)

SWEEPS = {
    "rotor": ("rotor_fault_efficiency", [1.0, 0.9, 0.8, 0.7, 0.6, 0.55, 0.5, 0.4, 0.3, 0.2, 0.1, 0.0]),
    "delay": ("measurement_delay", [0.0, 0.005, 0.01, 0.02, 0.03, 0.04, 0.045, 0.05]),
    "dropout": ("dropout_duration", [0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.6, 0.7, 1.0]),
    "servo0": ("servo_stuck_time", [0.0, 1.0, 1.5, 2.0, 3.0]),
    "servo1": ("servo_stuck_time", [0.0, 1.0, 2.0]),
    "servo2": ("servo_stuck_time", [0.0, 1.0, 2.0]),
    "appear": ("appear_time", [0.0, 1.0, 1.5, 1.8, 2.0, 2.1, 2.2, 2.3, 2.4, 2.5]),
}
QUICK = {"rotor": [1.0, 0.5, 0.0], "delay": [0.0, 0.05], "dropout": [0.0, 1.0], "servo0": [1.0],
         "servo1": [], "servo2": [], "appear": [0.0, 2.2]}


def _smooth(t, t0, t1):
    s = np.clip((np.asarray(t, float) - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def targets(t):
    """q_t (n, 6) and theta_t (n, 3) at the sample times t."""
    s = _smooth(t, 0.5, 2.5)
    q = np.zeros((t.size, 6))
    q[:, 1] = MOVE * s
    q[:, 2] = 1.0
    th = np.outer(s, ARM)
    return q, th


def scene(am: AerialManipulator):
    """The box next to the final position, and the late sphere: [(Superquadric, pose)]."""
    c = am.config
    # Rim of the +y-most rotor disc (hover pose at the origin): disc centre plus the disc radius.
    poses = am.body_poses(np.array([0.0, 0, 0, 0, 0, 0]), np.zeros(3))
    k = int(np.argmax([P[1, 3] for P in poses[:6]]))
    disc = poses[k][:3, 3]
    rim = float(disc[1]) + float(c["propellers"]["semi_axes"][0])
    a = [0.2, 0.155, 0.515]
    box = (Superquadric(a, [0.1, 0.1]), pose3([0.0, MOVE + rim + BOX_GAP + a[1], 1.0]))
    # The late sphere reaches SPHERE_DEPTH into the final position of that disc's rim: the target
    # is blocked, so the barrier must stop the vehicle short of it once it sees it.
    sphere = (Superquadric([0.1, 0.1, 0.1], [1.0, 1.0]),
              pose3([float(disc[0]), MOVE + rim - SPHERE_DEPTH + 0.1, 1.0 + float(disc[2])]))
    return box, sphere


def flight(am: AerialManipulator | None = None, fault: dict | None = None, appear_time: float | None = None,
           duration: float = DURATION, seed: int = 1) -> dict:
    """One flight under `fault` (dict of _core.PlantConditions fault fields); returns its figures."""
    am = am or AerialManipulator()
    dt = 1.0 / float(am.config["controller"]["rate_hz"])
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    q_t, th_t = targets(t)
    box, sphere = scene(am)
    obstacles = [box] if appear_time is None else [box, sphere]
    appear = None if appear_time is None else [0.0, float(appear_time)]
    sc = dict(fault or {})
    sc.setdefault("seed", seed)
    t0 = time.perf_counter()
    log = simulate_controlled(am, duration=duration, q_t=q_t, theta_t=th_t, obstacles=obstacles,
                              q0=[0, 0, 1, 0, 0, 0], scenario=sc, appear_times=appear)
    wall = time.perf_counter() - t0
    v = am.config["vehicle"]
    q = np.asarray(log["q"])
    T = np.asarray(log["T_cmd"])
    err = np.linalg.norm(q[:, :3] - q_t[:, :3], axis=1)
    finite = bool(np.all(np.isfinite(q)) and np.all(np.isfinite(T)))
    last = max(1, int(round(0.5 / dt)))
    dist = collision_depth(am, log, obstacles, every=10)["min_distance"] if finite else -np.inf
    status = np.asarray(log["status"])
    counts = {str(_core.Status(int(s))): int(np.sum(status == s)) for s in np.unique(status)}
    r = {
        "min_h": float(np.min(log["h_min"])) if finite else -np.inf,
        "min_distance_m": float(dist),
        "thrust_cmd_N": [float(T.min()), float(T.max())],
        "max_tracking_error_m": float(err.max()) if finite else np.inf,
        "final_error_m": float(err[-last:].mean()) if finite else np.inf,
        "max_tilt_rad": float(np.abs(q[:, 3:5]).max()) if finite else np.inf,
        "statuses": counts,
        "max_slack": float(np.max(log["slack"])),
        "wall_s": wall,
    }
    checks = {
        "h>0": r["min_h"] > 0 and r["min_distance_m"] > 0,
        "thrust": finite and r["thrust_cmd_N"][0] >= v["thrust_min"] - 1e-6 and r["thrust_cmd_N"][1] <= v["thrust_max"] + 1e-6,
        "tilt": r["max_tilt_rad"] <= TILT_BOUND,
    }
    if appear_time is None:  # with the sphere the target is blocked on purpose: no tracking criteria
        checks["track"] = r["max_tracking_error_m"] <= TRACK_BOUND
        checks["settle"] = r["final_error_m"] <= SETTLE_BOUND
    else:
        # Distance robot-sphere (closest points) and the vehicle's speed when the controller first
        # sees the sphere.
        k = min(n - 1, int(np.ceil(appear_time / dt - 1e-9)))
        at = {"q": q[k:k + 1], "theta": np.asarray(log["theta"])[k:k + 1]}
        r["appear_gap_m"] = float(collision_depth(am, at, [sphere], every=1)["min_distance"]) if finite else -np.inf
        r["appear_speed_mps"] = float(np.linalg.norm(np.asarray(log["q_dot"])[k, :3]))
    r["failed"] = [k for k, ok in checks.items() if not ok]
    r["survived"] = not r["failed"]
    return r


def _case(kind: str, value: float) -> tuple[dict, float | None]:
    if kind == "rotor":
        return {"rotor_fault_index": ROTOR, "rotor_fault_time": FAULT_TIME, "rotor_fault_efficiency": value}, None
    if kind == "delay":
        return {"measurement_delay": value}, None  # present from the start (a property of the link)
    if kind == "dropout":
        return {"dropout_start": FAULT_TIME, "dropout_duration": value}, None
    if kind.startswith("servo"):
        return {"servo_stuck_index": int(kind[-1]), "servo_stuck_time": value}, None
    if kind == "appear":
        return {}, value
    raise ValueError(f"faults: unknown sweep {kind!r} (known: {', '.join(SWEEPS)})")


def survey(kinds=None, quick: bool = False, progress=None) -> list[dict]:
    """Every sweep of SWEEPS (or QUICK): one row per (kind, value) with flight()'s figures."""
    am = AerialManipulator()
    rows = []
    for kind in kinds or SWEEPS:
        field, values = SWEEPS[kind]
        for value in (QUICK[kind] if quick else values):
            fault, appear = _case(kind, value)
            r = flight(am, fault, appear)
            r.update(kind=kind, field=field, value=float(value))
            rows.append(r)
            if progress:
                progress(r)
    return rows


def format_row(r: dict) -> str:
    st = ", ".join(f"{k} {v}" for k, v in sorted(r["statuses"].items()))
    verdict = "survives" if r["survived"] else "FAILS (" + ", ".join(r["failed"]) + ")"
    if "appear_gap_m" in r:
        verdict += f"  (seen {r['appear_gap_m']:+.3f} m away at {r['appear_speed_mps']:.2f} m/s)"
    return (f"{r['kind']:<8} {r['field']:<23} {r['value']:>6.3f}  min h {r['min_h']:>8.3f}  dist {r['min_distance_m']:>7.3f} m  "
            f"T [{r['thrust_cmd_N'][0]:5.2f}, {r['thrust_cmd_N'][1]:5.2f}] N  track {r['max_tracking_error_m']:6.3f} m  "
            f"final {r['final_error_m']:6.3f} m  tilt {r['max_tilt_rad']:5.3f}  {verdict}  [{st}]")


def summarize(rows: list[dict]) -> dict:
    """Per sweep: the values survived and the first failing one."""
    out = {}
    for r in rows:
        s = out.setdefault(r["kind"], {"field": r["field"], "survived": [], "failed": []})
        (s["survived"] if r["survived"] else s["failed"]).append(r["value"])
    return out
