"""The obstacles as the planar planner sees them at the flight level (docs/planner.md).

The planar planner (sec. 3) works in one horizontal plane: the vehicle at the scenario's
altitude h_t (eq. 11) with the arm in that plane. The robot occupies the vertical band
[z_lo, z_hi] (:func:`robot_band`: its eight SQs at hover, plus a tilt allowance and a
clearance). An obstacle SQ enters the plane with the largest horizontal section it has inside
that band:

* An obstacle SQ of the scenario is upright (yaw only): with the inside-outside function
  F = ((x/a1)^(2/e2) + (y/a2)^(2/e2))^(e2/e1) + (z/a3)^(2/e1) (eq. 3), its section at the
  height z (relative to its centre) is ``(x/(s a1))^(2/e2) + (y/(s a2))^(2/e2) <= 1`` with
  ``s(z) = (1 - |z/a3|^(2/e1))^(e1/2)``: exactly the 2D SQ (s a1, s a2, e2), for every pair of
  exponents. The sections are nested (scaled copies about one centre), so the union of the
  sections over the band is the section at the band's height closest to the centre: s = 1 if
  the band contains the centre, else s at the nearer band end (:func:`band_scale`).
* An obstacle entirely above or below the band (s = 0) is not in the plane.
* Semi-axes below ``FlightLevel.min_axis`` are raised to it (a section barely touching the band
  becomes a small SQ that contains it: conservative, and the proximity solver keeps a
  well-conditioned shape).

Tilted obstacle SQs (roll / pitch) are not part of the scenario format; their sections are not
2D SQs in general and would need a bound (e.g. the superellipse of their projection).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import Superquadric


@dataclass(frozen=True)
class FlightLevel:
    """The robot's vertical band around the flight level (all chosen, docs/planner.md).

    tilt: roll / pitch allowance [rad]: every robot point may move vertically by
    r sin(tilt), r its horizontal distance from the body centre, while the controller tracks the
    plan. clearance: added below and above [m]. rise: extra band above [m] (the mission's grasp
    ascent with the end-effector in the ring). min_axis: smallest section semi-axis [m].
    """

    tilt: float = 0.15
    clearance: float = 0.05
    rise: float = 0.03
    min_axis: float = 0.005

    def __post_init__(self):
        for k in ("tilt", "clearance", "rise", "min_axis"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"FlightLevel.{k} = {v!r} must be finite and >= 0")
        if not self.tilt < 0.5 * np.pi:
            raise ValueError(f"FlightLevel.tilt = {self.tilt!r} must be < pi/2")
        if not self.min_axis > 0.0:
            raise ValueError(f"FlightLevel.min_axis = {self.min_axis!r} must be > 0")


def robot_band(am, altitude: float, level: FlightLevel = FlightLevel()) -> tuple[float, float]:
    """(z_lo, z_hi) [m]: the vertical extent of the robot's eight SQs hovering at `altitude` with
    the arm straight (box bound of each SQ), widened by r_max sin(tilt) + clearance (+ rise above)."""
    q = np.array([0.0, 0.0, float(altitude), 0.0, 0.0, 0.0])
    poses = np.asarray(am.body_poses(q, np.zeros(3)), float)
    lo, hi, r_max = np.inf, -np.inf, 0.0
    for sq, T in zip(am.robot_superquadrics(), poses):
        ext = np.abs(T[:3, :3]) @ np.asarray(sq.a, float)  # axis-aligned half extents of the SQ's box
        lo, hi = min(lo, T[2, 3] - ext[2]), max(hi, T[2, 3] + ext[2])
        r_max = max(r_max, float(np.hypot(*T[:2, 3])) + float(np.hypot(ext[0], ext[1])))
    dz = r_max * np.sin(level.tilt) + level.clearance
    return float(lo - dz), float(hi + dz + level.rise)


def section_scale(a3, eps1, dz):
    """s(dz) of the module doc: the section of an upright SQ at height dz from its centre is its
    central section scaled by s (0 outside |dz| < a3)."""
    a3, eps1, dz = (np.asarray(v, float) for v in (a3, eps1, dz))
    r = np.clip(np.abs(dz) / a3, 0.0, 1.0)
    return np.power(np.maximum(1.0 - np.power(r, 2.0 / eps1), 0.0), 0.5 * eps1)


def band_scale(a3, eps1, z_centre, z_lo: float, z_hi: float):
    """Largest section scale of an upright SQ (centre height z_centre) inside [z_lo, z_hi]."""
    zc = np.asarray(z_centre, float)
    dz = np.where(zc < z_lo, z_lo - zc, np.where(zc > z_hi, zc - z_hi, 0.0))
    return section_scale(a3, eps1, dz)


@dataclass(frozen=True)
class PlanarObstacles:
    """The obstacle SQs in the plane (one per scenario obstacle crossing the band)."""

    index: np.ndarray   # (n,) scenario obstacle index of each planar obstacle
    names: tuple        # their names
    shapes: np.ndarray  # (n, 3) a1, a2, eps of the sections
    poses: np.ndarray   # (n, 3, 3) planar poses
    scale: np.ndarray   # (n,) section scale s (1 = the central section)
    band: tuple         # (z_lo, z_hi) [m]
    dropped: tuple      # names of the obstacles outside the band

    def superquadrics(self) -> list:
        return [Superquadric(s[:2], [s[2]]) for s in self.shapes]


def planar_obstacles(sc, am, level: FlightLevel = FlightLevel()) -> PlanarObstacles:
    """The scenario's obstacles at its altitude (module doc)."""
    z_lo, z_hi = robot_band(am, sc.altitude, level)
    obs = sc.obstacles
    # every obstacle's section scale in one array operation (the same elementwise operations as
    # one call per obstacle: the same values)
    s_all = band_scale(np.array([o.a[2] for o in obs], float), np.array([o.eps[0] for o in obs], float),
                       np.array([o.position[2] for o in obs], float), z_lo, z_hi).reshape(-1)
    keep, shapes, poses, scales, dropped = [], [], [], [], []
    for j, o in enumerate(obs):
        s = float(s_all[j])
        if s <= 0.0:
            dropped.append(o.name)
            continue
        keep.append(j)
        shapes.append([max(s * o.a[0], level.min_axis), max(s * o.a[1], level.min_axis), o.eps[1]])
        poses.append(o.pose2())
        scales.append(s)
    return PlanarObstacles(np.array(keep, int), tuple(sc.obstacles[j].name for j in keep),
                           np.array(shapes, float).reshape(-1, 3), np.array(poses, float).reshape(-1, 3, 3),
                           np.array(scales, float), (z_lo, z_hi), tuple(dropped))
