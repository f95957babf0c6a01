"""Issue 21 (large scenes): ``build_voronoi`` solves closest points only for the pairs whose
bounding discs are near and for the half-planes the discs cannot prove redundant for a cell
(docs/planner.md "Large scenes"), and must give the same diagram as the construction from all
n (n - 1) / 2 pairs (``voronoi_all_pairs.py``, the code as it was): the same groups, cells (the
same vertices to 1e-9; the start of a cell's vertex list may differ, it depends on which clips
came first), sides with the same neighbours and inner flags, the same graph and shortest paths,
and ``proxies`` / ``halfplanes`` that still answer for every pair. Counts, never timings, are
checked here (benchmarks/bench_voronoi.py times it).
"""
from __future__ import annotations

import pickle

import numpy as np
import pytest
from voronoi_all_pairs import build_voronoi_all_pairs, clip_loop, graph_all_pairs

from sqam_tools import geometry, metrics
from sqam_tools.planner import voronoi
from sqam_tools.planner.voronoi import TOUCH_TOLERANCE, _disc_radius, _graph, build_voronoi, shortest_path

#: a direction no cell side of these scenes is perpendicular to: it orders vertices and sides
_D = np.array([0.8123, 0.5832])


def _eps(rng):
    """An exponent in [0.1, 2.0], at an end of the range with probability 0.3."""
    u = rng.random()
    return 0.1 if u < 0.15 else 2.0 if u < 0.3 else float(rng.uniform(0.1, 2.0))


def _ws(half):
    return [-half, half, -half, half]


def _field(rng, n):
    """Random sizes, exponents, yaws and positions at a density where some overlap (unions)."""
    half = 0.8 * np.sqrt(n) + 0.5
    shapes = [geometry.Superquadric(rng.uniform(0.03, 0.45, 2), [_eps(rng)]) for _ in range(n)]
    poses = [geometry.pose2(*rng.uniform(-half + 0.3, half - 0.3, 2), rng.uniform(-np.pi, np.pi)) for _ in range(n)]
    return shapes, poses, _ws(half + 0.4 * rng.random())


def _unions(rng, n):
    """Clusters of overlapping boxes and of circles 4 mm (touching) or 2 cm (apart) from each other."""
    shapes, poses = [], []
    half = 1.0 * np.sqrt(n) + 1.0
    while len(shapes) < n:
        c = rng.uniform(-half + 1.0, half - 1.0, 2)
        if rng.random() < 0.5:   # overlapping SQs round c
            for _ in range(min(n - len(shapes), int(rng.integers(2, 5)))):
                shapes.append(geometry.Superquadric(rng.uniform(0.05, 0.3, 2), [_eps(rng)]))
                poses.append(geometry.pose2(*(c + rng.uniform(-0.25, 0.25, 2)), rng.uniform(-np.pi, np.pi)))
        else:                    # a chain of circles
            r0, th = float(rng.uniform(0.05, 0.2)), rng.uniform(0, 2 * np.pi)
            for _ in range(min(n - len(shapes), int(rng.integers(2, 5)))):
                shapes.append(geometry.Superquadric([r0, r0], [1.0]))
                poses.append(geometry.pose2(*c, 0.0))
                r1 = float(rng.uniform(0.05, 0.2))
                gap = 0.4 * TOUCH_TOLERANCE if rng.random() < 0.6 else 2.0 * TOUCH_TOLERANCE
                th += rng.uniform(-1.0, 1.0)
                c = c + (r0 + r1 + gap) * np.array([np.cos(th), np.sin(th)])
                r0 = r1
    return shapes, poses, _ws(half + 1.0)


def _lattice(rng, n):
    """Identical SQs on a square or hexagonal lattice, row by row: bisectors meet 3 or 4 at a point."""
    cols = max(1, int(round(np.sqrt(n))))
    a, eps, yaw = rng.uniform(0.08, 0.25, 2), _eps(rng), float(rng.choice([0.0, rng.uniform(0, np.pi)]))
    hexa, pitch = bool(rng.random() < 0.5), 1.0
    pts = [((k % cols) + (0.5 * ((k // cols) % 2) if hexa else 0.0), (k // cols) * (np.sqrt(0.75) if hexa else 1.0))
           for k in range(n)]
    pts = pitch * (np.array(pts) - np.mean(pts, axis=0))
    half = float(np.abs(pts).max()) + 1.0
    shapes = [geometry.Superquadric(a, [eps]) for _ in range(n)]
    return shapes, [geometry.pose2(x, y, yaw) for x, y in pts], _ws(half)


def _one_group(rng, n):
    """A row of overlapping boxes: one group, whose cells the workspace sides cut (the wall ring)."""
    shapes = [geometry.Superquadric([0.2, float(rng.uniform(0.05, 0.3))], [_eps(rng)]) for _ in range(n)]
    poses = [geometry.pose2(0.3 * k - 0.15 * n, float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.2, 0.2)))
             for k in range(n)]
    return shapes, poses, _ws(0.15 * n + 1.5)


KINDS = {"field": _field, "unions": _unions, "lattice": _lattice, "one_group": _one_group}
CASES = ([("field", s) for s in range(14)] + [("unions", s) for s in range(8)] + [("lattice", s) for s in range(8)]
         + [("one_group", s) for s in range(3)] + [("one", 0), ("two", 0), ("two", 1)])


def _scene(kind, seed):
    rng = np.random.default_rng(2100 + 97 * seed + len(kind))
    if kind in ("one", "two"):
        return _field(rng, 1 if kind == "one" else 2)
    n = int(rng.integers(2, 61)) if kind != "one_group" else int(rng.integers(2, 9))
    if kind == "lattice":
        n = int(rng.choice([4, 9, 16, 25, 36, 49]))
    return KINDS[kind](rng, n)


def _cell_sides(d, i, tol=1e-9):
    """Cell i's sides (p, q, neighbour, inner) longer than tol, ordered along _D."""
    k = np.nonzero((d.edge_cells[:, 0] == i) & (np.linalg.norm(d.edges[:, 1] - d.edges[:, 0], axis=1) > tol))[0]
    k = k[np.argsort(d.edges[k, 0] @ _D)]
    return d.edges[k], d.edge_cells[k, 1], d.inner[k]


def _canon(poly, tol=1e-9):
    """A cell's vertices, each within tol of the one before dropped (several bisectors through one
    point leave such pairs, depending on round-off), from the one lowest along _D (the list's
    start depends on the clip order)."""
    if len(poly) == 0:
        return poly
    poly = poly[np.r_[True, np.linalg.norm(np.diff(poly, axis=0), axis=1) > tol]]
    if len(poly) > 1 and np.linalg.norm(poly[-1] - poly[0]) <= tol:
        poly = poly[:-1]
    return np.roll(poly, -int(np.argmin(poly @ _D)), axis=0)


def _differences(ref, new, tol=1e-9) -> list[str]:
    """What differs between two diagrams of one scene (empty: the same)."""
    out = []
    if ref.groups != new.groups:
        out.append(f"groups {ref.groups} != {new.groups}")
    if len(ref.cells) != len(new.cells):
        return out + [f"{len(ref.cells)} / {len(new.cells)} cells"]
    for i, (a, b) in enumerate(zip(ref.cells, new.cells)):
        a, b = _canon(a, tol), _canon(b, tol)
        if a.shape != b.shape or (len(a) and np.abs(a - b).max() > tol):
            out.append(f"cell {i}: {len(a)} / {len(b)} vertices")
            continue
        (ea, na, ia), (eb, nb, ib) = _cell_sides(ref, i), _cell_sides(new, i)
        if ea.shape != eb.shape or (len(ea) and np.abs(ea - eb).max() > tol):
            out.append(f"cell {i}: sides differ")
        elif not (np.array_equal(na, nb) and np.array_equal(ia, ib)):
            out.append(f"cell {i}: neighbours {na.tolist()} / {nb.tolist()}, inner {ia.tolist()} / {ib.tolist()}")
    return out


@pytest.fixture(scope="module")
def diagrams():
    """(scene, all-pairs diagram, new diagram) per case, built once."""
    out = {}
    for kind, seed in CASES:
        shapes, poses, ws = _scene(kind, seed)
        out[(kind, seed)] = ((shapes, poses, ws), build_voronoi_all_pairs(shapes, poses, ws, geometry),
                             build_voronoi(shapes, poses, ws, geometry))
    return out


@pytest.mark.parametrize("case", CASES, ids=[f"{k}-{s}" for k, s in CASES])
def test_same_diagram_as_all_pairs(diagrams, case):
    (shapes, _, _), ref, new = diagrams[case]
    assert not _differences(ref, new), (case, len(shapes), _differences(ref, new)[:5])
    assert np.array_equal(new.inner, new.inner.astype(bool))


def test_the_cases_cover_what_they_claim(diagrams):
    """Sizes 2 to 60, unions (groups of several members, penetrating pairs among them), a lone
    group (its wall ring), lattices, and cells that needed more than their 8 nearest centres."""
    sizes = [len(ref.cells) for _, ref, _ in diagrams.values()]
    assert {1, 2} <= set(sizes) and max(sizes) >= 55
    assert sum(any(len(g) > 1 for g in ref.groups) for _, ref, _ in diagrams.values()) >= 10
    assert any(len(ref.groups) == 1 and len(ref.cells) > 1 for _, ref, _ in diagrams.values())
    assert any((ref.edge_cells[:, 1] <= voronoi.WALL).any() for _, ref, _ in diagrams.values())
    far = 0
    for (shapes, poses, _), ref, _ in diagrams.values():
        C = np.array([np.asarray(T)[:2, 2] for T in poses])
        for i, j in ref.edge_cells[ref.edge_cells[:, 1] >= 0]:
            far += int(np.sum(np.linalg.norm(C - C[i], axis=1) < np.linalg.norm(C[j] - C[i]))) > 8
    assert far > 0


def test_a_missing_half_plane_is_caught(diagrams, monkeypatch):
    """The comparison can fail: the same construction (its Python form: the C++ one is compared with
    it in test_voronoi_native.py) with one needed neighbour dropped from one cell differs from the
    all-pairs diagram."""
    (shapes, poses, ws), ref, _ = diagrams[("field", 3)]
    i0, j0 = (int(v) for v in ref.edge_cells[np.nonzero(ref.edge_cells[:, 1] >= 0)[0][0]])
    cell = voronoi._cell

    def dropped(i, rect, sites, slack, **kw):
        poly, keys = cell(i, rect, sites, slack, **kw)
        if i != i0:
            return poly, keys
        keys = [j for j in keys if j != j0]
        poly = rect.copy()
        for j in keys:
            n, c = sites.plane(min(i, j), max(i, j))
            poly = voronoi._clip(poly, n, c) if i < j else voronoi._clip(poly, -n, -c)
        return poly, keys

    monkeypatch.setattr(voronoi, "_cell", dropped)
    assert _differences(ref, build_voronoi(shapes, poses, ws, geometry, native=False))


@pytest.mark.parametrize("case", CASES[::3], ids=[f"{k}-{s}" for k, s in CASES[::3]])
def test_same_graph_and_paths(diagrams, case):
    """The graph (T-junctions split through a k-d tree) is the all-pairs split's, node for node,
    and the shortest path between two free points has the same length on both diagrams."""
    (_, _, ws), ref, new = diagrams[case]
    for include_border in (False, True):
        a, b = _graph(new, include_border), graph_all_pairs(new, include_border)
        assert np.array_equal(np.array(a[0]), np.array(b[0])) and a[1] == b[1] and np.array_equal(a[2], b[2])
    rng = np.random.default_rng(5)
    start, goal = rng.uniform(ws[0], ws[1], 2), rng.uniform(ws[2], ws[3], 2)
    la, lb = shortest_path(ref, start, goal).length, shortest_path(new, start, goal).length
    assert abs(la - lb) <= 1e-9 * (1.0 + la)


@pytest.mark.parametrize("case", [("unions", 1), ("one_group", 0), ("field", 4)])
def test_proxies_and_halfplanes_answer_for_every_pair(diagrams, case):
    """Keys in the all-pairs dicts' order, the same values (solved on access), pickled as dicts."""
    _, ref, new = diagrams[case]
    for a, b in ((ref.proxies, new.proxies), (ref.halfplanes, new.halfplanes)):
        assert list(a) == list(b) and len(a) == len(b)
        for key, val in a.items():
            assert key in b and all(np.array_equal(x, y) for x, y in zip(val, b[key]))
        assert (-1, 0) not in b and (1, 0) not in b and (0, len(new.cells)) not in b and "x" not in b
        with pytest.raises(KeyError):
            b[(1, 0)]
        c = pickle.loads(pickle.dumps(b))
        assert type(c) is dict and list(c) == list(a)


def test_every_solved_point_is_in_its_disc(diagrams):
    """The redundancy proof's premise: every closest or witness point the kernels returned lies in
    its SQ's bounding disc, and so does every boundary point of SQs over the exponent range."""
    worst = -np.inf
    for (shapes, poses, _), _, new in diagrams.values():
        sites = new.halfplanes._sites
        for (i, j), (_, pi, pj) in sites.solved.items():
            for k, p in ((i, pi), (j, pj)):
                worst = max(worst, np.linalg.norm(p - sites.centres[k]) - sites.radii[k])
    assert worst <= 0.0
    rng = np.random.default_rng(0)
    for eps in np.r_[0.1, 0.15, 0.5, 0.99, 1.0, 1.5, 2.0, rng.uniform(0.1, 2.0, 20)]:
        a = rng.uniform(0.01, 1.0, 2)
        T = geometry.pose2(*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi))
        pts = metrics.boundary([*a, eps], 512) @ T[:2, :2].T + T[:2, 2]
        r = _disc_radius(geometry.Superquadric(a, [eps]), T)
        assert np.linalg.norm(pts - T[:2, 2], axis=1).max() <= r


def test_solves_grow_linearly():
    """Closest points solved per SQ stay bounded as a constant-density field grows (the all-pairs
    construction solved (n - 1) / 2 per SQ)."""
    per = []
    for n in (25, 100, 400):
        rng = np.random.default_rng(n)
        half = 0.5 * np.sqrt(n)
        shapes = [geometry.Superquadric([0.15, 0.15], [_eps(rng)]) for _ in range(n)]
        poses = [geometry.pose2(*rng.uniform(-half, half, 2), rng.uniform(-np.pi, np.pi)) for _ in range(n)]
        d = build_voronoi(shapes, poses, _ws(half + 0.5), geometry)
        per.append(len(d.halfplanes._sites.solved) / n)
    assert max(per) <= 12.0 and per[-1] <= 1.5 * per[0], per


def test_vectorized_clip_gives_the_loops_bits():
    """_clip (vectorized) returns what the vertex-by-vertex loop returned, to the bit: random
    convex polygons, repeated vertices, lines through a vertex, empty results."""
    rng = np.random.default_rng(3)
    for _ in range(3000):
        k = int(rng.integers(0, 10))
        th = np.sort(rng.uniform(0, 2 * np.pi, k))
        P = np.c_[np.cos(th), np.sin(th)] * rng.uniform(0.1, 10) + rng.normal(size=2)
        if rng.random() < 0.2:
            P = np.repeat(P, 2, axis=0)
        n = rng.normal(size=2)
        c = float(n @ P[0]) if k and rng.random() < 0.2 else float(rng.normal() * 3)
        a, b = clip_loop(P, n, c), voronoi._clip(P, n, c)
        assert a.shape == b.shape and np.array_equal(a, b)


@pytest.mark.parametrize("seed", range(6))
def test_graph_of_jittered_segments(seed):
    """The graph of segments whose ends are copies of a few points jittered by up to 1.2 x the
    merge tolerance (groups of ends that are not all within it of each other: the point-by-point
    merge), or by 1e-12 (every group one node), with T-junctions: node for node the all-pairs
    graph's."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-1, 1, (12, 2))
    base = np.r_[base, 0.5 * (base[:4] + base[4:8])]           # on the segments between them
    jitter = 1.2e-7 if seed % 2 else 1e-12
    ends = base[rng.integers(0, len(base), (60, 2))] + rng.uniform(-jitter, jitter, (60, 2, 2)) / np.sqrt(2)
    labels = np.c_[rng.integers(0, 5, 60), rng.choice([-1, 0, 1, 2], 60)]
    d = voronoi.VoronoiDiagram(np.array([-1.0, 1, -1, 1]), {}, {}, [], ends, labels, [[0]], rng.random(60) < 0.3)
    for include_border in (False, True):
        a, b = _graph(d, include_border), graph_all_pairs(d, include_border)
        assert np.array_equal(np.array(a[0]), np.array(b[0])) and a[1] == b[1] and np.array_equal(a[2], b[2])
