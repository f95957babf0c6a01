"""Benchmark: replay.html of the lab mission: file size and opening time in headless Chromium.

Run (after installing the package into a venv; needs Debian's chromium)::

    python benchmarks/bench_replay.py                 # lab, 5 openings of each page
    python benchmarks/bench_replay.py --opens 10 --fps 20 --out out/bench_replay
    python benchmarks/bench_replay.py --opens 5 --out out/bench_replay --reuse   # time the pages only

What is measured:
* size of replay.html [MB] (goal: < 15 MB) and its parts: plotly.js, the replay data (poses,
  meshes, closest pairs), the static preview, the two figures;
* time to build it in Python (from_mission incl. the per-frame closest pairs, and render);
* opening: a fresh headless Chromium (one per opening, the pages alternating) navigates to the
  file; the times [s] from navigation start are the browser's own (``performance``): the first
  contentful paint (header, panel, slider), the largest contentful paint (the static preview of
  the scene), and the page's marks (``sqamReplay.marks``): plotly.js run, the 3D scene plotted
  (``Plotly.newPlot`` resolved), the 3D scene painted (the frame after it), everything ready
  (the history plot drawn too); then the wall clock until a screenshot taken after ready
  returns (the compositor has shown the WebGL frame). p50 / p90 / max over --opens openings
  (goal: open in < 3 s);
* the CPU time all Chromium processes spend from the navigation to ready (user + system, from
  /proc): on a loaded machine the wall clock measures the other tenants too, this does not;
* one slider step: ``sqamReplay.setFrame(k)`` until the 3D figure is restyled, p50 / p90 (ms).
The timing openings run without DevTools' Runtime and Log domains (``Browser(inspect=False)``):
with them V8 collects source positions for every function it compiles, which a user's browser
does not; one more opening with them checks the console for errors.

Peers in the same run:
* opening: plotly's own ``Figure.write_html(include_plotlyjs=True)`` of the same static frame-0
  3D figure (what plotly.js costs to load and draw the same scene), with the same plotted and
  painted marks; and plotly.js alone (``newPlot`` of an empty figure): the floor under anything
  plotly draws;
* size: the same frames as plotly animation frames carrying every robot vertex per frame (x, y, z
  of the eight meshes; the usual plotly way), estimated from the serialized JSON of the frames.
Timing noise: the machine's cores are shared; medians are quoted, ratios are in the same run, and
the load average is printed before and after.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python" / "tests"))
import headless  # noqa: E402

from sqam_tools import mission, replay  # noqa: E402


def _p(x, q):
    return float(np.percentile(np.asarray(x, float), q))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="lab")
    ap.add_argument("--opens", type=int, default=5)
    ap.add_argument("--fps", type=float, default=replay.DEFAULT_FPS)
    ap.add_argument("--out", default=None, help="keep the files here (default: a temporary directory)")
    ap.add_argument("--reuse", action="store_true",
                    help="only time the openings of --out's replay.html and peer pages (a previous run's)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_replay_"))
    out.mkdir(parents=True, exist_ok=True)

    path, peer = out / "replay.html", out / "peer_static.html"
    if not (args.reuse and path.exists() and peer.exists() and peer.with_name("peer_plotlyjs.html").exists()):
        frames = build(args, out)
    else:
        frames = len(replay.read_embedded(path)["t"])
    time_openings(args, path, peer, frames)
    print(f"files in {out}")
    return 0


def build(args, out: Path) -> int:
    print(f"flying {args.scenario} ...", flush=True)
    res = mission.run(args.scenario)
    mission.save(res, out)
    t0, c0 = time.perf_counter(), time.process_time()
    rep = replay.from_mission(res, out / "trajectory.npz", fps=args.fps)
    t_build, c_build = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    path = replay.write_html(rep, out / "replay.html")
    t_write, c_write = time.perf_counter() - t0, time.process_time() - c0
    size = path.stat().st_size / 1e6
    from plotly.offline import get_plotlyjs

    data, fig3, _ = replay.page_data(rep)
    js = len(get_plotlyjs()) / 1e6
    data_mb = len(json.dumps(data)) / 1e6
    html = path.read_text(encoding="utf-8")
    i = html.index('<img id="preview"')
    preview_mb = (html.index(">", i) - i) / 1e6
    print(f"{args.scenario}: {res.summary['simulated_s']:.0f} s flown, {len(rep.t)} frames at {args.fps:g} per s")
    print(f"replay.html {size:.2f} MB (goal < 15): plotly.js {js:.2f} MB, replay data {data_mb:.2f} MB, "
          f"preview {preview_mb:.2f} MB, figures + page {size - js - data_mb - preview_mb:.2f} MB")
    print(f"built in {t_build:.2f} s wall, {c_build:.2f} s CPU (incl. closest pairs of {len(rep.t)} frames) + rendered "
          f"in {t_write:.2f} s wall, {c_write:.2f} s CPU (incl. the preview)")

    # size peer: plotly animation frames with every robot vertex of every frame
    V = [np.asarray(v) for v in data["mesh"]["vertices"]]
    sample = np.linspace(0, len(rep.t) - 1, min(50, len(rep.t))).astype(int)
    per = []
    for k in sample:
        tr = []
        for b in range(8):
            W = V[b] @ rep.body_poses[k, b, :3, :3].T + rep.body_poses[k, b, :3, 3]
            tr.append({"x": np.round(W[:, 0], 6).tolist(), "y": np.round(W[:, 1], 6).tolist(),
                       "z": np.round(W[:, 2], 6).tolist()})
        per.append(len(json.dumps({"name": str(k), "data": tr, "traces": list(range(8))})))
    frames_mb = statistics.mean(per) * len(rep.t) / 1e6
    print(f"peer: plotly animation frames with all vertices: ~{frames_mb:.1f} MB of frames "
          f"(+ {js:.2f} MB plotly.js) vs {data_mb:.2f} MB of replay data here ({frames_mb / data_mb:.1f} x)")

    # opening peers: plotly's own html of the static 3D figure; plotly.js alone
    import plotly.graph_objects as go

    go.Figure(fig3).write_html(str(out / "peer_static.html"), include_plotlyjs=True, full_html=True, div_id="peer",
                               post_script=[PEER_MARKS])
    go.Figure().write_html(str(out / "peer_plotlyjs.html"), include_plotlyjs=True, full_html=True, div_id="peer",
                           post_script=[PEER_MARKS.replace("painted", "painted_")])
    return len(rep.t)


# The peers' marks, as the replay's: plotted when newPlot resolved, painted at the next frame.
PEER_MARKS = ("window.peerMarks = {plotted: performance.now()}; new Promise(function (r) {"
              " requestAnimationFrame(function () { setTimeout(r, 0); }); setTimeout(r, 100); }).then(function () {"
              " window.peerMarks.painted = performance.now(); window.peerDone = true; });")
READY = {"replay": "window.sqamReplay && window.sqamReplay.ready", "peer": "window.peerDone === true",
         "plotly.js": "window.peerDone === true"}
PAGE_TIMES = ("(function () { const m = window.sqamReplay ? window.sqamReplay.marks : window.peerMarks;"
              " const f = performance.getEntriesByName('first-contentful-paint')[0];"
              " return JSON.stringify({marks: m, fcp: f ? f.startTime : null}); })()")
LCP = ("new Promise(function (r) { new PerformanceObserver(function (l) { const e = l.getEntries();"
       " r(e[e.length - 1].startTime); }).observe({type: 'largest-contentful-paint', buffered: true});"
       " setTimeout(function () { r(null); }, 300); })")
ROWS = [("first contentful paint", "fcp"), ("largest contentful paint", "lcp"), ("plotly.js run", "plotly"),
        ("3D scene plotted", "scene"), ("3D scene painted", "painted"), ("all ready", "ready"),
        ("screenshot after ready (wall)", "shot"), ("CPU of all chromium processes to ready", "cpu")]


def open_once(path: Path, ready: str) -> dict:
    """One opening in a fresh browser: the page's times [s] from navigation start, the wall clock
    to a screenshot after ready, and the browsers' CPU time to ready."""
    with headless.Browser(timeout=900.0, inspect=False) as b:
        c0 = b.cpu_seconds()
        t0 = time.perf_counter()
        b.open(path, ready, timeout=900)
        cpu = b.cpu_seconds() - c0
        b.call("Page.captureScreenshot", format="png")
        shot = time.perf_counter() - t0
        page = json.loads(b.evaluate(PAGE_TIMES))
        lcp = b.evaluate(LCP, await_promise=True)
    m = page["marks"] or {}
    r = {"fcp": page["fcp"], "lcp": lcp, "shot": 1e3 * shot, "cpu": 1e3 * cpu}
    r.update({"plotly": m.get("plotly"), "scene": m.get("scene", m.get("plotted")), "painted": m.get("painted"),
              "ready": m.get("ready", m.get("painted"))})
    return {k: (None if v is None else v / 1e3) for k, v in r.items()}


def time_openings(args, path: Path, peer: Path, K: int) -> None:
    import os

    pages = {"replay": path, "peer": peer, "plotly.js": peer.with_name("peer_plotlyjs.html")}
    res = {name: [] for name in pages}
    print(f"load average before: {', '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores", flush=True)
    for _ in range(args.opens):
        for name, p in pages.items():
            res[name].append(open_once(p, READY[name]))
    with headless.Browser(timeout=900.0) as b:  # inspector on: console errors, then slider steps
        b.open(path, READY["replay"], timeout=900)
        errs = b.errors()
        print("console errors:", errs if errs else "none")
        steps = []
        for k in np.linspace(1, K - 1, 20).astype(int):
            t1 = time.perf_counter()
            b.evaluate(f"sqamReplay.setFrame({int(k)})", await_promise=True)
            steps.append(time.perf_counter() - t1)
    print(f"load average after: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")

    def cell(name, key):
        x = [r[key] for r in res[name] if r[key] is not None]
        return f"{_p(x, 50):6.2f} / {_p(x, 90):6.2f} / {max(x):6.2f}" if x else "      -"

    print(f"opening, {args.opens} fresh browsers per page, seconds from navigation, p50 / p90 / max (goal: open < 3 s):")
    print(f"  {'':40s} {'replay.html':>24s} {'peer: plotly write_html':>24s} {'plotly.js alone':>24s}")
    for label, key in ROWS:
        print(f"  {label:40s} {cell('replay', key):>24s} {cell('peer', key):>24s} {cell('plotly.js', key):>24s}")
    for key in ("painted", "shot", "cpu"):
        a, b_ = _p([r[key] for r in res["replay"]], 50), _p([r[key] for r in res["peer"]], 50)
        print(f"  ratio replay / peer, {key}: {a / b_:.2f}")
    print(f"one slider step (setFrame to restyled): p50 {1e3 * _p(steps, 50):.0f} ms  p90 {1e3 * _p(steps, 90):.0f} ms")


if __name__ == "__main__":
    sys.exit(main())
