"""The mission end to end: plan, fly the safety-critical closed loop, check it, show it.

``run(scenario)`` plans the whole-body path (sec. 3), turns it into the controller's targets
(eq. 11, s = t / T_d), flies them with the C++ ``Controller::step`` on the simulator plant with
the scenario's model mismatch, wind, fan gust and noise (sec. 5), then checks the flight
independently (``closest_points`` between the logged robot SQ poses and the obstacles) and
returns the logs and a summary. ``sqam run`` is its CLI.

Task sequence of this version: hover at h_t with the arm extended (theta = 0) at the plan's
start pose, follow q_t(t), theta_t(t) for T_d, then hold the final target for ``settle`` s.
Take-off, the ascent to grasp and the return leg of the paper's experiment are not flown yet.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .control import collision_depth, simulate_controlled
from .model import AerialManipulator
from .scenario import Scenario, load_scenario


@dataclass
class MissionResult:
    scenario: Scenario
    plan: object
    log: dict
    summary: dict
    obstacles: list = field(default_factory=list)


def plant_scenario(sc: Scenario, seed: int = 1) -> dict:
    """The scenario's simulation block as the plant's Scenario fields."""
    s = sc.simulation
    out = {
        "mass_error": float(s.mass_error),
        "inertia_error": [float(s.inertia_error)] * 3,
        "wind_force": [float(v) for v in s.wind],
        "noise_position": float(s.position_noise_std),
        "noise_attitude": float(s.attitude_noise_std),
        "seed": int(seed),
    }
    if s.measurement_delay > 0:  # sensor latency (simulator.hpp: a ring buffer of measurements)
        out["measurement_delay"] = float(s.measurement_delay)
    if s.gust is not None:
        peak = np.asarray(s.gust.peak, float)
        mag = float(np.linalg.norm(peak))
        if mag > 0:
            out.update(gust_peak=mag, gust_direction=(peak / mag).tolist(), gust_start=float(s.gust.start),
                       gust_duration=float(s.gust.duration))
    return out


def _percentiles(x) -> dict:
    x = np.asarray(x, float)
    return {"p50": float(np.percentile(x, 50)), "p90": float(np.percentile(x, 90)),
            "p99": float(np.percentile(x, 99)), "max": float(np.max(x))}


def run(scenario, settle: float = 5.0, safety: dict | None = None, seed: int = 1,
        check_every: int = 20, progress=None) -> MissionResult:
    """Plan and fly `scenario` (bundled name, path, dict or Scenario)."""
    from .planner import plan as make_plan

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    say = progress or (lambda msg: None)
    say(f"planning {sc.name} ...")
    p = make_plan(sc)
    am = AerialManipulator(sc.robot)
    dt = 1.0 / float(am.config["controller"]["rate_hz"])
    duration = sc.duration + settle
    t = np.arange(int(round(duration / dt))) * dt
    q_t, theta_t = p.targets(np.minimum(t, sc.duration))
    obstacles = [(o.sq3(), o.pose3()) for o in sc.obstacles]
    say(f"flying {duration:.0f} s of closed loop at {1 / dt:.0f} Hz ...")
    t0 = time.perf_counter()
    log = simulate_controlled(am, duration=duration, q_t=q_t, theta_t=theta_t, obstacles=obstacles,
                              scenario=plant_scenario(sc, seed), safety=safety)
    sim_wall = time.perf_counter() - t0
    say("checking the flight independently ...")
    check = collision_depth(am, log, obstacles, every=check_every)
    T = np.asarray(log["T"])
    track = np.linalg.norm(np.asarray(log["q"])[:, :3] - q_t[:, :3], axis=1)
    from . import _core

    statuses = sorted({str(_core.Status(int(v))) for v in np.unique(np.asarray(log["status"]))})
    vehicle = am.config["vehicle"]
    summary = {
        "scenario": sc.name,
        "min_h": float(np.min(log["h_min"])),
        "thrust_min_N": float(T.min()),
        "thrust_max_N": float(T.max()),
        "thrust_limits_N": [float(vehicle["thrust_min"]), float(vehicle["thrust_max"])],
        "min_distance_m": float(check["min_distance"]),
        "min_distance_check": "closest_points between the 8 logged robot SQ poses and every obstacle SQ, "
                              f"every {check_every} control periods",
        "max_tracking_error_m": float(track.max()),
        "final_position_error_m": float(track[-1]),
        "statuses_seen": statuses,
        "controller_step_ns": _percentiles(np.asarray(log["timing_ns"])[:, -1]),
        "simulated_s": float(duration),
        "simulation_wall_s": float(sim_wall),
        "planning_time_s": float(p.metrics["planning_time_s"]),
        "plan_min_distance_m": float(p.metrics["min_distance_m"]),
        "plan_reached": bool(p.metrics["reached"]),
    }
    summary["safe"] = bool(summary["min_h"] > 0 and summary["min_distance_m"] > 0
                           and summary["thrust_min_N"] >= vehicle["thrust_min"] - 1e-9
                           and summary["thrust_max_N"] <= vehicle["thrust_max"] + 1e-9)
    return MissionResult(sc, p, log, summary, obstacles)


def save(result: MissionResult, out_dir, every: int = 10) -> dict:
    """trajectory.npz, summary.json and the Fig. 7 / Fig. 8 figures in out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    am = AerialManipulator(result.scenario.robot)
    log = result.log
    idx = np.arange(0, len(log["t"]), every)
    poses = np.array([am.body_poses(log["q"][k], log["theta"][k]) for k in idx])
    robot = am.robot_superquadrics()
    np.savez_compressed(
        out / "trajectory.npz",
        t=np.asarray(log["t"]), q=np.asarray(log["q"]), theta=np.asarray(log["theta"]), T=np.asarray(log["T"]),
        h_min=np.asarray(log["h_min"]), q_t=np.asarray(log["q_t"]), theta_t=np.asarray(log["theta_t"]),
        body_poses_t=np.asarray(log["t"])[idx], body_poses=poses,
        body_shapes=np.array([[*s.a, *s.eps] for s in robot]),
        obstacle_poses=result.scenario.obstacle_poses3(), obstacle_shapes=result.scenario.obstacle_shapes3(),
    )
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2))
    plot_histories(result, out / "histories.png")
    plot_top_view(result, out / "top_view.png")
    return {"npz": str(out / "trajectory.npz"), "json": str(out / "summary.json"),
            "histories": str(out / "histories.png"), "top_view": str(out / "top_view.png")}


def plot_histories(result: MissionResult, path) -> None:
    """Fig. 7: displacement, Euler angles, joint angles (with targets), min h_co, thrusts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = result.log
    t, q, qt = np.asarray(log["t"]), np.asarray(log["q"]), np.asarray(log["q_t"])
    th, tht = np.asarray(log["theta"]), np.asarray(log["theta_t"])
    fig, ax = plt.subplots(5, 1, figsize=(8, 12), sharex=True)
    for k, c in zip(range(3), "rgb"):
        ax[0].plot(t, q[:, k] - q[0, k], c, label=f"dq{k + 1}")
        ax[0].plot(t, qt[:, k] - q[0, k], c + "--", lw=0.8)
        ax[1].plot(t, q[:, 3 + k], c, label=("roll", "pitch", "yaw")[k])
        ax[1].plot(t, qt[:, 3 + k], c + "--", lw=0.8)
        ax[2].plot(t, th[:, k], c, label=f"theta{k + 1}")
        ax[2].plot(t, tht[:, k], c + "--", lw=0.8)
    ax[0].set_ylabel("displacement [m]")
    ax[1].set_ylabel("Euler angles [rad]")
    ax[2].set_ylabel("joint angles [rad]")
    ax[3].semilogy(t, np.maximum(np.asarray(log["h_min"]), 1e-6), "k")
    ax[3].set_ylabel("min h_co (log)")
    T = np.asarray(log["T"])
    ax[4].plot(t, T, lw=0.8)
    lim = result.summary["thrust_limits_N"]
    for v in lim:
        ax[4].axhline(v, color="r", ls="--", lw=0.8)
    ax[4].set_ylabel("thrusts [N]")
    ax[4].set_xlabel("t [s]  (dashed: targets / limits)")
    for a in ax[:3]:
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{result.scenario.name}: closed-loop histories")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_top_view(result: MissionResult, path) -> None:
    """Fig. 8: multirotor and end-effector trajectories over the obstacles (top view), the ring."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    from .metrics import boundary

    sc = result.scenario
    am = AerialManipulator(sc.robot)
    log = result.log
    q, th = np.asarray(log["q"]), np.asarray(log["theta"])
    idx = np.arange(0, len(q), 20)
    eef = np.array([am.eef_pose(q[k], th[k])[:3, 3] for k in idx])
    fig, ax = plt.subplots(figsize=(7, 7))
    for o, shape, T in zip(sc.obstacles, sc.obstacle_shapes2(), sc.obstacle_poses2()):
        b = boundary(shape, 200) @ T[:2, :2].T + T[:2, 2]
        ax.add_patch(Polygon(b, closed=True, facecolor="0.35", edgecolor="k"))
        ax.text(T[0, 2], T[1, 2], o.name, fontsize=7, ha="center", color="w")
    ax.plot(q[:, 0], q[:, 1], "b", lw=2, label="multirotor")
    ax.plot(eef[:, 0], eef[:, 1], "c", lw=1.5, label="end-effector")
    ax.plot(result.plan.eef[:, 0], result.plan.eef[:, 1], "m--", lw=1, label="planned end-effector")
    if sc.ring is not None:
        ax.add_patch(Circle(sc.ring.center[:2], sc.ring.radius, fill=False, edgecolor="r", lw=2, label="ring"))
    ax.plot(*sc.target[:2], "r*", ms=12, label="target")
    ax.set_aspect("equal")
    ax.set_xlim(sc.workspace[0], sc.workspace[1])
    ax.set_ylim(sc.workspace[2], sc.workspace[3])
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(f"{sc.name}: top view")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
