"""Planar kinematics of the robot's top view, vectorized over many states (MATH.md 7).

The planner's outputs (``Plan.eef``, ``Plan.body_poses``), the Table-1 metrics and the
baselines (MPPI rolls out thousands of states at once) need the poses of the eight planar robot
SQs and the end-effector for N states z_sys = [x, y, psi, theta1, theta3]; one state at a time
the C++ model has the same (``AerialManipulator.planar_poses`` / ``planar_eef``), and
test_planner compares the two and the numpy reference (``reference.planner.Geometry``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class PlanarKinematics:
    """Planar robot geometry from a validated config dict (sqam_tools.load_config)."""

    rotors: np.ndarray        # (6, 2) rotor centres in the body frame [m]
    mount: np.ndarray         # (2,) joint-1 centre in the body frame [m]
    lengths: np.ndarray       # (2,) link lengths l1, l2 [m]

    @classmethod
    def from_config(cls, cfg: dict) -> "PlanarKinematics":
        v, arm = cfg["vehicle"], cfg["arm"]
        az = np.deg2rad(np.asarray(v["rotor_azimuth_deg"], float))
        return cls(v["arm_length"] * np.c_[np.cos(az), np.sin(az)], np.asarray(arm["mount"], float)[:2],
                   np.asarray(arm["link_lengths"], float))

    @staticmethod
    def _rotation(a) -> np.ndarray:
        return np.stack([np.stack([np.cos(a), -np.sin(a)], -1), np.stack([np.sin(a), np.cos(a)], -1)], -2)

    def _link2(self, Z):
        """(link-2 heading, its direction, link-2 centre) of N states: sq_poses_many's arithmetic for
        link 2 alone."""
        a2 = Z[:, 2] + Z[:, 3] + Z[:, 4]
        R0 = self._rotation(Z[:, 2])
        j1 = Z[:, :2] + R0 @ self.mount
        a1 = Z[:, 2] + Z[:, 3]
        j2 = j1 + self.lengths[0] * np.stack([np.cos(a1), np.sin(a1)], -1)
        e2 = np.stack([np.cos(a2), np.sin(a2)], -1)
        return a2, e2, j2 + 0.5 * self.lengths[1] * e2

    def sq_poses_many(self, Z) -> np.ndarray:
        """(N, 8, 3, 3) planar poses of the robot SQs (propellers 0..5, link 1, link 2) for N states."""
        Z = np.asarray(Z, float)
        N = len(Z)
        ang = [Z[:, 2], Z[:, 2] + Z[:, 3], Z[:, 2] + Z[:, 3] + Z[:, 4]]
        R = [self._rotation(a) for a in ang]
        j0 = Z[:, :2]
        j1 = j0 + R[0] @ self.mount
        j2 = j1 + self.lengths[0] * R[1][:, :, 0]
        out = np.tile(np.eye(3), (N, 8, 1, 1))
        for i in range(6):
            out[:, i, :2, :2] = R[0]
            out[:, i, :2, 2] = j0 + R[0] @ self.rotors[i]
        out[:, 6, :2, :2] = R[1]
        out[:, 6, :2, 2] = j1 + 0.5 * self.lengths[0] * R[1][:, :, 0]
        out[:, 7, :2, :2] = R[2]
        out[:, 7, :2, 2] = j2 + 0.5 * self.lengths[1] * R[2][:, :, 0]
        return out

    def eef_many(self, Z) -> np.ndarray:
        """(N, 3) end-effector poses [x, y, heading] for N states."""
        Z = np.asarray(Z, float)
        a2, e2, c2 = self._link2(Z)   # link 2 only (the tip is its far end), not all eight poses
        tip = c2 + 0.5 * self.lengths[1] * e2
        return np.c_[tip, a2]


__all__ = ["PlanarKinematics"]
