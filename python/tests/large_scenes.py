"""Seeded large scenes for the planner's scaling (issue 21): n trunks in a lattice or a random field.

Used by python/tests/test_planner_large.py and benchmarks/bench_planner_scaling.py (a test helper,
not part of the package). Trunks: 0.15 m vertical SQs (semi-axes 0.15, 0.15; eps = [0.1, e] with
the horizontal exponent e uniform in [0.1, 2.0], random yaw), 2.4 m tall (above the flight band).

* ``lattice``: a square lattice of pitch ``PITCH`` (1.5 m: 1.2 m between trunks, the vehicle is
  0.78 m across its discs), filled row by row.
* ``field``: centres thrown at random, at least ``MIN_GAP`` apart, one per PITCH^2 on average
  (the square grows with n), none within ``KEEP`` of the start's body or the target.

The start (body at a lattice cell centre, heading +x, arm out) and the target (end-effector pose
at a cell centre 4.5 m east and 3 m north, heading +x) sit near the middle of the scene for every
n, so the path and the local planner's work stay the same while the scene grows.
"""
from __future__ import annotations

import numpy as np

PITCH = 1.5     # [m]
MIN_GAP = 1.1   # [m] field: smallest centre distance
KEEP = 1.2      # [m] field: no trunk centre this close to the start body or the target
A = 0.15        # [m] trunk semi-axes
HEIGHT = 2.4    # [m]


def _trunk(k: int, xy, rng) -> dict:
    return {"name": f"trunk_{k}", "a": [A, A, HEIGHT / 2], "eps": [0.1, float(rng.uniform(0.1, 2.0))],
            "position": [float(xy[0]), float(xy[1]), HEIGHT / 2], "yaw": float(rng.uniform(-np.pi, np.pi))}


def _lattice_points(n: int) -> np.ndarray:
    cols = int(np.ceil(np.sqrt(n)))
    return PITCH * np.array([(k % cols, k // cols) for k in range(n)], float)


def _field_points(n: int, rng, keep) -> np.ndarray:
    side = PITCH * np.sqrt(n)
    pts = np.empty((0, 2))
    while len(pts) < n:
        p = rng.uniform(0.0, side, 2)
        if np.min(np.linalg.norm(keep - p, axis=1)) < KEEP:
            continue
        if len(pts) == 0 or np.min(np.linalg.norm(pts - p, axis=1)) >= MIN_GAP:
            pts = np.vstack([pts, p])
    return pts


def scene(kind: str, n: int, seed: int = 0) -> dict:
    """The scenario dict of n trunks (kind 'lattice' or 'field'), start and target as in the module doc."""
    if kind not in ("lattice", "field"):
        raise ValueError(f"kind = {kind!r}: 'lattice' or 'field'")
    rng = np.random.default_rng([seed, n, 0 if kind == "lattice" else 1])
    cols = int(np.ceil(np.sqrt(n)))
    c = PITCH * max(0, (cols - 4) // 2)  # the cell whose corner trunk is at (c, c): near the middle
    start_xy = np.array([c + 0.5 * PITCH, c + 0.5 * PITCH])
    target_xy = start_xy + np.array([3 * PITCH, 2 * PITCH])
    pts = _lattice_points(n) if kind == "lattice" else _field_points(n, rng, np.array([start_xy, target_xy]))
    obstacles = [_trunk(k, p, rng) for k, p in enumerate(pts)]
    lo = np.minimum(pts.min(axis=0), start_xy) - 1.0
    hi = np.maximum(pts.max(axis=0), target_xy) + 1.0
    return {
        "name": f"{kind}_{n}",
        "robot": "am.yaml",
        "workspace": [float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])],
        "altitude": 1.0,
        "duration": 30.0,
        "obstacles": obstacles,
        "start": [float(start_xy[0]), float(start_xy[1]), 0.0, 0.0, 0.0],
        "target": [float(target_xy[0]), float(target_xy[1]), 0.0],
    }
