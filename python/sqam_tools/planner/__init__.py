"""Offline whole-body planner: SQ-proxy Voronoi graph (global) + equilibrium manifold (local)."""
from .voronoi import GlobalPath, VoronoiDiagram, build_voronoi, shortest_path  # noqa: F401
from .local import ViaOptions, attracting_poses, local_settings, run_local  # noqa: F401
from .plan import AdaptiveMargin, Plan, plan  # noqa: F401
