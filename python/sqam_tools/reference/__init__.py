"""Pure-numpy reference implementation of sqam's C++ core.

Same names and signatures as the bound C++ (``sqam_tools``); pytest compares the two on every
run. Readable first, fast second.
"""
from .geometry import (  # noqa: F401
    AXIS_FLOOR,
    EPS_MAX,
    EPS_MIN,
    ClosestPointsResult,
    CriticalProxyResult,
    Superquadric,
    closest_points,
    critical_proxy,
    pose2,
    pose3,
)

__all__ = [
    "AXIS_FLOOR",
    "EPS_MIN",
    "EPS_MAX",
    "Superquadric",
    "ClosestPointsResult",
    "CriticalProxyResult",
    "closest_points",
    "critical_proxy",
    "pose2",
    "pose3",
    "AerialManipulator",
    "DobController",
    "euler_rate_matrix",
    "euler_rate_matrix_dot",
    "gust_force",
    "plant_derivative",
    "rotation_zyx",
]

from .model import (  # noqa: E402,F401
    AerialManipulator,
    DobController,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    gust_force,
    plant_derivative,
    rotation_zyx,
)
