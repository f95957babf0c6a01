"""Benchmark: where replay.html's opening time goes, by variants of its 3D figure in plotly's own page.

Run after benchmarks/bench_replay.py (it reads the 3D figure that run embedded in replay.html)::

    python benchmarks/bench_replay_parts.py --out /tmp/bench_replay --opens 3

Each variant is the frame-0 3D figure of replay.html written by plotly's ``write_html`` (plotly.js
inline) with the marks of bench_replay.py's peer (plotted: ``newPlot`` resolved; painted: the
next frame), opened in a fresh headless Chromium, the variants alternating; printed: p50 of the
plotted and painted marks, of the wall clock to a screenshot after painted, and of the CPU time of
all Chromium processes. The variants:

* ``full 2x``: the figure as it is, at plotly's default WebGL pixel ratio (2);
* ``full 1x``: the same at the screen's pixel ratio (``plotGlPixelRatio: 1``, what replay.html uses);
* ``meshes merged``: the 12 mesh traces merged into two (fewer traces, same vertices);
* ``coarse meshes``: every mesh on a grid with a quarter of the vertices;
* ``lines only`` / ``meshes only``: the scatter3d traces alone / the mesh3d traces alone;
* ``no tick labels``: the axes without tick labels and titles (no text to vectorize);
* ``one 3D line``: a single scatter3d line, default layout: the fixed cost of a plotly 3D scene;
* ``plotly.js alone``: ``newPlot`` of an empty figure: the floor under anything plotly draws;
* ``replay, inspector on``: replay.html opened with DevTools' Runtime and Log domains enabled
  (what the tests do), against ``replay`` without them (what bench_replay.py and a user do).
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python" / "tests"))
import bench_replay  # noqa: E402
import headless  # noqa: E402

from sqam_tools import replay  # noqa: E402


def _embedded(path: Path, element: str) -> dict:
    text = path.read_text(encoding="utf-8")
    tag = f'<script type="application/json" id="{element}">'
    i = text.index(tag) + len(tag)
    return json.loads(text[i:text.index("</script>", i)].replace("<\\/", "</"))


def _merged(traces: list) -> dict:
    out = dict(traces[0], name="merged")
    for a in "xyzijk":
        out[a] = []
    off = 0
    for t in traces:
        for a in "xyz":
            out[a] += list(t[a])
        for a in "ijk":
            out[a] += [v + off for v in t[a]]
        off += len(t["x"])
    return out


def _coarse(t: dict, n_eta: int, n_omega: int) -> dict:
    """A mesh trace on a grid_triangles(n_eta, n_omega) grid resampled to (n_eta // 2 + 1, n_omega // 2)."""
    V = np.c_[t["x"], t["y"], t["z"]].reshape(n_eta, n_omega, 3)
    ce, co = n_eta // 2 + 1, n_omega // 2
    V = V[np.linspace(0, n_eta - 1, ce).round().astype(int)][:, ::2].reshape(-1, 3)
    tri = replay.grid_triangles(ce, co)
    return dict(t, x=V[:, 0].tolist(), y=V[:, 1].tolist(), z=V[:, 2].tolist(),
                i=tri[:, 0].tolist(), j=tri[:, 1].tolist(), k=tri[:, 2].tolist())


def variants(fig3: dict) -> dict:
    data = fig3["data"]
    meshes = [t for t in data if t["type"] == "mesh3d"]
    lines = [t for t in data if t["type"] != "mesh3d"]
    n_obst = len(meshes) - 8
    coarse = [_coarse(t, *(replay.OBSTACLE_MESH if k < n_obst else replay.ROBOT_MESH)) for k, t in enumerate(meshes)]
    noticks = copy.deepcopy(fig3)
    for ax in ("xaxis", "yaxis", "zaxis"):
        noticks["layout"]["scene"][ax].update(showticklabels=False, title={"text": ""})
    one = {"data": [{"type": "scatter3d", "x": [0, 1], "y": [0, 1], "z": [0, 1], "mode": "lines"}], "layout": {}}
    return {
        "full 2x": (fig3, 2), "full 1x": (fig3, 1),
        "meshes merged": (dict(fig3, data=[_merged(meshes[:n_obst]), _merged(meshes[n_obst:])] + lines), 1),
        "coarse meshes": (dict(fig3, data=coarse + lines), 1),
        "lines only": (dict(fig3, data=lines), 1), "meshes only": (dict(fig3, data=meshes), 1),
        "no tick labels": (noticks, 1), "one 3D line": (one, 1), "plotly.js alone": ({"data": [], "layout": {}}, 1),
    }


def write(fig: dict, ratio: int, path: Path) -> Path:
    import plotly.graph_objects as go

    go.Figure(fig).write_html(str(path), include_plotlyjs=True, full_html=True, div_id="peer",
                              post_script=[bench_replay.PEER_MARKS], config={"plotGlPixelRatio": ratio},
                              default_width="100%", default_height="620px")
    return path


def open_replay_inspected(path: Path) -> dict:
    with headless.Browser(timeout=900.0) as b:
        c0 = b.cpu_seconds()
        t0 = time.perf_counter()
        b.open(path, bench_replay.READY["replay"], timeout=900)
        cpu = b.cpu_seconds() - c0
        b.call("Page.captureScreenshot", format="png")
        shot = time.perf_counter() - t0
        m = b.evaluate("sqamReplay.marks")
    return {"plotly": m["plotly"] / 1e3, "scene": m["scene"] / 1e3, "painted": m["painted"] / 1e3,
            "ready": m["ready"] / 1e3, "shot": shot, "cpu": cpu}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="bench_replay.py's --out (holds replay.html)")
    ap.add_argument("--opens", type=int, default=3)
    args = ap.parse_args(argv)
    out = Path(args.out)
    html = out / "replay.html"
    fig3 = _embedded(html, "replay-fig3d")
    pages = {name: write(fig, ratio, out / f"part_{k}.html") for k, (name, (fig, ratio)) in enumerate(variants(fig3).items())}
    res = {name: [] for name in list(pages) + ["replay", "replay, inspector on"]}
    print(f"load average before: {', '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores", flush=True)
    for _ in range(args.opens):
        for name, p in pages.items():
            res[name].append(bench_replay.open_once(p, bench_replay.READY["peer"]))
        res["replay"].append(bench_replay.open_once(html, bench_replay.READY["replay"]))
        res["replay, inspector on"].append(open_replay_inspected(html))
    print(f"load average after: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"p50 of {args.opens} openings [s from navigation]:")
    keys = [("plotly", "plotly.js run"), ("scene", "plotted"), ("painted", "painted"), ("shot", "screenshot"), ("cpu", "CPU")]
    print(f"  {'variant':24s}" + "".join(f"{label:>15s}" for _, label in keys))
    for name, rs in res.items():
        cells = []
        for k, _ in keys:
            x = [r[k] for r in rs if r.get(k) is not None]
            cells.append(f"{np.median(x):15.2f}" if x else f"{'-':>15s}")
        print(f"  {name:24s}" + "".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
