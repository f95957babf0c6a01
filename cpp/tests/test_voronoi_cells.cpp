// The global planner's Voronoi cells (voronoi_cells.hpp) against the all-pairs construction:
// each cell equals the workspace clipped by all n - 1 half-planes (every pair solved), and the
// search graph's pieces have distinct, ordered ends. Seeded scenes; --cases=N sets their number
// (N / 100, at least 3: each solves all n (n - 1) / 2 pairs for the oracle).
#include <doctest/doctest.h>

#include <sqam/voronoi_cells.hpp>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

#include "test_support.hpp"

using namespace sqam;

namespace {

struct Scene {
  std::vector<Superquadric2> shapes;
  std::vector<Pose2> poses;
  double ws[4];
};

Scene random_scene(int n) {
  Scene s;
  const double half = 0.8 * std::sqrt(double(n)) + 0.5;
  for (int k = 0; k < n; ++k) {
    Superquadric2 sq;
    REQUIRE(sq.init(Vec2(sqam_test::uniform(0.03, 0.45), sqam_test::uniform(0.03, 0.45)), sqam_test::uniform(0.1, 2.0)).ok());
    Pose2 p;
    const double th = sqam_test::uniform(-M_PI, M_PI);
    p.R << std::cos(th), -std::sin(th), std::sin(th), std::cos(th);
    p.t = Vec2(sqam_test::uniform(-half + 0.3, half - 0.3), sqam_test::uniform(-half + 0.3, half - 0.3));
    s.shapes.push_back(sq);
    s.poses.push_back(p);
  }
  s.ws[0] = s.ws[2] = -half - 0.2;
  s.ws[1] = s.ws[3] = half + 0.2;
  return s;
}

/// Groups of the touch pairs (union-find, smallest member first: voronoi.py _components' labels
/// need not match, only the partition matters for the half-planes).
std::vector<int> groups(int n, const std::vector<std::array<int, 2>>& pairs) {
  std::vector<int> parent(static_cast<size_t>(n));
  std::iota(parent.begin(), parent.end(), 0);
  auto root = [&](int a) {
    while (parent[size_t(a)] != a) a = parent[size_t(a)] = parent[size_t(parent[size_t(a)])];
    return a;
  };
  for (const auto& p : pairs) {
    const int a = root(p[0]), b = root(p[1]);
    parent[size_t(std::max(a, b))] = std::min(a, b);
  }
  std::vector<int> g(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) g[size_t(k)] = root(k);
  return g;
}

double poly_distance(const std::vector<Vec2>& a, const double* b, int nb) {
  // largest distance from a vertex of either polygon to the nearest vertex of the other
  double worst = 0.0;
  for (const Vec2& v : a) {
    double best = INFINITY;
    for (int k = 0; k < nb; ++k) best = std::min(best, std::hypot(v[0] - b[2 * k], v[1] - b[2 * k + 1]));
    worst = std::max(worst, best);
  }
  for (int k = 0; k < nb; ++k) {
    double best = INFINITY;
    for (const Vec2& v : a) best = std::min(best, std::hypot(v[0] - b[2 * k], v[1] - b[2 * k + 1]));
    worst = std::max(worst, best);
  }
  return worst;
}

}  // namespace

TEST_CASE("voronoi cells equal the all-pairs cells") {
  const int scenes = std::max(3, sqam_test::g_cases / 100);
  int checked = 0, sides = 0;
  for (int c = 0; c < scenes; ++c) {
    const int n = 10 + c % 31;  // above kVoronoiAllPairs: the grid, the nearest-first rounds
    const Scene s = random_scene(n);
    VoronoiSites sites;
    REQUIRE(sites.init(s.shapes.data(), s.poses.data(), n) == Error::None);
    const double slack = 1e-6 * std::max(1.0, std::fabs(s.ws[0]));
    const std::vector<int> gid = groups(n, sites.touching(0.01, slack));
    sites.set_groups(gid.data());
    VoronoiCells out;
    sites.cells(s.ws, slack, nullptr, nullptr, 0, 1e-9, out);
    REQUIRE(int(out.counts.size()) == n);
    const std::vector<Vec2> rect = {Vec2(s.ws[0], s.ws[2]), Vec2(s.ws[1], s.ws[2]), Vec2(s.ws[1], s.ws[3]),
                                    Vec2(s.ws[0], s.ws[3])};
    int at = 0;
    for (int i = 0; i < n; ++i) {
      std::vector<Vec2> ref = rect, scratch;
      for (int j = 0; j < n; ++j) {
        if (j == i) continue;
        const HalfPlane2 h = sites.plane(std::min(i, j), std::max(i, j));
        clip_polygon(ref, i < j ? h : HalfPlane2{-h.n0, -h.n1, -h.c}, scratch);
      }
      const int nv = out.counts[size_t(i)];
      CHECK(poly_distance(ref, out.vertices.data() + 2 * at, nv) <= 1e-9);
      CHECK((ref.size() >= 3) == (nv >= 3));
      at += nv;
      ++checked;
    }
    // every labelled side lies on its neighbour's half-plane, and the neighbour is never the cell
    for (size_t e = 0; e < out.edge_cells.size() / 2; ++e) {
      const int i = out.edge_cells[2 * e], j = out.edge_cells[2 * e + 1];
      if (j < 0) continue;
      CHECK(i != j);
      const HalfPlane2 h = sites.plane(std::min(i, j), std::max(i, j));
      const double scale = std::hypot(h.n0, h.n1) * std::max(1.0, std::fabs(s.ws[0]));
      for (int end = 0; end < 2; ++end) {
        const double* p = out.edges.data() + 4 * e + 2 * end;
        CHECK(std::fabs(h.n0 * p[0] + h.n1 * p[1] - h.c) <= 1e-9 * scale);
      }
      ++sides;
    }
    // the search graph: pieces u < v, sorted, distinct
    std::vector<unsigned char> flags(out.edge_cells.size() / 2, 0), keep(out.edge_cells.size() / 2, 1);
    VoronoiGraph g;
    voronoi_graph(out.edges.data(), flags.data(), keep.data(), int(keep.size()), 1e-7, g);
    for (size_t k = 0; k < g.segs.size() / 2; ++k) {
      CHECK(g.segs[2 * k] < g.segs[2 * k + 1]);
      if (k) CHECK(std::make_pair(g.segs[2 * k - 2], g.segs[2 * k - 1]) < std::make_pair(g.segs[2 * k], g.segs[2 * k + 1]));
    }
  }
  CHECK(checked >= 30);
  CHECK(sides > 0);
}

TEST_CASE("voronoi sites: every solved point lies in its bounding disc") {
  const Scene s = random_scene(25);
  VoronoiSites sites;
  REQUIRE(sites.init(s.shapes.data(), s.poses.data(), 25) == Error::None);
  for (int i = 0; i < 25; ++i)
    for (int j = i + 1; j < 25; ++j) {
      const VoronoiPair& p = sites.closest(i, j);
      CHECK((p.p_i - sites.centre(i)).norm() <= sites.radius(i));
      CHECK((p.p_j - sites.centre(j)).norm() <= sites.radius(j));
    }
  CHECK(int(sites.solved_keys().size()) == 25 * 24 / 2);
  CHECK(sites.init(s.shapes.data(), s.poses.data(), -1) == Error::InvalidDimension);
}
