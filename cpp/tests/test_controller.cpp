// Safety-critical controller (controller.hpp): validation, safe command, certificates of the
// QP solution on random states (thrust limits, HOCBF rows of eq. 21), and a closed loop that
// is stopped by the barrier (sim/closed_loop.hpp).
#include <doctest/doctest.h>

#include <sqam/controller.hpp>
#include <sqam/sim/closed_loop.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <limits>
#include <memory>
#include <vector>

#include "test_support.hpp"

using namespace sqam;
using namespace sqam::sim;
using namespace sqam_test;

namespace {

Obstacle make_obstacle(const Vec3& a, double e1, double e2, const Vec3& c, double yaw = 0.0) {
  Obstacle o;
  REQUIRE(o.shape.init(a, e1, e2).ok());
  o.pose.R = rotation_zyx(Vec3(0.0, 0.0, yaw));
  o.pose.t = c;
  return o;
}

std::unique_ptr<Controller> make_controller(const SafetySettings& s = {}) {
  auto c = std::make_unique<Controller>();
  REQUIRE(c->init(AMSettings{}, s).ok());
  return c;
}

ControlInput hover_input(const Vec6& q) {
  ControlInput in;
  in.q = q;
  in.q_t = q;
  return in;
}

}  // namespace

TEST_CASE("init and set_obstacles validate") {
  Controller c;
  SafetySettings bad;
  bad.slack_l1 = -1.0;
  CHECK(c.init(AMSettings{}, bad).code == Error::InvalidParameter);
  bad = SafetySettings{};
  bad.proxy_iterations = 0;
  CHECK(c.init(AMSettings{}, bad).code == Error::InvalidParameter);
  AMSettings am;
  am.vehicle.mass = -1.0;
  CHECK(!c.init(am).ok());
  CHECK(c.init(AMSettings{}).ok());
  std::vector<Obstacle> many(kMaxObstacles + 1, make_obstacle(Vec3(0.2, 0.2, 0.2), 1.0, 1.0, Vec3(3, 0, 1)));
  CHECK(c.set_obstacles(many.data(), int(many.size())).code == Error::InvalidDimension);
  many[0].pose.R(0, 0) = 2.0;
  CHECK(c.set_obstacles(many.data(), 2).code == Error::InvalidPose);
  CHECK(c.set_obstacles(many.data() + 1, kMaxObstacles).ok());
  CHECK(c.num_obstacles() == kMaxObstacles);
}

TEST_CASE("not initialized, NaN and gimbal lock give the documented safe command") {
  auto ctrl = std::make_unique<Controller>();
  ControlOutput out;
  ControlInput in = hover_input((Vec6() << 0, 0, 1, 0, 0, 0).finished());
  CHECK(ctrl->step(in, out) == Status::NotInitialized);
  CHECK(all_finite(out.thrust));
  ctrl = make_controller();
  const double m = 3.5, g = 9.81;
  REQUIRE(ctrl->reset(in.q, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  in.q[0] = std::numeric_limits<double>::quiet_NaN();
  CHECK(ctrl->step(in, out) == Status::InvalidInput);
  CHECK(out.info.error == Error::NonFiniteInput);
  CHECK(all_finite(out.thrust));
  // Attitude is level and finite: hover thrusts of the nominal model (MATH.md 3: 5.924 N each).
  for (int i = 0; i < 6; ++i) CHECK(out.thrust[i] == doctest::Approx(5.924).epsilon(1e-3));
  in.q[0] = 0.0;
  in.theta_t[1] = std::numeric_limits<double>::infinity();
  CHECK(ctrl->step(in, out) == Status::InvalidInput);
  CHECK(out.info.error == Error::NonFiniteInput);
  in.theta_t[1] = 0.0;
  in.q[4] = kPi / 2;  // gimbal lock: equal thrusts m g / (6 cos alpha_p)
  CHECK(ctrl->step(in, out) == Status::InvalidInput);
  CHECK(out.info.error == Error::GimbalLock);
  for (int i = 0; i < 6; ++i) CHECK(out.thrust[i] == doctest::Approx(m * g / (6 * std::cos(15 * kPi / 180))));
  in.q[3] = std::numeric_limits<double>::quiet_NaN();  // attitude unusable
  CHECK(ctrl->step(in, out) == Status::InvalidInput);
  CHECK(all_finite(out.thrust));
  // A valid step afterwards works and holds the hover: the nominal model's hover plus the arm's
  // weight torque, fed forward (SafetySettings::arm_weight_feedforward; the arm is out along x).
  in.q << 0, 0, 1, 0, 0, 0;
  CHECK(ctrl->step(in, out) == Status::Solved);
  KinematicsState ks;
  REQUIRE(kinematics_state(ctrl->model(), in.q, in.theta, Vec6::Zero(), Vec3::Zero(), ks) == Error::None);
  const Vec6 w_arm = arm_weight_wrench(ctrl->model(), ks);
  CHECK(w_arm.tail<3>().norm() > 0.1);  // the extended arm's weight torque [N m]
  Vec6 T_hover;
  REQUIRE(ctrl->model().thrusts(in.q.tail<3>(), ctrl->model().gravity() + w_arm, T_hover) == Error::None);
  for (int i = 0; i < 6; ++i) CHECK(out.thrust[i] == doctest::Approx(T_hover[i]).epsilon(1e-3));
}

TEST_CASE("random states: thrust rows hard, HOCBF rows hold or are reported relaxed") {
  const int cases = std::max(50, g_cases / 10);
  auto ctrl = make_controller();
  const double Tmin = 1.0, Tmax = 15.0, sigma = 1.0;
  int relaxed = 0, with_rows = 0;
  for (int c = 0; c < cases; ++c) {
    Obstacle obs[3];
    for (auto& o : obs)
      o = make_obstacle(Vec3(uniform(0.1, 0.5), uniform(0.1, 0.5), uniform(0.1, 0.8)), uniform(0.1, 1.5),
                        uniform(0.1, 1.5), Vec3(uniform(-1.5, 1.5), uniform(-1.5, 1.5), uniform(0.0, 2.0)),
                        uniform(-3, 3));
    REQUIRE(ctrl->set_obstacles(obs, 3).ok());
    Vec6 q, qd;
    q << uniform(-0.3, 0.3), uniform(-0.3, 0.3), uniform(0.7, 1.3), uniform(-0.3, 0.3), uniform(-0.3, 0.3), uniform(-3, 3);
    for (int k = 0; k < 6; ++k) qd[k] = uniform(-0.5, 0.5);
    Vec3 th(uniform(-1, 1), uniform(-0.3, 0.3), uniform(-1, 1)), thd(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
    REQUIRE(ctrl->reset(q, qd, th, thd) == Error::None);
    Vec6 qdes = q;
    for (int k = 0; k < 6; ++k) qdes[k] += uniform(-0.05, 0.05);
    REQUIRE(ctrl->set_references(qdes, th, Vec3(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1))) == Error::None);
    ControlInput in;
    in.q = q;
    in.q_dot = qd;
    in.theta = th;
    in.theta_dot = thd;
    for (int k = 0; k < 6; ++k) in.q_t[k] = q[k] + uniform(-1, 1);
    for (int k = 0; k < 3; ++k) in.theta_t[k] = uniform(-1.5, 1.5);
    ControlOutput out;
    const Status st = ctrl->step(in, out);
    REQUIRE((st == Status::Solved || st == Status::SolvedRelaxed));
    CHECK(all_finite(out.thrust));
    for (int i = 0; i < 6; ++i) {
      CHECK(out.thrust[i] >= Tmin - 1e-6);
      CHECK(out.thrust[i] <= Tmax + 1e-6);
    }
    // eq. 21 rows with the solution x: A_co x + sigma <= b_co unless relaxed.
    Vec9 x;
    x << out.q_dot_d, out.theta_ddot_d;
    double worst = -1e300;
    for (int i = 0; i < kNumRobotSQs; ++i)
      for (int j = 0; j < 3; ++j) {
        const PairTerms& p = ctrl->pair(i, j);
        if (!p.in_qp) continue;
        ++with_rows;
        // A_DX = R_j^T J_i with J_i of the proxy fixed in SQ i's body/link frame (eq. 13, 21).
        const AerialManipulator& am = ctrl->model();
        Vec3 r;
        RobotFrame f = RobotFrame::Body;
        if (i < 6) r = am.propeller_pose_body(i).R * p.point_local + am.propeller_pose_body(i).t;
        else {
          r = p.point_local + Vec3(0.5 * am.settings().arm.link_lengths[i - 6], 0, 0);
          f = i == 6 ? RobotFrame::Link1 : RobotFrame::Link2;
        }
        PointKinematics pk;
        REQUIRE(point_kinematics(am, f, r, q, th, qd, thd, pk) == Error::None);
        const Mat3& Rj = obs[j].pose.R;
        CHECK((Rj.transpose() * pk.J - p.A_dx).cwiseAbs().maxCoeff() < 1e-9);
        CHECK((Rj.transpose() * (pk.position - obs[j].pose.t) - p.delta_x).norm() < 1e-9);
        const double viol = (p.A_co.dot(x) + sigma - p.b_co) / p.A_co.norm();
        worst = std::max(worst, viol);
      }
    if (st == Status::Solved) CHECK(worst <= 1e-7);
    else {
      ++relaxed;
      CHECK(out.info.slack > 0.0);
      CHECK(out.info.relaxed_rows > 0);
    }
    // h_min is the min over evaluated pairs.
    double hm = std::numeric_limits<double>::infinity();
    for (int i = 0; i < kNumRobotSQs; ++i)
      for (int j = 0; j < 3; ++j)
        if (ctrl->pair(i, j).evaluated) hm = std::min(hm, ctrl->pair(i, j).h);
    CHECK(out.info.h_min == hm);
  }
  MESSAGE("cases " << cases << ", HOCBF rows " << with_rows << ", relaxed steps " << relaxed);
  CHECK(with_rows > 0);
}

TEST_CASE("pair skipping never drops a pair with small h") {
  auto ctrl = make_controller();
  // A box obstacle close to the arm and one far away.
  Obstacle obs[2] = {make_obstacle(Vec3(0.2, 0.155, 0.515), 0.1, 0.1, Vec3(1.05, 0.0, 1.0)),
                     make_obstacle(Vec3(0.2, 0.2, 0.5), 1.0, 1.0, Vec3(30.0, 0.0, 1.0))};
  REQUIRE(ctrl->set_obstacles(obs, 2).ok());
  const Vec6 q = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  REQUIRE(ctrl->reset(q, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  ControlOutput out;
  ControlInput in = hover_input(q);
  REQUIRE(ctrl->step(in, out) == Status::Solved);
  CHECK(ctrl->pair(7, 0).evaluated);      // link 2 near the box
  CHECK(!ctrl->pair(7, 1).evaluated);     // 30 m away: skipped
  for (int i = 0; i < kNumRobotSQs; ++i) CHECK(!ctrl->pair(i, 1).evaluated);
  CHECK(out.info.h_min_robot == 7);
  CHECK(out.info.h_min_obstacle == 0);
  CHECK(out.info.h_min > 0.0);
}

TEST_CASE("closed loop: the barrier stops a propeller and the swinging arm; a gust does not break it") {
  // Target y_t ramps to 0.6 m: rotor 2's disc (at +y) would end 0.3 m deep in box 0. The arm
  // swings to theta1 = -1.5 rad, through box 1. A 1.5 N fan gust pushes towards box 0.
  for (const bool barrier : {true, false}) {
    SafetySettings s;
    s.barrier_enabled = barrier;
    auto ctrl = make_controller(s);
    Obstacle box[2] = {make_obstacle(Vec3(0.2, 0.155, 0.515), 0.1, 0.1, Vec3(0.0, 0.85, 1.0)),
                       make_obstacle(Vec3(0.24, 0.195, 0.635), 0.1, 0.1, Vec3(0.55, -0.75, 1.0))};
    REQUIRE(ctrl->set_obstacles(box, 2).ok());
    PlantConditions sc;
    sc.gust_peak = 1.5;
    sc.gust_direction = Vec3(0, 1, 0);
    sc.gust_start = 3.0;
    sc.gust_duration = 3.0;
    Plant plant;
    REQUIRE(plant.init(ctrl->model(), PlantSettings{}, sc).ok());
    const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
    const Vec6 hold = ctrl->model().allocation(Vec3::Zero()) * plant.reset_at_rest(q0);
    REQUIRE(ctrl->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero(), &hold) == Error::None);
    const int n = 10000;
    std::vector<double> qt(6 * n, 0.0), tht(3 * n, 0.0), hmin(n), T(6 * n);
    for (int k = 0; k < n; ++k) {
      qt[6 * k + 1] = std::min(0.6, 0.25e-3 * k);
      qt[6 * k + 2] = 1.0;
      tht[3 * k] = -1.5 * std::min(1.0, 1e-4 * k);
    }
    LoopLog log;
    log.h_min = hmin.data();
    log.T_cmd = T.data();
    const Status st = run_safety_loop(plant, *ctrl, n, qt.data(), tht.data(), log);
    double hm = 1e300, Tlo = 1e300, Thi = -1e300;
    for (int k = 0; k < n; ++k) hm = std::min(hm, hmin[k]);
    for (double v : T) Tlo = std::min(Tlo, v), Thi = std::max(Thi, v);
    MESSAGE("barrier " << barrier << ": status " << std::string(to_string(st)) << ", min h " << hm << ", T in ["
                       << Tlo << ", " << Thi << "]");
    CHECK((st == Status::Solved || st == Status::SolvedRelaxed));
    CHECK(Tlo >= 1.0 - 1e-6);
    CHECK(Thi <= 15.0 + 1e-6);
    if (barrier) CHECK(hm > 0.0);
    else CHECK(hm < 0.0);
  }
}

namespace {
long long g_fake_ns = 0;
long long fake_clock() noexcept { return g_fake_ns += 1000; }  // 1 us per reading
}  // namespace

TEST_CASE("safety loop: the logged true state is the noise-free measurement, yaw continuous through pi") {
  // The one driver (sim/closed_loop.hpp) logs the measurement's noise-free coordinates for every
  // controller: without noise or delay the logged true pose is the measured one, to the bit. A
  // yaw target ramp through pi: the logged yaw stays on one continuous branch.
  auto ctrl = make_controller();
  Plant plant;
  REQUIRE(plant.init(ctrl->model(), PlantSettings{}, PlantConditions{}).ok());
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  const Vec6 hold = ctrl->model().allocation(Vec3::Zero()) * plant.reset_at_rest(q0);
  REQUIRE(ctrl->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero(), &hold) == Error::None);
  const int n = 8000;
  std::vector<double> qt(6 * n, 0.0), tht(3 * n, 0.0), q(6 * n), qm(6 * n), tau(6 * n), dh(6 * n);
  for (int k = 0; k < n; ++k) {
    qt[6 * k + 2] = 1.0;
    qt[6 * k + 5] = std::min(4.0, 0.7e-3 * k);
  }
  LoopLog log;
  log.q = q.data();
  log.q_meas = qm.data();
  log.tau = tau.data();
  log.d_hat = dh.data();
  const Status st = run_safety_loop(plant, *ctrl, n, qt.data(), tht.data(), log);
  CHECK((st == Status::Solved || st == Status::SolvedRelaxed));
  double worst = 0.0, jump = 0.0;
  for (int k = 0; k < n; ++k) {
    for (int j = 0; j < 6; ++j) worst = std::max(worst, std::fabs(q[6 * k + j] - qm[6 * k + j]));
    if (k > 0) jump = std::max(jump, std::fabs(q[6 * k + 5] - q[6 * (k - 1) + 5]));
  }
  MESSAGE("max |q - q_meas| " << worst << ", largest yaw step " << jump << ", final yaw " << q[6 * (n - 1) + 5]);
  CHECK(worst == 0.0);
  CHECK(jump < 0.01);
  CHECK(std::fabs(q[6 * (n - 1) + 5] - 4.0) < 0.1);
  // tau and d_hat are the controller's: the hover's DOB estimate is finite and tau holds the weight
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < 6; ++j) REQUIRE((std::isfinite(tau[6 * k + j]) && std::isfinite(dh[6 * k + j])));
  CHECK(tau[2] > 0.5 * 9.81 * ctrl->model().mass());
}

TEST_CASE("phase timers read the injected clock (Controller::set_phase_clock)") {
  auto ctrl = make_controller();
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  REQUIRE(ctrl->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  ctrl->set_phase_clock(&fake_clock);
  ControlOutput out;
  const long long before = g_fake_ns;
  REQUIRE(ctrl->step(hover_input(q0), out) == Status::Solved);
#if SQAM_PHASE_TIMERS
  // One reading at the start, one per phase mark (ta, t1, t2, t3), one at the end: each phase
  // between two consecutive readings is one tick.
  CHECK(g_fake_ns - before == 6000);
  CHECK(out.info.t_proxy_ns == 1000);
  CHECK(out.info.t_qp_ns == 1000);
  CHECK(out.info.t_inner_ns == 1000);
  CHECK(out.info.t_assembly_ns == 2000);
  CHECK(out.info.t_total_ns == 5000);
#else
  CHECK(g_fake_ns == before);  // compiled out: no clock call at all
  CHECK(out.info.t_total_ns == 0);
#endif
  ctrl->set_phase_clock(nullptr);  // back to steady_clock
  REQUIRE(ctrl->step(hover_input(q0), out) == Status::Solved);
  CHECK(out.info.t_total_ns >= 0);
}
