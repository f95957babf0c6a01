"""sqam_tools: planning, simulation and analysis around the sqam real-time core.

The C++17 core is bound as :mod:`sqam_tools._core`; :mod:`sqam_tools.reference` holds the
pure-numpy reference implementation the core is tested against.
"""
from ._core import __version__  # noqa: F401
from ._core import Error, Status  # noqa: F401
from .config import load_config, to_settings  # noqa: F401
from .model import AerialManipulator, simulate  # noqa: F401
from .geometry import (  # noqa: F401
    EPS_MAX,
    EPS_MIN,
    Superquadric,
    closest_points,
    closest_points_many,
    critical_proxy,
    critical_proxy_many,
    pose2,
    pose3,
)
from .qp import QP_MAX_ROWS, QP_MAX_VARIABLES, bench_qp, solve_qp  # noqa: F401
from .control import Controller, collision_depth, safety_settings, simulate_controlled  # noqa: F401
from .mission import MissionOptions, MissionResult, ablate, run  # noqa: F401

__all__ = [
    "__version__",
    "Status",
    "Error",
    "EPS_MIN",
    "EPS_MAX",
    "Superquadric",
    "closest_points",
    "closest_points_many",
    "critical_proxy",
    "critical_proxy_many",
    "pose2",
    "pose3",
    "solve_qp",
    "bench_qp",
    "QP_MAX_VARIABLES",
    "QP_MAX_ROWS",
    "load_config",
    "to_settings",
    "AerialManipulator",
    "simulate",
    "Controller",
    "simulate_controlled",
    "collision_depth",
    "safety_settings",
    "run",
    "ablate",
    "MissionOptions",
    "MissionResult",
]
