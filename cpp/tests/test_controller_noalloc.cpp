// Controller real-time contract: step() performs no heap allocation. Global operator new /
// delete are replaced by counting versions; set-up (init, set_obstacles, reset) is excluded.
// Built with -DSQAM_CHECK_RUNTIME_MALLOC=ON, Eigen additionally asserts inside step().
#include <doctest/doctest.h>

#include <sqam/controller.hpp>
#include <sqam/sim/closed_loop.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <cstdlib>
#include <memory>
#include <new>
#include <vector>

#include "test_support.hpp"

#include "alloc_counter.hpp"

using namespace sqam;
using namespace sqam::sim;
using namespace sqam_test;

TEST_CASE("the counter sees allocations") {
  g_news = 0;
  g_counting = true;
  auto* v = new std::vector<int>(100);
  g_counting = false;
  delete v;
  CHECK(g_news.load() >= 2);
}

TEST_CASE("Controller::step does not allocate: hover, approach, relaxed rows, invalid input") {
  auto ctrl = std::make_unique<Controller>();
  REQUIRE(ctrl->init(AMSettings{}).ok());
  std::vector<Obstacle> obs(20);
  for (int j = 0; j < 20; ++j) {
    REQUIRE(obs[j].shape.init(Vec3(0.2, 0.155, 0.515), 0.1 + 0.05 * (j % 3), 0.1 + 0.4 * (j % 2)).ok());
    const double a = 2.0 * kPi * j / 20.0, r = j < 3 ? 0.9 : 3.0 + 0.2 * j;
    obs[j].pose.t = Vec3(r * std::cos(a), r * std::sin(a), 1.0);
  }
  REQUIRE(ctrl->set_obstacles(obs.data(), 20).ok());
  Vec6 q0;
  q0 << 0, 0, 1, 0, 0, 0;
  REQUIRE(ctrl->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  std::vector<Pose3> poses(20);
  for (int j = 0; j < 20; ++j) poses[j] = obs[j].pose;
  ControlInput in;
  ControlOutput out;
  int solved = 0, relaxed = 0, invalid = 0;
  const int steps = std::max(200, g_cases);
  g_news = 0;
  g_counting = true;
  for (int k = 0; k < steps; ++k) {
    in.q = q0;
    in.q[0] = 0.4 * std::sin(1e-3 * k);
    in.q_dot[0] = 0.4 * std::cos(1e-3 * k);
    in.q_dot[1] = (k % 50 == 0) ? 3.0 : 0.0;  // occasional violent approach: relaxed rows
    in.theta[0] = 0.8 * std::sin(3e-3 * k);
    in.theta_dot[0] = 2.4 * std::cos(3e-3 * k);
    in.q_t = q0;
    in.q_t[1] = 0.8;
    in.obstacle_poses = (k % 7 == 0) ? poses.data() : nullptr;
    if (k % 97 == 0) in.q[2] = std::numeric_limits<double>::quiet_NaN();
    if (k % 89 == 0) in.q[4] = kPi / 2;
    const Status st = ctrl->step(in, out);
    solved += st == Status::Solved;
    relaxed += st == Status::SolvedRelaxed;
    invalid += st == Status::InvalidInput;
  }
  g_counting = false;
  MESSAGE("steps " << steps << ": solved " << solved << ", relaxed " << relaxed << ", invalid " << invalid);
  CHECK(g_news.load() == 0);
  CHECK(solved > 0);
  CHECK(invalid > 0);
}

TEST_CASE("the faulted closed loop does not allocate: delay, dropout, rotor loss, stuck servo, late obstacle") {
  auto ctrl = std::make_unique<Controller>();
  REQUIRE(ctrl->init(AMSettings{}).ok());
  Obstacle obs[2];
  REQUIRE(obs[0].shape.init(Vec3(0.2, 0.155, 0.515), 0.1, 0.1).ok());
  obs[0].pose.t = Vec3(0.0, 0.85, 1.0);
  REQUIRE(obs[1].shape.init(Vec3(0.15, 0.15, 0.15), 1.0, 1.0).ok());
  obs[1].pose.t = Vec3(0.6, 0.3, 1.0);
  REQUIRE(ctrl->set_obstacles(obs, 2).ok());
  PlantConditions sc;
  sc.measurement_delay = 0.01;
  sc.dropout_start = 0.05;
  sc.dropout_duration = 0.05;
  sc.rotor_fault_index = 1;
  sc.rotor_fault_time = 0.1;
  sc.rotor_fault_efficiency = 0.5;
  sc.servo_stuck_index = 0;
  sc.servo_stuck_time = 0.12;
  sc.noise_position = 1e-3;
  auto plant = std::make_unique<Plant>();
  REQUIRE(plant->init(ctrl->model(), PlantSettings{}, sc).ok());
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  plant->reset_at_rest(q0);
  REQUIRE(ctrl->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  const int n = 300;
  std::vector<double> qt(6 * n, 0.0), tht(3 * n, 0.0), T(6 * n);
  for (int k = 0; k < n; ++k) {
    qt[6 * k + 1] = 0.3;
    qt[6 * k + 2] = 1.0;
    tht[3 * k] = -0.5;
  }
  const double appear[2] = {0.0, 0.15};
  LoopLog log;
  log.T_cmd = T.data();
  g_news = 0;
  g_counting = true;
  const Status st = run_safety_loop(*plant, *ctrl, n, qt.data(), tht.data(), log, appear);
  ctrl->set_obstacle_enabled(1, false);
  ctrl->set_obstacle_enabled(1, true);
  g_counting = false;
  CHECK(g_news.load() == 0);
  CHECK(plant->rotor_fault_active());
  CHECK(plant->servo_stuck_active());
  CHECK((st == Status::Solved || st == Status::SolvedRelaxed));
}
