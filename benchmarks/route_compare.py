"""The global route's join and selection on generated scenes: start and goal joined to their
nearest Voronoi edge only (``global_options={"attach_reach": 0}``, the join before issue 13's
route work) against the default (joined to every edge within 1.5 m, candidate routes ranked,
route repair; docs/planner.md "Route selection and repair").

Run (after installing the package into a venv)::

    python benchmarks/route_compare.py --seed0 5000 --seeds 25          # every family
    python benchmarks/route_compare.py --seed0 5000 --seeds 25 --kinds forest --json out/routes.json

Each scene is the first draw of its seed (``scenes.generate_dict(..., validate=False)``: the
comparison must not depend on which draws the generator keeps). Per family and variant: the
plans that reach the target collision-free, the end-effector arc length over the start-target
distance (median, max), the plan's min whole-body distance (median, plans under 2 cm) and the
planning wall time (median). A measurement, not a test.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sqam_tools import scenes
from sqam_tools.planner import plan

VARIANTS = {"nearest edge": {"attach_reach": 0.0}, "default": {}}


def one(kind: str, seed: int) -> dict:
    d = scenes.generate_dict(kind, seed, validate=False)
    dist = float(np.linalg.norm(np.asarray(d["target"][:2]) - np.asarray(d["start"][:2])))
    row = {"kind": kind, "seed": seed}
    for name, opts in VARIANTS.items():
        try:
            p = plan(d, global_options=opts)
            m = p.metrics
            row[name] = {"reached": bool(m["reached"]) and float(m["min_distance_m"]) > 0.0,
                         "ratio": float(m["arc_length_m"]) / dist, "min_distance_m": float(m["min_distance_m"]),
                         "planning_s": float(p.timing["planning_s"]), "tries": int(p.info["route_tries"])}
        except ValueError as exc:   # the planner refuses the draw (start or target in collision, ...)
            row[name] = {"error": str(exc)}
    return row


def table(rows) -> str:
    out = [f"{'family':<11} {'variant':<13} {'n':>3} {'reached':>8} {'ratio p50':>9} {'ratio max':>9} "
           f"{'min d p50':>9} {'< 2 cm':>6} {'plan s p50':>10}"]
    for kind in dict.fromkeys(r["kind"] for r in rows):
        for name in VARIANTS:
            ok = [r[name] for r in rows if r["kind"] == kind and "error" not in r[name]]
            if not ok:
                continue
            ratio = [v["ratio"] for v in ok]
            md = [v["min_distance_m"] for v in ok]
            out.append(f"{kind:<11} {name:<13} {len(ok):>3} {sum(v['reached'] for v in ok):>8} "
                       f"{np.median(ratio):>9.2f} {max(ratio):>9.2f} {np.median(md):>9.3f} "
                       f"{sum(x < 0.02 for x in md):>6} {np.median([v['planning_s'] for v in ok]):>10.3f}")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed0", type=int, default=5000)
    ap.add_argument("--seeds", type=int, default=25)
    ap.add_argument("--kinds", default=",".join(scenes.KINDS))
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    rows = [one(k, s) for k in a.kinds.split(",") for s in range(a.seed0, a.seed0 + a.seeds)]
    print(table(rows))
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
