"""Benchmark: replay.html of the 83 s lab mission: file size and opening time in headless Chromium.

Run (after installing the package into a venv; needs Debian's chromium)::

    python benchmarks/bench_replay.py                 # lab, 5 openings
    python benchmarks/bench_replay.py --opens 10 --fps 20 --out out/bench_replay

What is measured:
* size of replay.html [MB] (goal: < 15 MB) and its parts: plotly.js, the replay data (poses,
  meshes, closest pairs), the two figures;
* time to build it in Python (from_mission incl. the per-frame closest pairs, and render);
* opening time: a fresh headless Chromium tab navigates to the file and waits until the page's
  script says it is ready (both figures drawn, frame 0 posed: ``sqamReplay.ready``); wall clock
  from the navigation request, p50 / p90 / max over --opens openings (goal: < 3 s);
* the CPU time all Chromium processes spend from the navigation to ready (user + system, from
  /proc): on a loaded machine the wall clock measures the other tenants, this does not;
* one slider step: ``sqamReplay.setFrame(k)`` until the 3D figure is restyled, p50 / p90 (ms).

Peers in the same run:
* opening: plotly's own ``Figure.write_html(include_plotlyjs=True)`` of the static frame-0 3D
  figure (what plotly.js alone costs to load and draw the same scene);
* size: the same frames as plotly animation frames carrying every robot vertex per frame (x, y, z
  of the eight meshes; the usual plotly way), estimated from the serialized JSON of the frames.
Timing noise: the machine's cores are shared; medians are quoted, ratios are in the same run.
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
                    help="only time the openings of --out's replay.html and peer_static.html (a previous run's)")
    args = ap.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_replay_"))
    out.mkdir(parents=True, exist_ok=True)

    path, peer = out / "replay.html", out / "peer_static.html"
    if not (args.reuse and path.exists() and peer.exists()):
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
    t0 = time.perf_counter()
    rep = replay.from_mission(res, out / "trajectory.npz", fps=args.fps)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    path = replay.write_html(rep, out / "replay.html")
    t_write = time.perf_counter() - t0
    size = path.stat().st_size / 1e6
    from plotly.offline import get_plotlyjs

    data, fig3, _ = replay.page_data(rep)
    js = len(get_plotlyjs()) / 1e6
    data_mb = len(json.dumps(data)) / 1e6
    print(f"{args.scenario}: {res.summary['simulated_s']:.0f} s flown, {len(rep.t)} frames at {args.fps:g} per s")
    print(f"replay.html {size:.2f} MB (goal < 15): plotly.js {js:.2f} MB, replay data {data_mb:.2f} MB, "
          f"figures + page {size - js - data_mb:.2f} MB")
    print(f"built in {t_build:.2f} s (incl. closest pairs of {len(rep.t)} frames) + rendered in {t_write:.2f} s")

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

    # opening peer: plotly's own html of the static 3D figure
    import plotly.graph_objects as go

    peer = out / "peer_static.html"
    go.Figure(fig3).write_html(str(peer), include_plotlyjs=True, full_html=True, div_id="peer")
    return len(rep.t)


def time_openings(args, path: Path, peer: Path, K: int) -> None:
    import os

    peer_ready = "document.querySelector('#peer canvas') !== null"
    opens, peers, steps, cpu, cpu_peer = [], [], [], [], []
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores", flush=True)
    for _ in range(args.opens):
        with headless.Browser(timeout=900.0) as b:
            c0 = b.cpu_seconds()
            opens.append(b.open(path, "window.sqamReplay && window.sqamReplay.ready", timeout=900))
            cpu.append(b.cpu_seconds() - c0)
            errs = b.errors()
            if errs:
                print("console errors:", errs)
            for k in np.linspace(1, K - 1, 20).astype(int):
                t1 = time.perf_counter()
                b.evaluate(f"sqamReplay.setFrame({int(k)})", await_promise=True)
                steps.append(time.perf_counter() - t1)
        with headless.Browser(timeout=900.0) as b:
            c0 = b.cpu_seconds()
            peers.append(b.open(peer, peer_ready, timeout=900))
            cpu_peer.append(b.cpu_seconds() - c0)
    print(f"open to ready in headless chromium, {args.opens} openings (goal < 3 s): p50 {_p(opens, 50):.2f} s  "
          f"p90 {_p(opens, 90):.2f} s  max {max(opens):.2f} s")
    print(f"peer (plotly write_html of the static frame-0 figure): p50 {_p(peers, 50):.2f} s  "
          f"p90 {_p(peers, 90):.2f} s; ratio replay / peer {_p(opens, 50) / _p(peers, 50):.2f}")
    print(f"CPU time of all chromium processes from navigation to ready (what the load does not inflate): "
          f"p50 {_p(cpu, 50):.2f} s; peer p50 {_p(cpu_peer, 50):.2f} s; ratio {_p(cpu, 50) / _p(cpu_peer, 50):.2f}")
    print(f"one slider step (setFrame to restyled): p50 {1e3 * _p(steps, 50):.0f} ms  p90 {1e3 * _p(steps, 90):.0f} ms")
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    sys.exit(main())
