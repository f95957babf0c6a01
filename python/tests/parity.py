"""Parity adapters: the numpy reference behind the product's interfaces (tests and benchmarks only).

The product never imports :mod:`sqam_tools.reference` and the reference never imports the
product (test_layering.py); what joins the two for a comparison lives here.
"""
from __future__ import annotations

import numpy as np

import sqam_tools
from sqam_tools import _core
from sqam_tools import reference
from sqam_tools.planner.local import local_settings
from sqam_tools.reference import planner as rp


# The numpy reference controller (sqam_tools.reference.control) puts every pair's row in the QP,
# each from the pair's critical proxy: the C++ controller compared with it skips no pair and solves
# every cold proxy in the step that needs it (no cold-solve budget: docs/firmware.md "Work bound").
REFERENCE_SAFETY = {"skip_far_pairs": False, "proxy_cold_budget": 8 * _core.MAX_OBSTACLES}


def _cpp_sq(sq) -> "sqam_tools.Superquadric":
    return sq if isinstance(sq, sqam_tools.Superquadric) else sqam_tools.Superquadric(sq.a, sq.eps)


def cpp_critical_proxy(sq_a, pose_a, sq_b, pose_b):
    """The C++ critical proxy as the proxy solver of ``reference.control.step`` / ``hocbf_terms``
    (``proxy=``): shapes with ``a`` and ``eps`` of either side, cold start. The numpy reference's
    own solver gives the same point (test_geometry) at ~0.1 s a pair, too slow for the step tests."""
    return sqam_tools.critical_proxy(_cpp_sq(sq_a), pose_a, _cpp_sq(sq_b), pose_b)


def reference_settings(st: "_core.LocalPlannerSettings") -> rp.Settings:
    """The reference's planner settings with the values of the C++ ones (every field)."""
    return rp.Settings(**{k: (np.array(getattr(st, k)) if k == "K_tgt" else getattr(st, k))
                          for k in _core.LocalPlannerSettings._fields})


def run_local_numpy(am, cfg: dict, obstacle_shapes, obstacle_poses, z0, u_via, s_via, settings=None, planner=None,
                    proximity: str = "numpy"):
    """``sqam_tools.planner.local.run_local`` with the numpy reference's integration loop
    (``reference.planner.run``); pass it to ``plan(..., local_planner=run_local_numpy)``.

    proximity: "numpy" = the reference's closest points, "cpp" = the C++ kernel (same proxies as
    the C++ planner, so only the loop differs); reported in info["proximity"]. ``planner`` (a
    C++ PlanarPlanner) is ignored.
    """
    if proximity not in ("cpp", "numpy"):
        raise ValueError(f"proximity must be 'cpp' or 'numpy', got {proximity!r}")
    st = settings or local_settings(cfg)
    geom = rp.Geometry.from_config(cfg)
    geo = reference if proximity == "numpy" else sqam_tools.geometry
    robot = [geo.Superquadric(a[:2], [a[2]]) for a in geom.shapes]
    obst = [geo.Superquadric(a[:2], [a[2]]) for a in np.asarray(obstacle_shapes)]
    s, z, u, info = rp.run(geom, reference_settings(st), z0, u_via, s_via, robot, obst, np.asarray(obstacle_poses),
                           geo.closest_points)
    info["proximity"] = proximity
    return s, z, u, info
