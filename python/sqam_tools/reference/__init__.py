"""Pure-numpy reference implementation of sqam's C++ core.

Same names and signatures as the bound C++ (``sqam_tools``); pytest compares the two on every
run. Readable first, fast second.
"""

from .model import (  # noqa: E402,F401
    AerialManipulator,
    DobController,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    gust_force,
    plant_derivative,
    rotation_zyx,
)
