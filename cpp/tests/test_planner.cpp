// Equilibrium-manifold local planner: derivatives vs finite differences, no heap use in run().
#include <doctest/doctest.h>

#include <sqam/obstacle_grid.hpp>
#include <sqam/planar_planner.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <set>
#include <vector>

#include "test_support.hpp"

#include "alloc_counter.hpp"

using sqam_test::g_allocations;

using namespace sqam;

namespace {

/// The lab scene's two cuboids (top view) with a 0.6 m gap along y = 0.
struct Scene {
  Superquadric2 sq[2];
  Pose2 pose[2];
  Scene() {
    sq[0].init({0.2, 0.155}, 0.1);
    sq[1].init({0.24, 0.195}, 0.1);
    for (int k = 0; k < 2; ++k) pose[k].R << 0.0, -1.0, 1.0, 0.0;
    pose[0].t = {0.0, 0.5};
    pose[1].t = {0.0, -0.54};
  }
};

AerialManipulator make_am() {
  AerialManipulator am;
  REQUIRE(am.init(AMSettings{}).ok());
  return am;
}

/// run() from z0 = (-1.2, 0, 0, 0, 0) along n via points straight to the end-effector at (0.30, 0)
/// (through the gap), counting heap allocations; the outputs' rows in zo.
struct GapRun {
  LocalPlanInfo info;
  long allocations = 0;
  std::vector<double> so, zo, uo;
  GapRun(PlanarPlanner& pl, const AerialManipulator& am, int n)
      : so(kPlannerMaxSamples), zo(5 * kPlannerMaxSamples), uo(3 * kPlannerMaxSamples) {
    const Vec5 z0(-1.2, 0.0, 0.0, 0.0, 0.0);
    const Vec3 e0 = planar_eef(am, z0);
    std::vector<double> u(3 * n), s(n);
    for (int k = 0; k < n; ++k) {
      const double t = k / double(n - 1);
      u[3 * k] = e0.x() + t * (0.30 - e0.x());
      u[3 * k + 1] = 0.0;
      u[3 * k + 2] = 0.0;
      s[k] = t;
    }
    const long before = g_allocations.load();
#ifdef EIGEN_RUNTIME_NO_MALLOC
    Eigen::internal::set_is_malloc_allowed(false);
#endif
    info = pl.run(z0, u.data(), s.data(), n, kPlannerMaxSamples, so.data(), zo.data(), uo.data());
#ifdef EIGEN_RUNTIME_NO_MALLOC
    Eigen::internal::set_is_malloc_allowed(true);
#endif
    allocations = g_allocations.load() - before;
  }
};

}  // namespace

TEST_CASE("frozen-proxy gradient and Hessians match central differences") {
  const AerialManipulator am = make_am();
  Scene sc;
  const int cases = std::max(20, sqam_test::g_cases / 50);
  int checked = 0;
  for (int c = 0; c < cases; ++c) {
    Vec5 z(sqam_test::uniform(-0.6, -0.3), sqam_test::uniform(-0.08, 0.08), sqam_test::uniform(-0.3, 0.3),
           sqam_test::uniform(-0.4, 0.4), sqam_test::uniform(-0.4, 0.4));
    const Vec3 u(sqam_test::uniform(0.0, 0.4), sqam_test::uniform(-0.1, 0.1), sqam_test::uniform(-0.5, 0.5));
    LocalPlannerSettings st;
    PlanarPlanner pl;
    REQUIRE(pl.init(am, st, sc.sq, sc.pose, 2).ok());
    PotentialEval ev;
    pl.evaluate(z, u, 2, ev);
    if (ev.active_pairs == 0 || ev.min_distance <= 0.0) continue;
    // move the closest pair into the stiffness transition (e = 0.4 d0)
    st.margin = ev.min_distance - 0.4 * st.d0;
    if (st.margin < 0.0) continue;
    REQUIRE(pl.init(am, st, sc.sq, sc.pose, 2).ok());
    pl.evaluate(z, u, 2, ev);
    const double h = 1e-6;
    Vec5 g_fd;
    Mat5 H_fd;
    Mat53 Hzu_fd;
    PotentialEval a, b;
    for (int k = 0; k < 5; ++k) {
      const Vec5 dz = h * Vec5::Unit(k);
      pl.evaluate_frozen(z + dz, u, 1, a);
      pl.evaluate_frozen(z - dz, u, 1, b);
      g_fd[k] = (a.W - b.W) / (2 * h);
      H_fd.col(k) = (a.grad - b.grad) / (2 * h);
    }
    for (int k = 0; k < 3; ++k) {
      pl.evaluate_frozen(z, u + h * Vec3::Unit(k), 1, a);
      pl.evaluate_frozen(z, u - h * Vec3::Unit(k), 1, b);
      Hzu_fd.col(k) = (a.grad - b.grad) / (2 * h);
    }
    const double sg = ev.grad.cwiseAbs().maxCoeff() + 1e-9, sH = ev.hess.cwiseAbs().maxCoeff();
    CHECK((g_fd - ev.grad).cwiseAbs().maxCoeff() <= 1e-5 * sg);
    CHECK((H_fd - ev.hess).cwiseAbs().maxCoeff() <= 1e-5 * sH);
    CHECK((Hzu_fd - ev.hess_zu).cwiseAbs().maxCoeff() <= 1e-5 * ev.hess_zu.cwiseAbs().maxCoeff());
    ++checked;
  }
  CHECK(checked >= cases / 4);
}

TEST_CASE("run() integrates through the gap without touching the heap") {
  const AerialManipulator am = make_am();
  Scene sc;
  PlanarPlanner* pl = new PlanarPlanner;  // large object: set-up may allocate
  REQUIRE(pl->init(am, LocalPlannerSettings{}, sc.sq, sc.pose, 2).ok());
  const GapRun r(*pl, am, 60);
  const LocalPlanInfo& info = r.info;
  const std::vector<double>& zo = r.zo;
  CHECK(r.allocations == 0);
  CHECK(info.status == Status::Solved);
  CHECK(info.min_distance > 0.0);
  const int last = info.samples - 1;
  Vec5 zf;
  for (int c = 0; c < 5; ++c) zf[c] = zo[5 * last + c];
  const Vec3 ef = planar_eef(am, zf);
  CHECK(std::hypot(ef.x() - 0.30, ef.y()) < 1e-3);
  // the vehicle stays west of the gap (0.78 m across its discs > 0.6 m): only the arm passes
  CHECK(zf.x() < -0.3);
  delete pl;
}

TEST_CASE("invalid settings and inputs are reported") {
  const AerialManipulator am = make_am();
  Scene sc;
  PlanarPlanner pl;
  LocalPlannerSettings st;
  st.margin = -1.0;
  CHECK(pl.init(am, st, sc.sq, sc.pose, 2).code == Error::InvalidParameter);
  CHECK(pl.init(am, LocalPlannerSettings{}, sc.sq, sc.pose, -1).code == Error::InvalidDimension);
  CHECK(pl.init(am, LocalPlannerSettings{}, nullptr, nullptr, 2).code == Error::InvalidDimension);
  REQUIRE(pl.init(am, LocalPlannerSettings{}, sc.sq, sc.pose, 2).ok());
  double u[6] = {0, 0, 0, 1, 0, 0}, s[2] = {0.0, std::nan("")}, so[4], zo[20], uo[12];
  CHECK(pl.run(Vec5::Zero(), u, s, 2, 4, so, zo, uo).status == Status::InvalidInput);
}

TEST_CASE("the paper's W_px and eq. 10c: run() touches no heap, the flow moves the proxies, inputs validated") {
  const AerialManipulator am = make_am();
  Scene sc;
  LocalPlannerSettings st;
  st.paper_potential = true;
  st.proxy_flow = true;
  st.k_post = 0.0;
  PlanarPlanner* pl = new PlanarPlanner;
  REQUIRE(pl->init(am, st, sc.sq, sc.pose, 2).ok());
  const GapRun r(*pl, am, 40);
  const LocalPlanInfo& info = r.info;
  const std::vector<double>& zo = r.zo;
  CHECK(r.allocations == 0);
  CHECK(info.status != Status::InvalidInput);
  CHECK(info.samples > 2);
  CHECK(info.proxy_substeps > 0);
  bool finite = true;
  for (int k = 0; k < 5 * info.samples; ++k) finite = finite && std::isfinite(zo[k]);
  CHECK(finite);
  // a flowing pair keeps its gammas on the parameter range (eq. 4)
  for (int i = 0; i < kNumRobotSQs; ++i)
    for (int j = 0; j < 2; ++j) {
      CHECK(std::fabs(pl->pair(i, j).gamma_robot) <= kPi + 1e-12);
      CHECK(std::fabs(pl->pair(i, j).gamma_obstacle) <= kPi + 1e-12);
    }
  delete pl;
  LocalPlannerSettings bad;
  bad.proxy_flow = true;  // eq. 10c is the flow of the paper's W_px
  PlanarPlanner p2;
  CHECK(p2.init(am, bad, sc.sq, sc.pose, 2).code == Error::InvalidParameter);
  bad.paper_potential = true;
  bad.alpha = 0.0;
  CHECK(p2.init(am, bad, sc.sq, sc.pose, 2).code == Error::InvalidParameter);
}

namespace {

/// The lab gap's two cuboids and n - 2 seeded posed 2D SQs (semi-axes 0.1 to 0.5 m, eps 0.1 to 2)
/// on a jittered 1.2 m lattice around the origin, leaving the corridor of the gap run free.
struct Field {
  std::vector<Superquadric2> sq;
  std::vector<Pose2> pose;
  explicit Field(int n) {
    const Scene lab;  // the gap of the runs first
    for (int k = 0; k < 2; ++k) {
      sq.push_back(lab.sq[k]);
      pose.push_back(lab.pose[k]);
    }
    const int cols = static_cast<int>(std::ceil(std::sqrt(n + 12.0)));
    for (int k = 0; static_cast<int>(sq.size()) < n; ++k) {
      const double x = 1.2 * (k % cols - cols / 2) + sqam_test::uniform(-0.2, 0.2);
      const double y = 1.2 * (k / cols - cols / 2) + sqam_test::uniform(-0.2, 0.2);
      if (std::fabs(y) < 1.3 && x > -2.6 && x < 1.3) continue;  // the corridor of the runs
      Superquadric2 q;
      REQUIRE(q.init({sqam_test::uniform(0.1, 0.5), sqam_test::uniform(0.1, 0.3)}, sqam_test::uniform(0.1, 2.0)).ok());
      Pose2 P;
      const double a = sqam_test::uniform(-kPi, kPi);
      P.R << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
      P.t = {x, y};
      sq.push_back(q);
      pose.push_back(P);
    }
  }
};

void check_same(const PotentialEval& a, const PotentialEval& b) {
  CHECK(a.W == b.W);
  CHECK(a.W_px == b.W_px);
  CHECK(a.active_pairs == b.active_pairs);
  CHECK(a.min_distance == b.min_distance);
  CHECK(a.grad == b.grad);
  CHECK(a.hess == b.hess);
  CHECK(a.hess_zu == b.hess_zu);
}

}  // namespace

TEST_CASE("ObstacleGrid: every disc overlapping the box is found once, ascending") {
  const int n = 300;
  std::vector<double> x(n), y(n), r(n);
  for (int j = 0; j < n; ++j) {
    x[j] = sqam_test::uniform(-20.0, 20.0);
    y[j] = sqam_test::uniform(-5.0, 5.0);
    r[j] = j == 7 ? 8.0 : sqam_test::uniform(0.05, 0.6);  // one large disc among small ones
  }
  ObstacleGrid g;
  g.build(x.data(), y.data(), r.data(), n);
  CHECK(g.cells() <= 4 * n + 16);
  std::vector<int> out(n);
  const int cases = std::max(200, sqam_test::g_cases / 5);
  for (int c = 0; c < cases; ++c) {
    const double cx = sqam_test::uniform(-25.0, 25.0), cy = sqam_test::uniform(-8.0, 8.0);
    const double hw = sqam_test::uniform(0.0, 2.0), hh = sqam_test::uniform(0.0, 2.0);
    const int k = g.query(cx - hw, cy - hh, cx + hw, cy + hh, out.data());
    CHECK(std::is_sorted(out.begin(), out.begin() + k));
    CHECK(std::set<int>(out.begin(), out.begin() + k).size() == static_cast<size_t>(k));
    const std::set<int> found(out.begin(), out.begin() + k);
    for (int j = 0; j < n; ++j) {  // the disc meets the box: it must be found
      const double dx = std::max(std::fabs(x[j] - cx) - hw, 0.0), dy = std::max(std::fabs(y[j] - cy) - hh, 0.0);
      if (std::hypot(dx, dy) <= r[j]) CHECK(found.count(j) == 1);
    }
  }
  g.set_all(true);
  CHECK(g.query(100.0, 100.0, 101.0, 101.0, out.data()) == n);
  g.set_all(false);
  CHECK(g.query(100.0, 100.0, 101.0, 101.0, out.data()) == 0);
  // an infinite cull distance (or discs too large to grid): every query returns every obstacle
  r[3] = std::numeric_limits<double>::infinity();
  ObstacleGrid inf;
  inf.build(x.data(), y.data(), r.data(), n);
  CHECK(inf.all());
  inf.set_all(false);
  CHECK(inf.query(100.0, 100.0, 101.0, 101.0, out.data()) == n);
}

TEST_CASE("spatial index: 120 obstacles, the culled evaluations and run() equal the all-obstacle ones, no heap") {
  const AerialManipulator am = make_am();
  const Field f(120);
  for (const bool paper : {false, true}) {
    LocalPlannerSettings st;
    st.paper_potential = paper;
    if (paper) st.margin = 0.3;  // d' in F's units
    PlanarPlanner on, off;
    REQUIRE(on.init(am, st, f.sq.data(), f.pose.data(), 120).ok());
    REQUIRE(off.init(am, st, f.sq.data(), f.pose.data(), 120).ok());
    off.set_spatial_index(false);
    CHECK(on.spatial_index());
    CHECK_FALSE(off.spatial_index());
    int active = 0;
    for (int c = 0; c < std::max(50, sqam_test::g_cases / 20); ++c) {
      const Vec5 z(sqam_test::uniform(-7.0, 7.0), sqam_test::uniform(-7.0, 7.0), sqam_test::uniform(-kPi, kPi),
                   sqam_test::uniform(-1.0, 1.0), sqam_test::uniform(-1.0, 1.0));
      const Vec3 u(sqam_test::uniform(-7.0, 7.0), sqam_test::uniform(-7.0, 7.0), sqam_test::uniform(-kPi, kPi));
      PotentialEval a, b;
      on.evaluate(z, u, 2, a);
      off.evaluate(z, u, 2, b);
      check_same(a, b);
      CHECK(on.visited_obstacles() < 30);
      CHECK(off.visited_obstacles() == 120);
      active += a.active_pairs;
    }
    CHECK(active > 0);
    on.reset();
    off.reset();
    const GapRun ra(on, am, 40), rb(off, am, 40);
    CHECK(ra.allocations == 0);
    CHECK(ra.info.samples == rb.info.samples);
    CHECK(ra.info.evaluations == rb.info.evaluations);
    CHECK(ra.zo == rb.zo);
    CHECK(ra.so == rb.so);
  }
}
