"""Issue 21: the global planner's cells, labelled sides and search graph in C++
(``_core.VoronoiSites`` / ``_core.voronoi_graph``, cpp/include/sqam/voronoi_cells.hpp) against
their Python reference in voronoi.py (``build_voronoi(..., native=False)``, ``_graph(...,
native=False)``), which test_voronoi_scaling.py checks against the all-pairs oracle. The C++ code
follows the Python arithmetic operation for operation: the same groups, the same closest points
and half-planes (bits), the same cells (vertex for vertex, to 1e-12; only a tie among the 8
nearest centres may change a clip order), the same side labels and inner flags, the same graph
node for node. Properties, never timings (benchmarks/bench_voronoi.py times them)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from test_voronoi_scaling import CASES, _differences, _lattice, _scene, _unions

from sqam_tools import geometry
from sqam_tools.planner import voronoi
from sqam_tools.planner.voronoi import _graph, build_voronoi, shortest_path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_voronoi import scene as bench_scene  # noqa: E402  (the benchmark's seeded fields and lattices)

#: the bundled size range plus large scenes: cells that need several rounds, the grid's k-NN rings
BIG = [("field", 100), ("lattice", 100), ("field", 400), ("lattice", 225)]


def _big(kind, n):
    return bench_scene(kind, n)


def _both(shapes, poses, ws):
    return build_voronoi(shapes, poses, ws, geometry, native=False), build_voronoi(shapes, poses, ws, geometry)


@pytest.fixture(scope="module")
def pairs():
    """(scene, Python diagram, C++ diagram) per case."""
    out = {}
    for case in CASES:
        sc = _scene(*case)
        out[case] = (sc, *_both(*sc))
    for kind, n in BIG:
        sc = _big(kind, n)
        out[(kind, n)] = (sc, *_both(*sc))
    rng = np.random.default_rng(21)
    for k in range(3):  # larger unions and lattices than the scaling cases (groups over 9 SQs, hexagonal ties)
        sc = (_unions if k < 2 else _lattice)(rng, 150)
        out[("more", k)] = (sc, *_both(*sc))
    return out


def _cell_differences(ref, new, tol=1e-12) -> list[str]:
    out = []
    if ref.groups != new.groups:
        out.append("groups differ")
    if len(ref.cells) != len(new.cells):
        return out + ["cell counts differ"]
    for i, (a, b) in enumerate(zip(ref.cells, new.cells)):
        if a.shape != b.shape or (len(a) and np.abs(a - b).max() > tol):
            out.append(f"cell {i}: {a.shape} / {b.shape}")
    if ref.edges.shape != new.edges.shape or (len(ref.edges) and np.abs(ref.edges - new.edges).max() > tol):
        out.append("sides differ")
    elif not (np.array_equal(ref.edge_cells, new.edge_cells) and np.array_equal(ref.inner, new.inner)):
        out.append("side labels or inner flags differ")
    return out


def test_the_cases_need_the_large_scene_machinery(pairs):
    """Sizes 1 to 400, groups of several members in scenes over 9 SQs (the grid's touch pairs), and
    cells that needed more than one round of unproven half-planes (the redo in increasing j)."""
    sizes = [len(ref.cells) for _, ref, _ in pairs.values()]
    assert max(sizes) >= 400 and min(sizes) == 1
    assert any(len(ref.cells) > 9 and max(len(g) for g in ref.groups) >= 3 for _, ref, _ in pairs.values())
    (_, _, ws), ref, _ = pairs[("field", 400)]
    rect = np.array([[ws[0], ws[2]], [ws[1], ws[2]], [ws[1], ws[3]], [ws[0], ws[3]]])
    slack = voronoi.REDUNDANCY_SLACK * max(1.0, np.abs(ws).max())
    rounds = [len(voronoi._cell(i, rect, ref.halfplanes._sites, slack)[1]) > voronoi._cell.__defaults__[0]
              for i in range(0, 400, 7)]
    assert any(rounds)
    keys_per_cell = [len(new.halfplanes._sites.solved) / len(new.cells) for _, _, new in pairs.values() if len(new.cells) > 50]
    assert keys_per_cell and max(keys_per_cell) < 15


@pytest.mark.parametrize("case", list(CASES) + BIG + [("more", k) for k in range(3)], ids=str)
def test_native_cells_equal_the_python_cells(pairs, case):
    _, ref, new = pairs[case]
    # lattices: where four bisectors meet at a point another clip order may keep a second copy
    # of a vertex (1e-15 away); compared as the scaling test compares with the all-pairs cells
    diff = _differences(ref, new, 1e-12) if _lattice_case(case) else _cell_differences(ref, new)
    assert not diff, diff[:5]
    assert new.edges.dtype == ref.edges.dtype and new.edge_cells.dtype == ref.edge_cells.dtype
    # the same half-planes, to the bit, for every pair both solved; the same pairs solved (but on
    # lattices, whose exact ties among the 8 nearest centres scipy and the grid break differently)
    a, b = ref.halfplanes._sites.solved, new.halfplanes._sites.solved
    assert set(a) == set(b) or _lattice_case(case)
    for key in [k for k in a if k in b][:400]:
        assert all(np.array_equal(x, y) for x, y in zip(a[key], b[key]))
        assert all(np.array_equal(x, y) for x, y in zip(ref.halfplanes[key], new.halfplanes[key]))


def _lattice_case(case) -> bool:
    return case[0] == "lattice" or case == ("more", 2)


def test_cells_are_the_same_bits_without_ties(pairs):
    """Outside exact ties among the nearest centres (lattices) the clip order is the Python one:
    every cell and side bit-equal."""
    n = 0
    for case, (_, ref, new) in pairs.items():
        if not _lattice_case(case):
            assert all(np.array_equal(a, b) for a, b in zip(ref.cells, new.cells)), case
            assert np.array_equal(ref.edges, new.edges), case
            n += len(ref.cells)
    assert n > 1000


@pytest.mark.parametrize("case", list(CASES[::2]) + BIG + [("more", k) for k in range(3)], ids=str)
def test_native_graph_equals_the_python_graph(pairs, case):
    (_, _, ws), _, new = pairs[case]
    for include_border in (False, True):
        a, b = _graph(new, include_border), _graph(new, include_border, native=False)
        assert np.array_equal(np.array(a[0]).reshape(-1, 2), np.array(b[0]).reshape(-1, 2))
        assert a[1] == b[1] and a[2].dtype == b[2].dtype and np.array_equal(a[2], b[2])
    rng = np.random.default_rng(9)
    start, goal = rng.uniform(ws[0], ws[1], 2), rng.uniform(ws[2], ws[3], 2)
    p = shortest_path(new, start, goal)
    assert p.length >= np.linalg.norm(goal - start) - 1e-12


@pytest.mark.parametrize("seed", range(6))
def test_native_graph_of_jittered_segments(seed):
    """Ends jittered by up to 1.2 x the merge tolerance (the point-by-point merge's order decides),
    T-junctions, border sides: node for node the numpy graph."""
    rng = np.random.default_rng(40 + seed)
    base = rng.uniform(-1, 1, (12, 2))
    base = np.r_[base, 0.5 * (base[:4] + base[4:8])]
    jitter = 1.2e-7 if seed % 2 else 1e-12
    ends = base[rng.integers(0, len(base), (80, 2))] + rng.uniform(-jitter, jitter, (80, 2, 2)) / np.sqrt(2)
    labels = np.c_[rng.integers(0, 5, 80), rng.choice([-1, 0, 1, 2], 80)]
    d = voronoi.VoronoiDiagram(np.array([-1.0, 1, -1, 1]), {}, {}, [], ends, labels, [[0]], rng.random(80) < 0.3)
    for include_border in (False, True):
        a, b = _graph(d, include_border), _graph(d, include_border, native=False)
        assert np.array_equal(np.array(a[0]), np.array(b[0])) and a[1] == b[1] and np.array_equal(a[2], b[2])


def test_native_sites_answer_like_the_python_sites(pairs):
    """Pairs neither construction solved, asked for afterwards: the same closest points and
    half-planes; misuse is an exception."""
    _, ref, new = pairs[("field", 100)]
    rng = np.random.default_rng(3)
    for _ in range(30):
        i, j = sorted(rng.choice(len(new.cells), 2, replace=False).tolist())
        assert all(np.array_equal(x, y) for x, y in zip(ref.halfplanes[(i, j)], new.halfplanes[(i, j)]))
        if (i, j) in ref.proxies:
            assert all(np.array_equal(x, y) for x, y in zip(ref.proxies[(i, j)], new.proxies[(i, j)]))
    core = new.halfplanes._sites.core
    with pytest.raises(ValueError):
        core.closest(3, 3)
    with pytest.raises(ValueError):
        core.plane(0, len(new.cells))
    assert np.array_equal(core.radii, ref.halfplanes._sites.radii)
