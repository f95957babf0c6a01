"""Global planner (paper sec. 3.2): SQ-proxy Voronoi cells and a shortest path on their boundaries.

For each pair of (disjoint) obstacle SQs the 2D closest-point proxies p_i, p_j define the
max-margin separating line HP_ij (the perpendicular bisector of p_i p_j). The cell of obstacle i
is V_i = W ∩ {x : |x - p_i| <= |x - p_j| for all j != i}, a convex polygon (the workspace
rectangle clipped by one half-plane per other obstacle). The cells' shared boundaries form a
graph with Euclidean edge weights; start and goal are joined to it at their nearest edge and
`scipy.sparse.csgraph.dijkstra` returns the shortest path.

Choices (documented in docs/planner.md):
* Boundary segments that lie on the workspace border are not Voronoi edges; they are left out
  of the graph unless no path exists without them (then they are added with their length).
* Overlapping obstacles have no bisector: ``build_voronoi`` raises ValueError naming the pair.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


@dataclass
class VoronoiDiagram:
    workspace: np.ndarray                  # [xmin, xmax, ymin, ymax]
    proxies: dict                          # (i, j) -> (p_i, p_j): closest points, i < j
    halfplanes: dict                       # (i, j) -> (n, c): cell i is n.x <= c (n = p_j - p_i)
    cells: list                            # cell polygons (k x 2), counter-clockwise
    edges: np.ndarray                      # (E, 2, 2) shared boundary segments
    edge_cells: np.ndarray                 # (E, 2) the two cells each segment separates (-1 = W)


@dataclass
class GlobalPath:
    points: np.ndarray                     # (K, 2) via points from start to goal
    length: float
    diagram: VoronoiDiagram
    used_border: bool                      # True if workspace-border edges were needed


def _clip(poly: np.ndarray, n: np.ndarray, c: float) -> np.ndarray:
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


def build_voronoi(shapes, poses, workspace, backend) -> VoronoiDiagram:
    """Cells of the SQ-proxy Voronoi diagram.

    shapes: list of 2D ``backend.Superquadric``; poses: matching 3x3 homogeneous poses;
    backend: ``sqam_tools`` (C++ kernels) or ``sqam_tools.reference`` (numpy).
    """
    m = len(shapes)
    ws = np.asarray(workspace, dtype=float)
    proxies, halfplanes = {}, {}
    for i in range(m):
        for j in range(i + 1, m):
            r = backend.closest_points(shapes[i], poses[i], shapes[j], poses[j])
            if str(r.status) == "intersecting":
                raise ValueError(f"obstacles {i} and {j} overlap (penetration {r.penetration:.4f} m): "
                                 "the Voronoi planner needs pairwise disjoint obstacles")
            pi, pj = np.asarray(r.point_a, float), np.asarray(r.point_b, float)
            proxies[(i, j)] = (pi, pj)
            n = pj - pi
            c = 0.5 * (pj @ pj - pi @ pi)
            halfplanes[(i, j)] = (n, c)
    rect = np.array([[ws[0], ws[2]], [ws[1], ws[2]], [ws[1], ws[3]], [ws[0], ws[3]]])
    cells = []
    for i in range(m):
        poly = rect.copy()
        for j in range(m):
            if j == i:
                continue
            n, c = halfplanes[(min(i, j), max(i, j))]
            poly = _clip(poly, n, c) if i < j else _clip(poly, -n, -c)
        cells.append(poly)
    edges, edge_cells = _shared_edges(cells, halfplanes, ws)
    return VoronoiDiagram(ws, proxies, halfplanes, cells, edges, edge_cells)


def _shared_edges(cells, halfplanes, ws, tol=1e-9):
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


def _graph(diagram: VoronoiDiagram, include_border: bool, tol=1e-7):
    """Nodes (merged segment end points) and undirected segments between them.

    Cells built from pairwise proxy bisectors need not meet at common vertices (three
    bisectors are not concurrent in general), so a vertex of one cell can lie inside another
    cell's side: such T-junctions are split so the graph is connected through them.
    """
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

    segs = []
    for (p, q), (a, b) in zip(diagram.edges, diagram.edge_cells):
        if b < 0 and not include_border:
            continue
        u, v = node(p), node(q)
        if u != v:
            segs.append((u, v))
    P = np.array(nodes) if nodes else np.zeros((0, 2))
    # Split every segment at the nodes lying inside it (one pass: splitting adds no nodes).
    out = []
    for u, v in segs:
        d = P[v] - P[u]
        L2 = d @ d
        t = (P - P[u]) @ d / L2
        off = np.abs((P[:, 0] - P[u, 0]) * d[1] - (P[:, 1] - P[u, 1]) * d[0]) / np.sqrt(L2)
        inner = np.where((t > 1e-9) & (t < 1 - 1e-9) & (off <= tol))[0]
        chain = [u] + [int(w) for w in inner[np.argsort(t[inner])]] + [v]
        out += list(zip(chain[:-1], chain[1:]))
    segs = out
    uniq = sorted({(min(u, v), max(u, v)) for u, v in segs})
    return nodes, uniq


def _attach(nodes, segs, x, allowed=None):
    """Join point x to the graph at its nearest segment (among `allowed`, a mask): split it
    there, link x to the foot."""
    if not segs:
        raise ValueError("the Voronoi graph has no edges")
    S = np.asarray(segs)
    N = np.asarray(nodes)
    p, q = N[S[:, 0]], N[S[:, 1]]
    d = q - p
    t = np.clip(np.einsum("ka,ka->k", x - p, d) / np.maximum(np.einsum("ka,ka->k", d, d), 1e-300), 0.0, 1.0)
    feet = p + t[:, None] * d
    dist = np.linalg.norm(x - feet, axis=1)
    if allowed is not None:
        dist = np.where(np.asarray(allowed[:len(segs)], bool), dist, np.inf)
    k = int(np.argmin(dist))
    if not np.isfinite(dist[k]):
        raise ValueError("the Voronoi graph has no edges")
    foot = feet[k]
    u, v = segs.pop(k)
    f = len(nodes)
    nodes.append(foot)
    segs += [(u, f), (f, v)]
    xi = len(nodes)
    nodes.append(np.asarray(x, float))
    segs.append((f, xi))
    return xi


def _split(nodes, segs, piece):
    """Subdivide every segment into pieces no longer than `piece` (new interior nodes)."""
    if not segs:
        return segs
    S = np.asarray(segs)
    N = np.asarray(nodes)
    p, q = N[S[:, 0]], N[S[:, 1]]
    k = np.maximum(1, np.ceil(np.linalg.norm(q - p, axis=1) / piece).astype(int))
    out = []
    base = len(nodes)
    new = []
    for e in range(len(S)):
        ke = k[e]
        if ke == 1:
            out.append((int(S[e, 0]), int(S[e, 1])))
            continue
        t = np.arange(1, ke)[:, None] / ke
        new.append(p[e] + t * (q[e] - p[e]))
        ids = list(range(base, base + ke - 1))
        base += ke - 1
        chain = [int(S[e, 0])] + ids + [int(S[e, 1])]
        out += list(zip(chain[:-1], chain[1:]))
    if new:
        nodes.extend(np.vstack(new))
    return out


def _on_border(P, u, v, ws, tol=1e-9):
    """Segments lying on one side of the workspace rectangle."""
    t = tol * max(1.0, np.abs(ws).max())
    pu, pv = P[u], P[v]
    out = np.zeros(len(u), bool)
    for c, val in ((0, ws[0]), (0, ws[1]), (1, ws[2]), (1, ws[3])):
        out |= (np.abs(pu[:, c] - val) < t) & (np.abs(pv[:, c] - val) < t)
    return out


@dataclass
class PathCost:
    """Body-aware weights of the global search (docs/planner.md).

    A graph piece whose midpoint clearance (``clearance(points) -> distances``) is below
    ``min_clearance`` (the vehicle's footprint radius) costs ``penalty`` x its length unless its
    graph distance to the goal is at most ``arm_zone`` (where only the arm has to enter). Pieces
    on the workspace border are in the graph and cost ``border_factor`` x their length.
    """

    clearance: object
    min_clearance: float
    arm_zone: float
    penalty: float = 100.0
    border_factor: float = 1.5
    piece: float = 0.1


def shortest_path(diagram: VoronoiDiagram, start, goal, cost: PathCost | None = None) -> GlobalPath:
    """Shortest path on the cell-boundary graph from start to goal.

    With ``cost`` (:class:`PathCost`), segments are first split into pieces no longer than
    ``cost.piece`` [m], the workspace-border segments are part of the graph, start and goal are
    attached to their nearest Voronoi (non-border) segment, and the weights are body-aware.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    ws = diagram.workspace
    for include_border in ((True,) if cost is not None else (False, True)):
        nodes, segs = _graph(diagram, include_border)
        segs = list(segs)
        if not segs:
            continue
        if cost is not None:
            segs = _split(nodes, segs, cost.piece)
            P0 = np.array(nodes)
            su, sv = np.array(segs).T
            interior = ~_on_border(P0, su, sv, ws)
            s = _attach(nodes, segs, start, interior if interior.any() else None)
            interior = np.r_[interior, np.ones(len(segs) - len(interior), bool)]
            g = _attach(nodes, segs, goal, interior if interior.any() else None)
        else:
            s = _attach(nodes, segs, start)
            g = _attach(nodes, segs, goal)
        n = len(nodes)
        P = np.array(nodes)
        u = np.array([a for a, b in segs] + [b for a, b in segs])
        v = np.array([b for a, b in segs] + [a for a, b in segs])
        w = np.linalg.norm(P[u] - P[v], axis=1) + 1e-12  # zero-length edges must still exist
        if cost is not None:
            G0 = coo_matrix((w, (u, v)), shape=(n, n)).tocsr()
            dg = dijkstra(G0, directed=True, indices=g)
            half = len(segs)
            clear = np.asarray(cost.clearance(0.5 * (P[u[:half]] + P[v[:half]])))
            clear = np.r_[clear, clear]
            blocked = (clear < cost.min_clearance) & (np.minimum(dg[u], dg[v]) > cost.arm_zone)
            w = w * np.where(blocked, cost.penalty, 1.0) * np.where(_on_border(P, u, v, ws), cost.border_factor, 1.0)
        G = coo_matrix((w, (u, v)), shape=(n, n)).tocsr()
        dist, pred = dijkstra(G, directed=True, indices=s, return_predecessors=True)
        if np.isfinite(dist[g]):
            path = [g]
            while path[-1] != s:
                path.append(pred[path[-1]])
            pts = P[path[::-1]]
            # drop repeated points (zero-length joins)
            keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9]
            pts = pts[keep]
            length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
            return GlobalPath(pts, length, diagram, include_border)
    raise ValueError("no path: start and goal are not connected in the Voronoi graph")
