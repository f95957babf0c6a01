"""The ``sqam`` command line.

Sub-commands grow with the project; each prints a short summary and writes its artefacts.

    sqam demo [--out DIR]     geometry demo: SQ shapes, closest points, critical proxies
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import __version__


def _demo(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .geometry import Superquadric, closest_points, critical_proxy, pose2

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    # Left: the exponent family (eq. 3 in 2D).
    t = np.linspace(-np.pi, np.pi, 721)
    for k, eps in enumerate([0.1, 0.3, 0.6, 1.0, 1.5, 2.0]):
        s = Superquadric([1.0, 0.6], [eps])
        p = s.surface_radial(np.c_[np.cos(t), np.sin(t)])
        axes[0].plot(p[:, 0], p[:, 1], label=f"eps = {eps}")
    axes[0].set_aspect("equal")
    axes[0].set_title("2D superquadrics, a = (1.0, 0.6)")
    axes[0].legend(fontsize=8)
    # Right: a scene of obstacle SQs, a robot link, closest points and critical proxies.
    link = Superquadric([0.175, 0.02], [0.2])
    link_pose = pose2(0.0, 0.0, 0.4)
    scene = {
        "cuboid 0.40 x 0.31": (Superquadric([0.2, 0.155], [0.1]), pose2(0.55, 0.35, 0.2)),
        "cuboid 0.48 x 0.39": (Superquadric([0.24, 0.195], [0.1]), pose2(-0.5, 0.45, -0.3)),
        "cylinder r 0.29": (Superquadric([0.29, 0.29], [1.0]), pose2(0.3, -0.6, 0.0)),
    }
    summary = {"version": __version__, "pairs": []}

    def draw(sqo, pose, **kw):
        p = sqo.surface_radial(np.c_[np.cos(t), np.sin(t)], pose)
        axes[1].plot(p[:, 0], p[:, 1], **kw)

    draw(link, link_pose, color="tab:blue", lw=2, label="robot link SQ")
    for name, (obs, pose) in scene.items():
        draw(obs, pose, color="k")
        cp = closest_points(link, link_pose, obs, pose)
        px = critical_proxy(link, link_pose, obs, pose)
        axes[1].plot(*np.c_[cp.point_a, cp.point_b], "r--", lw=1)
        axes[1].plot(*px.point, "mo", ms=5)
        summary["pairs"].append(
            {"obstacle": name, "status": str(cp.status), "distance_m": cp.distance, "proxy_h": px.h, "proxy_point": px.point.tolist()}
        )
    axes[1].plot([], [], "r--", label="closest points")
    axes[1].plot([], [], "mo", label="critical proxy (min h_obstacle)")
    axes[1].set_aspect("equal")
    axes[1].legend(fontsize=8, loc="lower left")
    axes[1].set_title("Closest points and critical proxies")
    fig.tight_layout()
    fig.savefig(out / "geometry_demo.png", dpi=120)
    (out / "geometry_demo.json").write_text(json.dumps(summary, indent=2))
    for p in summary["pairs"]:
        print(f"  {p['obstacle']:<20} {p['status']:<12} distance {p['distance_m']:.4f} m   proxy h {p['proxy_h']:.4f}")
    print(f"wrote {out / 'geometry_demo.png'} and {out / 'geometry_demo.json'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sqam", description="sqam: SQ whole-body planning and safety-critical control")
    ap.add_argument("--version", action="version", version=f"sqam {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="geometry demo figure")
    d.add_argument("--out", default="out/demo", help="output directory")
    d.set_defaults(func=_demo)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"sqam {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
