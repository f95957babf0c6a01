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

Large scenes (issue 21): the construction does not solve all n (n - 1) / 2 pairs. Every SQ
has a bounding disc (centre c_i, radius r_i); a cell is clipped first by its nearest centres'
half-planes, then by those of the SQs whose discs do not prove them redundant for it
(``_Sites.unproven``), until none is left, so it is the cell that all n - 1 half-planes give;
the touch groups need only the pairs whose discs come within the tolerance. Closest points are
solved for O(n) pairs (k-d trees find the candidates), the diagram is the all-pairs one
(python/tests/test_voronoi_scaling.py; docs/planner.md "Large scenes").

Choices (documented in docs/planner.md):
* Boundary segments that lie on the workspace border are not Voronoi edges; they are left out
  of the graph unless no path exists without them (then they are added with their length).
* With fewer than two groups there is no bisector between sites; the workspace sides then act
  as sites (the bisector between the group's extreme point towards a side and its foot on the
  side), so a single obstacle gets a ring of edges around it. No obstacle at all: the path is
  the straight segment from start to goal.
"""
from __future__ import annotations

import operator
from collections.abc import Mapping
from dataclasses import dataclass
from itertools import chain as _flat, compress as _compress

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .. import _core, geometry


@dataclass
class VoronoiDiagram:
    workspace: np.ndarray                  # [xmin, xmax, ymin, ymax]
    proxies: Mapping                       # (i, j) -> (p_i, p_j): closest points, i < j in different groups
    halfplanes: Mapping                    # (i, j) -> (n, c): cell i is n.x <= c (n = p_j - p_i)
    #                                        (both: every pair, solved on first access; _PairMap)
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


def _clip_pts(pts: list, nx: float, ny: float, c: float) -> list:
    """Sutherland-Hodgman clip of a convex polygon ((x, y) floats, in order) to nx x + ny y <= c.

    Plain floats: on the few vertices of a cell, far faster than numpy calls."""
    m = len(pts)
    f = [x * nx + y * ny - c for x, y in pts]
    if all(v <= 0 for v in f):
        return pts
    out = []
    for k in range(m):
        fp, fq = f[k], f[k + 1 - m]
        if fp <= 0:
            out.append(pts[k])
        if fp * fq < 0:
            t = fp / (fp - fq)
            (px, py), (qx, qy) = pts[k], pts[k + 1 - m]
            out.append((px + t * (qx - px), py + t * (qy - py)))
    return out


def _clip(poly: np.ndarray, n: np.ndarray, c: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex polygon to n.x <= c (the same arithmetic, so the same
    bits, as numpy's n @ p - c and p + t (q - p) vertex by vertex)."""
    if len(poly) == 0:
        return poly
    out = _clip_pts(poly.tolist(), float(n[0]), float(n[1]), float(c))
    return np.array(out, float).reshape(-1, 2)


def _seg_array(segs) -> np.ndarray:
    """(n, 2) int array of a list of segments (u, v): ``np.array(segs)``, built faster."""
    return np.fromiter(_flat.from_iterable(segs), int, 2 * len(segs)).reshape(-1, 2)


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


#: [x workspace scale] margin by which the bounding discs must prove a half-plane redundant for a
#: cell (it then keeps >= half of it from every point of the cell): far above round-off, and above
#: the 1e-9 to which :func:`_shared_edges` matches a side to its half-plane
REDUNDANCY_SLACK = 1e-6
#: up to this many SQs every pair is solved (each cell needs about that many), without k-d trees
SMALL = 9


def _disc_radius(sq, T) -> float:
    """Radius of the disc about the pose's translation holding the posed 2D SQ.

    The boundary point of angle w is (a1 |cos w|^eps, a2 |sin w|^eps) up to signs, at distance
    sqrt(a1^2 |cos w|^(2 eps) + a2^2 |sin w|^(2 eps)) from the centre: at most max(a1, a2) for
    eps >= 1 (|cos w|^(2 eps) <= cos^2 w) and at most hypot(a1, a2) for eps < 1 (each power <= 1).
    The SQ is star-shaped about its centre, so all of it (boundary, witness points, centre) is in
    the disc; the pose's 2x2 block stretches it by at most its spectral norm."""
    a = np.abs(np.asarray(sq.a, float).ravel()[:2])
    eps = float(np.asarray(sq.eps, float).ravel()[0])
    r = float(a.max()) if eps >= 1.0 else float(np.hypot(a[0], a[1]))
    (a11, a12), (a21, a22) = np.asarray(T, float)[:2, :2]
    f2 = a11 * a11 + a12 * a12 + a21 * a21 + a22 * a22     # largest singular value, closed form
    s = np.sqrt(0.5 * (f2 + np.sqrt(max(f2 * f2 - 4.0 * (a11 * a22 - a12 * a21) ** 2, 0.0))))
    return r * float(s) * (1.0 + 1e-9) + 1e-12


class _Sites:
    """The obstacles' bounding discs (centres in k-d trees, one per radius class of a factor 2, so
    a query near small discs is not widened by a large one) and their pairwise closest points and
    half-planes, solved on first use and cached."""

    def __init__(self, shapes, poses, backend):
        self.shapes, self.poses, self.backend = shapes, poses, backend
        self.centres = np.array([np.asarray(T, float)[:2, 2] for T in poses]).reshape(-1, 2)
        self.radii = np.array([_disc_radius(sq, T) for sq, T in zip(shapes, poses)])
        self.gid = np.zeros(len(shapes), int)    # group of each SQ (set once the groups are known)
        self.solved: dict = {}                   # (i, j), i < j -> (distance, p_i, p_j)
        self.planes: dict = {}                   # (i, j), i < j -> (n, c): cell i is n.x <= c
        self.floats: dict = {}                   # (i, j) -> (n0, n1, c) of cell i (either order)
        self.classes, self.tree = [], None
        if len(shapes) > SMALL:
            cls = np.floor(np.log2(np.maximum(self.radii, 1e-300)))
            self.classes = [(cKDTree(self.centres[idx]), idx, float(self.radii[idx].max()))
                            for idx in (np.nonzero(cls == k)[0] for k in np.unique(cls))]
            self.tree = cKDTree(self.centres)

    def closest(self, i: int, j: int):
        """(distance, p_i, p_j) of the SQs i < j: their 2D closest points (the witness points and
        minus the penetration when they overlap)."""
        if (i, j) not in self.solved:
            r = self.backend.closest_points(self.shapes[i], self.poses[i], self.shapes[j], self.poses[j])
            d = -float(r.penetration) if str(r.status) == "intersecting" else float(r.distance)
            self.solved[(i, j)] = (d, np.asarray(r.point_a, float), np.asarray(r.point_b, float))
        return self.solved[(i, j)]

    def plane(self, i: int, j: int):
        """The half-plane (n, c) between the SQs i < j, cell i being n.x <= c: the proxy bisector
        HP_ij between groups, the centre-offset normal through the witness midpoint in one."""
        if (i, j) not in self.planes:
            _, pi, pj = self.closest(i, j)
            if self.gid[i] != self.gid[j]:
                self.planes[(i, j)] = (pj - pi, 0.5 * (pj @ pj - pi @ pi))
            else:
                n = self.centres[j] - self.centres[i]
                self.planes[(i, j)] = (n, float(n @ (0.5 * (pi + pj))))
        return self.planes[(i, j)]

    def side(self, i: int, j: int):
        """(n0, n1, c) as floats: cell i is n0 x + n1 y <= c (the pair's plane, negated if i > j)."""
        if (i, j) not in self.floats:
            n, c = self.plane(min(i, j), max(i, j))
            n0, n1, c = float(n[0]), float(n[1]), float(c)
            self.floats[(i, j)] = (n0, n1, c) if i < j else (-n0, -n1, -c)
        return self.floats[(i, j)]

    def near(self, points, reach) -> np.ndarray:
        """Sorted SQ indices: every j with |points[k] - c_j| - r_j <= reach[k] for some k (and
        possibly others: the caller tests them)."""
        found = [np.zeros(0, int)]
        for tree, idx, rmax in self.classes:
            found += [idx[hits] for hits in tree.query_ball_point(points, np.asarray(reach) + rmax) if hits]
        return np.unique(np.concatenate(found))

    def touching(self, tol: float, slack: float) -> list:
        """The pairs i < j at closest-point distance <= tol, in order. Only pairs whose discs
        come within tol + slack are solved: the closest points of the others lie in discs
        farther apart. With few SQs every pair is solved (the cells need them all)."""
        m = len(self.radii)
        if m <= SMALL:
            pairs = [(i, j) for i in range(m) for j in range(i + 1, m)]
        else:
            found = [np.zeros((0, 2), int)]
            for a, (ta, ia, ra) in enumerate(self.classes):   # class pairs: the k-d trees' own pair searches
                for tb, ib, rb in self.classes[a:]:
                    r = ra + rb + tol + slack
                    if tb is ta:
                        ij = ta.query_pairs(r, output_type="ndarray").reshape(-1, 2)
                    else:
                        sdm = ta.sparse_distance_matrix(tb, r, output_type="ndarray")
                        ij = np.c_[sdm["i"], sdm["j"]].astype(int)
                    found.append(np.c_[ia[ij[:, 0]], ib[ij[:, 1]]])
            ij = np.sort(np.concatenate(found), axis=1)
            gap = np.linalg.norm(self.centres[ij[:, 1]] - self.centres[ij[:, 0]], axis=1) - self.radii[ij].sum(axis=1)
            pairs = sorted(set(map(tuple, ij[gap <= tol + slack].tolist())))
        return [(i, j) for i, j in pairs if self.closest(i, j)[0] <= tol]

    def unproven(self, i: int, poly: np.ndarray, slack: float) -> np.ndarray:
        """The j != i whose half-plane the discs cannot prove to hold the convex polygon `poly`
        (a superset of cell i) with margin: |v - c_j| - r_j >= |v - c_i| + r_i + slack at every
        vertex v. Where that holds, v is at least slack / 2 inside the half-plane, whatever the
        pair's points p_i, p_j in the two discs: between groups, |v - p_j| - |v - p_i| >= slack
        and v's distance to the bisector HP_ij is (|v-p_j|^2 - |v-p_i|^2) / (2 |p_j - p_i|) >=
        slack / 2 (as |v-p_j| + |v-p_i| >= |p_j - p_i|); in one group (the line normal to
        u = (c_j - c_i) / D through m = (p_i + p_j) / 2), u.(v - (c_i + c_j) / 2) =
        (|v-c_i|^2 - |v-c_j|^2) / (2 D) <= -(r_i + r_j + slack) / 2 (as |v-c_j| + |v-c_i| >= D)
        and m is within (r_i + r_j) / 2 of (c_i + c_j) / 2. The polygon is the convex hull of its
        vertices, so the half-plane holds all of it, and any smaller cell, with that margin."""
        reach = np.linalg.norm(poly - self.centres[i], axis=1) + self.radii[i] + slack
        js = self.near(poly, reach)
        js = js[js != i]
        D = np.linalg.norm(poly[:, None, :] - self.centres[js][None], axis=2) - self.radii[js]
        return js[~np.all(D >= reach[:, None], axis=0)]


def _clip_by(pts: list, i: int, js, sites: _Sites) -> list:
    """pts clipped to cell i's side of the half-planes between i and each j of js, in order."""
    for j in js:
        pts = _clip_pts(pts, *sites.side(i, j))
    return pts


def _cell(i: int, rect: np.ndarray, sites: _Sites, slack: float, k_start: int = 8, batch: int = 4):
    """Cell of SQ i (before a lone group's walls) and the j whose half-planes made it.

    Clipped by the half-planes of its k_start nearest centres, then, a few nearest first, of the
    j that the discs do not prove redundant for the polygon so far (:meth:`_Sites.unproven`),
    until none is left: the cell is then the workspace clipped by all n - 1 half-planes, as the
    all-pairs construction has it. After more than one round the clipping is redone in
    increasing j (that construction's order: the same cell to round-off, which the proofs'
    margin covers). Returns (polygon, the sorted j): every half-plane that may hold a side of
    the cell is there."""
    m = len(sites.radii)
    if m <= max(SMALL, k_start + 1):   # all of them
        keys = [j for j in range(m) if j != i]
        return np.array(_clip_by([tuple(v) for v in rect.tolist()], i, keys, sites), float).reshape(-1, 2), keys
    _, first = sites.tree.query(sites.centres[i], k_start + 1)
    cand = {int(j) for j in np.atleast_1d(first) if j != i}
    pts = _clip_by([tuple(v) for v in rect.tolist()], i, sorted(cand), sites)
    rounds = 1
    while pts:
        new = np.array(sorted(set(sites.unproven(i, np.array(pts), slack).tolist()) - cand), dtype=int)
        if not len(new):
            break
        # the nearest few first: their clips often prove the farther ones redundant
        gap = np.linalg.norm(sites.centres[new] - sites.centres[i], axis=1) - sites.radii[new]
        add = sorted(int(j) for j in new[np.argsort(gap, kind="stable")[:batch]])
        pts = _clip_by(pts, i, add, sites)
        cand.update(add)
        rounds += 1
    keys = sorted(cand)
    if rounds > 1:
        pts = _clip_by([tuple(v) for v in rect.tolist()], i, keys, sites)
    return np.array(pts, float).reshape(-1, 2), keys


class _PairMap(Mapping):
    """``VoronoiDiagram.proxies`` (ring None) or ``.halfplanes``: the all-pairs construction's
    dict, with its keys in its order ((i, j), i < j, members of different groups only for
    proxies; then (i, WALL - k) of a lone group's walls for every i), each entry solved on first
    access (the construction solves only the pairs it needs). Pickles as a plain dict."""

    def __init__(self, sites: _Sites, ring: dict | None = None):
        self._sites, self._ring, self._proxies = sites, ring or {}, ring is None

    def __contains__(self, key) -> bool:
        try:
            i, j = (operator.index(k) for k in key)
        except (TypeError, ValueError):
            return False
        m, gid = len(self._sites.radii), self._sites.gid
        if not 0 <= i < m:
            return False
        if j < 0:
            return not self._proxies and (0, j) in self._ring
        return i < j < m and (not self._proxies or gid[i] != gid[j])

    def __getitem__(self, key):
        if key not in self:
            raise KeyError(key)
        i, j = (operator.index(k) for k in key)
        if j < 0:
            return self._ring[(0, j)]
        if self._proxies:
            return self._sites.closest(i, j)[1:]
        return self._sites.plane(i, j)

    def __iter__(self):
        m, gid = len(self._sites.radii), self._sites.gid
        for i in range(m):
            yield from ((i, j) for j in range(i + 1, m) if not self._proxies or gid[i] != gid[j])
        if not self._proxies:
            yield from ((i, k) for i in range(m) for _, k in self._ring)

    def __len__(self) -> int:
        m = len(self._sites.radii)
        same = sum(s * (s - 1) // 2 for s in np.bincount(self._sites.gid)) if self._proxies else 0
        return m * (m - 1) // 2 - same + (0 if self._proxies else m * len(self._ring))

    def __reduce__(self):
        return dict, (list(self.items()),)

    def __repr__(self) -> str:
        return f"<{'proxies' if self._proxies else 'halfplanes'} of {len(self)} pairs, {len(self._sites.solved)} solved>"


def build_voronoi(shapes, poses, workspace, backend, touch_tolerance: float = TOUCH_TOLERANCE,
                  native: bool | None = None) -> VoronoiDiagram:
    """Cells of the SQ-proxy Voronoi diagram of the groups of touching obstacles.

    shapes: list of 2D ``backend.Superquadric``; poses: matching 3x3 homogeneous poses;
    backend: ``sqam_tools.geometry`` (C++ kernels) or ``sqam_tools.reference`` (numpy). Obstacles whose
    closest-point distance is <= touch_tolerance [m] (overlapping ones included) are one group.

    Every member SQ has a cell (the workspace clipped by one half-plane per other member); the
    cell of a group is the union of its members' cells. Between members of different groups the
    half-plane is the proxy bisector HP_ij; between members of one group (no separating line in
    general) it is the line normal to their centre offset through the midpoint of their witness
    points: it splits the group's cell among its members, which decides whose proxy bisectors
    apply where. Its sides (``inner``) stay in the graph where they lie in free space (cells of
    non-concurrent bisectors leave slivers, and these sides keep the graph connected round
    them); the search drops their pieces inside the union or in the slot between two members.

    Cost: closest points are solved only for the pairs whose bounding discs are near (touch
    groups) and for the half-planes that the discs cannot prove redundant for a cell
    (:func:`_cell`), O(n log n) for scenes of bounded density; the diagram is the same as with
    all n (n - 1) / 2 pairs (docs/planner.md "Large scenes"). ``proxies`` and ``halfplanes``
    still answer for every pair, solving the others on first access.

    native: the discs, closest points, cells and labelled sides in C++ (``_core.VoronoiSites``,
    cpp/include/sqam/voronoi_cells.hpp: this module's construction, operation for operation);
    False: in Python (:class:`_Sites`, :func:`_cell`, :func:`_shared_edges`: its reference);
    None: C++ when the backend is ``sqam_tools.geometry``.
    """
    m = len(shapes)
    ws = np.asarray(workspace, dtype=float)
    slack = REDUNDANCY_SLACK * max(1.0, np.abs(ws).max())
    native = backend is geometry if native is None else bool(native)
    sites = _NativeSites(shapes, poses) if native else _Sites(shapes, poses, backend)
    groups = _components(m, sites.touching(touch_tolerance, slack))
    for g, members in enumerate(groups):
        sites.gid[members] = g
    ring = _wall_halfplanes(shapes, poses, ws) if len(groups) == 1 else {}
    walls = [(k, n, c) for (_, k), (n, c) in ring.items()]
    cells, edges, edge_cells = (_native_cells if native else _python_cells)(sites, ws, slack, walls)
    gid = sites.gid
    inner = (edge_cells[:, 1] >= 0) & (gid[edge_cells[:, 0]] == gid[np.maximum(edge_cells[:, 1], 0)])
    return VoronoiDiagram(ws, _PairMap(sites), _PairMap(sites, ring), cells, edges, edge_cells, groups, inner)


def _python_cells(sites: _Sites, ws, slack: float, walls: list) -> tuple:
    """(cells, edges, edge_cells) in Python: :func:`_cell` per SQ, a lone group's walls, and
    :func:`_shared_edges` (the reference of :func:`_native_cells`)."""
    rect = np.array([[ws[0], ws[2]], [ws[1], ws[2]], [ws[1], ws[3]], [ws[0], ws[3]]])
    cells, sides = [], []
    for i in range(len(sites.radii)):
        poly, keys = _cell(i, rect, sites, slack)
        for _, n, c in walls:
            poly = _clip(poly, n, c)
        cells.append(poly)
        sides.append([(j, *sites.plane(min(i, j), max(i, j))) for j in keys] + walls)
    return (cells, *_shared_edges(cells, sides, ws))


class _NativeSites:
    """:class:`_Sites`' interface over the C++ sites (``_core.VoronoiSites``): the same discs,
    closest points and half-planes, solved and cached in C++."""

    def __init__(self, shapes, poses):
        P = np.asarray([np.asarray(T, float) for T in poses], float).reshape(-1, 3, 3)
        self.core = _core.VoronoiSites([sq.core for sq in shapes], P)
        self.centres, self.radii = self.core.centres, self.core.radii
        self.gid = np.zeros(len(shapes), int)    # group of each SQ (sent to C++ before the cells)

    def closest(self, i: int, j: int):
        return self.core.closest(int(i), int(j))

    def plane(self, i: int, j: int):
        return self.core.plane(int(i), int(j))

    def touching(self, tol: float, slack: float) -> list:
        return [tuple(ij) for ij in self.core.touching(tol, slack).tolist()]

    @property
    def solved(self) -> dict:
        """(i, j) -> (distance, p_i, p_j) of every pair solved so far, in order."""
        ij, d, pi, pj = self.core.solved()
        return {(a, b): (dd, p, q) for (a, b), dd, p, q in zip(ij.tolist(), d.tolist(), pi, pj)}


def _native_cells(sites: _NativeSites, ws, slack: float, walls: list) -> tuple:
    """(cells, edges, edge_cells) from C++ (:func:`_python_cells`' construction)."""
    sites.core.set_groups(sites.gid)
    W = np.array([[n[0], n[1], c] for _, n, c in walls], float).reshape(-1, 3)
    out = sites.core.cells(ws, slack, W, np.array([k for k, _, _ in walls], int))
    cells = np.split(out["vertices"], np.cumsum(out["counts"])[:-1]) if len(out["counts"]) else []
    return cells, out["edges"], out["edge_cells"].astype(int)


def _shared_edges(cells, sides, ws, tol=1e-9):
    """Every cell side, labelled with the neighbouring cell (or -1 on the workspace border).

    sides[i]: the half-planes (other, n, c) of cell i in increasing other, a lone group's walls
    last (the all-pairs dict's order); the first holding both ends of a side names it. Any
    half-plane left out keeps >= slack / 2 from the cell (:meth:`_Sites.unproven`), far beyond tol.
    All cells at once: every vertex against its cell's half-planes (padded to the longest list)."""
    wscale = max(1.0, np.abs(ws).max())
    live = [i for i, poly in enumerate(cells) if len(poly)]
    if not live:
        return np.zeros((0, 2, 2)), np.zeros((0, 2), int)
    nv = np.array([len(cells[i]) for i in live])
    V = np.concatenate([np.asarray(cells[i], float).reshape(-1, 2) for i in live])
    cell = np.repeat(np.arange(len(live)), nv)              # (position in live of) each vertex's cell
    first_v = np.cumsum(nv) - nv
    nxt = np.arange(len(V)) + 1
    nxt[first_v + nv - 1] = first_v                          # the next vertex round its cell
    other = np.full(len(V), -1)
    ks = np.array([len(sides[i]) for i in live])
    if ks.max() > 0:
        flat = [sd for i in live for sd in sides[i]]
        N = np.array([n for _, n, _ in flat], float).reshape(-1, 2)
        C = np.array([c for _, _, c in flat], float)
        O = np.array([o for o, _, _ in flat])
        bound = tol * (np.maximum(np.linalg.norm(N, axis=1), 1e-300) * wscale)
        slots = np.arange(ks.max())
        valid = (slots < ks[:, None])[cell]                  # (vertex, slot): a half-plane of its cell
        h = np.where(valid, (np.cumsum(ks) - ks)[cell, None] + slots, 0)
        F = N[h, 0] * V[:, :1] + N[h, 1] * V[:, 1:]          # (vertex, slot)
        on = (np.abs(F - C[h]) <= bound[h]) & valid
        hit = on & on[nxt]
        first = np.argmax(hit, axis=1)
        at = np.arange(len(V))
        other = np.where(hit[at, first], O[h[at, first]], -1)
    Q = V[nxt]
    d = Q - V
    keep = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) >= 1e-12
    labels = np.c_[np.asarray(live)[cell[keep]], other[keep]].astype(int)
    return np.stack([V[keep], Q[keep]], axis=1), labels


def _graph(diagram: VoronoiDiagram, include_border: bool, tol=1e-7, native: bool = True):
    """Nodes (merged segment end points), undirected segments between them and, per segment,
    whether it lies on a side between two members of one group (``diagram.inner``).

    Cells built from pairwise proxy bisectors need not meet at common vertices (three
    bisectors are not concurrent in general), so a vertex of one cell can lie inside another
    cell's side: such T-junctions are split so the graph is connected through them.
    native: in C++ (``_core.voronoi_graph``); False: in numpy (its reference, the same graph).
    """
    inner = diagram.inner if diagram.inner is not None else np.zeros(len(diagram.edges), bool)
    keep = np.ones(len(diagram.edges), bool) if include_border else diagram.edge_cells[:, 1] != -1
    if native:
        P, S, flags = _core.voronoi_graph(np.asarray(diagram.edges, float).reshape(-1, 2, 2), inner, keep, tol)
        return list(P), list(zip(S[:, 0].tolist(), S[:, 1].tolist())), flags
    ends = np.asarray(diagram.edges, float).reshape(-1, 2, 2)[keep]
    of, nodes = _merge_points(ends.reshape(-1, 2), tol)
    u, v = of[0::2], of[1::2]
    ok = u != v
    P = np.array(nodes) if nodes else np.zeros((0, 2))
    return (nodes, *_undirected(*_split_at_nodes(P, np.c_[u[ok], v[ok]], np.asarray(inner, bool)[keep][ok], tol)))


def _undirected(segs, flags):
    """The distinct undirected segments (u < v, sorted; a list of int pairs) and, per segment,
    whether every copy of it was flagged (inner). segs: (n, 2) array or list of pairs."""
    S = segs if isinstance(segs, np.ndarray) else _seg_array(segs)
    if not len(S):
        return [], np.zeros(0, bool)
    lo, hi = np.minimum(S[:, 0], S[:, 1]), np.maximum(S[:, 0], S[:, 1])
    base = int(hi.max()) + 1
    uniq, inv = np.unique(lo * base + hi, return_inverse=True)
    unflagged = np.bincount(inv.ravel(), weights=~np.asarray(flags, bool), minlength=len(uniq)) > 0
    return list(zip((uniq // base).tolist(), (uniq % base).tolist())), ~unflagged


def _merge_points(X: np.ndarray, tol: float):
    """Points X in order, each merged into the first node within tol of it (a new node where
    there is none): (node of every point, node coordinates: the first point of each).

    The points within tol of each other (a k-d tree's pairs) form groups; where every group is a
    clique (all its points within tol of each other: the copies of one cell vertex), a group is
    one node, the first point in it, which is what merging point by point gives. Otherwise the
    point-by-point merge (a hash grid of cell size tol: a candidate is in one of the 3x3 cells)."""
    if len(X) == 0:
        return np.zeros(0, int), []
    pairs = cKDTree(X).query_pairs(2.0 * tol, output_type="ndarray")
    pairs = pairs[np.hypot(X[pairs[:, 0], 0] - X[pairs[:, 1], 0], X[pairs[:, 0], 1] - X[pairs[:, 1], 1]) <= tol]
    first, label = np.unique(_first_of_group(len(X), pairs), return_inverse=True)  # groups by their first point
    k = len(first)
    size = np.bincount(label, minlength=k)
    if np.all(np.bincount(label[pairs[:, 0]], minlength=k) == size * (size - 1) // 2):
        return label, list(X[first])
    nodes: list[np.ndarray] = []
    grid: dict = {}
    of = np.empty(len(X), int)
    for a, x in enumerate(X):
        cx, cy = int(np.floor(x[0] / tol)), int(np.floor(x[1] / tol))
        of[a] = next((kk for dx in (-1, 0, 1) for dy in (-1, 0, 1) for kk in grid.get((cx + dx, cy + dy), ())
                      if np.hypot(x[0] - nodes[kk][0], x[1] - nodes[kk][1]) <= tol), len(nodes))
        if of[a] == len(nodes):
            nodes.append(np.asarray(x, float).copy())
            grid.setdefault((cx, cy), []).append(len(nodes) - 1)
    return of, nodes


def _first_of_group(n: int, pairs) -> np.ndarray:
    """The smallest index in the connected component of every point 0..n-1 of the graph with
    the edges `pairs` (k, 2): the smallest label of the two ends spread along every edge, with
    pointer jumping, until no edge changes a label."""
    lab = np.arange(n)
    a, b = pairs[:, 0], pairs[:, 1]
    while len(a):
        m = np.minimum(lab[a], lab[b])
        new = lab.copy()
        np.minimum.at(new, a, m)
        np.minimum.at(new, b, m)
        new = new[new]
        if np.array_equal(new, lab):
            break
        lab = new
    return lab


#: up to this many (segment, node) pairs :func:`_split_at_nodes` tests them all (no k-d tree)
SPLIT_ALL_PAIRS = 1 << 15


def _split_at_nodes(P, S, flags, tol):
    """Split every segment (u, v) of S ((n, 2) node indices; flags: one per segment) at the nodes
    P lying inside it (within tol of it, strictly between its ends; one pass: splitting adds no
    nodes): (pieces (k, 2), their flags), segment after segment, along each. Such a node is
    within half the length + tol of the segment's midpoint: a k-d tree query finds the
    candidates (in increasing node order per segment), tested as before; on small graphs every
    (segment, node) pair is tested (in the same order: the same nodes pass, as those outside the
    query's ball fail the test)."""
    if not len(S):
        return np.zeros((0, 2), int), np.zeros(0, bool)
    pu, d = P[S[:, 0]], P[S[:, 1]] - P[S[:, 0]]
    if len(S) * len(P) <= SPLIT_ALL_PAIRS:
        seg, cand = np.divmod(np.arange(len(S) * len(P)), len(P))
    else:
        near = cKDTree(P).query_ball_point(pu + 0.5 * d, 0.5 * np.hypot(d[:, 0], d[:, 1]) + 2.0 * tol)
        seg = np.repeat(np.arange(len(S)), [len(c) for c in near])
        cand = np.fromiter(_flat.from_iterable(near), int, len(seg))
    w = P[cand] - pu[seg]
    L2 = d[seg, 0] * d[seg, 0] + d[seg, 1] * d[seg, 1]
    t = (w[:, 0] * d[seg, 0] + w[:, 1] * d[seg, 1]) / L2
    off = np.abs(w[:, 0] * d[seg, 1] - w[:, 1] * d[seg, 0]) / np.sqrt(L2)
    on = np.nonzero((t > 1e-9) & (t < 1 - 1e-9) & (off <= tol))[0]
    on = on[np.lexsort((t[on], seg[on]))]         # by segment, then along it
    # each segment's chain u, its inside nodes in order, v, chain after chain
    cnt = np.bincount(seg[on], minlength=len(S))
    L = cnt + 2
    first = np.cumsum(L) - L
    chain = np.empty(int(L.sum()), int)
    chain[first], chain[first + L - 1] = S[:, 0], S[:, 1]
    e = seg[on]
    chain[first[e] + 1 + np.arange(len(on)) - (np.cumsum(cnt) - cnt)[e]] = cand[on]
    starts = np.ones(len(chain), bool)
    starts[first + L - 1] = False                 # a piece starts anywhere but at a chain's end
    k = np.nonzero(starts)[0]
    return np.c_[chain[k], chain[k + 1]], np.repeat(np.asarray(flags, bool), L - 1)


def _edge_feet(nodes, segs, x, reach: float, allowed=None) -> np.ndarray:
    """The closest point of x on every graph segment (the unsplit Voronoi edges; `allowed`: a
    mask) within `reach` [m] of x: (k, 2), nearest first."""
    if not segs or reach <= 0.0:
        return np.zeros((0, 2))
    S = _seg_array(segs)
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
            extra=None, N=None, S=None, log: dict | None = None):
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
    the segments would decide). Returns the node index of x. N: ``np.array(nodes)``, S: the
    (k, 2) array of `segs`, when the caller has them. log (a dict): gets ``removed``, the sorted
    indices of the segments taken out; the others stay in order, the new ones follow them
    (:func:`_joined`)."""
    if not segs:
        raise ValueError("the Voronoi graph has no edges")
    if S is None or len(S) != len(segs):
        S = _seg_array(segs)
    if N is None or len(N) != len(nodes):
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
    taken = set(near.tolist())
    for kk in _holders(p, d, feet, extra):
        if kk >= 0 and kk not in taken:
            via.append(kk)
            taken.add(kk)
    free_k = free is not None and free(x, feet[k])
    if free is None or (len(near) == 1 and not via and free_k):
        foot = feet[k]
        if log is not None:
            log["removed"] = [k]
        u, v = segs.pop(k)
        f = len(nodes)
        nodes.append(foot)
        segs += [(u, f), (f, v)]
        xi = len(nodes)
        nodes.append(np.asarray(x, float))
        segs.append((f, xi))
        return xi
    # free connectors: to the segments (allowed ones) as near as the nearest one, or, when
    # its connector is blocked, to the k_alt nearest of any segment
    cands = _first_free(free, x, feet, near if free_k else np.argsort(dist_all), k_alt)
    rest = [kk for kk in via if kk not in cands]
    cands += _first_free(free, x, feet, rest, len(rest))
    if not cands:
        raise ValueError(f"no collision-free straight connection from {np.round(x, 3).tolist()} to the Voronoi graph")
    xi = len(nodes)
    x = np.asarray(x, float)
    nodes.append(x)
    out, at = [], 0
    if log is not None:
        log["removed"] = sorted(set(cands))
    for kk in sorted(set(cands)):  # segs without the joined ones, in order
        out += segs[at:kk]
        at = kk + 1
    out += segs[at:]
    # each connector x -> foot split into pieces <= `piece` (:func:`_chain`'s nodes, computed at once)
    ends = feet[cands]
    n, inter = _chain_points(x, ends, piece)
    at = 0
    for kk, foot, nk in zip(cands, ends, n.tolist()):
        u, v = segs[kk]
        f = len(nodes)
        nodes.append(foot)
        out += [(u, f), (f, v)]
        nodes.extend(inter[at:at + nk - 1])
        at += nk - 1
        chain = [xi, *range(f + 1, f + nk), f]
        out += list(zip(chain[:-1], chain[1:]))
    segs[:] = out
    return xi


def _holders(p, d, feet, extra, box: float = 1e-6) -> list:
    """For every point f of `extra` (in order): the first segment (p, p + d) that holds f, within
    1e-7 (``np.linalg.norm(p + clip(((f - p) . d) / max(d . d, 1e-300), 0, 1) d - f)``), and on
    which x's foot (`feet`) is f, within 1e-6; -1 if there is none. That test runs on the
    (point, segment) pairs whose segment's bounding box, grown by `box` (far above the 1e-7),
    holds the point: the others are farther than 1e-7 from the segment."""
    E = np.zeros((0, 2)) if extra is None else np.asarray(extra, float).reshape(-1, 2)
    out = [-1] * len(E)
    if not (len(E) and len(p)):
        return out
    q = p + d
    lo, hi = np.minimum(p, q) - box, np.maximum(p, q) + box
    # the segments whose grown box meets the points' bounding box (in order), then the (point,
    # segment) pairs in the grown boxes among them, by point, then by segment
    cand = np.nonzero((hi[:, 0] >= E[:, 0].min()) & (lo[:, 0] <= E[:, 0].max())
                      & (hi[:, 1] >= E[:, 1].min()) & (lo[:, 1] <= E[:, 1].max()))[0]
    lo, hi = lo[cand], hi[cand]
    ex, ey = E[:, :1], E[:, 1:]
    r, kk = np.nonzero((ex >= lo[:, 0]) & (ex <= hi[:, 0]) & (ey >= lo[:, 1]) & (ey <= hi[:, 1]))
    kk = cand[kk]
    if not len(r):
        return out
    f, pk, dk = E[r], p[kk], d[kk]
    t = np.clip(np.einsum("ka,ka->k", f - pk, dk) / np.maximum(np.einsum("ka,ka->k", dk, dk), 1e-300), 0.0, 1.0)
    ok = (np.linalg.norm(pk + t[:, None] * dk - f, axis=1) <= 1e-7) & (np.linalg.norm(feet[kk] - f, axis=1) <= 1e-6)
    for ri, ki in zip(r[ok][::-1].tolist(), kk[ok][::-1].tolist()):  # the first segment of each point wins
        out[ri] = ki
    return out


def _joined(S, segs, log, P, ws, border):
    """(S', border', k): the (k, 2) array of `segs` after an :func:`_attach` (its `log`) on the
    segments S, and their border mask (:func:`_on_border`), from S and its mask `border`: the
    kept rows in order, then the new segments (the last len(segs) - k), the only ones computed."""
    rem = log["removed"]
    k = len(S) - len(rem)
    new = _seg_array(segs[k:])
    return (np.concatenate([np.delete(S, rem, axis=0), new]),
            np.concatenate([np.delete(border, rem), _on_border(P, new[:, 0], new[:, 1], ws)]), k)


def _chain_points(x, ends, piece: float):
    """(n, interior points): the straight segments x -> ends[i] split into n[i] pieces <= `piece`,
    and their n[i] - 1 interior points, segment after segment (:func:`_chain`'s arithmetic)."""
    D = ends - x
    n = np.maximum(1, np.ceil(np.linalg.norm(D, axis=1) / piece).astype(int))
    rep = np.repeat(np.arange(len(n)), n - 1)
    j = np.arange(len(rep)) - np.repeat(np.cumsum(n - 1) - (n - 1), n - 1) + 1   # 1 .. n[i] - 1
    return n, x + (j / n[rep])[:, None] * D[rep]


def _first_free(free, x, feet, pool, limit: int) -> list:
    """The first `limit` segments of `pool` (in order) whose connector x -> feet[kk] is free:
    free(x, foot) per connector, or free.many(x, feet) (one bool a connector) on batches of
    `limit`, 2 `limit`, 4 `limit`, ... when the check has it (the same answer, fewer calls)."""
    out = []
    if limit <= 0:
        return out
    many = getattr(free, "many", None)
    pool = [int(kk) for kk in pool]
    a, step = 0, (limit if many is not None else 1)
    while a < len(pool):
        idx = pool[a:a + step]
        ok = many(x, feet[idx]) if many is not None else [free(x, feet[kk]) for kk in idx]
        for kk, fr in zip(idx, ok):
            if fr:
                out.append(kk)
                if len(out) == limit:
                    return out
        a += len(idx)
        if many is not None:
            step *= 2  # a long blocked stretch (a goal behind a wall): fewer, larger batches
    return out


def _split(nodes, segs, piece, flags=None):
    """Subdivide every segment into pieces no longer than `piece` (new interior nodes); with
    `flags` (one per segment) also returns the flag of every piece."""
    if not segs:
        return (segs, np.zeros(0, bool)) if flags is not None else segs
    S = _seg_array(segs)
    N = np.asarray(nodes)
    p, q = N[S[:, 0]], N[S[:, 1]]
    k = np.maximum(1, np.ceil(np.linalg.norm(q - p, axis=1) / piece).astype(int))
    # interior points j / k_e of every segment e, segment after segment (new nodes from len(nodes) on)
    e = np.repeat(np.arange(len(S)), k - 1)
    first = np.cumsum(k) - k                                # each segment's first piece
    j = np.arange(len(e)) - np.repeat(np.cumsum(k - 1) - (k - 1), k - 1) + 1
    ids = len(nodes) + np.arange(len(e))
    a, b = np.empty(int(k.sum()), int), np.empty(int(k.sum()), int)
    a[first], b[first + k - 1] = S[:, 0], S[:, 1]
    a[first[e] + j], b[first[e] + j - 1] = ids, ids
    if len(e):
        nodes.extend(p[e] + (j / k[e])[:, None] * (q[e] - p[e]))
    out = list(zip(a.tolist(), b.tolist()))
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
    #: inside(points) -> bool per point: exactly ``clearance(points) < 0`` (inside an obstacle),
    #: cheaper (no distances); None: from `clearance` (the connector checks use it)
    inside: object = None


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
    (cost.clearance < 0 there; ``cost.inside``, when the cost has it, answers that alone).
    ``free.many(x, feet)``: the same for several connectors in one call."""
    def points(x, foot):
        n = max(2, int(np.ceil(np.linalg.norm(foot - x) / step)) + 1)
        return x + np.linspace(0.0, 1.0, n)[:, None] * (foot - x)

    def blocked(pts):
        if cost.inside is not None:
            return np.asarray(cost.inside(pts), bool)
        return np.asarray(cost.clearance(pts)) < 0.0

    def free(x, foot):
        return not bool(np.any(blocked(points(x, foot))))

    def many(x, feet):
        """free(x, f) for every f of feet (k, 2): the same points (linspace's arithmetic), one call."""
        feet = np.asarray(feet, float).reshape(-1, 2)
        if not len(feet):
            return []
        # the rows' norms are those of np.linalg.norm(f - x) bit for bit (both sqrt of x0^2 + x1^2)
        n = np.maximum(2, np.ceil(np.linalg.norm(feet - x, axis=1) / step).astype(int) + 1)
        first = np.r_[0, np.cumsum(n)[:-1]]
        k = np.arange(n.sum()) - np.repeat(first, n)
        t = k * np.repeat(1.0 / (n - 1), n)  # np.linspace(0, 1, n): arange(n) * (1 / (n - 1)), ends at 1
        t[first + n - 1] = 1.0
        hit = blocked(x + t[:, None] * np.repeat(feet - x, n, axis=0))
        return [not h for h in np.logical_or.reduceat(hit, first).tolist()]

    free.many = many
    return free


def _search_graph(diagram: VoronoiDiagram, piece: float) -> tuple:
    """(nodes, pieces, their inner flags, interior mask, unsplit edges, node array, inner
    pieces): :class:`PathSearch`'s graph of a diagram (workspace border included) before any
    attachment. The pieces are the segments split into pieces <= `piece`; interior: a piece
    that start and goal may join (not on the border, not inner); unsplit edges: (nodes,
    segments, Voronoi edge mask), the edges near start and goal are looked up on
    (:func:`_edge_feet`); node array: ``np.array(nodes)``; inner pieces: the set of the inner
    ones; then the pieces as an (k, 2) array, the sorted :func:`_piece_keys` of the inner
    ones and the pieces' border mask. Shared read-only: the searches copy the node and piece lists before attaching."""
    nodes, segs, inner = _graph(diagram, True)
    segs = list(segs)
    if not segs:
        raise ValueError("no path: start and goal are not connected in the Voronoi graph")
    ws = diagram.workspace
    P0 = np.array(nodes)
    su, sv = _seg_array(segs).T
    edge_ok = ~_on_border(P0, su, sv, ws) & ~inner
    edges = (P0, list(segs), edge_ok)  # the unsplit Voronoi edges (the goal's `extra`)
    segs, inner = _split(nodes, segs, piece, inner)
    S = _seg_array(segs)
    P = np.array(nodes)
    # start and goal join Voronoi edges: not the border, not a side between two members
    border = _on_border(P, S[:, 0], S[:, 1], ws)
    interior = ~border & ~inner
    return (nodes, segs, inner, interior, edges, P, frozenset(_compress(segs, inner.tolist())), S,
            np.sort(_piece_keys(S[inner])), border)


def _piece_keys(S) -> np.ndarray:
    """One integer per piece (u, v) of S (k, 2), in its orientation: u 2^32 + v."""
    return (np.asarray(S, np.int64)[:, 0] << 32) + np.asarray(S, np.int64)[:, 1]


def _grown(nodes, P) -> np.ndarray:
    """``np.array(nodes)`` from P, the array of its first len(P) nodes (nodes only grow)."""
    if len(nodes) == len(P):
        return P
    return np.concatenate([P, np.array(nodes[len(P):], float).reshape(-1, 2)])


class PathSearch:
    """Body-aware shortest paths (:func:`shortest_path` with a cost) from one start on one diagram
    to any number of goals: the graph, its pieces, the start's attachment and the clearance of
    every piece are made once, each goal adds its own attachment and the two Dijkstra searches.
    ``PathSearch(d, start, cost).to(goal)`` is ``shortest_path(d, start, goal, cost)`` (the same
    operations on the same numbers). Raises ValueError as shortest_path does (no edges, no free
    connector from the start).

    graphs: a dict shared by the searches on one diagram (plan()'s route attempts): the graph and
    its pieces, which depend on the diagram and ``cost.piece`` only, are made once
    (:func:`_search_graph`) and kept there by piece length."""

    def __init__(self, diagram: VoronoiDiagram, start, cost: PathCost, graphs: dict | None = None):
        self.diagram, self.cost = diagram, cost
        self.start = np.asarray(start, float)
        if not diagram.groups:  # no obstacle: the straight segment
            return
        ws = diagram.workspace
        g = None if graphs is None else graphs.get(cost.piece)
        if g is None:
            g = _search_graph(diagram, cost.piece)
            if graphs is not None:
                graphs[cost.piece] = g
        nodes, segs, _, interior, self._edges, P, _, S0, inner_keys, border0 = list(g[0]), list(g[1]), *g[2:]
        P0, segs0, edge_ok = self._edges
        extra_s = _edge_feet(P0, segs0, self.start, cost.attach_reach, edge_ok)
        self.free = _connector_check(cost)
        log = {}
        self.s = _attach(nodes, segs, self.start, interior if interior.any() else None, self.free, cost.piece,
                         extra=extra_s, N=P, S=S0, log=log)
        P = _grown(nodes, P)
        # the array and masks of the new list (a one-segment join pops that segment from the middle
        # of it; the new pieces hold a new node, so no key of theirs is an inner piece's)
        S, border, _ = _joined(S0, segs, log, P, ws, border0)
        key = _piece_keys(S)
        at = np.minimum(np.searchsorted(inner_keys, key), max(len(inner_keys) - 1, 0))
        was_inner = inner_keys[at] == key if len(inner_keys) else np.zeros(len(S), bool)
        interior = ~border & ~was_inner
        self.nodes, self.segs, self.interior, self._P, self._S, self._border = nodes, segs, interior, P, S, border
        # every piece's clearance (midpoint: its two nodes); a goal's search keeps those of the
        # pieces its attachment keeps
        self._clear = np.asarray(cost.clearance(0.5 * (P[S[:, 0]] + P[S[:, 1]])))

    def _clearance(self, P, S, log, k):
        """cost.clearance at the midpoints of S, the pieces after the goal's attachment (`log`, the
        first k kept from the start graph's, in order): the kept ones' from the start graph's."""
        new = S[k:]
        fresh = np.asarray(self.cost.clearance(0.5 * (P[new[:, 0]] + P[new[:, 1]])))
        return np.concatenate([np.delete(self._clear, log["removed"]), fresh])

    def to(self, goal) -> GlobalPath:
        goal = np.asarray(goal, float)
        d, cost = self.diagram, self.cost
        if not d.groups:
            return GlobalPath(np.array([self.start, goal]), float(np.linalg.norm(goal - self.start)), d, False)
        P0, segs0, edge_ok = self._edges
        extra_g = _edge_feet(P0, segs0, goal, cost.attach_reach, edge_ok)
        nodes, segs, s, log = list(self.nodes), list(self.segs), self.s, {}
        g = _attach(nodes, segs, goal, self.interior if self.interior.any() else None, self.free, cost.piece,
                    extra=extra_g, N=self._P, S=self._S, log=log)
        if len(d.groups or ()) == 1:  # lone site: the straight segment is a candidate too
            _chain(nodes, segs, s, g, cost.piece)
        n = len(nodes)
        P = _grown(nodes, self._P)
        S, border, k = _joined(self._S, segs, log, P, d.workspace, self._border)
        u, v = np.r_[S[:, 0], S[:, 1]], np.r_[S[:, 1], S[:, 0]]
        w = np.linalg.norm(P[u] - P[v], axis=1) + 1e-12  # zero-length edges must still exist
        G0 = coo_matrix((w, (u, v)), shape=(n, n)).tocsr()
        # the goal's graph distances only up to the arm zone (the one test below: scipy's limit
        # keeps every distance <= it, the same values, and leaves the others inf, > it as they were)
        dg = dijkstra(G0, directed=True, indices=g, limit=cost.arm_zone if cost.arm_zone >= 0.0 else 0.0)
        clear = self._clearance(P, S, log, k)
        clear = np.r_[clear, clear]
        blocked = (clear < cost.min_clearance) & (np.minimum(dg[u], dg[v]) > cost.arm_zone)
        w = w * np.where(blocked, cost.penalty, 1.0) * np.where(np.r_[border, border], cost.border_factor, 1.0)
        # pieces inside an obstacle (a bisector crossing a member of a concave union) or in a
        # slot narrower than the touch tolerance (between two members of one group) are dropped
        inside = clear < 0.5 * TOUCH_TOLERANCE
        u, v, w = u[~inside], v[~inside], w[~inside]
        path = _dijkstra_path(P, u, v, w, s, g, d, True)
        if path is None:
            raise ValueError("no path: start and goal are not connected in the Voronoi graph")
        return path


def _dijkstra_path(P, u, v, w, s: int, g: int, diagram, used_border: bool):
    """The shortest path s -> g on the directed edges (u, v, w) over nodes P; None if there is none."""
    n = len(P)
    G = coo_matrix((w, (u, v)), shape=(n, n)).tocsr()
    dist, pred = dijkstra(G, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return None
    path = [g]
    while path[-1] != s:
        path.append(pred[path[-1]])
    pts = P[path[::-1]]
    # drop repeated points (zero-length joins)
    keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9]
    pts = pts[keep]
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return GlobalPath(pts, length, diagram, used_border)


def shortest_path(diagram: VoronoiDiagram, start, goal, cost: PathCost | None = None,
                  graphs: dict | None = None) -> GlobalPath:
    """Shortest path on the cell-boundary graph from start to goal.

    With ``cost`` (:class:`PathCost`), segments are first split into pieces no longer than
    ``cost.piece`` [m], the workspace-border segments are part of the graph, start and goal are
    attached to their nearest Voronoi (non-border) segment, and the weights are body-aware
    (:class:`PathSearch`, which also serves several goals from one start; `graphs`: its cache
    of the graph, shared by searches on one diagram).
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    if not diagram.groups:  # no obstacle: the straight segment
        pts = np.array([start, goal])
        return GlobalPath(pts, float(np.linalg.norm(goal - start)), diagram, False)
    if cost is not None:
        return PathSearch(diagram, start, cost, graphs).to(goal)
    for include_border in (False, True):
        nodes, segs, _ = _graph(diagram, include_border)
        segs = list(segs)
        if not segs:
            continue
        s = _attach(nodes, segs, start)
        g = _attach(nodes, segs, goal)
        P = np.array(nodes)
        u = np.array([a for a, b in segs] + [b for a, b in segs])
        v = np.array([b for a, b in segs] + [a for a, b in segs])
        w = np.linalg.norm(P[u] - P[v], axis=1) + 1e-12  # zero-length edges must still exist
        path = _dijkstra_path(P, u, v, w, s, g, diagram, include_border)
        if path is not None:
            return path
    raise ValueError("no path: start and goal are not connected in the Voronoi graph")
