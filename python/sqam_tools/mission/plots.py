"""The mission's figures: the closed-loop histories (Fig. 7), the top view (Fig. 8) and the GIF
animation (top and side views of the robot SQs over the obstacles)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model import AerialManipulator
from .flight import MissionResult


def phase_bands(ax, phases):
    colours = {"takeoff": "0.93", "deploy": "0.88", "insert": "#fde0c5", "ascend": "#fcc89b", "withdraw": "#fde0c5",
               "hold": "0.93"}
    for p in phases:
        if p["name"] in colours:
            ax.axvspan(p["t0"], p["t1"], color=colours[p["name"]], lw=0, zorder=0)


def _label_phases(ax, phases):
    for p in phases:
        ax.text(0.5 * (p["t0"] + p["t1"]), 1.02, p["name"], transform=ax.get_xaxis_transform(), fontsize=6,
                ha="center", va="bottom", rotation=90 if p["t1"] - p["t0"] < 6 else 0)


def plot_histories(result: MissionResult, path) -> None:
    """Fig. 7: displacement, Euler angles, joint angles (with targets), min h_co, thrusts; the
    phases shaded (grey: take-off, deploy, hold; orange: insert, ascend, withdraw)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = result.log
    t, q, qt = np.asarray(log["t"]), np.asarray(log["q"]), np.asarray(log["q_t"])
    th, tht = np.asarray(log["theta"]), np.asarray(log["theta_t"])
    fig, ax = plt.subplots(5, 1, figsize=(9, 12.5), sharex=True)
    for k, c in zip(range(3), "rgb"):
        ax[0].plot(t, q[:, k] - q[0, k], c, label=f"dq{k + 1}")
        ax[0].plot(t, qt[:, k] - q[0, k], c + "--", lw=0.8)
        ax[1].plot(t, q[:, 3 + k], c, label=("roll", "pitch", "yaw")[k])
        ax[1].plot(t, qt[:, 3 + k], c + "--", lw=0.8)
        ax[2].plot(t, th[:, k], c, label=f"theta{k + 1}")
        ax[2].plot(t, tht[:, k], c + "--", lw=0.8)
    ax[0].set_ylabel("displacement from t0 [m]")
    ax[1].set_ylabel("Euler angles [rad]")
    ax[2].set_ylabel("joint angles [rad]")
    ax[3].semilogy(t, np.maximum(np.asarray(log["h_min"]), 1e-6), "k")
    ax[3].set_ylabel("min h_co (log)")
    T = np.asarray(log["T"])
    ax[4].plot(t, T, lw=0.8)
    lim = result.summary.thrust_limits_N
    for v in lim:
        ax[4].axhline(v, color="r", ls="--", lw=0.8)
    ax[4].set_ylabel("thrusts [N]")
    ax[4].set_xlabel("t [s]  (dashed: targets / limits)")
    for a in ax:
        phase_bands(a, result.phases)
    _label_phases(ax[0], result.phases)
    for a in ax[:3]:
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{result.scenario.name}: closed-loop histories")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _draw_obstacles_top(ax, sc):
    from matplotlib.patches import Polygon

    from ..metrics import boundary

    for o, shape, T in zip(sc.obstacles, sc.obstacle_shapes2(), sc.obstacle_poses2()):
        b = boundary(shape, 200) @ T[:2, :2].T + T[:2, 2]
        ax.add_patch(Polygon(b, closed=True, facecolor="0.35", edgecolor="k"))
        ax.text(T[0, 2], T[1, 2], o.name, fontsize=6, ha="center", color="w")


def plot_top_view(result: MissionResult, path) -> None:
    """Fig. 8: multirotor and end-effector trajectories over the obstacles (top view), the ring."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    sc = result.scenario
    log = result.log
    q = np.asarray(log["q"])
    t = np.asarray(log["t"])
    t_back = next((p["t0"] for p in result.phases if p["name"] == "withdraw"), t[-1])
    fig, ax = plt.subplots(figsize=(7, 7))
    _draw_obstacles_top(ax, sc)
    go = t <= t_back
    ax.plot(q[go, 0], q[go, 1], "b", lw=2, label="multirotor (take-off to grasp)")
    ax.plot(q[~go, 0], q[~go, 1], "b:", lw=1.2, label="multirotor (return)")
    if result.eef is not None:
        e, et = result.eef, result.eef_t
        ax.plot(e[et <= t_back, 0], e[et <= t_back, 1], "c", lw=1.5, label="end-effector")
        ax.plot(e[et > t_back, 0], e[et > t_back, 1], "c:", lw=1.0, label="end-effector (return)")
    ax.plot(result.plan.eef[:, 0], result.plan.eef[:, 1], "m--", lw=1, label="planned end-effector")
    if sc.ring is not None:
        r = sc.ring
        ax.add_patch(Circle(r.center[:2], r.radius, fill=False, edgecolor="r", lw=1.5, label="ring (radius)"))
        n = np.array([-np.sin(r.axis_yaw), np.cos(r.axis_yaw)]) * r.radius
        ax.plot([r.center[0] - n[0], r.center[0] + n[0]], [r.center[1] - n[1], r.center[1] + n[1]], "r", lw=3)
    ax.plot(*sc.target[:2], "r*", ms=10, label="target")
    ax.set_aspect("equal")
    ax.set_xlim(sc.workspace[0], sc.workspace[1])
    ax.set_ylim(sc.workspace[2], sc.workspace[3])
    ax.legend(fontsize=7, loc="lower left")
    s = result.summary
    ax.set_title(f"{sc.name}: top view  (ring passed: {s.ring_passed}, returned: {s.returned}, "
                 f"{s.return_error_m * 100:.1f} cm)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def sq_surface_points(a, eps, n_eta: int = 9, n_omega: int = 16) -> np.ndarray:
    """Points on a 3D SQ surface (eq. 1 parametrization with signed powers), (n_eta * n_omega, 3)."""
    def spow(x, e):
        return np.sign(x) * np.abs(x) ** e

    eta = np.linspace(-np.pi / 2, np.pi / 2, n_eta)
    om = np.linspace(-np.pi, np.pi, n_omega, endpoint=False)
    E, O = np.meshgrid(eta, om, indexing="ij")
    x = a[0] * spow(np.cos(E), eps[0]) * spow(np.cos(O), eps[1])
    y = a[1] * spow(np.cos(E), eps[0]) * spow(np.sin(O), eps[1])
    z = a[2] * spow(np.sin(E), eps[0])
    return np.c_[x.ravel(), y.ravel(), z.ravel()]


def _outline(points2):
    """Convex outline of projected points (an SQ with eps <= 2 is convex, so is its projection)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return points2[ConvexHull(points2).vertices]
    except (QhullError, ValueError):
        return points2


def animate_mission(result: MissionResult, path, max_frames: int = 120, fps: int = 10) -> Path:
    """GIF of the flight: top view (x, y) and side view (x, z) of the robot SQs (convex outlines
    of their projected surfaces) and the obstacles, `max_frames` frames evenly spaced in time.
    Rendered with matplotlib (Agg): the static scene is drawn once and each frame redraws only
    the robot, its trail and the title over it (blitting); pillow writes the GIF."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon
    from PIL import Image

    sc = result.scenario
    am = AerialManipulator(sc.robot)
    log = result.log
    t, q, th = np.asarray(log["t"]), np.asarray(log["q"]), np.asarray(log["theta"])
    frames = np.unique(np.linspace(0, len(t) - 1, max(2, int(max_frames))).astype(int))
    robot = [sq_surface_points(s.a, s.eps) for s in am.robot_superquadrics()]
    fig, (ax_t, ax_s) = plt.subplots(1, 2, figsize=(11, 5.2), dpi=70)
    for o in sc.obstacles:
        P = sq_surface_points(o.a, o.eps, 13, 32) @ o.pose3()[:3, :3].T + o.pose3()[:3, 3]
        ax_t.add_patch(Polygon(_outline(P[:, :2]), closed=True, facecolor="0.45", edgecolor="k"))
        ax_s.add_patch(Polygon(_outline(P[:, [0, 2]]), closed=True, facecolor="0.45", edgecolor="k", alpha=0.6))
    if sc.ring is not None:
        r = sc.ring
        ang = np.linspace(0, 2 * np.pi, 60)
        u = np.array([-np.sin(r.axis_yaw), np.cos(r.axis_yaw), 0.0])
        ring = r.center + r.radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * np.array([0, 0, 1.0]))
        ax_t.plot(ring[:, 0], ring[:, 1], "r", lw=2)
        ax_s.plot(ring[:, 0], ring[:, 2], "r", lw=2)
    ws = sc.workspace
    ax_t.set_xlim(ws[0], ws[1])
    ax_t.set_ylim(ws[2], ws[3])
    ax_s.set_xlim(ws[0], ws[1])
    ax_s.set_ylim(0.0, max(1.6, sc.altitude + 0.6))
    for a, lab in ((ax_t, ("x [m]", "y [m]")), (ax_s, ("x [m]", "z [m]"))):
        a.set_aspect("equal")
        a.set_xlabel(lab[0])
        a.set_ylabel(lab[1])
    ax_t.set_title("top view")
    ax_s.set_title("side view")
    fig.suptitle(f"{sc.name}: t = 000.0 s  withdraw", color="w")  # reserves the title's space
    fig.tight_layout()
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    colours = ["tab:blue"] * 6 + ["tab:orange", "tab:green"]
    kw = dict(closed=True, ec="k", lw=0.4, alpha=0.8, animated=True)
    patches_t = [ax_t.add_patch(Polygon(np.zeros((3, 2)), fc=c, **kw)) for c in colours]
    patches_s = [ax_s.add_patch(Polygon(np.zeros((3, 2)), fc=c, **kw)) for c in colours]
    trail_t, = ax_t.plot([], [], "b-", lw=0.8, animated=True)
    trail_s, = ax_s.plot([], [], "b-", lw=0.8, animated=True)
    title = fig.text(0.5, 0.97, "", ha="center", va="top", fontsize=12, animated=True)

    def phase_at(tk):
        for p in result.phases:
            if p["t0"] <= tk < p["t1"]:
                return p["name"]
        return result.phases[-1]["name"] if result.phases else ""

    images = []
    for k in frames:
        fig.canvas.restore_region(background)
        poses = am.body_poses(q[k], th[k])
        for i, (pts, pt, ps) in enumerate(zip(robot, patches_t, patches_s)):
            W = pts @ poses[i][:3, :3].T + poses[i][:3, 3]
            pt.set_xy(_outline(W[:, :2]))
            ps.set_xy(_outline(W[:, [0, 2]]))
            ax_t.draw_artist(pt)
            ax_s.draw_artist(ps)
        trail_t.set_data(q[: k + 1: 20, 0], q[: k + 1: 20, 1])
        trail_s.set_data(q[: k + 1: 20, 0], q[: k + 1: 20, 2])
        ax_t.draw_artist(trail_t)
        ax_s.draw_artist(trail_s)
        title.set_text(f"{sc.name}: t = {t[k]:5.1f} s   {phase_at(t[k])}")
        fig.draw_artist(title)
        rgba = np.asarray(fig.canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3].copy()).quantize(colors=64, method=Image.Quantize.MEDIANCUT))
    plt.close(fig)
    images[0].save(str(path), save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return Path(path)
