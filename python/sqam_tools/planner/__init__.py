"""Offline whole-body planner: SQ-proxy Voronoi graph (global) + equilibrium manifold (local)."""
from .voronoi import GlobalPath, VoronoiDiagram, build_voronoi, shortest_path  # noqa: F401
