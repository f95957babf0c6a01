"""An interactive 3D replay of a flight or a plan: one self-contained ``replay.html``.

``sqam run SCENARIO --html`` and ``sqam plan SCENARIO --html`` write it (docs/replay.md). The
page shows the obstacle SQs and the eight robot SQs as meshes, the flown and target base and
end-effector paths, the ring, a time slider with play / pause, the current min h_co, the six
thrusts and the mission phase, and the closest robot-obstacle pair at each frame (the pair's
meshes recoloured, a segment between its closest points).

How it stays small and opens offline: plotly draws it, with plotly.js embedded in the file
(nothing is fetched). Every SQ is meshed ONCE in its own frame (:func:`sq_mesh`, one triangle
list shared by all robot bodies and all frames); a frame carries only the eight body poses
(rotation row-major + position, 12 numbers each), and a short inline script transforms the
vertices when the slider moves (``w = R v + p``) and restyles the eight robot traces. Frames are
the logged body poses decimated to ``fps`` per second of flight.

How it opens fast (docs/replay.md, measured by benchmarks/bench_replay.py): plotly.js (4.8 MB) and
its WebGL scene, rendered in software on a GPU-less machine, take seconds before anything of the
scene shows. So the page paints first without them: the header, the panel at frame 0, the slider
and a static picture of the frame-0 scene (:func:`preview_png`, drawn by matplotlib from the same
3D figure). plotly.js sits in an inert ``<script type="text/plain">`` element and runs after that
paint; the 3D scene is built at frame 0 (closest pair highlighted) so nothing is restyled to show
it, and replaces the picture; the history plot comes last.

The page's data lives in one ``<script type="application/json" id="replay-data">`` element
(:func:`read_embedded`), so tests and tools read exactly what the browser shows.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .mission import sq_surface_points

ROBOT_MESH = (11, 20)      # (n_eta, n_omega) of each robot SQ's mesh (chosen: smooth enough, 220 vertices)
OBSTACLE_MESH = (19, 40)   # of each obstacle's mesh (static, sent once)
DEFAULT_FPS = 20.0         # [1/s] replay frames per second of flight (chosen: file size vs smoothness)
SERIES_HZ = 25.0           # [1/s] samples per second of the h_co and thrust history plots (SVG: cheap to draw)
DIGITS = 6                 # decimals of every number in the page (1 um, 1e-6 rad)

ROBOT_COLOURS = ["#1f77b4"] * 6 + ["#ff7f0e", "#2ca02c"]
OBSTACLE_COLOUR = "#9a9a9a"
HIGHLIGHT_ROBOT = "#d62728"
HIGHLIGHT_OBSTACLE = "#e377c2"


@dataclass
class Replay:
    """Everything the page shows; :func:`from_mission` and :func:`from_plan` build one."""

    title: str
    t: np.ndarray                  # (K,) frame times [s]
    body_poses: np.ndarray         # (K, 8, 4, 4) world poses of the robot SQs at t
    robot_shapes: np.ndarray       # (8, 5) a1, a2, a3 [m], eps1, eps2
    robot_names: tuple
    obstacle_shapes: np.ndarray    # (m, 5)
    obstacle_poses: np.ndarray     # (m, 4, 4)
    obstacle_names: tuple
    paths: list = field(default_factory=list)   # [{'name', 'points' (P, 3), 'color', 'dash'}]
    ring: dict | None = None       # {'center', 'radius', 'axis_yaw'}
    target: np.ndarray | None = None  # end-effector target point [m]
    phases: list = field(default_factory=list)  # [{'name', 't0', 't1'}]
    h_min: np.ndarray | None = None     # (K,) min h_co at the frames
    thrusts: np.ndarray | None = None   # (K, 6) [N] at the frames
    thrust_limits: tuple | None = None  # (T_min, T_max) [N]
    series: dict | None = None     # {'t', 'h_min', 'T'}: the history plots (SERIES_HZ)
    info: list = field(default_factory=list)    # header lines
    closest: dict | None = None    # filled by closest_pairs(): per frame robot, obstacle, points, distance


def sq_mesh(a, eps, n_eta: int, n_omega: int):
    """(vertices (n_eta * n_omega, 3) in the SQ's frame, triangles (F, 3)) of an SQ's surface:
    eq. 1's (eta, omega) grid of :func:`sq_surface_points`, each grid cell two triangles, omega
    wrapping around. The triangles depend only on (n_eta, n_omega): one list serves every SQ
    meshed with the same grid."""
    v = sq_surface_points(a, eps, n_eta, n_omega)
    return v, grid_triangles(n_eta, n_omega)


def grid_triangles(n_eta: int, n_omega: int) -> np.ndarray:
    r, c = np.meshgrid(np.arange(n_eta - 1), np.arange(n_omega), indexing="ij")
    v00 = r * n_omega + c
    v01 = r * n_omega + (c + 1) % n_omega
    v10 = v00 + n_omega
    v11 = v01 + n_omega
    return np.r_[np.c_[v00.ravel(), v10.ravel(), v11.ravel()], np.c_[v00.ravel(), v11.ravel(), v01.ravel()]]


def closest_pairs(rep: Replay) -> dict:
    """The closest (robot SQ, obstacle) pair at every frame, exactly (geometry.set_clearance: branch
    and bound on the SQs' boxes, closest_points on the pairs that can be the closest). Returns robot
    (K,), obstacle (K,), p_robot, p_obstacle (K, 3), distance (K,) (index -1 and inf without
    obstacles)."""
    from .geometry import Superquadric, set_clearance

    K, m = len(rep.t), len(rep.obstacle_shapes)
    if m == 0:
        return {"robot": np.full(K, -1), "obstacle": np.full(K, -1), "p_robot": np.zeros((K, 3)),
                "p_obstacle": np.zeros((K, 3)), "distance": np.full(K, np.inf)}
    robot = [Superquadric(s[:3], s[3:]) for s in rep.robot_shapes]
    obst = [(Superquadric(s[:3], s[3:]), T) for s, T in zip(rep.obstacle_shapes, rep.obstacle_poses)]
    r = set_clearance(robot, rep.body_poses, obst)
    return {"robot": r["pair"][:, 0].astype(int), "obstacle": r["pair"][:, 1].astype(int), "p_robot": r["point_a"],
            "p_obstacle": r["point_b"], "distance": r["distance"]}


# -- builders ----------------------------------------------------------------------------------

def _stride(times, hz: float) -> int:
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    return max(1, int(round(1.0 / (hz * dt))))


def _window_reduce(x, n: int, fn):
    """fn over consecutive windows of n samples (the last one shorter), along axis 0."""
    idx = np.arange(0, len(x), n)
    return fn.reduceat(np.asarray(x, float), idx, axis=0)


def _eef_path(am, q, theta):
    return np.array([am.eef_pose(a, b)[:3, 3] for a, b in zip(q, theta)])


def from_mission(result, npz_path, fps: float = DEFAULT_FPS) -> Replay:
    """The replay of a flown mission (:class:`sqam_tools.mission.MissionResult`) from the
    trajectory.npz that :func:`sqam_tools.mission.save` wrote: the frames are its logged body
    poses (``body_poses`` at ``body_poses_t``) every ``fps``-th of a second, untouched."""
    from .model import AerialManipulator

    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"replay fps = {fps!r}: expected a finite number > 0 [1/s]")
    with np.load(npz_path) as z:
        d = {k: z[k] for k in z.files}
    sc = result.scenario
    am = AerialManipulator(sc.robot)
    t_log = d["t"]
    bt = d["body_poses_t"]
    sel = np.arange(0, len(bt), _stride(bt, fps))
    if sel[-1] != len(bt) - 1:
        sel = np.r_[sel, len(bt) - 1]
    t = bt[sel]
    k_log = np.searchsorted(t_log, t)  # body_poses_t are logged sample times
    ns = _stride(t_log, SERIES_HZ)
    ps = _stride(t_log, 2 * fps)
    q, q_t, th_t = d["q"], d["q_t"], d["theta_t"]
    paths = [{"name": "base flown", "points": q[::ps, :3], "color": "#1f77b4", "dash": "solid"},
             {"name": "base target", "points": q_t[::ps, :3], "color": "#1f77b4", "dash": "dot"}]
    if "eef" in d:
        paths.append({"name": "end-effector flown", "points": d["eef"][::_stride(d["eef_t"], 2 * fps)],
                      "color": "#17becf", "dash": "solid"})
    paths.append({"name": "end-effector target", "points": _eef_path(am, q_t[::ps], th_t[::ps]),
                  "color": "#9467bd", "dash": "dot"})
    s = result.summary
    ring = None
    if "ring_center" in d:
        ring = {"center": d["ring_center"], "radius": float(d["ring_radius"]), "axis_yaw": float(d["ring_axis_yaw"])}
    w = s.min_distance_where
    info = [f"{'SAFE' if s.safe else 'NOT SAFE'}, task {'completed' if s.task_completed else 'NOT completed'}; "
            f"min h_co {s.min_h:.3f}; thrusts [{s.thrust_min_N:.2f}, {s.thrust_max_N:.2f}] N "
            f"(limits {s.thrust_limits_N[0]:g}-{s.thrust_limits_N[1]:g})",
            f"min robot-obstacle distance {s.min_distance_m:.4f} m ({w.robot_sq} - {w.obstacle} "
            f"at t = {w.t or 0:.1f} s); ring passed {s.ring_passed}; returned {s.returned} "
            f"({100 * s.return_error_m:.1f} cm); seed {s.seed}"]
    if s.control_lost_at_s is not None:
        info.append(f"CONTROL LOST at t = {s.control_lost_at_s:.1f} s")
    rep = Replay(
        title=f"sqam run {sc.name}", t=t, body_poses=d["body_poses"][sel], robot_shapes=d["body_shapes"],
        robot_names=_robot_names(), obstacle_shapes=d["obstacle_shapes"].reshape(-1, 5),
        obstacle_poses=d["obstacle_poses"].reshape(-1, 4, 4), obstacle_names=tuple(o.name for o in sc.obstacles),
        paths=paths, ring=ring,
        target=None if sc.ring is not None else _eef_path(am, *result.plan.targets(np.full(1, result.plan.duration)))[0],
        phases=[{"name": str(n), "t0": float(a), "t1": float(b)}
                for n, a, b in zip(d["phase_names"], d["phase_t0"], d["phase_t1"])],
        h_min=d["h_min"][k_log], thrusts=d["T"][k_log], thrust_limits=tuple(s.thrust_limits_N),
        series={"t": t_log[::ns], "h_min": _window_reduce(d["h_min"], ns, np.minimum),
                "T": d["T"][::ns]},
        info=info)
    rep.closest = closest_pairs(rep)
    return rep


def from_plan(p, fps: float = DEFAULT_FPS) -> Replay:
    """The replay of a plan alone (no flight): the robot at eq. 11's targets q_t(t), theta_t(t)
    over [0, T_d] at the plan's altitude."""
    from .model import AerialManipulator

    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"replay fps = {fps!r}: expected a finite number > 0 [1/s]")
    sc = p.scenario
    am = AerialManipulator(sc.robot)
    T_d = float(p.duration)
    t = np.unique(np.r_[np.arange(0.0, T_d, 1.0 / fps), T_d])
    q, th = p.targets(t)
    poses = np.array([am.body_poses(a, b) for a, b in zip(q, th)])
    robot = am.robot_superquadrics()
    m = p.metrics
    ring = None if sc.ring is None else {"center": sc.ring.center, "radius": sc.ring.radius,
                                         "axis_yaw": sc.ring.axis_yaw}
    rep = Replay(
        title=f"sqam plan {sc.name}", t=t, body_poses=poses,
        robot_shapes=np.array([[*s.a, *s.eps] for s in robot]), robot_names=_robot_names(),
        obstacle_shapes=sc.obstacle_shapes3().reshape(-1, 5), obstacle_poses=sc.obstacle_poses3().reshape(-1, 4, 4),
        obstacle_names=tuple(o.name for o in sc.obstacles),
        paths=[{"name": "base planned", "points": q[:, :3], "color": "#1f77b4", "dash": "dot"},
               {"name": "end-effector planned", "points": _eef_path(am, q, th), "color": "#9467bd", "dash": "dot"}],
        ring=ring, target=None if sc.ring is not None else _eef_path(am, q[-1:], th[-1:])[0],
        phases=[{"name": "plan", "t0": 0.0, "t1": T_d}],
        info=[f"plan status {p.info.get('status')}, reached {m.get('reached')}; min distance "
              f"{m.get('min_distance_m', float('nan')):.4f} m (planner, 2D); arc length "
              f"{m.get('arc_length_m', float('nan')):.3f} m; T_d {T_d:g} s (eq. 11 targets shown, no flight)"])
    rep.closest = closest_pairs(rep)
    return rep


def _robot_names() -> tuple:
    from .control import ROBOT_SQ_NAMES

    return tuple(ROBOT_SQ_NAMES)


# -- the page ----------------------------------------------------------------------------------

def _r(x, digits: int = DIGITS):
    """Rounded nested lists for JSON (inf / nan become None: JSON has neither)."""
    a = np.round(np.asarray(x, float), digits)
    finite = np.isfinite(a)
    if finite.all():
        return a.tolist()
    o = a.astype(object)
    o[~finite] = None
    return o.tolist()


def _bounds(rep: Replay, obstacle_points) -> tuple:
    pts = [rep.body_poses[:, :, :3, 3].reshape(-1, 3)] + [p["points"] for p in rep.paths] + list(obstacle_points)
    P = np.vstack([np.asarray(p, float).reshape(-1, 3) for p in pts])
    P = P[np.all(np.isfinite(P), axis=1)]
    lo, hi = P.min(axis=0) - 0.3, P.max(axis=0) + 0.3
    lo[2] = min(lo[2], 0.0)
    return lo, hi


def _ring_points(ring) -> np.ndarray:
    ang = np.linspace(0, 2 * np.pi, 49)
    y = ring["axis_yaw"]
    u = np.array([-np.sin(y), np.cos(y), 0.0])
    return np.asarray(ring["center"], float) + ring["radius"] * (
        np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * np.array([0.0, 0.0, 1.0]))


def page_data(rep: Replay) -> tuple[dict, dict, dict]:
    """(data, 3D figure, history figure) as JSON-ready dicts. data holds what the script needs
    per frame; the figures are plotly figure dicts (frame 0 drawn)."""
    import plotly.graph_objects as go

    tri = grid_triangles(*ROBOT_MESH)
    robot_local = [sq_mesh(s[:3], s[3:], *ROBOT_MESH)[0] for s in rep.robot_shapes]
    obs_tri = grid_triangles(*OBSTACLE_MESH)
    obs_world = [sq_mesh(s[:3], s[3:], *OBSTACLE_MESH)[0] @ T[:3, :3].T + T[:3, 3]
                 for s, T in zip(rep.obstacle_shapes, rep.obstacle_poses)]
    fig = go.Figure()
    traces = {"obstacles": [], "robot": [], "closest": None}
    light = dict(ambient=0.55, diffuse=0.8, specular=0.15, roughness=0.6)
    c = rep.closest or closest_pairs(rep)
    i0, j0 = int(c["robot"][0]), int(c["obstacle"][0])  # the figure shows frame 0 as the script would draw it
    for o, (name, V) in enumerate(zip(rep.obstacle_names, obs_world)):
        traces["obstacles"].append(len(fig.data))
        fig.add_trace(go.Mesh3d(x=_r(V[:, 0]), y=_r(V[:, 1]), z=_r(V[:, 2]), i=obs_tri[:, 0].tolist(),
                                j=obs_tri[:, 1].tolist(), k=obs_tri[:, 2].tolist(),
                                color=HIGHLIGHT_OBSTACLE if o == j0 else OBSTACLE_COLOUR,
                                flatshading=False, lighting=light, name=name, hoverinfo="name", showlegend=False))
    P0 = rep.body_poses[0]
    for b, (name, V) in enumerate(zip(rep.robot_names, robot_local)):
        W = V @ P0[b, :3, :3].T + P0[b, :3, 3]
        traces["robot"].append(len(fig.data))
        fig.add_trace(go.Mesh3d(x=_r(W[:, 0]), y=_r(W[:, 1]), z=_r(W[:, 2]), i=tri[:, 0].tolist(),
                                j=tri[:, 1].tolist(), k=tri[:, 2].tolist(),
                                color=HIGHLIGHT_ROBOT if b == i0 else ROBOT_COLOURS[b],
                                flatshading=False, lighting=light, name=name, hoverinfo="name", showlegend=False))
    traces["closest"] = len(fig.data)
    seg = np.array([c["p_robot"][0], c["p_obstacle"][0]]) if i0 >= 0 else np.full((2, 3), np.nan)
    fig.add_trace(go.Scatter3d(x=_r(seg[:, 0]), y=_r(seg[:, 1]), z=_r(seg[:, 2]), mode="lines+markers",
                               line=dict(color=HIGHLIGHT_ROBOT, width=6), marker=dict(size=3, color=HIGHLIGHT_ROBOT),
                               name="closest pair", hoverinfo="name"))
    for pth in rep.paths:
        P = np.asarray(pth["points"], float)
        fig.add_trace(go.Scatter3d(x=_r(P[:, 0], 4), y=_r(P[:, 1], 4), z=_r(P[:, 2], 4), mode="lines",
                                   line=dict(color=pth["color"], width=4 if pth["dash"] == "solid" else 2,
                                             dash=pth["dash"]), name=pth["name"], hoverinfo="name"))
    if rep.ring is not None:
        R = _ring_points(rep.ring)
        fig.add_trace(go.Scatter3d(x=_r(R[:, 0]), y=_r(R[:, 1]), z=_r(R[:, 2]), mode="lines",
                                   line=dict(color="#d62728", width=8), name="ring", hoverinfo="name"))
    if rep.target is not None:
        fig.add_trace(go.Scatter3d(x=[float(rep.target[0])], y=[float(rep.target[1])], z=[float(rep.target[2])],
                                   mode="markers", marker=dict(size=5, color="#d62728", symbol="diamond"),
                                   name="target", hoverinfo="name"))
    lo, hi = _bounds(rep, obs_world)
    span = hi - lo
    fig.update_layout(
        uirevision="replay", margin=dict(l=0, r=0, t=0, b=0), paper_bgcolor="white",
        legend=dict(x=0.01, y=0.99, bgcolor="rgba(255,255,255,0.7)", font=dict(size=11)),
        scene=dict(xaxis=dict(range=[lo[0], hi[0]], title="x [m]"), yaxis=dict(range=[lo[1], hi[1]], title="y [m]"),
                   zaxis=dict(range=[lo[2], hi[2]], title="z [m]"), aspectmode="manual",
                   aspectratio=dict(x=1.0, y=span[1] / span[0], z=span[2] / span[0]),
                   camera=dict(eye=dict(x=-0.95, y=-1.1, z=0.7))))
    hist = _history_figure(rep)
    poses = np.concatenate([rep.body_poses[:, :, :3, :3].reshape(len(rep.t), 8, 9),
                            rep.body_poses[:, :, :3, 3]], axis=2)
    data = {
        "format": "sqam-replay-1",
        "title": rep.title, "info": rep.info,
        "t": _r(rep.t), "robot_names": list(rep.robot_names), "obstacle_names": list(rep.obstacle_names),
        "robot_colours": ROBOT_COLOURS, "obstacle_colour": OBSTACLE_COLOUR,
        "highlight": {"robot": HIGHLIGHT_ROBOT, "obstacle": HIGHLIGHT_OBSTACLE},
        "mesh": {"grid": list(ROBOT_MESH), "vertices": [_r(V) for V in robot_local]},
        "poses": _r(poses),  # (K, 8, 12): R row-major (9), p (3); world pose of each robot SQ
        "phases": rep.phases,
        "h_min": None if rep.h_min is None else _r(rep.h_min),
        "thrusts": None if rep.thrusts is None else _r(rep.thrusts, 4),
        "thrust_limits": None if rep.thrust_limits is None else list(rep.thrust_limits),
        "closest": {"robot": c["robot"].tolist(), "obstacle": c["obstacle"].tolist(),
                    "p_robot": _r(c["p_robot"]), "p_obstacle": _r(c["p_obstacle"]), "distance": _r(c["distance"])},
        "traces": traces,
        "history_cursor_shape": len(hist.layout.shapes) - 1 if hist is not None else None,
    }
    return data, fig.to_plotly_json(), None if hist is None else hist.to_plotly_json()


def _history_figure(rep: Replay):
    """min h_co and the six thrusts over time with the phases shaded and a cursor (last shape)."""
    if rep.series is None:
        return None
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    s = rep.series
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08)
    fig.add_trace(go.Scatter(x=_r(s["t"], 3), y=_r(np.maximum(s["h_min"], 1e-6), 5), mode="lines",
                             line=dict(color="black", width=1), name="min h_co", showlegend=False), row=1, col=1)
    for r in range(np.asarray(s["T"]).shape[1]):
        fig.add_trace(go.Scatter(x=_r(s["t"], 3), y=_r(np.asarray(s["T"])[:, r], 3), mode="lines", line=dict(width=1),
                                 name=f"T{r}", showlegend=False), row=2, col=1)
    if rep.thrust_limits is not None:
        for v in rep.thrust_limits:
            fig.add_hline(y=v, line=dict(color="red", dash="dash", width=1), row=2, col=1)
    shade = {"takeoff": "#eeeeee", "deploy": "#e0e0e0", "insert": "#fde0c5", "ascend": "#fcc89b",
             "withdraw": "#fde0c5", "hold": "#eeeeee"}
    for p in rep.phases:
        if p["name"] in shade:
            fig.add_vrect(x0=p["t0"], x1=p["t1"], fillcolor=shade[p["name"]], line_width=0, layer="below")
    fig.add_shape(type="line", xref="x", yref="paper", x0=float(rep.t[0]), x1=float(rep.t[0]), y0=0.0, y1=1.0,
                  line=dict(color="#d62728", width=2))  # the cursor across both plots: the last shape
    fig.update_yaxes(type="log", dtick="D2", title_text="min h_co", row=1, col=1)
    fig.update_yaxes(title_text="thrusts [N]", row=2, col=1)
    fig.update_xaxes(title_text="t [s]", row=2, col=1)
    fig.update_layout(margin=dict(l=60, r=10, t=10, b=40), paper_bgcolor="white",
                      plot_bgcolor="white", hovermode="x")
    return fig


def json_script(obj) -> str:
    """JSON safe to embed in a <script> element."""
    import plotly.io

    text = plotly.io.json.to_json_plotly(obj) if not isinstance(obj, str) else obj
    return text.replace("</", "<\\/")


def plotly_js() -> str:
    """plotly.js (the version plotly.py ships) safe to inline in a <script> element."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs().replace("</script", "<\\/script")


def render_html(rep: Replay) -> str:
    """The self-contained page (plotly.js embedded, nothing fetched)."""
    import base64

    data, fig3, fig2 = page_data(rep)
    png = base64.b64encode(preview_png(fig3)).decode("ascii")
    img = (f'<img id="preview" alt="the scene at t = {float(rep.t[0]):.2f} s: a static preview while the interactive '
           f'view loads" src="data:image/png;base64,{png}">')
    html = _TEMPLATE
    for key, value in (("@@TITLE@@", _escape(rep.title)), ("@@PREVIEW@@", img), ("@@PLOTLYJS@@", plotly_js()),
                       ("@@DATA@@", json_script(data)), ("@@FIG3D@@", json_script(fig3)),
                       ("@@FIG2D@@", json_script(fig2 if fig2 is not None else "null")), ("@@SCRIPT@@", _SCRIPT)):
        html = html.replace(key, value, 1)
    return html


def _escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def write_html(rep: Replay, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_html(rep), encoding="utf-8")
    return path


def read_embedded(path) -> dict:
    """The replay-data JSON embedded in a replay.html (what the page's script reads)."""
    text = Path(path).read_text(encoding="utf-8")
    tag = '<script type="application/json" id="replay-data">'
    start = text.index(tag) + len(tag)
    end = text.index("</script>", start)
    return json.loads(text[start:end].replace("<\\/", "</"))


def body_poses_of(data: dict) -> np.ndarray:
    """(K, 8, 4, 4) body poses from the embedded data's (K, 8, 12) rows."""
    a = np.asarray(data["poses"], float)
    T = np.zeros(a.shape[:2] + (4, 4))
    T[..., :3, :3] = a[..., :9].reshape(a.shape[:2] + (3, 3))
    T[..., :3, 3] = a[..., 9:]
    T[..., 3, 3] = 1.0
    return T


# -- the static preview (the page's first paint) ------------------------------------------------

PREVIEW_PX = (1160, 620)   # [px] size of the preview image: the scene's area in a 1400 x 950 window
PREVIEW_EYE_FOV = 45.0     # [deg] vertical field of view of plotly's 3D camera (gl-plot3d's fovy = pi / 4)
PREVIEW_ZOOM = 1.4         # matplotlib's box zoom that frames the scene about as plotly's camera does


def preview_png(fig3: dict, px=PREVIEW_PX) -> bytes:
    """A static picture of the 3D figure dict ``fig3`` (as :func:`page_data` builds it: frame 0),
    drawn by matplotlib's 3D axes, shown until plotly has drawn the interactive scene.

    Why: plotly.js is 4.8 MB of JavaScript and its WebGL scene renders in software on a GPU-less
    machine; together they take seconds before anything of the scene shows (docs/replay.md,
    measured). The preview is drawn from the same figure (mesh traces with their colours, the line
    traces, the axis ranges, aspect ratio and camera), so it shows what the interactive view will.
    Faces are shaded like a Lambert surface lit from the camera and depth-sorted by matplotlib
    (one collection, so the sort is global)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    from matplotlib.colors import to_rgb

    sc = fig3["layout"]["scene"]
    rng = [sc[a]["range"] for a in ("xaxis", "yaxis", "zaxis")]
    ar = sc["aspectratio"]
    eye = np.array([sc["camera"]["eye"][a] for a in "xyz"], float)
    dpi = 100
    fig = plt.figure(figsize=(px[0] / dpi, px[1] / dpi), dpi=dpi)
    ax = fig.add_axes([0, 0, 1, 1], projection="3d")
    ax.set_proj_type("persp", focal_length=1.0 / np.tan(np.radians(PREVIEW_EYE_FOV) / 2))
    ax.view_init(elev=np.degrees(np.arctan2(eye[2], np.hypot(eye[0], eye[1]))),
                 azim=np.degrees(np.arctan2(eye[1], eye[0])))
    ax.set_box_aspect((ar["x"], ar["y"], ar["z"]), zoom=PREVIEW_ZOOM)
    light = eye / np.linalg.norm(eye)
    polys, colours = [], []
    for tr in fig3["data"]:
        if tr.get("type") != "mesh3d":
            continue
        V = np.c_[tr["x"], tr["y"], tr["z"]].astype(float)
        F = np.c_[tr["i"], tr["j"], tr["k"]]
        P = V[F]                                       # (F, 3, 3) triangles
        n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        n *= np.sign(np.sum(n * (P.mean(axis=1) - V.mean(axis=0)), axis=1))[:, None]  # outward (convex SQ)
        ln = np.linalg.norm(n, axis=1)
        keep = ln > 1e-12                              # the grid's poles give degenerate triangles
        n = n[keep] / ln[keep, None]
        shade = np.clip(0.55 + 0.6 * np.clip(n @ light, 0.0, 1.0), 0.0, 1.15)
        polys.append(P[keep])
        colours.append(np.clip(np.array(to_rgb(tr["color"]))[None, :] * shade[:, None], 0.0, 1.0))
    if polys:
        c = np.concatenate(colours)  # edges in the face colour: no seams between the triangles
        ax.add_collection3d(Poly3DCollection(np.concatenate(polys), facecolors=c, edgecolors=c, linewidths=0.3))
    for tr in fig3["data"]:
        if tr.get("type") != "scatter3d":
            continue
        x, y, z = (np.array([np.nan if v is None else v for v in tr[a]], float) for a in "xyz")
        line = tr.get("line", {})
        style = {"solid": "-", "dot": ":", "dash": "--"}.get(line.get("dash", "solid"), "-")
        label = tr.get("name") if tr.get("showlegend", True) else None
        if "lines" in tr.get("mode", "lines"):
            ax.plot(x, y, z, style, color=line.get("color", "k"), lw=0.5 * line.get("width", 2), label=label)
            label = None
        if "markers" in tr.get("mode", ""):
            ax.plot(x, y, z, "o", color=tr.get("marker", {}).get("color", "k"), ms=4, label=label)
    ax.set_xlim(*rng[0])
    ax.set_ylim(*rng[1])
    ax.set_zlim(*rng[2])
    for a, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), ("xaxis", "yaxis", "zaxis")):
        a.set_pane_color((0.898, 0.925, 0.965, 1.0))   # plotly's default scene background
        title = sc[name].get("title", "")               # plotly's JSON: {"text": ...}
        a.set_label_text(title.get("text", "") if isinstance(title, dict) else title)
    ax.tick_params(labelsize=8)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=8, frameon=False)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white")
    plt.close(fig)
    return buf.getvalue()


_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>@@TITLE@@ - sqam replay</title>
<style>
 html, body { height: 100%; margin: 0; }
 body { font-family: system-ui, sans-serif; color: #222; display: flex; flex-direction: column; overflow: hidden; }
 header { padding: 6px 12px; border-bottom: 1px solid #ddd; flex: 0 0 auto; }
 header h1 { font-size: 17px; margin: 0 0 2px 0; }
 header p { font-size: 12px; margin: 0; color: #444; }
 #main { display: flex; flex: 1 1 auto; min-height: 300px; }
 #view { flex: 1 1 auto; min-width: 0; position: relative; }
 #scene { position: absolute; inset: 0; }
 #preview { position: absolute; inset: 0; width: 100%; height: 100%; object-fit: contain; background: white; }
 #loading { position: absolute; left: 10px; bottom: 8px; font-size: 12px; color: #666; background: rgba(255,255,255,0.8); }
 #panel { flex: 0 0 240px; padding: 8px 10px; font-size: 13px; border-left: 1px solid #ddd; overflow: auto; }
 #panel table { border-collapse: collapse; width: 100%; }
 #panel p { margin: 8px 0 2px 0; }
 #panel td { padding: 1px 3px; white-space: nowrap; } #panel td.v { text-align: right; font-variant-numeric: tabular-nums; }
 #controls { display: flex; align-items: center; gap: 10px; padding: 6px 12px; border-top: 1px solid #ddd;
             border-bottom: 1px solid #ddd; font-size: 13px; flex: 0 0 auto; }
 #slider { flex: 1 1 auto; } #time { width: 150px; font-variant-numeric: tabular-nums; }
 #history { flex: 0 0 250px; width: 100%; }
 .bar { display: inline-block; height: 8px; background: #1f77b4; vertical-align: middle; }
 .warn { color: #d62728; font-weight: bold; }
</style>
</head><body>
<header><h1 id="title"></h1><div id="info"></div></header>
<div id="main"><div id="view"><div id="scene"></div>@@PREVIEW@@<div id="loading">loading the interactive 3D view&hellip;</div></div>
<div id="panel"></div></div>
<div id="controls"><button id="play" type="button">Play</button>
 <input id="slider" type="range" min="0" max="0" value="0" step="1" aria-label="time">
 <span id="time"></span>
 <label>speed <select id="speed"><option>0.5</option><option selected>1</option><option>2</option>
 <option>5</option><option>10</option></select></label></div>
<div id="history"></div>
<script type="application/json" id="replay-data">@@DATA@@</script>
<script type="application/json" id="replay-fig3d">@@FIG3D@@</script>
<script type="application/json" id="replay-fig2d">@@FIG2D@@</script>
<script type="text/javascript">@@SCRIPT@@</script>
<script type="text/plain" id="plotly-js">@@PLOTLYJS@@</script>
</body></html>
"""

# The page's script. It first fills the header, the panel and the slider from the embedded data
# (no plotly needed: the page is readable, with the static preview of frame 0, before plotly.js is
# even compiled), then loads plotly.js from its inert <script type="text/plain"> element, draws the
# 3D scene (built at frame 0 with frame 0's closest pair, so nothing is restyled to show it), then
# the history plot. On a frame change it transforms the shared local vertices by the frame's body
# poses (w = R v + p) and restyles the robot traces, the closest-pair segment and the highlight
# colours; moves the history plot's cursor; fills the panel. window.sqamReplay is its interface
# (tests and benchmarks/bench_replay.py use it): `ready` once both plots are drawn at the current
# frame, `sceneReady` once the 3D scene is, `marks` the times [ms] of each step.
_SCRIPT = r"""
(function () {
  'use strict';
  const D = JSON.parse(document.getElementById('replay-data').textContent);
  const K = D.t.length, NB = D.robot_names.length;
  const scene = document.getElementById('scene'), hist = document.getElementById('history');
  const slider = document.getElementById('slider'), playBtn = document.getElementById('play');
  const api = { data: D, frame: -1, ready: false, sceneReady: false, renders: 0, marks: { script: performance.now() } };
  window.sqamReplay = api;
  document.getElementById('title').textContent = D.title;
  document.getElementById('info').innerHTML = D.info.map(function (s) {
    const p = document.createElement('p'); p.textContent = s; return p.outerHTML; }).join('');
  slider.max = String(K - 1);

  function phaseAt(t) {
    for (let i = 0; i < D.phases.length; i++) { const p = D.phases[i]; if (t >= p.t0 && t < p.t1) return p.name; }
    return D.phases.length ? D.phases[D.phases.length - 1].name : '';
  }
  function worldVertices(k, b) {
    const P = D.poses[k][b], V = D.mesh.vertices[b], n = V.length;
    const x = new Array(n), y = new Array(n), z = new Array(n);
    for (let i = 0; i < n; i++) {
      const v = V[i];
      x[i] = P[0] * v[0] + P[1] * v[1] + P[2] * v[2] + P[9];
      y[i] = P[3] * v[0] + P[4] * v[1] + P[5] * v[2] + P[10];
      z[i] = P[6] * v[0] + P[7] * v[1] + P[8] * v[2] + P[11];
    }
    return [x, y, z];
  }
  api.worldVertices = worldVertices;
  function fmt(v, d) { return (v === null || v === undefined) ? 'n/a' : Number(v).toFixed(d); }

  function panel(k) {
    const c = D.closest, rows = [];
    rows.push(['t', fmt(D.t[k], 2) + ' s']);
    rows.push(['phase', phaseAt(D.t[k])]);
    if (D.h_min) rows.push(['min h_co', '<span class="' + (D.h_min[k] <= 0 ? 'warn' : '') + '">' + fmt(D.h_min[k], 4) + '</span>']);
    if (c.robot[k] >= 0) {
      rows.push(['closest', D.robot_names[c.robot[k]] + ' &ndash; ' + D.obstacle_names[c.obstacle[k]]]);
      rows.push(['distance', '<span class="' + (c.distance[k] <= 0 ? 'warn' : '') + '">' + fmt(c.distance[k], 4) + ' m</span>']);
    }
    let html = '<table>' + rows.map(function (r) { return '<tr><td>' + r[0] + '</td><td class="v">' + r[1] + '</td></tr>'; }).join('') + '</table>';
    if (D.thrusts) {
      const lo = D.thrust_limits[0], hi = D.thrust_limits[1];
      html += '<p>thrusts [N] (limits ' + lo + '&ndash;' + hi + ')</p><table>';
      D.thrusts[k].forEach(function (T, r) {
        const w = Math.max(0, Math.min(1, (T - lo) / (hi - lo))) * 110;
        const bad = T < lo - 1e-9 || T > hi + 1e-9;
        html += '<tr><td>T' + r + '</td><td><span class="bar" style="width:' + w.toFixed(0) + 'px' + (bad ? ';background:#d62728' : '') +
                '"></span></td><td class="v' + (bad ? ' warn' : '') + '">' + fmt(T, 2) + '</td></tr>';
      });
      html += '</table>';
    }
    document.getElementById('panel').innerHTML = html;
  }

  // What each plot shows now: the figures are built at frame 0 (poses, closest pair, cursor).
  const c0 = D.closest;
  let sceneOn = false, histOn = false, sceneFrame = 0, histFrame = 0, shownPair = [c0.robot[0], c0.obstacle[0]];
  let pending = null, busy = false;
  function render(k) {  // draws frame k where it is not drawn yet; cheap when all is in sync
    busy = true;
    const done = [];
    const c = D.closest, i = c.robot[k], j = c.obstacle[k];
    if (sceneOn && sceneFrame !== k) {
      const xs = [], ys = [], zs = [], idx = [];
      for (let b = 0; b < NB; b++) { const w = worldVertices(k, b); xs.push(w[0]); ys.push(w[1]); zs.push(w[2]); idx.push(D.traces.robot[b]); }
      if (i >= 0) {
        xs.push([c.p_robot[k][0], c.p_obstacle[k][0]]); ys.push([c.p_robot[k][1], c.p_obstacle[k][1]]);
        zs.push([c.p_robot[k][2], c.p_obstacle[k][2]]); idx.push(D.traces.closest);
      }
      done.push(Plotly.restyle(scene, { x: xs, y: ys, z: zs }, idx));
      sceneFrame = k;
    }
    if (sceneOn && (i !== shownPair[0] || j !== shownPair[1])) {  // recolour only when the closest pair changes
      const colours = [], cidx = [];
      for (let b = 0; b < NB; b++) { colours.push(b === i ? D.highlight.robot : D.robot_colours[b]); cidx.push(D.traces.robot[b]); }
      D.traces.obstacles.forEach(function (ti, o) { colours.push(o === j ? D.highlight.obstacle : D.obstacle_colour); cidx.push(ti); });
      done.push(Plotly.restyle(scene, { color: colours }, cidx));
      shownPair = [i, j];
    }
    if (histOn && histFrame !== k && D.history_cursor_shape !== null) {
      const s = 'shapes[' + D.history_cursor_shape + ']', u = {}; u[s + '.x0'] = D.t[k]; u[s + '.x1'] = D.t[k];
      done.push(Plotly.relayout(hist, u));
      histFrame = k;
    }
    panel(k);
    slider.value = String(k);
    document.getElementById('time').textContent = 't = ' + fmt(D.t[k], 2) + ' / ' + fmt(D.t[K - 1], 1) + ' s';
    api.frame = k;
    return Promise.all(done).then(function () {
      api.renders++; busy = false;
      if (pending !== null) { const n = pending; pending = null; return render(n); }
    });
  }
  function setFrame(k) {
    k = Math.max(0, Math.min(K - 1, Math.round(k)));
    if (busy) { pending = k; return Promise.resolve(); }
    return render(k);
  }
  api.setFrame = setFrame;
  function frameAt(t) {  // the last frame at or before t (frames are sorted)
    let lo = 0, hi = K - 1;
    while (lo < hi) { const m = (lo + hi + 1) >> 1; if (D.t[m] <= t) lo = m; else hi = m - 1; }
    return lo;
  }

  let playing = false, wall0 = 0, t0 = 0;
  function tick() {  // a timer, not requestAnimationFrame: that one does not run in a hidden or headless tab
    if (!playing) return;
    const now = performance.now();
    const speed = Number(document.getElementById('speed').value);
    const k = frameAt(t0 + (now - wall0) / 1000 * speed);
    if (k >= K - 1) { setFrame(K - 1); stop(); return; }
    if (k !== api.frame && !busy) setFrame(k);
    setTimeout(tick, 15);
  }
  function play() {
    if (api.frame >= K - 1) setFrame(0);
    playing = true; playBtn.textContent = 'Pause'; wall0 = performance.now(); t0 = D.t[Math.max(api.frame, 0)];
    setTimeout(tick, 15);
  }
  function stop() { playing = false; playBtn.textContent = 'Play'; }
  playBtn.addEventListener('click', function () { if (playing) stop(); else play(); });
  document.getElementById('speed').addEventListener('change', function () { if (playing) { wall0 = performance.now(); t0 = D.t[api.frame]; } });
  slider.addEventListener('input', function () { stop(); setFrame(Number(slider.value)); });
  document.addEventListener('keydown', function (e) {
    if (e.target.tagName === 'SELECT') return;
    if (e.key === ' ') { e.preventDefault(); if (playing) stop(); else play(); }
    if (e.key === 'ArrowRight') { stop(); setFrame(api.frame + 1); }
    if (e.key === 'ArrowLeft') { stop(); setFrame(api.frame - 1); }
  });

  setFrame(0);  // the panel, the slider and the time: readable before plotly.js is loaded
  api.marks.panel = performance.now();

  function nextFrame() {  // after the browser has painted (rAF, or a timer where rAF is paused)
    return new Promise(function (resolve) {
      requestAnimationFrame(function () { setTimeout(resolve, 0); });
      setTimeout(resolve, 100);
    });
  }
  function loadPlotly() {  // plotly.js from its inert element, run as a classic script
    const src = document.getElementById('plotly-js');
    if (!window.Plotly && src && src.textContent) {
      const s = document.createElement('script');
      s.text = src.textContent;
      document.head.appendChild(s);
    }
    api.marks.plotly = performance.now();
    if (!window.Plotly) {
      document.getElementById('loading').textContent = 'this file lacks plotly.js: the 3D view and the history plot are not shown';
      return Promise.reject(new Error('no plotly.js'));
    }
    return Promise.resolve();
  }
  // plotGlPixelRatio: plotly draws its WebGL scene at 2x the screen's pixels by default; at the
  // screen's own ratio (antialiased all the same) a software renderer draws a quarter of the pixels
  const config = { responsive: true, displaylogo: false, plotGlPixelRatio: Math.max(1, Math.min(4, window.devicePixelRatio || 1)) };
  function drawScene() {
    const F3 = JSON.parse(document.getElementById('replay-fig3d').textContent);
    return Plotly.newPlot(scene, F3.data, F3.layout, config).then(function () {
      sceneOn = true; api.sceneReady = true; api.marks.scene = performance.now();
      return setFrame(api.frame);  // the frame the user moved to meanwhile, if any
    });
  }
  function dropPreview() {  // once the canvas has drawn
    ['preview', 'loading'].forEach(function (id) { const e = document.getElementById(id); if (e) e.remove(); });
    api.marks.painted = performance.now();
  }
  function drawHistory() {
    const F2 = JSON.parse(document.getElementById('replay-fig2d').textContent);
    if (!F2) { hist.style.display = 'none'; return Promise.resolve(); }
    return Plotly.newPlot(hist, F2.data, F2.layout, config).then(function () {
      histOn = true; api.marks.history = performance.now();
      hist.on('plotly_click', function (ev) { if (ev.points.length) { stop(); setFrame(frameAt(ev.points[0].x)); } });
      return setFrame(api.frame);
    });
  }
  function start() {
    nextFrame().then(loadPlotly).then(drawScene).then(nextFrame).then(dropPreview).then(drawHistory)
      .then(function () { api.ready = true; api.readyAt = api.marks.ready = performance.now(); },
            function (e) { if (e.message !== 'no plotly.js') throw e; });
  }
  if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', start); else start();
})();
"""


# -- what the CLI calls ------------------------------------------------------------------------

def write_run_replay(result, out_dir, fps: float = DEFAULT_FPS) -> Path:
    """out_dir/replay.html of a saved mission (after :func:`sqam_tools.mission.save`)."""
    out = Path(out_dir)
    return write_html(from_mission(result, out / "trajectory.npz", fps=fps), out / "replay.html")


def write_plan_replay(p, path, fps: float = DEFAULT_FPS) -> Path:
    return write_html(from_plan(p, fps=fps), path)
