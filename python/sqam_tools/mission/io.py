"""``save``: a flown mission's trajectory.npz, summary.json and figures in a directory."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..model import AerialManipulator
from .flight import MissionResult
from .plots import animate_mission, plot_histories, plot_top_view


def save(result: MissionResult, out_dir, every: int = 10, animate: bool = False, progress=None) -> dict:
    """trajectory.npz, summary.json, the Fig. 7 / Fig. 8 figures (and mission.gif) in out_dir."""
    say = progress or (lambda msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    am = AerialManipulator(result.scenario.robot)
    log = result.log
    idx = np.arange(0, len(log["t"]), every)
    poses = np.array([am.body_poses(log["q"][k], log["theta"][k]) for k in idx])
    robot = am.robot_superquadrics()
    ph = result.phases
    extra = {}
    if result.eef is not None:
        extra.update(eef=result.eef, eef_t=result.eef_t)
    if "clearance_m" in log:
        extra.update(clearance_t=log["clearance_t"], clearance_m=log["clearance_m"])
    if "q_dot_t" in log:  # the timed targets' rates (analytic, sqam_tools.timing)
        extra.update(q_dot_t=np.asarray(log["q_dot_t"]), theta_dot_t=np.asarray(log["theta_dot_t"]))
    s = result.summary
    for k in ("timing", "mission_duration_s", "plan_thrust_margin_N", "flight_thrust_margin_N", "max_tracking_error_m",
              "plan_peak_base_speed_mps", "plan_peak_yaw_rate_radps", "plan_peak_joint_speed_radps"):
        extra[k] = np.asarray(getattr(s, k))
    if result.scenario.ring is not None:
        r = result.scenario.ring
        extra.update(ring_center=np.asarray(r.center, float), ring_radius=float(r.radius),
                     ring_axis_yaw=float(r.axis_yaw))
    np.savez_compressed(
        out / "trajectory.npz",
        t=np.asarray(log["t"]), q=np.asarray(log["q"]), theta=np.asarray(log["theta"]), T=np.asarray(log["T"]),
        h_min=np.asarray(log["h_min"]), q_t=np.asarray(log["q_t"]), theta_t=np.asarray(log["theta_t"]),
        status=np.asarray(log["status"]),
        body_poses_t=np.asarray(log["t"])[idx], body_poses=poses,
        body_shapes=np.array([[*s.a, *s.eps] for s in robot]),
        obstacle_poses=result.scenario.obstacle_poses3(), obstacle_shapes=result.scenario.obstacle_shapes3(),
        phase_names=np.array([p["name"] for p in ph]), phase_t0=np.array([p["t0"] for p in ph]),
        phase_t1=np.array([p["t1"] for p in ph]), **extra,
    )
    (out / "summary.json").write_text(json.dumps(result.summary.to_dict(), indent=2))
    files = {"npz": str(out / "trajectory.npz"), "json": str(out / "summary.json"),
             "histories": str(out / "histories.png"), "top_view": str(out / "top_view.png")}
    plot_histories(result, out / "histories.png")
    plot_top_view(result, out / "top_view.png")
    if animate:
        say("rendering the animation ...")
        files["animation"] = str(animate_mission(result, out / "mission.gif"))
    return files
