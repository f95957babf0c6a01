"""The global planner's diagram as it was built before issue 21: closest points of all
n (n - 1) / 2 obstacle pairs, each cell clipped by all n - 1 half-planes, every cell side matched
against every half-plane of its cell, T-junctions split by testing every node against every
segment (O(n^2) and more), with the loop clip of the time. Kept verbatim as the oracle of ``test_voronoi_scaling.py`` and the
reference of ``benchmarks/bench_voronoi.py``; nothing in the package uses it.
"""
from __future__ import annotations

import numpy as np

from sqam_tools.planner.voronoi import (TOUCH_TOLERANCE, VoronoiDiagram, _components, _undirected,
                                        _wall_halfplanes)


def clip_loop(poly: np.ndarray, n: np.ndarray, c: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex polygon to n.x <= c."""
    if len(poly) == 0:
        return poly
    out = []
    m = len(poly)
    for k in range(m):
        p, q = poly[k], poly[(k + 1) % m]
        fp, fq = n @ p - c, n @ q - c
        if fp <= 0:
            out.append(p)
        if fp * fq < 0:
            t = fp / (fp - fq)
            out.append(p + t * (q - p))
    return np.array(out) if out else np.zeros((0, 2))

def build_voronoi_all_pairs(shapes, poses, workspace, backend, touch_tolerance: float = TOUCH_TOLERANCE) -> VoronoiDiagram:
    """``build_voronoi`` before issue 21 (what the diagram is: its docstring): every pair solved,
    every cell clipped by all n - 1 half-planes in the order of the pairs."""
    m = len(shapes)
    ws = np.asarray(workspace, dtype=float)
    pair = {}
    for i in range(m):
        for j in range(i + 1, m):
            r = backend.closest_points(shapes[i], poses[i], shapes[j], poses[j])
            d = -float(r.penetration) if str(r.status) == "intersecting" else float(r.distance)
            pair[(i, j)] = (d, np.asarray(r.point_a, float), np.asarray(r.point_b, float))
    groups = _components(m, [ij for ij, (d, _, _) in pair.items() if d <= touch_tolerance])
    gid = np.empty(m, int)
    for g, members in enumerate(groups):
        gid[members] = g
    proxies, halfplanes = {}, {}
    for (i, j), (d, pi, pj) in pair.items():
        if gid[i] != gid[j]:
            proxies[(i, j)] = (pi, pj)
            halfplanes[(i, j)] = (pj - pi, 0.5 * (pj @ pj - pi @ pi))
        else:
            n = np.asarray(poses[j], float)[:2, 2] - np.asarray(poses[i], float)[:2, 2]
            halfplanes[(i, j)] = (n, float(n @ (0.5 * (pi + pj))))
    if len(groups) == 1:
        ring = _wall_halfplanes(shapes, poses, ws)
        for i in range(m):
            for (_, k), hp in ring.items():
                halfplanes[(i, k)] = hp
    rect = np.array([[ws[0], ws[2]], [ws[1], ws[2]], [ws[1], ws[3]], [ws[0], ws[3]]])
    cells = []
    for i in range(m):
        poly = rect.copy()
        for (a, b), (n, c) in halfplanes.items():
            if a == i:
                poly = clip_loop(poly, n, c)
            elif b == i:
                poly = clip_loop(poly, -n, -c)
        cells.append(poly)
    edges, edge_cells = shared_edges_all_pairs(cells, halfplanes, ws)
    inner = (edge_cells[:, 1] >= 0) & (gid[edge_cells[:, 0]] == gid[np.maximum(edge_cells[:, 1], 0)])
    return VoronoiDiagram(ws, proxies, halfplanes, cells, edges, edge_cells, groups, inner)


def shared_edges_all_pairs(cells, halfplanes, ws, tol=1e-9):
    """Every cell side, labelled with the neighbouring cell (or -1 on the workspace border)."""
    edges, labels = [], []
    wscale = max(1.0, np.abs(ws).max())
    for i, poly in enumerate(cells):
        k = len(poly)
        if k == 0:
            continue
        # the bisectors HP_ij of cell i, in dict order (first match wins, as before)
        keys = [(a, b) for (a, b) in halfplanes if i in (a, b)]
        if keys:
            N = np.array([halfplanes[key][0] for key in keys])
            C = np.array([halfplanes[key][1] for key in keys])
            scale = np.maximum(np.linalg.norm(N, axis=1), 1e-300) * wscale
        for s in range(k):
            p, q = poly[s], poly[(s + 1) % k]
            if np.linalg.norm(q - p) < 1e-12:
                continue
            other = -1
            if keys:
                hit = np.nonzero((np.abs(N @ p - C) <= tol * scale) & (np.abs(N @ q - C) <= tol * scale))[0]
                if hit.size:
                    a, b = keys[int(hit[0])]
                    other = b if a == i else a
            edges.append((p, q))
            labels.append((i, other))
    return np.array(edges).reshape(-1, 2, 2), np.array(labels, dtype=int).reshape(-1, 2)


def graph_all_pairs(diagram: VoronoiDiagram, include_border: bool, tol=1e-7):
    """``voronoi._graph`` before issue 21: ends merged point by point, every segment tested
    against every node for T-junctions."""
    nodes: list[np.ndarray] = []
    grid: dict = {}  # hash grid of cell size tol: a merge candidate is in one of the 3x3 cells

    def node(x):
        cx, cy = int(np.floor(x[0] / tol)), int(np.floor(x[1] / tol))
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for k in grid.get((cx + dx, cy + dy), ()):
                    if np.hypot(x[0] - nodes[k][0], x[1] - nodes[k][1]) <= tol:
                        return k
        nodes.append(np.asarray(x, float))
        grid.setdefault((cx, cy), []).append(len(nodes) - 1)
        return len(nodes) - 1

    segs, flags = [], []
    inner = diagram.inner if diagram.inner is not None else np.zeros(len(diagram.edges), bool)
    for (p, q), (a, b), fl in zip(diagram.edges, diagram.edge_cells, inner):
        if b == -1 and not include_border:
            continue
        u, v = node(p), node(q)
        if u != v:
            segs.append((u, v))
            flags.append(bool(fl))
    P = np.array(nodes) if nodes else np.zeros((0, 2))
    # Split every segment at the nodes lying inside it (one pass: splitting adds no nodes).
    out, out_flags = [], []
    for (u, v), fl in zip(segs, flags):
        d = P[v] - P[u]
        L2 = d @ d
        t = (P - P[u]) @ d / L2
        off = np.abs((P[:, 0] - P[u, 0]) * d[1] - (P[:, 1] - P[u, 1]) * d[0]) / np.sqrt(L2)
        inner = np.where((t > 1e-9) & (t < 1 - 1e-9) & (off <= tol))[0]
        chain = [u] + [int(w) for w in inner[np.argsort(t[inner])]] + [v]
        out += list(zip(chain[:-1], chain[1:]))
        out_flags += [fl] * (len(chain) - 1)
    return (nodes, *_undirected(out, out_flags))   # (unchanged: shared with voronoi._graph)
