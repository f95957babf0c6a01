// Proximity: closest points and critical proxies against brute-force dense sampling.
#include <doctest/doctest.h>

#include <sqam/proximity.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <utility>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.hpp"

using namespace sqam;
using sqam_test::uniform;

namespace {

// Smooth convex shapes (eps <= 1: boxes, cylinders, discs, ellipsoids - every shape the
// planner and controller use) get strict checks; eps in (1, 2] (vertices, edges at 2) is
// exercised separately with the weaker guarantees documented in proximity.hpp.
double rand_eps(double emax = 1.0) {
  const double u = uniform(0, 1);
  if (u < 0.15) return kEpsMin;
  if (u < 0.3) return emax;
  return uniform(kEpsMin, emax);
}

Superquadric2 rand_sq2(double emax = 1.0) {
  Superquadric2 s;
  REQUIRE(s.init({uniform(0.05, 0.6), uniform(0.05, 0.6)}, rand_eps(emax)).ok());
  return s;
}
Superquadric3 rand_sq3(double emax = 1.0) {
  Superquadric3 s;
  REQUIRE(s.init({uniform(0.05, 0.6), uniform(0.05, 0.6), uniform(0.05, 0.6)}, rand_eps(emax), rand_eps(emax)).ok());
  return s;
}
Pose2 rand_pose2(double spread) {
  Pose2 p;
  const double a = uniform(-M_PI, M_PI);
  p.R << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  p.t = Vec2(uniform(-spread, spread), uniform(-spread, spread));
  return p;
}
Pose3 rand_pose3(double spread) {
  Pose3 p;
  Eigen::Quaterniond q(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
  q.normalize();
  p.R = q.toRotationMatrix();
  p.t = Vec3(uniform(-spread, spread), uniform(-spread, spread), uniform(-spread, spread));
  return p;
}

// Dense boundary samples in world coordinates through the radial map (uniform in direction).
std::vector<Vec2> sample2(const Superquadric2& s, const Pose2& p, int n) {
  std::vector<Vec2> out;
  for (int i = 0; i < n; ++i) {
    const double t = 2 * M_PI * i / n;
    out.push_back(p.R * s.surface_radial(Vec2(std::cos(t), std::sin(t))) + p.t);
    out.push_back(p.R * s.surface(t) + p.t);  // eq. 4 samples crowd the corners: union of both
  }
  return out;
}
std::vector<Vec3> sample3(const Superquadric3& s, const Pose3& p, int n) {
  std::vector<Vec3> out;
  for (int i = 0; i < n; ++i) {
    // Fibonacci sphere directions plus eq. 4 samples on a grid.
    const double z = 1.0 - 2.0 * (i + 0.5) / n, r = std::sqrt(1 - z * z), ph = i * 2.399963229728653;
    out.push_back(p.R * s.surface_radial(Vec3(r * std::cos(ph), r * std::sin(ph), z)) + p.t);
  }
  const int m = static_cast<int>(std::sqrt(n));
  for (int i = 0; i <= m; ++i)
    for (int j = 0; j < m; ++j)
      out.push_back(p.R * s.surface(Vec2(-M_PI / 2 + M_PI * i / m, -M_PI + 2 * M_PI * j / m)) + p.t);
  return out;
}

// Exact nearest neighbours of sampled point sets (the reference for closest_points and the
// sampling resolution): a k-d tree on an index permutation, median split on the widest axis, so
// the brute-force answers below are the all-pairs minima at O(n log n) rather than O(n^2) (the
// all-pairs loops made this suite ~8 min under the sanitizers).
template <class V>
class KdTree {
 public:
  explicit KdTree(const std::vector<V>& pts) : p_(pts), idx_(pts.size()), axis_(pts.size(), 0) {
    for (size_t i = 0; i < idx_.size(); ++i) idx_[i] = i;
    build(0, idx_.size());
  }
  /// Squared distance from x to the nearest point whose index is not `skip`.
  double nearest_sq(const V& x, size_t skip = size_t(-1)) const {
    double best = 1e300;
    query(0, idx_.size(), x, skip, best);
    return best;
  }

 private:
  static constexpr size_t kLeaf = 12;
  void build(size_t lo, size_t hi) {
    if (hi - lo <= kLeaf) return;
    V mn = p_[idx_[lo]], mx = mn;
    for (size_t k = lo; k < hi; ++k) {
      mn = mn.cwiseMin(p_[idx_[k]]);
      mx = mx.cwiseMax(p_[idx_[k]]);
    }
    int ax = 0;
    (mx - mn).maxCoeff(&ax);
    const size_t mid = lo + (hi - lo) / 2;
    std::nth_element(idx_.begin() + lo, idx_.begin() + mid, idx_.begin() + hi,
                     [&](size_t a, size_t b) { return p_[a][ax] < p_[b][ax]; });
    axis_[mid] = ax;
    build(lo, mid);
    build(mid + 1, hi);
  }
  void visit(size_t k, const V& x, size_t skip, double& best) const {
    if (idx_[k] != skip) best = std::min(best, (p_[idx_[k]] - x).squaredNorm());
  }
  void query(size_t lo, size_t hi, const V& x, size_t skip, double& best) const {
    if (hi - lo <= kLeaf) {
      for (size_t k = lo; k < hi; ++k) visit(k, x, skip, best);
      return;
    }
    const size_t mid = lo + (hi - lo) / 2;
    const double diff = x[axis_[mid]] - p_[idx_[mid]][axis_[mid]];
    visit(mid, x, skip, best);
    if (diff < 0) {
      query(lo, mid, x, skip, best);
      if (diff * diff < best) query(mid + 1, hi, x, skip, best);
    } else {
      query(mid + 1, hi, x, skip, best);
      if (diff * diff < best) query(lo, mid, x, skip, best);
    }
  }
  const std::vector<V>& p_;
  std::vector<size_t> idx_;
  std::vector<int> axis_;
};

template <class V>
double brute_min(const std::vector<V>& A, const std::vector<V>& B) {  // min over all pairs |a - b|
  const KdTree<V> tree(B);
  double best = 1e300;
  for (const V& a : A) best = std::min(best, tree.nearest_sq(a));
  return std::sqrt(best);
}
template <class V>
double spacing(const std::vector<V>& A) {  // largest nearest-neighbour gap: the resolution
  const KdTree<V> tree(A);
  double worst = 0;
  for (size_t i = 0; i < A.size(); ++i) worst = std::max(worst, tree.nearest_sq(A[i], i));
  return std::sqrt(worst);
}

template <class SQ, class V, class P>
bool any_inside(const SQ& s, const P& p, const std::vector<V>& pts) {
  typename SQ::Eval ev;
  for (const V& x : pts) {
    s.eval_world(p, x, ev, 0);
    if (ev.F < 0) return true;
  }
  return false;
}

}  // namespace

TEST_CASE("2D closest points agree with dense sampling; classification is correct") {
  const int cases = std::max(50, sqam_test::g_cases / 10);
  int disjoint = 0, intersecting = 0;
  for (int c = 0; c < cases; ++c) {
    const Superquadric2 a = rand_sq2(), b = rand_sq2();
    const Pose2 pa = rand_pose2(0.8), pb = rand_pose2(0.8);
    const auto SA = sample2(a, pa, 720), SB = sample2(b, pb, 720);
    const ClosestPoints2 r = closest_points(a, pa, b, pb);
    const bool overlap = any_inside(a, pa, SB) || any_inside(b, pb, SA);
    INFO("case ", c, " status ", std::string(to_string(r.status)), " d ", r.distance);
    if (r.status == Status::Intersecting) {
      ++intersecting;
      CHECK(r.penetration > 0);
      // Sampling may miss a very shallow overlap; a real one is found.
      if (r.penetration > 2 * spacing(SA) + 2 * spacing(SB)) CHECK(overlap);
    } else {
      REQUIRE(r.status == Status::Solved);
      ++disjoint;
      CHECK_FALSE(overlap);
      const double bf = brute_min(SA, SB);
      const double res = spacing(SA) + spacing(SB);
      CHECK(r.distance <= bf + 1e-12);  // sampled pairs are feasible: an upper bound
      CHECK(r.distance >= bf - res);
      CHECK(std::fabs((r.point_b - r.point_a).norm() - r.distance) <= 1e-9);
      SQEval2 e;
      a.eval_world(pa, r.point_a, e, 0);
      CHECK(std::fabs(e.F) <= 1e-9);
      b.eval_world(pb, r.point_b, e, 0);
      CHECK(std::fabs(e.F) <= 1e-9);
    }
  }
  CHECK(disjoint > cases / 10);
  CHECK(intersecting > cases / 10);
}

TEST_CASE("3D closest points agree with dense sampling, cold and warm") {
  const int cases = std::max(30, sqam_test::g_cases / 20);
  int disjoint = 0, intersecting = 0;
  std::vector<int> cold_its, warm_its;
  for (int c = 0; c < cases; ++c) {
    const Superquadric3 a = rand_sq3(), b = rand_sq3();
    const Pose3 pa = rand_pose3(0.7), pb = rand_pose3(0.7);
    const auto SA = sample3(a, pa, 3000), SB = sample3(b, pb, 3000);
    const ClosestPoints3 r = closest_points(a, pa, b, pb);
    const bool overlap = any_inside(a, pa, SB) || any_inside(b, pb, SA);
    INFO("case ", c, " status ", std::string(to_string(r.status)), " d ", r.distance);
    if (r.status == Status::Intersecting) {
      ++intersecting;
      CHECK(r.penetration > 0);
      if (r.penetration > 0.05) CHECK(overlap);
      continue;
    }
    REQUIRE(r.status == Status::Solved);
    ++disjoint;
    CHECK_FALSE(overlap);
    const double bf = brute_min(SA, SB);
    CHECK(r.distance <= bf + 1e-12);
    CHECK(r.distance >= bf - 0.5 * (spacing(SA) + spacing(SB)) - 1e-9);
    CHECK(std::fabs((r.point_b - r.point_a).norm() - r.distance) <= 1e-9);
    // Warm start from this answer after a small motion of B: same answer as a cold solve.
    Pose3 pb2 = pb;
    pb2.t += Vec3(0.01, -0.005, 0.004);
    const ClosestPoints3 cold = closest_points(a, pa, b, pb2);
    const ClosestPoints3 warm = closest_points(a, pa, b, pb2, &r.warm);
    if (cold.status == Status::Solved && warm.status == Status::Solved) {
      CHECK(std::fabs(cold.distance - warm.distance) <= 1e-8);
      cold_its.push_back(cold.iterations);
      warm_its.push_back(warm.iterations);
    } else {
      CHECK(cold.status == warm.status);
    }
  }
  CHECK(disjoint > cases / 10);
  CHECK(intersecting > cases / 10);
  // warm starts pay off: fewer iterations at the median than cold starts on the same problems
  REQUIRE(cold_its.size() > 5);
  std::sort(cold_its.begin(), cold_its.end());
  std::sort(warm_its.begin(), warm_its.end());
  CHECK(warm_its[warm_its.size() / 2] < cold_its[cold_its.size() / 2]);
}

TEST_CASE("critical proxy is the minimum of h_B over A's surface; h >= 0 means no penetration") {
  const int cases = std::max(40, sqam_test::g_cases / 20);
  int positive = 0;
  for (int c = 0; c < cases; ++c) {
    const Superquadric3 a = rand_sq3(), b = rand_sq3();
    const Pose3 pa = rand_pose3(0.8), pb = rand_pose3(0.8);
    const CriticalProxy3 r = critical_proxy(a, pa, b, pb);
    REQUIRE(r.status == Status::Solved);
    const auto SA = sample3(a, pa, 3000);
    double hmin = 1e300;
    SQEval3 e;
    for (const Vec3& x : SA) {
      b.eval_world(pb, x, e, 0);
      hmin = std::min(hmin, e.h);
    }
    INFO("case ", c, " h ", r.h, " sampled min ", hmin);
    CHECK(r.h <= hmin + 1e-9);
    b.eval_world(pb, r.point, e, 0);
    CHECK(std::fabs(e.h - r.h) <= 1e-12 * (1 + std::fabs(r.h)));
    a.eval_world(pa, r.point, e, 0);
    CHECK(std::fabs(e.F) <= 1e-9);
    CHECK((a.surface(r.gamma) - r.point_local).norm() <= 1e-8 * a.max_semi_axis());
    if (r.h >= 0) {
      ++positive;
      // no surface sample of A, and no sample of A's interior (scaled surfaces), is inside B
      CHECK_FALSE(any_inside(b, pb, SA));
      for (double s : {0.25, 0.5, 0.75}) {
        std::vector<Vec3> inner;
        for (const Vec3& x : SA) inner.push_back(pa.t + s * (x - pa.t));
        CHECK_FALSE(any_inside(b, pb, inner));
      }
    }
    // warm start from the answer converges immediately
    const CriticalProxy3 w = critical_proxy(a, pa, b, pb, &r.point_local);
    CHECK(std::fabs(w.h - r.h) <= 1e-10 * (1 + std::fabs(r.h)));
    CHECK(w.iterations <= 1);
  }
  CHECK(positive > 0);
}

TEST_CASE("2D critical proxy matches sampling") {
  const int cases = std::max(100, sqam_test::g_cases / 5);
  for (int c = 0; c < cases; ++c) {
    const Superquadric2 a = rand_sq2(), b = rand_sq2();
    const Pose2 pa = rand_pose2(0.8), pb = rand_pose2(0.8);
    const CriticalProxy2 r = critical_proxy(a, pa, b, pb);
    REQUIRE(r.status == Status::Solved);
    double hmin = 1e300;
    SQEval2 e;
    for (const Vec2& x : sample2(a, pa, 2000)) {
      b.eval_world(pb, x, e, 0);
      hmin = std::min(hmin, e.h);
    }
    INFO("case ", c, " h ", r.h, " sampled ", hmin);
    CHECK(r.h <= hmin + 1e-9);
  }
}

TEST_CASE("proximity rejects non-finite input with a status, never NaN") {
  Superquadric3 a, b;
  REQUIRE(a.init({0.2, 0.2, 0.2}, 1, 1).ok());
  REQUIRE(b.init({0.2, 0.2, 0.2}, 1, 1).ok());
  Pose3 pa, pb;
  pb.t = Vec3(NAN, 0, 0);
  const ClosestPoints3 r = closest_points(a, pa, b, pb);
  CHECK(r.status == Status::InvalidInput);
  CHECK(r.error == Error::NonFiniteInput);
  const CriticalProxy3 c = critical_proxy(a, pa, b, pb);
  CHECK(c.status == Status::InvalidInput);
  // concentric identical bodies: intersecting, finite output
  pb.t.setZero();
  const ClosestPoints3 s = closest_points(a, pa, b, pb);
  CHECK(s.status == Status::Intersecting);
  CHECK(std::isfinite(s.distance));
  CHECK(all_finite(s.point_a));
}

TEST_CASE("pointy shapes (1 < eps <= 2): finite, correctly classified, near the sampled optimum") {
  // Vertices (eps > 1) and edges (eps = 2) make the radial map non-smooth; the solvers still
  // return finite answers, classify overlap correctly and stay near the optimum in most cases.
  const int cases = std::max(60, sqam_test::g_cases / 10);
  int near = 0, total = 0;
  for (int c = 0; c < cases; ++c) {
    const Superquadric3 a = rand_sq3(2.0), b = rand_sq3(2.0);
    const Pose3 pa = rand_pose3(0.7), pb = rand_pose3(0.7);
    const auto SA = sample3(a, pa, 3000), SB = sample3(b, pb, 3000);
    const ClosestPoints3 r = closest_points(a, pa, b, pb);
    CHECK(std::isfinite(r.distance));
    CHECK(all_finite(r.point_a));
    const bool overlap = any_inside(a, pa, SB) || any_inside(b, pb, SA);
    if (overlap) CHECK(r.status == Status::Intersecting);
    if (r.status == Status::Solved) {
      CHECK_FALSE(overlap);
      ++total;
      const double bf = brute_min(SA, SB);
      CHECK(r.distance <= bf + 1e-12);  // the reported points are real surface points
      if (r.distance >= bf - 0.5 * (spacing(SA) + spacing(SB)) - 1e-9) ++near;
    }
  }
  REQUIRE(total > 5);
  CHECK(near >= 0.9 * total);
}

TEST_CASE("box_distance_bound is a lower bound; set_clearance is the all-pairs minimum") {
  const int cases = std::max(30, sqam_test::g_cases / 20);
  int bounded = 0, pruned = 0, culled_checked = 0;
  for (int c = 0; c < cases; ++c) {
    // a set of 3 robot-like SQs against 4 obstacles, spread so that some pairs are far apart
    Superquadric3 A[3], B[4];
    Pose3 PA[3], PB[4];
    for (int i = 0; i < 3; ++i) {
      A[i] = rand_sq3();
      PA[i] = rand_pose3(1.0);
    }
    for (int j = 0; j < 4; ++j) {
      B[j] = rand_sq3();
      PB[j] = rand_pose3(1.5);
    }
    double best = std::numeric_limits<double>::infinity();
    int bi = -1, bj = -1;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 4; ++j) {
        const ClosestPoints3 r = closest_points(A[i], PA[i], B[j], PB[j]);
        const double lb = box_distance_bound(A[i].a(), PA[i], B[j].a(), PB[j]);
        INFO("case ", c, " pair ", i, ",", j, " status ", std::string(to_string(r.status)), " d ", r.distance, " lb ", lb);
        if (r.status == Status::Solved) {
          CHECK(lb <= r.distance + 1e-12);
          ++bounded;
        } else if (r.status == Status::Intersecting) {
          CHECK(lb <= 0.0);  // overlapping shapes have overlapping boxes
        }
        if (r.distance < best) {
          best = r.distance;
          bi = i;
          bj = j;
        }
      }
    const SetClearance s = set_clearance(A, PA, 3, B, PB, 4, std::numeric_limits<double>::infinity());
    INFO("case ", c, " best ", best, " set ", s.distance);
    CHECK(s.distance == best);  // the same closest_points call on the same pair: bit for bit
    CHECK(s.a == bi);
    CHECK(s.b == bj);
    CHECK(s.solved_pairs >= 1);
    if (s.solved_pairs < 12) ++pruned;
    const ClosestPoints3 r = closest_points(A[bi], PA[bi], B[bj], PB[bj]);
    CHECK((s.point_a - r.point_a).norm() == 0.0);
    CHECK((s.point_b - r.point_b).norm() == 0.0);
    // with culling: a lower bound everywhere, exact where it is <= exact_below
    const double cut = 0.2;
    const SetClearance t = set_clearance(A, PA, 3, B, PB, 4, cut);
    CHECK(t.distance <= best + 1e-12);
    if (best <= cut) {
      CHECK(t.distance == best);
    } else {
      CHECK(t.distance > cut);
      ++culled_checked;
    }
  }
  CHECK(bounded > cases);     // most pairs disjoint: the bound was checked many times
  CHECK(pruned > cases / 4);  // branch and bound skipped pairs
  CHECK(culled_checked > 0);
  // empty sets: +inf, no pair
  const Superquadric3 one = rand_sq3();
  const Pose3 p = rand_pose3(0.5);
  const SetClearance e = set_clearance(&one, &p, 1, nullptr, nullptr, 0, 0.5);
  CHECK(std::isinf(e.distance));
  CHECK(e.a == -1);
}

TEST_CASE("box_separation is a lower bound of the distance, with a separating plane and its lowest vertex") {
  // The controller's conservative row (controller.cpp box_terms): random SQs with eps up to 2 and
  // named shapes (boxes, cylinders, ellipsoids, eps = 2 double pyramids), rotated, near and far.
  const int cases = std::max(200, sqam_test::g_cases / 2);
  auto named = [](int kind) {
    Superquadric3 s;
    const Vec3 a(uniform(0.05, 0.6), uniform(0.05, 0.6), uniform(0.05, 0.6));
    const double e[5][2] = {{kEpsMin, kEpsMin}, {kEpsMin, 1.0}, {1.0, 1.0}, {2.0, 2.0}, {2.0, 1.0}};
    if (kind < 5) REQUIRE(s.init(a, e[kind][0], e[kind][1]).ok());
    else s = rand_sq3(2.0);
    return s;
  };
  int solved = 0, intersecting = 0, separated = 0;
  double worst_cp = -1e300, worst_plane = -1e300, sum_ratio = 0.0;
  for (int c = 0; c < cases; ++c) {
    const Superquadric3 A = named(c % 7), B = named((c / 7) % 7);
    const Pose3 pa = rand_pose3(0.2 + 0.8 * (c % 4)), pb = rand_pose3(0.3);
    const BoxSeparation sep = box_separation(A.a(), pa, B.a(), pb);
    INFO("case ", c, " distance bound ", sep.distance);
    REQUIRE(std::isfinite(sep.distance));
    CHECK(std::fabs(sep.axis.norm() - 1.0) < 1e-12);
    CHECK(sep.axis.dot(pa.t - pb.t) >= 0.0);
    // at least as tight as the balls' gap and the face-normal bound
    CHECK(sep.distance >= box_distance_bound(A.a(), pa, B.a(), pb) - 1e-12);
    // The vertex realizes it and is the lowest of A's 8 box vertices along the axis.
    const double sB = box_support(B.a(), pb.R.transpose() * sep.axis);
    CHECK(std::fabs(sep.axis.dot(pa.t + pa.R * sep.vertex_a - pb.t) - sB - sep.distance) < 1e-12);
    for (int v = 0; v < 8; ++v) {
      const Vec3 w((v & 1 ? 1 : -1) * A.a()[0], (v & 2 ? 1 : -1) * A.a()[1], (v & 4 ? 1 : -1) * A.a()[2]);
      CHECK(sep.axis.dot(pa.R * w) >= sep.axis.dot(pa.R * sep.vertex_a) - 1e-12);
    }
    // The plane certificate on dense surface samples (any eps): B below axis.(y - t_B) = s_B, A at
    // least `distance` above it, so |x - y| >= axis.(x - y) >= distance for every x in A, y in B.
    for (const Vec3& y : sample3(B, pb, 400)) worst_plane = std::max(worst_plane, sep.axis.dot(y - pb.t) - sB);
    for (const Vec3& x : sample3(A, pa, 400))
      worst_plane = std::max(worst_plane, sB + sep.distance - sep.axis.dot(x - pb.t));
    // Against closest_points where it answers (its distance is that of two surface points).
    const ClosestPoints3 r = closest_points(A, pa, B, pb);
    if (r.status == Status::Solved) {
      ++solved;
      worst_cp = std::max(worst_cp, sep.distance - r.distance);
      if (sep.distance > 0.0) {
        ++separated;
        sum_ratio += sep.distance / r.distance;
      }
    } else if (r.status == Status::Intersecting) {
      ++intersecting;
      CHECK(sep.distance <= 0.0);  // overlapping shapes have overlapping boxes along every axis
    }
  }
  MESSAGE("box_separation: " << solved << " solved (" << separated << " with a positive bound, mean bound / distance "
                             << (separated ? sum_ratio / separated : 0.0) << "), " << intersecting
                             << " intersecting; worst bound - distance " << worst_cp << ", worst plane violation "
                             << worst_plane);
  CHECK(worst_cp <= 1e-12);
  CHECK(worst_plane <= 1e-12);
  CHECK(solved > cases / 5);  // the rest: intersecting, or closest_points at its limit on eps = 2 shapes
  CHECK(intersecting > 0);
  CHECK(separated > cases / 5);
}

TEST_CASE("the k-d tree reference equals the all-pairs minima") {
  for (int c = 0; c < 20; ++c) {
    const Superquadric3 a = rand_sq3(), b = rand_sq3();
    const Pose3 pa = rand_pose3(0.7), pb = rand_pose3(0.7);
    const auto SA = sample3(a, pa, 200 + 37 * c), SB = sample3(b, pb, 150 + 23 * c);
    double all = 1e300, gap = 0;
    for (const Vec3& x : SA)
      for (const Vec3& y : SB) all = std::min(all, (x - y).squaredNorm());
    for (size_t i = 0; i < SA.size(); ++i) {
      double nn = 1e300;
      for (size_t j = 0; j < SA.size(); ++j)
        if (j != i) nn = std::min(nn, (SA[i] - SA[j]).squaredNorm());
      gap = std::max(gap, nn);
    }
    CHECK(brute_min(SA, SB) == std::sqrt(all));  // the same minimum of the same sums: bit for bit
    CHECK(spacing(SA) == std::sqrt(gap));
  }
}

namespace {
// Independent global minimum of h_B over A's surface: a dense latitude x longitude grid of A's
// surface (radial map of A-scaled directions, 64 x 128 = 8192 points; far denser than the
// solver's cold-start grid), then local refinement, the proxy warm-started from the grid's best 8
// discrete local minima (each refined value is a real surface point, re-evaluated here).
double global_min_h(const Superquadric3& a, const Pose3& pa, const Superquadric3& b, const Pose3& pb) {
  constexpr int kLat = 64, kLon = 128;
  std::vector<double> h(kLat * kLon);
  std::vector<Vec3> dirs(kLat * kLon);
  SQEval3 e;
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < kLat; ++i)
    for (int j = 0; j < kLon; ++j) {
      const double lat = -M_PI / 2 + M_PI * (i + 0.5) / kLat, lon = 2 * M_PI * j / kLon;
      const Vec3 d = a.a().cwiseProduct(Vec3(std::cos(lat) * std::cos(lon), std::cos(lat) * std::sin(lon), std::sin(lat)));
      const Vec3 x = a.surface_radial(d);
      dirs[i * kLon + j] = x;
      b.eval_world(pb, pa.R * x + pa.t, e, 0);
      h[i * kLon + j] = e.h;
      best = std::min(best, e.h);
    }
  std::vector<std::pair<double, int>> minima;
  for (int i = 0; i < kLat; ++i)
    for (int j = 0; j < kLon; ++j) {
      const double v = h[i * kLon + j];
      bool m = v <= h[i * kLon + (j + 1) % kLon] && v <= h[i * kLon + (j + kLon - 1) % kLon];
      if (i > 0) m = m && v <= h[(i - 1) * kLon + j];
      if (i < kLat - 1) m = m && v <= h[(i + 1) * kLon + j];
      if (m) minima.emplace_back(v, i * kLon + j);
    }
  std::sort(minima.begin(), minima.end());
  for (size_t k = 0; k < minima.size() && k < 8; ++k) {
    const CriticalProxy3 r = critical_proxy(a, pa, b, pb, &dirs[minima[k].second]);
    a.eval_world(pa, r.point, e, 0);
    if (!(std::fabs(e.F) <= 1e-9)) continue;
    b.eval_world(pb, r.point, e, 0);
    best = std::min(best, e.h);
  }
  return best;
}
}  // namespace

TEST_CASE("cold critical proxy reaches the global minimum (eps <= 1.8, deep overlaps, thin shapes)") {
  // Seeded pairs, half with eps in [0.1, 1] and half in [0.1, 1.8] (the end values in a quarter of the
  // draws), semi-axes log-uniform in 0.02-0.6 (thin shapes), centres 0-1.2 x (sum of the largest
  // semi-axes) apart: deep overlaps, shallow ones and separated pairs. An h above the true minimum is
  // optimistic for the barrier, so a miss of more than 1e-6 (1 + |h|) fails. main's A-centred seed
  // grid alone missed 2 of these 400 pairs (1 separated). eps in (1.8, 2] (edges) is not asserted here: there the
  // local Newton itself can stop short at an edge (benchmarks/proxy_cold_sweep.py measures it).
  // Own generator: the stream does not depend on the tests above.
  std::mt19937_64 g(16016ULL);
  auto U = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(g); };
  double emax = kEpsMax;
  auto eps = [&]() { return U(0, 1) < 0.25 ? (U(0, 1) < 0.5 ? kEpsMin : emax) : U(kEpsMin, emax); };
  auto shape = [&]() {
    Superquadric3 s;
    auto axis = [&]() { return std::exp(U(std::log(0.02), std::log(0.6))); };
    const double a0 = axis(), a1 = axis(), a2 = axis(), e1 = eps(), e2 = eps();
    REQUIRE(s.init({a0, a1, a2}, e1, e2).ok());
    return s;
  };
  auto rotation = [&]() {
    Eigen::Quaterniond q(U(-1, 1), U(-1, 1), U(-1, 1), U(-1, 1));
    return Mat3(q.normalized().toRotationMatrix());
  };
  const int cases = std::max(400, sqam_test::g_cases / 5);
  // misses / pairs by the largest exponent of the pair (<= 1, <= 1.8) and by overlap
  int pairs[2][2] = {}, missed[2][2] = {}, worst_it = 0;
  for (int c = 0; c < cases; ++c) {
    emax = (c % 2 == 0) ? 1.0 : 1.8;
    const Superquadric3 a = shape(), b = shape();
    Pose3 pa, pb;
    pa.R = rotation();
    pa.t = Vec3(U(-0.5, 0.5), U(-0.5, 0.5), U(-0.5, 0.5));
    pb.R = rotation();
    const Vec3 u = Vec3(U(-1, 1), U(-1, 1), U(-1, 1)).normalized();
    pb.t = pa.t + u * U(0.0, 1.2) * (a.max_semi_axis() + b.max_semi_axis());
    const CriticalProxy3 r = critical_proxy(a, pa, b, pb);
    const double hmin = global_min_h(a, pa, b, pb);
    const int bin = c % 2, ov = hmin < 0;
    worst_it = std::max(worst_it, r.iterations);
    INFO("case ", c, " eps A ", a.eps1(), ",", a.eps2(), " B ", b.eps1(), ",", b.eps2(), " h ", r.h, " global min ", hmin,
         " status ", std::string(to_string(r.status)));
    const bool miss = r.h > hmin + 1e-6 * (1 + std::fabs(hmin));
    ++pairs[bin][ov];
    missed[bin][ov] += miss;
    CHECK_FALSE(miss);
  }
  const std::string names[2] = {"eps <= 1", "eps <= 1.8"};
  int overlapping = 0;
  for (int k = 0; k < 2; ++k) {
    MESSAGE("cold proxy misses, ", names[k], ": separated ", missed[k][0], " of ", pairs[k][0], ", overlapping ",
            missed[k][1], " of ", pairs[k][1]);
    overlapping += pairs[k][1];
  }
  MESSAGE("cold proxy: worst iterations (all starts) ", worst_it);
  CHECK(overlapping > cases / 5);
  CHECK(cases - overlapping > cases / 5);
}

// ------------------------------------------------------------- the whole exponent range
namespace {

// Exponents over [0.1, 2] with the two ends and the neighbourhood of 2 (where the gauge loses
// its smoothness) drawn often.
double rand_eps_full() {
  const double u = uniform(0, 1);
  if (u < 0.2) return kEpsMin;
  if (u < 0.45) return kEpsMax;
  if (u < 0.6) return uniform(1.9, 2.0);
  return uniform(kEpsMin, kEpsMax);
}
Superquadric3 rand_sq3_full() {
  Superquadric3 s;
  REQUIRE(s.init({uniform(0.05, 0.6), uniform(0.05, 0.6), uniform(0.05, 0.6)}, rand_eps_full(), rand_eps_full()).ok());
  return s;
}
Superquadric2 rand_sq2_full() {
  Superquadric2 s;
  REQUIRE(s.init({uniform(0.05, 0.6), uniform(0.05, 0.6)}, rand_eps_full()).ok());
  return s;
}

std::string describe(const Superquadric2& s, const Pose2& p) {
  std::ostringstream os;
  os.precision(17);
  os << "a " << s.a().transpose() << " eps " << s.eps() << " R " << Eigen::Map<const Eigen::Matrix<double, 4, 1>>(p.R.data()).transpose()
     << " t " << p.t.transpose();
  return os.str();
}
std::string describe(const Superquadric3& s, const Pose3& p) {
  std::ostringstream os;
  os.precision(17);
  os << "a " << s.a().transpose() << " eps " << s.eps1() << " " << s.eps2() << " R " << Eigen::Map<const Eigen::Matrix<double, 9, 1>>(p.R.data()).transpose()
     << " t " << p.t.transpose();
  return os.str();
}

// phi(n) = min_B n.y - max_A n.x (a lower bound on the distance for every unit n), from the
// support functions.
template <class SQ, class P, class V>
double support_gap_bound(const SQ& a, const P& pa, const SQ& b, const P& pb, const V& n) {
  return n.dot(pb.t - pa.t) - a.support(V(pa.R.transpose() * n)) - b.support(V(-(pb.R.transpose() * n)));
}

}  // namespace

TEST_CASE("support function: the maximum of v.x over dense surface samples, attained at its point") {
  for (int c = 0; c < 40; ++c) {
    const Superquadric3 s = rand_sq3_full();
    const auto S = sample3(s, Pose3{}, 4000);
    for (int k = 0; k < 10; ++k) {
      Vec3 v(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
      if (k == 0) v = Vec3::Unit(c % 3);  // axis directions: ties at eps = 2
      Vec3 x;
      const double h = s.support(v, &x);
      double best = -1e300;
      for (const Vec3& p : S) best = std::max(best, v.dot(p));
      CHECK(h >= best - 1e-12);                       // an upper bound of the samples
      CHECK(h <= best + 0.05 * v.norm() * s.a().maxCoeff());  // and close to them
      CHECK(std::fabs(v.dot(x) - h) <= 1e-12 * (1 + std::fabs(h)));
      typename Superquadric3::Eval ev;
      s.eval(x, ev, 0);
      CHECK(ev.F <= 1e-9);  // the maximizer is in the body (on the surface)
    }
  }
}

TEST_CASE("closest points over eps in [0.1, 2]^2: every pair solved or intersecting, certified") {
  const int cases = std::max(150, sqam_test::g_cases / 4);
  int solved = 0, intersecting = 0;
  for (int c = 0; c < cases; ++c) {
    const Superquadric3 a = rand_sq3_full(), b = rand_sq3_full();
    Pose3 pa = rand_pose3(0.3), pb;
    pb = rand_pose3(0.0);
    const double L = std::max(a.a().maxCoeff(), b.a().maxCoeff());
    if (c % 3 == 0) {  // unrotated, the other centre on an axis of A
      pa.R.setIdentity();
      pb.t = pa.t + Vec3::Unit(c % 9 / 3) * uniform(0.3, 1.6) * (a.a().maxCoeff() + b.a().maxCoeff());
    } else {
      Vec3 u(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
      pb.t = pa.t + u.normalized() * uniform(0.3, 1.6) * (a.a().maxCoeff() + b.a().maxCoeff());
    }
    const ClosestPoints3 r = closest_points(a, pa, b, pb);
    INFO("case " << c << " eps A " << a.eps1() << "," << a.eps2() << " B " << b.eps1() << "," << b.eps2()
                 << " status " << std::string(to_string(r.status)) << " d " << r.distance);
    INFO(describe(a, pa) << " | " << describe(b, pb));
    REQUIRE((r.status == Status::Solved || r.status == Status::Intersecting));
    if (r.status == Status::Intersecting) {
      ++intersecting;
      continue;
    }
    ++solved;
    typename Superquadric3::Eval ev;
    a.eval_world(pa, r.point_a, ev, 0);
    CHECK(std::fabs(ev.F) <= 1e-9);
    b.eval_world(pb, r.point_b, ev, 0);
    CHECK(std::fabs(ev.F) <= 1e-9);
    CHECK(std::fabs((r.point_b - r.point_a).norm() - r.distance) <= 1e-12 * L);
    // the certificate recomputed from the returned direction (beyond the touching band, proximity.hpp)
    if (r.distance > 1e-8 * L) {
      CHECK(std::fabs(r.certificate.norm() - 1.0) <= 1e-12);
      CHECK(r.distance - support_gap_bound(a, pa, b, pb, r.certificate) <= 1e-8);
      CHECK(std::fabs(support_gap_bound(a, pa, b, pb, r.certificate) - r.lower_bound) <= 1e-12);
    }
  }
  CHECK(solved > cases / 5);
  CHECK(intersecting > 0);
}

TEST_CASE("2D closest points over eps in [0.1, 2]: every pair solved or intersecting, certified") {
  const int cases = std::max(300, sqam_test::g_cases / 2);
  for (int c = 0; c < cases; ++c) {
    const Superquadric2 a = rand_sq2_full(), b = rand_sq2_full();
    Pose2 pa = rand_pose2(0.3), pb = rand_pose2(0.0);
    const double reach = uniform(0.3, 1.6) * (a.a().maxCoeff() + b.a().maxCoeff());
    if (c % 3 == 0) {
      pa.R.setIdentity();
      pb.t = pa.t + Vec2::Unit(c % 2) * reach;
    } else {
      const double t = uniform(-M_PI, M_PI);
      pb.t = pa.t + Vec2(std::cos(t), std::sin(t)) * reach;
    }
    const ClosestPoints2 r = closest_points(a, pa, b, pb);
    INFO("case " << c << " eps A " << a.eps() << " B " << b.eps() << " status " << std::string(to_string(r.status)));
    REQUIRE((r.status == Status::Solved || r.status == Status::Intersecting));
    if (r.status == Status::Solved && r.distance > 1e-8 * std::max(a.max_semi_axis(), b.max_semi_axis()))
      CHECK(r.distance - support_gap_bound(a, pa, b, pb, r.certificate) <= 1e-8);
  }
}

TEST_CASE("critical proxy over eps in [0.1, 2]^2: every proxy with B's centre outside A certified") {
  // Rotated and axis-aligned pairs, ends of the range drawn often (rand_eps_full). Solved means the
  // proxy's N_B is within the tolerance of a gauge-duality lower bound; the bound is recomputed here
  // from dense samples of A's surface, independently of the solver: no sample may lie below it.
  const int cases = std::max(100, sqam_test::g_cases / 6);
  int solved = 0, total = 0, worst_it = 0;
  for (int c = 0; c < cases; ++c) {
    const Superquadric3 a = rand_sq3_full(), b = rand_sq3_full();
    Pose3 pa = rand_pose3(0.3), pb = rand_pose3(0.0);
    Vec3 u(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
    if (c % 3 == 0) {
      pa.R.setIdentity();
      u = Vec3::Unit(c % 9 / 3);
    }
    pb.t = pa.t + u.normalized() * uniform(0.6, 1.6) * (a.a().maxCoeff() + b.a().maxCoeff());
    typename Superquadric3::Eval ev;
    a.eval_world(pa, pb.t, ev, 0);
    if (ev.h <= 0.0) continue;  // B's centre inside A: the certificate does not apply
    const CriticalProxy3 r = critical_proxy(a, pa, b, pb);
    INFO("case ", c, " h ", r.h, " h_lower ", r.h_lower, " status ", std::string(to_string(r.status)), " iterations ",
         r.iterations);
    INFO(describe(a, pa) << " | " << describe(b, pb));
    CHECK(r.status == Status::Solved);
    ++total;
    solved += r.status == Status::Solved;
    worst_it = std::max(worst_it, r.iterations);
    a.eval_world(pa, r.point, ev, 0);
    CHECK(std::fabs(ev.F) <= 1e-9);
    REQUIRE(std::isfinite(r.h));
    REQUIRE(std::isfinite(r.h_lower));
    // The bound recomputed from its direction (gauge duality with the support functions) ...
    const double cb = b.gauge_exponent();
    const Vec3 n = r.certificate;
    CHECK(std::fabs(n.norm() - 1.0) <= 1e-12);
    const double num = n.dot(pa.t - pb.t) - a.support(Vec3(-(pa.R.transpose() * n)));
    const double den = b.support(Vec3(pb.R.transpose() * n));
    REQUIRE(num > 0.0);
    CHECK(std::fabs(std::log(num / den) / cb - r.h_lower) <= 1e-12 * (1.0 + std::fabs(r.h_lower)));
    // ... within the tolerance of the proxy's h: B scaled to the two levels differs by <= 1e-8 L on
    // B's largest semi-axis [m] ...
    const double L = std::max(a.max_semi_axis(), b.max_semi_axis());
    CHECK((std::exp(cb * r.h) - std::exp(cb * r.h_lower)) * b.max_semi_axis() <= 1e-8 * L);
    // ... and below h_B at every dense sample of A's surface (the bound is a bound).
    if (c % 4 == 0) {
      double hs = std::numeric_limits<double>::infinity();
      for (const Vec3& x : sample3(a, pa, 4000)) {
        b.eval_world(pb, x, ev, 0);
        hs = std::min(hs, ev.h);
      }
      CHECK(hs >= r.h_lower - 1e-9 * (1.0 + std::fabs(r.h_lower)));
      CHECK((std::exp(cb * r.h) - std::exp(cb * hs)) * b.max_semi_axis() <= 1e-8 * L);  // nor above them
    }
  }
  MESSAGE("critical proxy, full range: ", solved, " of ", total, " certified; worst iterations ", worst_it);
}

// ------------------------------------------------------------- near contact, whole exponent range
namespace {
Superquadric2 rand_full(Superquadric2*) { return rand_sq2_full(); }
Superquadric3 rand_full(Superquadric3*) { return rand_sq3_full(); }
Pose2 rand_pose(Pose2*, double spread) { return rand_pose2(spread); }
Pose3 rand_pose(Pose3*, double spread) { return rand_pose3(spread); }
template <class V>
V rand_unit() {
  V u;
  for (int k = 0; k < V::RowsAtCompileTime; ++k) u[k] = uniform(-1, 1);
  return u.normalized();
}

/// Pairs over eps in [0.1, 2] brought to a prescribed gap: a certified disjoint pair is translated
/// along its closest-points normal by d - delta. For convex bodies that leaves the two supporting
/// planes separating them, so the new distance is delta (to the first solve's certified gap); for
/// delta < 0 the distance is at most |delta| (the translated points are |delta| apart) and the pair
/// overlaps unless both bodies have a vertex at the contact. Checked: closest points Solved with
/// |distance - delta| <= 1e-8 m for delta > 0; touching (delta = 0) within 1e-8 m; and the two critical
/// proxies (A in B, B in A) certified for delta >= 0, both positive exactly when the closest points
/// are disjoint (at |delta| >= 1e-6 L).
template <class SQ>
void near_contact(int cases, int& n_solved, int& n_intersecting, int& n_proxies) {
  using Vec = Eigen::Matrix<double, SQ::Dim, 1>;
  using Pose = typename SQ::Pose;
  const double deltas[] = {1e-3, 1e-6, 1e-9, 0.0, -1e-6, -1e-3};
  for (int c = 0; c < cases; ++c) {
    const SQ a = rand_full(static_cast<SQ*>(nullptr)), b = rand_full(static_cast<SQ*>(nullptr));
    Pose pa = rand_pose(static_cast<Pose*>(nullptr), 0.3), pb = rand_pose(static_cast<Pose*>(nullptr), 0.0);
    Vec u = rand_unit<Vec>();
    if (c % 3 == 0) {  // axis-aligned
      pa.R.setIdentity();
      u = Vec::Unit(c % SQ::Dim);
    }
    const double L = std::max(a.max_semi_axis(), b.max_semi_axis());
    pb.t = pa.t + u * 2.5 * (a.max_semi_axis() + b.max_semi_axis());  // clearly apart
    const ClosestPointsResult<SQ::Dim> r0 = closest_points(a, pa, b, pb);
    REQUIRE(r0.status == Status::Solved);
    for (const double dl : deltas) {
      const double delta = dl * L;
      Pose pb2 = pb;
      pb2.t = pb.t - (r0.distance - delta) * r0.normal;
      const ClosestPointsResult<SQ::Dim> r = closest_points(a, pa, b, pb2);
      INFO("case ", c, " dim ", SQ::Dim, " delta ", delta, " status ", std::string(to_string(r.status)), " d ", r.distance);
      INFO(describe(a, pa) << " | " << describe(b, pb2));
      if (delta > 0.0) {
        CHECK(r.status == Status::Solved);
        CHECK(std::fabs(r.distance - delta) <= 1e-8);
      } else if (delta == 0.0) {
        CHECK((r.status == Status::Solved || r.status == Status::Intersecting));
        CHECK(std::fabs(r.distance) <= 1e-8);
      } else {
        CHECK((r.status == Status::Intersecting || (r.status == Status::Solved && r.distance <= -delta + 1e-8)));
      }
      n_solved += r.status == Status::Solved;
      n_intersecting += r.status == Status::Intersecting;
      // the critical proxies of the same pair, both ways; B's centre is outside A (and A's outside B)
      // whenever delta >= 0
      const CriticalProxyResult<SQ::Dim> pab = critical_proxy(a, pa, b, pb2), pba = critical_proxy(b, pb2, a, pa);
      for (const CriticalProxyResult<SQ::Dim>* p : {&pab, &pba}) {
        INFO("proxy h ", p->h, " h_lower ", p->h_lower, " status ", std::string(to_string(p->status)));
        if (delta >= 0.0) CHECK(p->status == Status::Solved);
        // the same classification as the closest points (a vertex on a vertex may slide past for delta < 0)
        if (std::fabs(dl) >= 1e-6) CHECK((p->h > 0.0) == (r.status == Status::Solved && r.distance > 0.0));
        ++n_proxies;
      }
    }
  }
}
}  // namespace

TEST_CASE("near contact over eps in [0.1, 2]: gaps down to 1e-9 L, touching and overlapping, 3D and 2D") {
  int solved = 0, intersecting = 0, proxies = 0;
  near_contact<Superquadric3>(std::max(60, sqam_test::g_cases / 8), solved, intersecting, proxies);
  near_contact<Superquadric2>(std::max(60, sqam_test::g_cases / 8), solved, intersecting, proxies);
  MESSAGE("near contact: ", solved, " closest points solved, ", intersecting, " intersecting, ", proxies, " proxies");
  CHECK(intersecting > 0);
}

// Ellipsoid (ellipse) pairs take the dual solve (proximity.cpp ellipsoid_distance); the general
// solver on the same shapes with eps = 1 - 1e-12 (not exactly 1: the primal Newton / GJK path) is
// the reference. Rotated and axis-aligned (the other centre on an axis), disjoint, near contact
// and overlapping; cold and warm (after a 1e-3 L motion).
TEST_CASE("ellipsoid pairs: the dual solve agrees with the general solver and is certified, 3D and 2D") {
  const int cases = std::max(200, sqam_test::g_cases / 4);
  const double near_one = 1.0 - 1e-12;
  int solved = 0, intersecting = 0;
  for (int c = 0; c < cases; ++c) {
    const Vec3 aa(uniform(0.02, 0.6), uniform(0.02, 0.6), uniform(0.02, 0.6)), ab(uniform(0.02, 0.6), uniform(0.02, 0.6), uniform(0.02, 0.6));
    Superquadric3 a, b, a_ref, b_ref;
    REQUIRE(a.init(aa, 1.0, 1.0).ok());
    REQUIRE(b.init(ab, 1.0, 1.0).ok());
    REQUIRE(a_ref.init(aa, near_one, near_one).ok());
    REQUIRE(b_ref.init(ab, near_one, near_one).ok());
    Pose3 pa = rand_pose3(0.3), pb = rand_pose3(0.0);
    const double L = std::max(aa.maxCoeff(), ab.maxCoeff());
    const double reach = (c % 5 == 0 ? uniform(0.2, 0.6) : uniform(0.5, 1.6)) * (aa.maxCoeff() + ab.maxCoeff());
    if (c % 3 == 0) {
      pa.R.setIdentity();
      pb.R.setIdentity();
      pb.t = pa.t + Vec3::Unit(c % 9 / 3) * reach;
    } else {
      pb.t = pa.t + Vec3(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1)).normalized() * reach;
    }
    const ClosestPoints3 r = closest_points(a, pa, b, pb), g = closest_points(a_ref, pa, b_ref, pb);
    INFO("case " << c << " " << describe(a, pa) << " | " << describe(b, pb) << " status " << std::string(to_string(r.status))
                 << " d " << r.distance << " general " << std::string(to_string(g.status)) << " " << g.distance);
    REQUIRE((r.status == Status::Solved || r.status == Status::Intersecting));
    CHECK(r.status == g.status);
    if (r.status == Status::Intersecting) {
      ++intersecting;
      continue;
    }
    ++solved;
    CHECK(std::fabs(r.distance - g.distance) <= 1e-9 * L);
    typename Superquadric3::Eval ev;
    a.eval_world(pa, r.point_a, ev, 0);
    CHECK(std::fabs(ev.F) <= 1e-12);
    b.eval_world(pb, r.point_b, ev, 0);
    CHECK(std::fabs(ev.F) <= 1e-12);
    CHECK(std::fabs((r.point_b - r.point_a).norm() - r.distance) <= 1e-12 * L);
    CHECK(r.distance - support_gap_bound(a, pa, b, pb, r.certificate) <= 1e-9 * L);
    CHECK(std::fabs(support_gap_bound(a, pa, b, pb, r.certificate) - r.lower_bound) <= 1e-12);
    // warm after a small motion of B: same answer as cold
    Pose3 pb2 = pb;
    pb2.t += Vec3(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1)) * 1e-3 * L;
    const ClosestPoints3 cold = closest_points(a, pa, b, pb2), warm = closest_points(a, pa, b, pb2, &r.warm);
    CHECK(warm.status == cold.status);
    if (warm.status == Status::Solved && cold.status == Status::Solved) {
      CHECK(std::fabs(warm.distance - cold.distance) <= 1e-9 * L);
      CHECK(warm.iterations <= 4);
    }
  }
  CHECK(solved > cases / 3);
  CHECK(intersecting > 0);
  // 2D: ellipses against the general solver
  for (int c = 0; c < cases; ++c) {
    const Vec2 aa(uniform(0.02, 0.6), uniform(0.02, 0.6)), ab(uniform(0.02, 0.6), uniform(0.02, 0.6));
    Superquadric2 a, b, a_ref, b_ref;
    REQUIRE(a.init(aa, 1.0).ok());
    REQUIRE(b.init(ab, 1.0).ok());
    REQUIRE(a_ref.init(aa, near_one).ok());
    REQUIRE(b_ref.init(ab, near_one).ok());
    Pose2 pa = rand_pose2(0.3), pb = rand_pose2(0.0);
    const double L = std::max(aa.maxCoeff(), ab.maxCoeff());
    const double t = uniform(-M_PI, M_PI);
    pb.t = pa.t + Vec2(std::cos(t), std::sin(t)) * uniform(0.2, 1.6) * (aa.maxCoeff() + ab.maxCoeff());
    const ClosestPoints2 r = closest_points(a, pa, b, pb), g = closest_points(a_ref, pa, b_ref, pb);
    INFO("2D case " << c << " " << describe(a, pa) << " | " << describe(b, pb));
    REQUIRE((r.status == Status::Solved || r.status == Status::Intersecting));
    CHECK(r.status == g.status);
    if (r.status == Status::Solved) {
      CHECK(std::fabs(r.distance - g.distance) <= 1e-9 * L);
      CHECK(r.distance - support_gap_bound(a, pa, b, pb, r.certificate) <= 1e-9 * L);
    }
  }
}
