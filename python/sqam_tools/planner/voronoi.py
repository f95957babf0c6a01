"""Global planner (paper sec. 3.2): SQ-proxy Voronoi cells and a shortest path on their boundaries.

For each pair of (disjoint) obstacle SQs the 2D closest-point proxies p_i, p_j define the
max-margin separating line HP_ij (the perpendicular bisector of p_i p_j). The cell of obstacle i
is V_i = W ∩ {x : |x - p_i| <= |x - p_j| for all j != i}, a convex polygon (the workspace
rectangle clipped by one half-plane per other obstacle). The cells' shared boundaries form a
graph with Euclidean edge weights; start and goal are joined to it at their nearest edge and
`scipy.sparse.csgraph.dijkstra` returns the shortest path.

Unions of SQs: obstacles may touch and overlap. ``build_voronoi`` groups them into connected
components (two SQs are connected when their 2D closest-point distance is <= ``touch_tolerance``,
penetrating pairs included) and each *group* is one site of the diagram: the distance to a group
is the min over its members, its cell is the union of its members' cells (the sides between
two members only join the graph where they lie in free space), and the bisectors between two
groups are those of their members' closest-point proxies (so a concave union, a
U-shaped shelf, keeps edges inside its opening). The local planner and the controller still see
every member SQ.

Choices (documented in docs/planner.md):
* Boundary segments that lie on the workspace border are not Voronoi edges; they are left out
  of the graph unless no path exists without them (then they are added with their length).
* With fewer than two groups there is no bisector between sites; the workspace sides then act
  as sites (the bisector between the group's extreme point towards a side and its foot on the
  side), so a single obstacle gets a ring of edges around it. No obstacle at all: the path is
  the straight segment from start to goal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


@dataclass
class VoronoiDiagram:
    workspace: np.ndarray                  # [xmin, xmax, ymin, ymax]
    proxies: dict                          # (i, j) -> (p_i, p_j): closest points, i < j in different groups
    halfplanes: dict                       # (i, j) -> (n, c): cell i is n.x <= c (n = p_j - p_i)
    cells: list                            # cell polygons (k x 2), counter-clockwise, one per member
    edges: np.ndarray                      # (E, 2, 2) shared boundary segments
    edge_cells: np.ndarray                 # (E, 2) the two cells each segment separates
    #                                        (-1 = workspace border, WALL - k = bisector with side k)
    groups: list = None                    # member obstacle indices of each group (site)
    inner: np.ndarray = None               # (E,) edge between two members of one group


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


WALL = -2  # edge label of the bisector with workspace side k: WALL - k (k = 0..3: xmin, xmax, ymin, ymax)
TOUCH_TOLERANCE = 0.01  # [m] SQs closer than this are one site (no robot part passes a 1 cm slot)


def _components(m: int, links) -> list[list[int]]:
    """Connected components (sorted member lists, ordered by their smallest member) of the graph
    on 0..m-1 with the edges `links` (union-find)."""
    parent = list(range(m))

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in links:
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    comps: dict = {}
    for a in range(m):
        comps.setdefault(root(a), []).append(a)
    return sorted(comps.values(), key=lambda g: g[0])


def _wall_halfplanes(shapes, poses, ws, n_boundary: int = 64) -> dict:
    """Bisectors between a lone group and the four workspace sides: the group's extreme point
    towards side k (polygonized member boundaries) and its foot on the side."""
    from .. import metrics

    pts = np.vstack([metrics.boundary([*np.asarray(sq.a, float)[:2], float(np.asarray(sq.eps, float).ravel()[0])],
                                      n_boundary) @ np.asarray(T)[:2, :2].T + np.asarray(T)[:2, 2]
                     for sq, T in zip(shapes, poses)])
    out = {}
    for k, (axis, sign) in enumerate(((0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0))):
        p = pts[np.argmax(sign * pts[:, axis])]
        q = p.copy()
        q[axis] = ws[k]
        n = q - p
        if sign * n[axis] <= 0.0:  # the group reaches the side: no room between them
            continue
        out[(0, WALL - k)] = (n, 0.5 * (q @ q - p @ p))
    return out


def build_voronoi(shapes, poses, workspace, backend, touch_tolerance: float = TOUCH_TOLERANCE) -> VoronoiDiagram:
    """Cells of the SQ-proxy Voronoi diagram of the groups of touching obstacles.

    shapes: list of 2D ``backend.Superquadric``; poses: matching 3x3 homogeneous poses;
    backend: ``sqam_tools`` (C++ kernels) or ``sqam_tools.reference`` (numpy). Obstacles whose
    closest-point distance is <= touch_tolerance [m] (overlapping ones included) are one group.

    Every member SQ has a cell (the workspace clipped by one half-plane per other member); the
    cell of a group is the union of its members' cells. Between members of different groups the
    half-plane is the proxy bisector HP_ij; between members of one group (no separating line in
    general) it is the line normal to their centre offset through the midpoint of their witness
    points: it splits the group's cell among its members, which decides whose proxy bisectors
    apply where. Its sides (``inner``) stay in the graph where they lie in free space (cells of
    non-concurrent bisectors leave slivers, and these sides keep the graph connected round
    them); the search drops their pieces inside the union or in the slot between two members.
    """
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
                poly = _clip(poly, n, c)
            elif b == i:
                poly = _clip(poly, -n, -c)
        cells.append(poly)
    edges, edge_cells = _shared_edges(cells, halfplanes, ws)
    inner = (edge_cells[:, 1] >= 0) & (gid[edge_cells[:, 0]] == gid[np.maximum(edge_cells[:, 1], 0)])
    return VoronoiDiagram(ws, proxies, halfplanes, cells, edges, edge_cells, groups, inner)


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
    """Nodes (merged segment end points), undirected segments between them and, per segment,
    whether it lies on a side between two members of one group (``diagram.inner``).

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
    inner_of: dict = {}  # a segment is inner only if every copy of it is
    for (u, v), fl in zip(out, out_flags):
        key = (min(u, v), max(u, v))
        inner_of[key] = inner_of.get(key, True) and fl
    uniq = sorted(inner_of)
    return nodes, uniq, np.array([inner_of[k] for k in uniq], bool)


def _edge_feet(nodes, segs, x, reach: float, allowed=None) -> np.ndarray:
    """The closest point of x on every graph segment (the unsplit Voronoi edges; `allowed`: a
    mask) within `reach` [m] of x: (k, 2), nearest first."""
    if not segs or reach <= 0.0:
        return np.zeros((0, 2))
    S = np.asarray(segs)
    N = np.asarray(nodes)
    p, d = N[S[:, 0]], N[S[:, 1]] - N[S[:, 0]]
    t = np.clip(np.einsum("ka,ka->k", x - p, d) / np.maximum(np.einsum("ka,ka->k", d, d), 1e-300), 0.0, 1.0)
    feet = p + t[:, None] * d
    dist = np.linalg.norm(feet - x, axis=1)
    keep = dist <= reach
    if allowed is not None:
        keep &= np.asarray(allowed, bool)
    order = np.nonzero(keep)[0]
    return feet[order[np.argsort(dist[order])]]


def _attach(nodes, segs, x, allowed=None, free=None, piece: float = 0.1, k_alt: int = 16, tie: float = 1e-3,
            extra=None):
    """Join point x to the graph at its nearest segment (among `allowed`, a mask): split it
    there, link x to the foot.

    extra ((k, 2) points on the graph, e.g. :func:`_edge_feet` of the unsplit edges): x is also
    joined, by a free straight connector, to the segment holding each of them (at that point),
    so the search can leave x towards every edge near it and not only along its nearest one
    (a start between two rows of trunks, its nearest edge leading back between them).

    free(x, foot) -> bool (optional): whether the straight connector is collision-free. When
    the nearest connector is not (it crosses an obstacle, e.g. a wall between x and its nearest
    edge), x is joined instead to the k_alt nearest segments with a free connector (any segment,
    workspace border included), each connector split into pieces <= `piece` so the body-aware
    cost weighs it; the graph search picks among them. Likewise when another segment is as near
    as the nearest, to `tie` [m], at a different place (feet more than `piece` apart: a target
    midway between two edges, as in a shelf), x is joined to all of them (otherwise the order of
    the segments would decide). Returns the node index of x."""
    if not segs:
        raise ValueError("the Voronoi graph has no edges")
    S = np.asarray(segs)
    N = np.asarray(nodes)
    p, q = N[S[:, 0]], N[S[:, 1]]
    d = q - p
    t = np.clip(np.einsum("ka,ka->k", x - p, d) / np.maximum(np.einsum("ka,ka->k", d, d), 1e-300), 0.0, 1.0)
    feet = p + t[:, None] * d
    dist_all = np.linalg.norm(x - feet, axis=1)
    dist = dist_all
    if allowed is not None:
        dist = np.where(np.asarray(allowed[:len(segs)], bool), dist, np.inf)
    k = int(np.argmin(dist))
    if not np.isfinite(dist[k]):
        raise ValueError("the Voronoi graph has no edges")
    # other attachments as near (to `tie`) at a different place (not a piece sharing the foot)
    near = np.nonzero((dist <= dist[k] + tie) & (np.linalg.norm(feet - feet[k], axis=1) > piece))[0]
    near = np.r_[k, near]
    via = []  # the segments holding the `extra` points (x's foot on such a segment is that point)
    for f in (np.zeros((0, 2)) if extra is None else np.asarray(extra, float).reshape(-1, 2)):
        off = np.linalg.norm(p + np.clip(np.einsum("ka,ka->k", f - p, d) / np.maximum(
            np.einsum("ka,ka->k", d, d), 1e-300), 0.0, 1.0)[:, None] * d - f, axis=1)
        hold = [int(kk) for kk in np.nonzero(off <= 1e-7)[0] if np.linalg.norm(feet[kk] - f) <= 1e-6]
        if hold and hold[0] not in near and hold[0] not in via:
            via.append(hold[0])
    if free is None or (len(near) == 1 and not via and free(x, feet[k])):
        foot = feet[k]
        u, v = segs.pop(k)
        f = len(nodes)
        nodes.append(foot)
        segs += [(u, f), (f, v)]
        xi = len(nodes)
        nodes.append(np.asarray(x, float))
        segs.append((f, xi))
        return xi
    cands = []
    # free connectors: to the segments (allowed ones) as near as the nearest one, or, when
    # its connector is blocked, to the k_alt nearest of any segment
    pool = near if free(x, feet[k]) else np.argsort(dist_all)
    for kk in pool:
        if free(x, feet[kk]):
            cands.append(int(kk))
            if len(cands) == k_alt:
                break
    cands += [kk for kk in via if kk not in cands and free(x, feet[kk])]
    if not cands:
        raise ValueError(f"no collision-free straight connection from {np.round(x, 3).tolist()} to the Voronoi graph")
    xi = len(nodes)
    nodes.append(np.asarray(x, float))
    drop = set(cands)
    out = [sg for i, sg in enumerate(segs) if i not in drop]
    for kk in cands:
        u, v = segs[kk]
        f = len(nodes)
        nodes.append(feet[kk])
        out += [(u, f), (f, v)]
        _chain(nodes, out, xi, f, piece)
    segs[:] = out
    return xi


def _split(nodes, segs, piece, flags=None):
    """Subdivide every segment into pieces no longer than `piece` (new interior nodes); with
    `flags` (one per segment) also returns the flag of every piece."""
    if not segs:
        return (segs, np.zeros(0, bool)) if flags is not None else segs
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
    return (out, np.repeat(np.asarray(flags, bool), k)) if flags is not None else out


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

    A graph piece whose midpoint clearance (``clearance(points) -> distances``, negative inside an
    obstacle: such pieces are dropped) is below ``min_clearance`` (the vehicle's footprint radius) costs ``penalty`` x its length unless its
    graph distance to the goal is at most ``arm_zone`` (where only the arm has to enter). Pieces
    on the workspace border are in the graph and cost ``border_factor`` x their length.
    """

    clearance: object
    min_clearance: float
    arm_zone: float
    penalty: float = 100.0
    border_factor: float = 1.5
    piece: float = 0.1
    #: [m] start and goal are also joined to every Voronoi edge within this distance whose
    #: straight connector is free (:func:`_attach` ``extra``), not only to their nearest edge
    attach_reach: float = 1.5


def _chain(nodes, segs, a: int, b: int, piece: float) -> None:
    """Append the straight segment between nodes a and b, split into pieces <= `piece`."""
    x, y = np.asarray(nodes[a], float), np.asarray(nodes[b], float)
    n = max(1, int(np.ceil(np.linalg.norm(y - x) / piece)))
    ids = list(range(len(nodes), len(nodes) + n - 1))
    nodes.extend(x + (np.arange(1, n)[:, None] / n) * (y - x))
    chain = [a] + ids + [b]
    segs += list(zip(chain[:-1], chain[1:]))


def _connector_check(cost: PathCost, step: float = 0.02):
    """free(x, foot): no point of the straight connector (every `step` m) inside an obstacle
    (cost.clearance < 0 there)."""
    def free(x, foot):
        n = max(2, int(np.ceil(np.linalg.norm(foot - x) / step)) + 1)
        pts = x + np.linspace(0.0, 1.0, n)[:, None] * (foot - x)
        return bool(np.all(np.asarray(cost.clearance(pts)) >= 0.0))
    return free


def shortest_path(diagram: VoronoiDiagram, start, goal, cost: PathCost | None = None) -> GlobalPath:
    """Shortest path on the cell-boundary graph from start to goal.

    With ``cost`` (:class:`PathCost`), segments are first split into pieces no longer than
    ``cost.piece`` [m], the workspace-border segments are part of the graph, start and goal are
    attached to their nearest Voronoi (non-border) segment, and the weights are body-aware.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    ws = diagram.workspace
    if not diagram.groups:  # no obstacle: the straight segment
        pts = np.array([start, goal])
        return GlobalPath(pts, float(np.linalg.norm(goal - start)), diagram, False)
    for include_border in ((True,) if cost is not None else (False, True)):
        nodes, segs, inner = _graph(diagram, include_border)
        segs = list(segs)
        if not segs:
            continue
        if cost is not None:
            P0 = np.array(nodes)
            su, sv = np.array(segs).T
            edge_ok = ~_on_border(P0, su, sv, ws) & ~inner
            extra_s = _edge_feet(nodes, segs, start, cost.attach_reach, edge_ok)
            extra_g = _edge_feet(nodes, segs, goal, cost.attach_reach, edge_ok)
            segs, inner = _split(nodes, segs, cost.piece, inner)
            P0 = np.array(nodes)
            su, sv = np.array(segs).T
            # start and goal join Voronoi edges: not the border, not a side between two members
            interior = ~_on_border(P0, su, sv, ws) & ~inner
            free = _connector_check(cost)
            n_before = len(segs)
            inner_set = {sg for sg, fl in zip(segs, inner) if fl}
            s = _attach(nodes, segs, start, interior if interior.any() else None, free, cost.piece, extra=extra_s)
            if len(segs) == n_before + 2:
                interior = np.r_[interior, np.ones(len(segs) - len(interior), bool)]
            else:  # joined at several segments: the masks of the new list
                su, sv = np.array(segs).T
                interior = ~_on_border(np.array(nodes), su, sv, ws) & ~np.array([sg in inner_set for sg in segs])
            g = _attach(nodes, segs, goal, interior if interior.any() else None, free, cost.piece, extra=extra_g)
            if len(diagram.groups or ()) == 1:  # lone site: the straight segment is a candidate too
                _chain(nodes, segs, s, g, cost.piece)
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
            # pieces inside an obstacle (a bisector crossing a member of a concave union) or in a
            # slot narrower than the touch tolerance (between two members of one group) are dropped
            inside = clear < 0.5 * TOUCH_TOLERANCE
            u, v, w = u[~inside], v[~inside], w[~inside]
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
