// The 3D local planner (whole_body_planner.hpp): derivatives vs finite differences, a run over a
// low wall without heap use, and the errors of init() and run() naming the field. Its agreement
// with the Python reference is python/tests/test_whole_body_cpp.py.
#include <doctest/doctest.h>

#include <sqam/whole_body_planner.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "test_support.hpp"

#include "alloc_counter.hpp"

using sqam_test::g_allocations;

using namespace sqam;

namespace {

/// A low wall across the path: x in [0.3, 0.5], |y| <= 0.6, z in [0, 1] (the arm passes 6.5 cm over it).
struct Wall {
  Superquadric3 sq;
  Pose3 pose;
  Wall() {
    REQUIRE(sq.init(Vec3(0.1, 0.6, 0.5), 0.1, 0.1).ok());
    pose.t = Vec3(0.4, 0.0, 0.5);
  }
};

AerialManipulator make_am() {
  AerialManipulator am;
  REQUIRE(am.init(AMSettings{}).ok());
  return am;
}

Vec7 random_state() {
  return (Vec7() << sqam_test::uniform(-0.4, 0.6), sqam_test::uniform(-0.3, 0.3), sqam_test::uniform(1.1, 1.3),
          sqam_test::uniform(-0.6, 0.6), sqam_test::uniform(-0.5, 0.5), sqam_test::uniform(-0.3, 0.3),
          sqam_test::uniform(-0.5, 0.5))
      .finished();
}

}  // namespace

TEST_CASE("the gradient is that of W with re-solved proxies; d2_zu W and the eef Jacobian are exact") {
  const AerialManipulator am = make_am();
  Wall w;
  LocalPlannerSettings st;
  st.margin = 0.1;  // a smooth stiffness: central differences resolve it
  st.d0 = 0.02;
  WholeBodyPlanner pl;
  REQUIRE(pl.init(am, st, WholeBodySettings{}, &w.sq, &w.pose, 1).ok());
  const int cases = std::max(20, sqam_test::g_cases / 50);
  int checked = 0;
  for (int c = 0; c < cases; ++c) {
    const Vec7 z = random_state();
    const Vec4 u(sqam_test::uniform(0.0, 1.0), sqam_test::uniform(-0.2, 0.2), sqam_test::uniform(1.0, 1.2),
                 sqam_test::uniform(-3.0, 3.0));
    WholeBodyEval ev, a, b;
    pl.evaluate(z, u, 2, ev);
    if (ev.active_pairs == 0 || !(ev.min_distance > 0.0) || ev.min_distance > st.margin + 0.05) continue;
    const double h = 1e-6;
    Vec7 g_fd;
    for (int k = 0; k < 7; ++k) {
      pl.evaluate(z + h * Vec7::Unit(k), u, 0, a);
      pl.evaluate(z - h * Vec7::Unit(k), u, 0, b);
      g_fd[k] = (a.W - b.W) / (2 * h);
    }
    pl.evaluate(z, u, 2, ev);
    Mat74 Hzu_fd;
    for (int k = 0; k < 4; ++k) {
      pl.evaluate_frozen(z, u + h * Vec4::Unit(k), 1, a);
      pl.evaluate_frozen(z, u - h * Vec4::Unit(k), 1, b);
      Hzu_fd.col(k) = (a.grad - b.grad) / (2 * h);
    }
    CHECK((g_fd - ev.grad).cwiseAbs().maxCoeff() <= 1e-4 * (ev.grad.cwiseAbs().maxCoeff() + 1e-6));
    CHECK((Hzu_fd - ev.hess_zu).cwiseAbs().maxCoeff() <= 1e-6 * ev.hess_zu.cwiseAbs().maxCoeff());
    Vec4 e, ep, em;
    Mat47 J, J_fd;
    whole_body_eef(am, z, e, &J);
    for (int k = 0; k < 7; ++k) {
      whole_body_eef(am, z + h * Vec7::Unit(k), ep);
      whole_body_eef(am, z - h * Vec7::Unit(k), em);
      J_fd.col(k) = (ep - em) / (2 * h);
    }
    CHECK((J_fd - J).cwiseAbs().maxCoeff() <= 1e-8);
    ++checked;
  }
  CHECK(checked >= cases / 10);
}

TEST_CASE("run() carries the arm over the wall to the target without touching the heap") {
  const AerialManipulator am = make_am();
  Wall w;
  WholeBodyPlanner* pl = new WholeBodyPlanner;  // large object: set-up may allocate
  REQUIRE(pl->init(am, LocalPlannerSettings{}, WholeBodySettings{}, &w.sq, &w.pose, 1).ok());
  const Vec7 z0(-1.0, 0.0, 1.2, 0.0, 0.0, 0.0, 0.0);
  Vec4 e0;
  whole_body_eef(am, z0, e0);
  const Vec4 target(1.2, 0.0, e0[2], 0.0);
  constexpr int n = 80;
  std::vector<double> u(4 * n), s(n), so(kPlannerMaxSamples), zo(7 * kPlannerMaxSamples), uo(4 * kPlannerMaxSamples);
  for (int k = 0; k < n; ++k) {
    const double t = k / double(n - 1);
    for (int c = 0; c < 4; ++c) u[4 * k + c] = e0[c] + t * (target[c] - e0[c]);
    s[k] = t;
  }
  const long before = g_allocations.load();
  const WholeBodyPlanInfo info = pl->run(z0, u.data(), s.data(), n, kPlannerMaxSamples, so.data(), zo.data(), uo.data());
  CHECK(g_allocations.load() == before);
  CHECK(info.status == Status::Solved);
  CHECK(info.min_distance > 0.0);
  CHECK(info.min_distance < 0.1);  // the wall was seen
  CHECK(info.samples == info.path_samples + info.settle_steps);
  CHECK(info.evaluations > info.steps);
  Vec7 zf;
  for (int c = 0; c < 7; ++c) zf[c] = zo[7 * (info.samples - 1) + c];
  Vec4 ef;
  whole_body_eef(am, zf, ef);
  CHECK((ef - target).head<3>().norm() < 1e-3);
  CHECK(std::fabs(ef[3] - target[3]) < 1e-3);
  // a second run on the same planner (warm starts reset) gives the same samples
  std::vector<double> zo2(zo.size());
  const WholeBodyPlanInfo again = pl->run(z0, u.data(), s.data(), n, kPlannerMaxSamples, so.data(), zo2.data(), uo.data());
  CHECK(again.samples == info.samples);
  CHECK(std::equal(zo.begin(), zo.begin() + 7 * info.samples, zo2.begin()));
  delete pl;
}

TEST_CASE("invalid settings and inputs name the field") {
  const AerialManipulator am = make_am();
  Wall w;
  WholeBodyPlanner pl;
  double u[8] = {0, 0, 1, 0, 1, 0, 1, 0}, s[2] = {0.0, 1.0}, so[4], zo[28], uo[16];
  CHECK(pl.run(Vec7::Zero(), u, s, 2, 4, so, zo, uo).status == Status::NotInitialized);
  auto field = [](const ValidationError& e) { return std::string(e.field); };
  WholeBodySettings wb;
  wb.k_pitch = -1.0;
  CHECK(field(pl.init(am, LocalPlannerSettings{}, wb, &w.sq, &w.pose, 1)) == "whole_body.k_pitch");
  wb = WholeBodySettings{};
  wb.max_steps = 0;
  CHECK(field(pl.init(am, LocalPlannerSettings{}, wb, &w.sq, &w.pose, 1)) == "whole_body.max_steps");
  LocalPlannerSettings st;
  st.margin = -1.0;
  CHECK(field(pl.init(am, st, WholeBodySettings{}, &w.sq, &w.pose, 1)) == "local_planner.margin");
  const ValidationError negative = pl.init(am, LocalPlannerSettings{}, WholeBodySettings{}, &w.sq, &w.pose, -1);
  CHECK(field(negative) == "obstacles");
  CHECK(negative.code == Error::InvalidDimension);
  Pose3 bad = w.pose;
  bad.R(0, 0) = 2.0;
  const ValidationError eb = pl.init(am, LocalPlannerSettings{}, WholeBodySettings{}, &w.sq, &bad, 1);
  CHECK(field(eb) == "obstacle_poses");
  CHECK(eb.index == 0);
  CHECK_FALSE(pl.initialized());
  REQUIRE(pl.init(am, LocalPlannerSettings{}, WholeBodySettings{}, &w.sq, &w.pose, 1).ok());
  Vec7 z0 = Vec7::Zero();
  z0[2] = 2.0;
  CHECK(pl.run(z0, u, s, 2, 4, so, zo, uo).status != Status::InvalidInput);
  double s_bad[2] = {0.5, 0.2};
  WholeBodyPlanInfo r = pl.run(z0, u, s_bad, 2, 4, so, zo, uo);
  CHECK(r.status == Status::InvalidInput);
  CHECK(field(r.input) == "s_via");
  CHECK(r.input.index == 1);
  u[5] = std::nan("");
  CHECK(field(pl.run(z0, u, s, 2, 4, so, zo, uo).input) == "u_via");
  u[5] = 0.0;
  z0[3] = std::nan("");
  CHECK(field(pl.run(z0, u, s, 2, 4, so, zo, uo).input) == "z0");
  z0[3] = 0.0;
  CHECK(field(pl.run(z0, u, s, 2, 1, so, zo, uo).input) == "capacity");
  CHECK(field(pl.run(z0, u, s, 1, 4, so, zo, uo).input) == "u_via");
}

TEST_CASE("spatial index: the wall among 100 boxes, the culled evaluations and run() equal the all-obstacle ones") {
  const AerialManipulator am = make_am();
  Wall w;
  std::vector<Superquadric3> sq{w.sq};
  std::vector<Pose3> pose{w.pose};
  for (int k = 0; static_cast<int>(sq.size()) < 100; ++k) {
    const Vec3 c(1.3 * (k % 12 - 6) + sqam_test::uniform(-0.2, 0.2), 1.3 * (k / 12 - 5) + sqam_test::uniform(-0.2, 0.2),
                 sqam_test::uniform(0.3, 1.8));
    if (std::fabs(c.y()) < 1.2 && c.x() > -2.2 && c.x() < 2.2) continue;  // the corridor of the run
    Superquadric3 q;
    REQUIRE(q.init(Vec3(sqam_test::uniform(0.1, 0.4), sqam_test::uniform(0.1, 0.4), sqam_test::uniform(0.1, 0.6)),
                   sqam_test::uniform(0.1, 2.0), sqam_test::uniform(0.1, 2.0))
                .ok());
    Pose3 P;
    const double a = sqam_test::uniform(-kPi, kPi);
    P.R << std::cos(a), -std::sin(a), 0.0, std::sin(a), std::cos(a), 0.0, 0.0, 0.0, 1.0;
    P.t = c;
    sq.push_back(q);
    pose.push_back(P);
  }
  auto* on = new WholeBodyPlanner;
  auto* off = new WholeBodyPlanner;
  REQUIRE(on->init(am, LocalPlannerSettings{}, WholeBodySettings{}, sq.data(), pose.data(), 100).ok());
  REQUIRE(off->init(am, LocalPlannerSettings{}, WholeBodySettings{}, sq.data(), pose.data(), 100).ok());
  off->set_spatial_index(false);
  int pairs = 0;
  for (int c = 0; c < std::max(50, sqam_test::g_cases / 20); ++c) {
    Vec7 z = random_state();
    z.head<2>() = Vec2(sqam_test::uniform(-8.0, 8.0), sqam_test::uniform(-7.0, 7.0));
    const Vec4 u(z[0] + 0.5, z[1], 1.1, 0.3);
    WholeBodyEval a, b;
    on->evaluate(z, u, 2, a);
    off->evaluate(z, u, 2, b);
    CHECK(a.W == b.W);
    CHECK(a.grad == b.grad);
    CHECK(a.hess == b.hess);
    CHECK(a.min_distance == b.min_distance);
    CHECK(a.active_pairs == b.active_pairs);
    CHECK(on->visited_obstacles() < 30);
    CHECK(off->visited_obstacles() == 100);
    pairs += a.active_pairs;
  }
  CHECK(pairs > 0);
  const Vec7 z0(-1.0, 0.0, 1.2, 0.0, 0.0, 0.0, 0.0);
  Vec4 e0;
  whole_body_eef(am, z0, e0);
  constexpr int n = 80;
  std::vector<double> u(4 * n), s(n), so(kPlannerMaxSamples), za(7 * kPlannerMaxSamples), zb(za.size()),
      uo(4 * kPlannerMaxSamples);
  for (int k = 0; k < n; ++k) {
    const double t = k / double(n - 1);
    for (int c = 0; c < 4; ++c) u[4 * k + c] = e0[c] + t * ((c == 0 ? 1.2 : c == 3 ? 0.0 : e0[c]) - e0[c]);
    s[k] = t;
  }
  const long before = g_allocations.load();
  const WholeBodyPlanInfo ia = on->run(z0, u.data(), s.data(), n, kPlannerMaxSamples, so.data(), za.data(), uo.data());
  CHECK(g_allocations.load() == before);
  const WholeBodyPlanInfo ib = off->run(z0, u.data(), s.data(), n, kPlannerMaxSamples, so.data(), zb.data(), uo.data());
  CHECK(ia.status == Status::Solved);
  CHECK(ia.samples == ib.samples);
  CHECK(ia.evaluations == ib.evaluations);
  CHECK(za == zb);
  delete on;
  delete off;
}
