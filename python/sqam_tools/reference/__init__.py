"""Pure-numpy reference implementation of sqam's C++ core: the oracle the product is tested against.

Same names and signatures as the bound C++ (``sqam_tools``); pytest compares the two on every
run. Readable first, fast second.

Independence (test_layering.py checks it with ``ast``): this package imports the standard
library, numpy, scipy and qpsolvers (the QP of :mod:`.control`) and its own modules only, never
the rest of ``sqam_tools``; and no product module imports it, so a bug here cannot move the
product and its check together. Configuration comes in as a plain dict, the validated
configuration that the tests load with ``sqam_tools.load_config()`` (the reference reads no
files); shapes may be any objects with ``a`` and ``eps``. Whatever joins the two sides for a
comparison (settings conversion, the numpy planner behind ``plan``'s ``local_planner``) lives in
python/tests/parity.py.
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
