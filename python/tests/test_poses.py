"""Rotation -> quaternion conversion used to start the plant (sqam_tools.poses)."""
import numpy as np
import pytest

from sqam_tools import _core
from sqam_tools.model import simulate
from sqam_tools.poses import quat_from_rotation

RNG = np.random.default_rng(11)


def rotation_of_quat(q):
    """Independent: the rotation matrix of a unit quaternion (w, x, y, z) by Rodrigues' formula."""
    w, v = q[0], np.asarray(q[1:])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + 2 * w * K + 2 * K @ K


def axis_angle(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


CASES = ([axis_angle(RNG.normal(size=3), RNG.uniform(0, np.pi)) for _ in range(200)]
         + [axis_angle(ax, np.pi) for ax in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3])]
         + [axis_angle(RNG.normal(size=3), np.pi - 1e-9) for _ in range(20)]
         + [_core.rotation_zyx(np.array([0.0, 0.0, np.pi])), np.eye(3)])


def test_quat_from_rotation_round_trip():
    """Random rotations, exact half turns about several axes and near-half turns."""
    for R in CASES:
        q = quat_from_rotation(R)
        assert abs(np.linalg.norm(q) - 1) < 1e-14 and q[0] >= 0
        np.testing.assert_allclose(rotation_of_quat(q), R, atol=1e-12)


@pytest.mark.parametrize("yaw", [np.pi, -np.pi, np.pi - 1e-7, 3.0])
def test_plant_starts_at_a_start_yaw_near_pi(yaw):
    """Regression: the w-first conversion gave the quaternion (1, 0, 0, 0) for yaw = pi, so the
    plant started at yaw 0 instead of the requested pose."""
    q0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, yaw])
    log = simulate(duration=0.01, q_d=q0, q0=q0)
    q = np.asarray(log["q"])
    assert abs(np.remainder(q[0, 5] - yaw + np.pi, 2 * np.pi) - np.pi) < 1e-6
    assert np.max(np.abs(q[0, 3:5])) < 1e-6
