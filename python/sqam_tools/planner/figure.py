"""The paper's Fig. 4 for a plan: Voronoi regions and boundaries, target, u(s), z(s), footprints."""
from __future__ import annotations

import numpy as np

from ..metrics import boundary


def plot_plan(p, out_path, footprints: int = 8, timed: dict | None = None):
    """The plan's top view; with `timed` (sqam_tools.timing.plan_timing) also the approach's speed
    profile (base speed, yaw rate, joint speeds with their limits) and its thrusts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    if timed is None:
        fig, ax = plt.subplots(figsize=(7.5, 7.5))
    else:
        fig = plt.figure(figsize=(14, 7.5))
        ax = fig.add_subplot(1, 2, 1)
        _plot_profile(fig.add_subplot(2, 2, 2), fig.add_subplot(2, 2, 4), timed)
    d = p.path.diagram
    for k, cell in enumerate(d.cells):
        if len(cell):
            ax.add_patch(Polygon(cell, closed=True, facecolor=(0.55, 0.7, 1.0, 0.18), edgecolor=(0.2, 0.35, 0.9, 0.6), lw=0.8,
                                 label="Voronoi regions" if k == 0 else None))
    first = True
    for (a, b), (i, j) in zip(d.edges, d.edge_cells):
        if j >= 0:
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.45", lw=1.2, label="Voronoi boundaries" if first else None)
            first = False
    for k, (shape, T) in enumerate(zip(p.obstacle_shapes, p.obstacle_poses)):
        b = boundary(shape, 200) @ T[:2, :2].T + T[:2, 2]
        ax.add_patch(Polygon(b, closed=True, facecolor="0.25", edgecolor="k", label="obstacles" if k == 0 else None))
    ax.plot(p.path.points[:, 0], p.path.points[:, 1], ":", color="0.2", lw=1, label="global path (Voronoi graph)")
    ax.plot(p.u[:, 0], p.u[:, 1], color="m", lw=2, label="u(s)")
    ax.plot(p.z_sys[:, 0], p.z_sys[:, 1], color="b", lw=2, label="z(s): multirotor")
    ax.plot(p.eef[:, 0], p.eef[:, 1], "--", color="c", lw=1, label="end-effector")
    bnds = [boundary(s, 80) for s in p.body_shapes]
    idx = np.unique(np.linspace(0, len(p.s) - 1, footprints).round().astype(int))
    for n, k in enumerate(idx):
        alpha = 0.25 + 0.75 * n / max(1, len(idx) - 1)
        for i, T in enumerate(p.body_poses[k]):
            b = bnds[i] @ T[:2, :2].T + T[:2, 2]
            ax.add_patch(Polygon(b, closed=True, fill=False, edgecolor=(0.0, 0.2, 0.8, alpha) if i < 6 else (0.9, 0.4, 0.0, alpha), lw=1))
    t = p.scenario.target
    ax.plot(t[0], t[1], "r*", ms=16, label="target", zorder=5)
    ax.arrow(t[0], t[1], 0.15 * np.cos(t[2]), 0.15 * np.sin(t[2]), color="r", width=0.008, zorder=5)
    ws = p.scenario.workspace
    ax.set_xlim(ws[0], ws[1])
    ax.set_ylim(ws[2], ws[3])
    ax.set_aspect("equal")
    m = p.metrics
    ax.set_title(f"{p.scenario.name}: reached={m.get('reached')}  min-distance {m.get('min_distance_m', float('nan')):.3f} m  "
                 f"time {1e3 * m.get('planning_time_s', float('nan')):.1f} ms", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)


def _plot_profile(ax_v, ax_T, timed: dict) -> None:
    lim = timed["limits"]
    t = timed["t"]
    ax_v.plot(t, timed["base_speed"], "b", label="base speed [m/s]")
    ax_v.plot(t, np.abs(timed["yaw_rate"]), "r", label="|yaw rate| [rad/s]")
    ax_v.plot(t, np.abs(timed["joint_speed"][:, 0]), "g", lw=0.8, label="|theta1 rate| [rad/s]")
    ax_v.plot(t, np.abs(timed["joint_speed"][:, 1]), "c", lw=0.8, label="|theta3 rate| [rad/s]")
    for v, c in ((lim.base_speed_max, "b"), (lim.yaw_rate_max, "r")):
        ax_v.axhline(v, color=c, ls="--", lw=0.8)
    ax_v.set_ylabel("speed profile")
    ax_v.set_title(f"approach, timing '{timed['timing']}': {timed['duration_s']:.1f} s "
                   f"(timed in {1e3 * timed['timing_wall_s']:.1f} ms)", fontsize=10)
    ax_v.legend(fontsize=7, loc="upper right")
    ax_T.plot(t, timed["thrusts"], lw=0.8)
    for v in (lim.thrust_min, lim.thrust_max):
        ax_T.axhline(v, color="r", ls="--", lw=0.8)
    for v in lim.thrust_bounds:
        ax_T.axhline(v, color="0.5", ls=":", lw=0.8)
    ax_T.set_ylabel("planned rotor thrusts [N]")
    ax_T.set_xlabel("t [s] (dashed: limits; dotted: limits less the margin)")
