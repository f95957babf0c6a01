// Fault injection (sim/plant.hpp: measurement delay, dropout, rotor thrust loss, stuck servo;
// controller.hpp: obstacles enabled mid-flight) and the controller's behaviour under each:
// every fault does exactly what it says, and the closed loop keeps returning finite thrusts in
// [T_min, T_max] with a truthful status (Solved only when every HOCBF row of eq. 21 holds).
#include <doctest/doctest.h>

#include <sqam/controller.hpp>
#include <sqam/sim/closed_loop.hpp>
#include <sqam/sim/plant.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "test_support.hpp"

using namespace sqam;
using namespace sqam::sim;

namespace {

constexpr double kDt = 1e-3;  // default controller.rate_hz = 1000
constexpr int kSub = 2;       // default plant.substeps

AerialManipulator make_am() {
  AerialManipulator am;
  REQUIRE(am.init(AMSettings{}).ok());
  return am;
}

Obstacle make_obstacle(const Vec3& a, double e1, double e2, const Vec3& c) {
  Obstacle o;
  REQUIRE(o.shape.init(a, e1, e2).ok());
  o.pose.R.setIdentity();
  o.pose.t = c;
  return o;
}

// A plant at rest at p = (0, 0, 1) with its hover thrusts.
void start_hover(Plant& plant) { plant.reset_at_rest((Vec6() << 0, 0, 1, 0, 0, 0).finished()); }

bool field_is(const ValidationError& v, const char* name) {
  return v.code == Error::InvalidParameter && std::strncmp(v.field, name, std::strlen(name)) == 0;
}

// An open-loop command that moves the plant (so that samples differ from step to step).
void wobble(int k, const Vec6& T_h, Vec6& T, Vec3& th) {
  T = T_h;
  T[0] += 0.3 * std::sin(0.02 * k);
  T[3] -= 0.3 * std::sin(0.02 * k);
  th = Vec3(0.5 * std::sin(0.01 * k), 0.3, -0.4);
}

}  // namespace

TEST_CASE("fault fields are validated, naming the field and the value") {
  const AerialManipulator am = make_am();
  Plant p;
  auto bad = [&](auto set, const char* name, double value) {
    PlantConditions sc;
    set(sc);
    const ValidationError v = p.init(am, PlantSettings{}, sc);
    INFO(name);
    CHECK(field_is(v, name));
    if (std::isfinite(value)) CHECK(v.value == value);
    else CHECK(!std::isfinite(v.value));
  };
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  bad([](PlantConditions& s) { s.measurement_delay = -0.001; }, "scenario.measurement_delay", -0.001);
  bad([](PlantConditions& s) { s.measurement_delay = nan; }, "scenario.measurement_delay", nan);
  bad([](PlantConditions& s) { s.measurement_delay = 0.3; }, "scenario.measurement_delay", 0.3);  // > 255 periods
  bad([](PlantConditions& s) { s.dropout_start = -1.0; }, "scenario.dropout_start", -1.0);
  bad([](PlantConditions& s) { s.dropout_duration = nan; }, "scenario.dropout_duration", nan);
  bad([](PlantConditions& s) { s.rotor_fault_index = 6; }, "scenario.rotor_fault_index", 6);
  bad([](PlantConditions& s) { s.rotor_fault_index = -2; }, "scenario.rotor_fault_index", -2);
  bad([](PlantConditions& s) { s.rotor_fault_time = -0.5; }, "scenario.rotor_fault_time", -0.5);
  bad([](PlantConditions& s) { s.rotor_fault_efficiency = 1.5; }, "scenario.rotor_fault_efficiency", 1.5);
  bad([](PlantConditions& s) { s.rotor_fault_efficiency = nan; }, "scenario.rotor_fault_efficiency", nan);
  bad([](PlantConditions& s) { s.servo_stuck_index = 3; }, "scenario.servo_stuck_index", 3);
  bad([](PlantConditions& s) { s.servo_stuck_time = std::numeric_limits<double>::infinity(); }, "scenario.servo_stuck_time",
      std::numeric_limits<double>::infinity());
  PlantConditions ok;
  ok.measurement_delay = kMaxMeasurementDelaySteps * kDt;  // exactly the capacity
  ok.rotor_fault_index = 5;
  ok.rotor_fault_efficiency = 1.0;
  ok.servo_stuck_index = 2;
  CHECK(p.init(am, PlantSettings{}, ok).ok());
  CHECK(p.measurement_delay_steps() == kMaxMeasurementDelaySteps);
}

TEST_CASE("measurement delay shifts the samples by exactly round(delay / dt) periods") {
  const AerialManipulator am = make_am();
  for (const double delay : {0.0004, 0.001, 0.0124, 0.05, kMaxMeasurementDelaySteps * kDt}) {
    const int d = int(std::lround(delay / kDt));
    PlantConditions sc;
    sc.noise_position = 1e-3;  // noise travels with its sample (drawn when the sample is taken)
    sc.noise_rate = 1e-2;
    Plant ref, del;
    REQUIRE(ref.init(am, PlantSettings{}, sc).ok());
    sc.measurement_delay = delay;
    REQUIRE(del.init(am, PlantSettings{}, sc).ok());
    CHECK(del.measurement_delay_steps() == d);
    start_hover(ref);
    start_hover(del);
    const Vec6 T_h = ref.state().thrust;
    const int n = d + 300;
    std::vector<Vec6> q_ref(n), qd_ref(n);
    int mismatches = 0;
    for (int k = 0; k < n; ++k) {
      Vec6 q, qd, qr, qdr;
      ref.measure(qr, qdr);
      del.measure(q, qd);
      q_ref[k] = qr;
      qd_ref[k] = qdr;
      const int src = std::max(0, k - d);  // before d samples exist: the first one
      if (q != q_ref[src] || qd != qd_ref[src]) ++mismatches;
      CHECK(del.last_true_q() == ref.last_true_q());  // the state itself is not delayed
      Vec6 T;
      Vec3 th;
      wobble(k, T_h, T, th);
      ref.step(T, th, kDt, kSub);
      del.step(T, th, kDt, kSub);
    }
    INFO("delay " << delay);
    CHECK(mismatches == 0);
    CHECK((q_ref[n - 1] - q_ref[n - 1 - std::max(d, 1)]).norm() > 1e-6);  // the samples did move
  }
}

TEST_CASE("dropout freezes the measurement at the last delivered sample") {
  const AerialManipulator am = make_am();
  for (const double delay : {0.0, 0.01}) {
    PlantConditions sc;
    sc.measurement_delay = delay;
    Plant ref, drop;
    REQUIRE(ref.init(am, PlantSettings{}, sc).ok());
    sc.dropout_start = 0.1005;  // periods start at k dt: samples 101..150 are lost
    sc.dropout_duration = 0.05;
    REQUIRE(drop.init(am, PlantSettings{}, sc).ok());
    start_hover(ref);
    start_hover(drop);
    const Vec6 T_h = ref.state().thrust;
    std::vector<Vec6> q_ref(400);
    int mismatches = 0, held = 0;
    for (int k = 0; k < 400; ++k) {
      Vec6 q, qd, qr, qdr;
      ref.measure(qr, qdr);
      drop.measure(q, qd);
      q_ref[k] = qr;
      const bool lost = k >= 101 && k <= 150;
      const Vec6& expect = lost ? q_ref[100] : q_ref[k];
      if (q != expect) ++mismatches;
      if (lost && qr != q_ref[100]) ++held;  // the undropped sample did change meanwhile
      Vec6 T;
      Vec3 th;
      wobble(k, T_h, T, th);
      ref.step(T, th, kDt, kSub);
      drop.step(T, th, kDt, kSub);
    }
    INFO("delay " << delay);
    CHECK(mismatches == 0);
    CHECK(held == 50);
  }
}

TEST_CASE("rotor fault: the rotor's thrust is scaled from the fault on, and so is its wrench") {
  const AerialManipulator am = make_am();
  for (const double eff : {0.0, 0.35, 1.0}) {
    PlantConditions sc;
    sc.arm_dynamics = false;  // lumped arm: a = F / m and alpha = J^-1 (tau - w x J w) exactly
    sc.rotor_fault_index = 2;
    sc.rotor_fault_time = 0.2;
    sc.rotor_fault_efficiency = eff;
    Plant p;
    REQUIRE(p.init(am, PlantSettings{}, sc).ok());
    start_hover(p);
    const Vec6 T_h = p.state().thrust;
    const Vec3 th = Vec3::Zero();
    // The derivative sees the fault from its time on: the lag pulls towards eff * T_cmd.
    const PlantVector x = pack(p.state());
    const double tau_m = PlantSettings{}.motor_time_constant;
    Vec6 Tc = T_h;
    Tc[2] += 1.0;
    CHECK(p.derivative(x, Tc, th, 0.1)[21] == doctest::Approx((Tc[2] - T_h[2]) / tau_m));
    CHECK(p.derivative(x, Tc, th, 0.3)[21] == doctest::Approx((eff * Tc[2] - T_h[2]) / tau_m));
    CHECK(p.derivative(x, Tc, th, 0.3)[20] == doctest::Approx((Tc[1] - T_h[1]) / tau_m));
    // Held at its hover command, the healthy plant keeps T = T_h; the faulty rotor drops to
    // eff * T_h at the fault instant and stays there (its lag target is eff * T_h too).
    for (int k = 0; k < 200; ++k) p.step(T_h, th, kDt, kSub);
    CHECK(!p.rotor_fault_active());
    CHECK((p.state().thrust - T_h).norm() < 1e-12);
    p.step(T_h, th, kDt, kSub);
    CHECK(p.rotor_fault_active());
    Vec6 T_f = T_h;
    T_f[2] *= eff;
    CHECK((p.state().thrust - T_f).norm() < 1e-9);
    for (int k = 0; k < 50; ++k) p.step(T_h, th, kDt, kSub);
    CHECK((p.state().thrust - T_f).norm() < 1e-9);
    // Its wrench: Xi diag(1, 1, eff, 1, 1, 1) T_h (independent Newton-Euler of the lumped body).
    const PlantState s = p.state();
    const Mat3 R = Eigen::Quaterniond(s.quat[0], s.quat[1], s.quat[2], s.quat[3]).toRotationMatrix();
    const Vec6 w = am.Xi() * T_f;
    const PlantVector dx = p.derivative(pack(s), T_h, th, 0.3);
    const Vec3 a_ref = R * w.head<3>() / p.base_mass() - Vec3(0, 0, am.settings().vehicle.gravity);
    const Vec3 alpha_ref = p.base_inertia().inverse() * (w.tail<3>() - s.omega.cross(p.base_inertia() * s.omega));
    CHECK((dx.segment<3>(3) - a_ref).norm() < 1e-9);
    CHECK((dx.segment<3>(10) - alpha_ref).norm() < 1e-9);
    if (eff < 1.0) CHECK(alpha_ref.norm() > 0.1);  // a lost rotor does tip the vehicle
  }
}

TEST_CASE("stuck servo: the joint stops dead at the fault time and holds its angle") {
  const AerialManipulator am = make_am();
  for (int j = 0; j < 3; ++j) {
    PlantConditions sc;
    sc.servo_stuck_index = j;
    sc.servo_stuck_time = 0.08;
    Plant p, ref;
    REQUIRE(p.init(am, PlantSettings{}, sc).ok());
    sc.servo_stuck_index = -1;
    REQUIRE(ref.init(am, PlantSettings{}, sc).ok());
    start_hover(p);
    start_hover(ref);
    const Vec6 T_h = p.state().thrust;
    const Vec3 th_d(0.8, 0.6, -0.7);  // every joint on its way at t = 0.08 s
    for (int k = 0; k < 80; ++k) {
      p.step(T_h, th_d, kDt, kSub);
      ref.step(T_h, th_d, kDt, kSub);
    }
    CHECK(p.state().theta == ref.state().theta);  // identical before the fault
    CHECK(std::fabs(p.state().theta_dot[j]) > 0.1);
    const double held = p.state().theta[j];
    double drift = 0.0;
    for (int k = 0; k < 1000; ++k) {
      p.step(T_h, th_d, kDt, kSub);
      ref.step(T_h, th_d, kDt, kSub);
      drift = std::max(drift, std::fabs(p.state().theta[j] - held));
      CHECK(p.state().theta_dot[j] == 0.0);
    }
    INFO("joint " << j);
    CHECK(p.servo_stuck_active());
    CHECK(drift == 0.0);
    CHECK(std::fabs(ref.state().theta[j] - th_d[j]) < 1e-3);  // the healthy joint got there
    for (int i = 0; i < 3; ++i)
      if (i != j) CHECK(std::fabs(p.state().theta[i] - th_d[i]) < 1e-3);  // the others still move
    p.reset(PlantState{});  // reset() re-arms the fault
    CHECK(!p.servo_stuck_active());
  }
}

TEST_CASE("set_obstacle_enabled: a disabled slot is as if absent, and is real-time safe") {
  auto a = std::make_unique<Controller>(), b = std::make_unique<Controller>();
  REQUIRE(a->init(AMSettings{}).ok());
  REQUIRE(b->init(AMSettings{}).ok());
  const Obstacle o0 = make_obstacle(Vec3(0.2, 0.155, 0.515), 0.1, 0.1, Vec3(0.0, 0.75, 1.0));
  const Obstacle o1 = make_obstacle(Vec3(0.3, 0.3, 0.3), 1.0, 1.0, Vec3(0.6, 0.0, 1.0));
  const Obstacle both[2] = {o0, o1};
  REQUIRE(a->set_obstacles(both, 2).ok());
  REQUIRE(b->set_obstacles(&o0, 1).ok());
  CHECK(a->set_obstacle_enabled(2, false) == Error::InvalidDimension);
  CHECK(a->set_obstacle_enabled(-1, true) == Error::InvalidDimension);
  CHECK(a->obstacle_enabled(1));
  REQUIRE(a->set_obstacle_enabled(1, false) == Error::None);
  CHECK(!a->obstacle_enabled(1));
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  REQUIRE(a->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  REQUIRE(b->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  ControlInput in;
  in.q = q0;
  ControlOutput oa, ob;
  for (int k = 0; k < 50; ++k) {
    in.q[1] = 0.002 * k;
    in.q_dot[1] = 0.2;
    in.q_t = q0;
    in.q_t[1] = 0.5;
    in.theta_t = Vec3(-0.5, 0.0, 0.0);
    a->step(in, oa);
    b->step(in, ob);
    CHECK(oa.thrust == ob.thrust);  // bitwise: the disabled obstacle takes no part
    CHECK(oa.info.barrier_rows == ob.info.barrier_rows);
    CHECK(oa.info.h_min == ob.info.h_min);
    for (int i = 0; i < kNumRobotSQs; ++i) CHECK(!a->pair(i, 1).evaluated);
  }
  REQUIRE(a->set_obstacle_enabled(1, true) == Error::None);
  a->step(in, oa);
  CHECK(oa.info.h_min_obstacle == 1);  // the sphere, 0.3 m ahead, is seen at once (cold proxies)
  CHECK(oa.info.h_min < ob.info.h_min);
}

namespace {

struct FaultFlight {
  int steps = 0, solved = 0, relaxed = 0, other = 0;
  int out_of_limits = 0, non_finite = 0, untruthful = 0, relaxed_without_slack = 0;
  double Tlo = 1e300, Thi = -1e300, h_min = 1e300, worst_solved_violation = -1e300;
};

// The closed loop of sim/closed_loop.hpp written out, with a certificate check of every step:
// status Solved => every HOCBF row in the QP holds at the returned x (eq. 21, normalized);
// SolvedRelaxed => slack reported. Also checks that run_safety_loop gives the same thrusts.
FaultFlight fly(const PlantConditions& sc, const std::vector<Obstacle>& obs, const std::vector<double>& appear, int n) {
  SafetySettings ss;
  auto ctrl = std::make_unique<Controller>(), ctrl2 = std::make_unique<Controller>();
  REQUIRE(ctrl->init(AMSettings{}, ss).ok());
  REQUIRE(ctrl2->init(AMSettings{}, ss).ok());
  REQUIRE(ctrl->set_obstacles(obs.data(), int(obs.size())).ok());
  REQUIRE(ctrl2->set_obstacles(obs.data(), int(obs.size())).ok());
  Plant plant, plant2;
  REQUIRE(plant.init(ctrl->model(), PlantSettings{}, sc).ok());
  REQUIRE(plant2.init(ctrl->model(), PlantSettings{}, sc).ok());
  start_hover(plant);
  start_hover(plant2);
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  const Vec6 hold = ctrl->model().allocation(Vec3::Zero()) * plant.state().thrust;
  REQUIRE(ctrl->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero(), &hold) == Error::None);
  REQUIRE(ctrl2->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero(), &hold) == Error::None);
  // Targets: y ramps to 0.6 m (towards obstacle 0), the arm swings to theta1 = -1.5 rad.
  std::vector<double> qt(6 * n, 0.0), tht(3 * n, 0.0);
  for (int k = 0; k < n; ++k) {
    qt[6 * k + 1] = std::min(0.6, 0.4e-3 * k);
    qt[6 * k + 2] = 1.0;
    tht[3 * k] = -1.5 * std::min(1.0, 5e-4 * k);
  }
  const auto& v = ctrl->model().settings().vehicle;
  FaultFlight f;
  ControlInput in;
  ControlOutput out;
  std::vector<double> T_manual(6 * n);
  for (int k = 0; k < n; ++k) {
    for (int j = 0; j < int(obs.size()); ++j) ctrl->set_obstacle_enabled(j, plant.time() >= appear[j]);
    plant.measure(in.q, in.q_dot);
    in.theta = plant.state().theta;
    in.theta_dot = plant.state().theta_dot;
    in.q_t = Eigen::Map<const Vec6>(&qt[6 * k]);
    in.theta_t = Eigen::Map<const Vec3>(&tht[3 * k]);
    const Status st = ctrl->step(in, out);
    ++f.steps;
    Eigen::Map<Vec6> T_k(&T_manual[6 * k]);
    T_k = out.thrust;
    if (!all_finite(out.thrust) || !all_finite(out.theta_d) || !all_finite(out.q_d)) ++f.non_finite;
    for (int i = 0; i < 6; ++i) {
      f.Tlo = std::min(f.Tlo, out.thrust[i]);
      f.Thi = std::max(f.Thi, out.thrust[i]);
      if (out.thrust[i] < v.thrust_min - 1e-6 || out.thrust[i] > v.thrust_max + 1e-6) ++f.out_of_limits;
    }
    if (std::isfinite(out.info.h_min)) f.h_min = std::min(f.h_min, out.info.h_min);
    if (st == Status::Solved || st == Status::SolvedRelaxed) {
      Vec9 x;
      x << out.q_dot_d, out.theta_ddot_d;
      double worst = -1e300;
      for (int i = 0; i < kNumRobotSQs; ++i)
        for (int j = 0; j < int(obs.size()); ++j) {
          const PairTerms& p = ctrl->pair(i, j);
          if (p.in_qp) worst = std::max(worst, (p.A_co.dot(x) + p.sigma - p.b_co) / p.A_co.norm());
          if (p.evaluated && !ctrl->obstacle_enabled(j)) ++f.untruthful;
        }
      if (st == Status::Solved) {
        ++f.solved;
        f.worst_solved_violation = std::max(f.worst_solved_violation, worst);
        if (worst > 1e-7) ++f.untruthful;
      } else {
        ++f.relaxed;
        if (!(out.info.slack > 0.0) || out.info.relaxed_rows < 1) ++f.relaxed_without_slack;
      }
    } else {
      ++f.other;
    }
    plant.step(out.thrust, out.theta_d, ctrl->dt(), plant.settings().substeps);
  }
  // The library loop with appear_time does the same thing, bit for bit.
  std::vector<double> T2(6 * n);
  LoopLog log;
  log.T_cmd = T2.data();
  run_safety_loop(plant2, *ctrl2, n, qt.data(), tht.data(), log, appear.data());
  CHECK(T2 == T_manual);
  return f;
}

}  // namespace

TEST_CASE("closed loop under each fault: finite thrusts within limits and a truthful status") {
  // 3 s flights; 1.2 s (every fault and appearance has happened by 0.6 s) with few --cases
  // (the sanitizer build runs --cases=100).
  const int n = sqam_test::g_cases >= 1000 ? 3000 : 1200;
  const std::vector<Obstacle> boxes = {make_obstacle(Vec3(0.2, 0.155, 0.515), 0.1, 0.1, Vec3(0.0, 0.85, 1.0)),
                                       make_obstacle(Vec3(0.24, 0.195, 0.635), 0.1, 0.1, Vec3(0.55, -0.75, 1.0))};
  struct Case {
    const char* name;
    PlantConditions sc;
    std::vector<Obstacle> obs;
    std::vector<double> appear;
  };
  std::vector<Case> cases;
  auto add = [&](const char* name, auto set) {
    Case c{name, PlantConditions{}, boxes, {0.0, 0.0}};
    set(c);
    cases.push_back(c);
  };
  add("none", [](Case&) {});
  add("delay 20 ms", [](Case& c) { c.sc.measurement_delay = 0.02; });
  add("dropout 0.4 s", [](Case& c) {
    c.sc.dropout_start = 0.8;
    c.sc.dropout_duration = 0.4;
  });
  add("rotor 2 at 50 %", [](Case& c) {
    c.sc.rotor_fault_index = 2;
    c.sc.rotor_fault_time = 0.5;
    c.sc.rotor_fault_efficiency = 0.5;
  });
  add("rotor 0 lost", [](Case& c) {
    c.sc.rotor_fault_index = 0;
    c.sc.rotor_fault_time = 0.5;
    c.sc.rotor_fault_efficiency = 0.0;
  });
  add("servo 0 stuck", [](Case& c) {
    c.sc.servo_stuck_index = 0;
    c.sc.servo_stuck_time = 0.6;
  });
  add("obstacle appears ahead", [](Case& c) {
    // A sphere across the lateral path, seen only at t = 0.6 s, when the vehicle is ~0.15 m from it.
    c.obs.push_back(make_obstacle(Vec3(0.15, 0.15, 0.15), 1.0, 1.0, Vec3(0.0, 0.62, 1.0)));
    c.appear.push_back(0.6);
  });
  add("obstacle appears on the robot", [](Case& c) {
    // Appears already overlapping rotor 1's disc: the barrier cannot hold h >= 0 at once.
    c.obs.push_back(make_obstacle(Vec3(0.1, 0.1, 0.1), 1.0, 1.0, Vec3(0.35, 0.2, 1.0)));
    c.appear.push_back(0.3);
  });
  for (const Case& c : cases) {
    const FaultFlight f = fly(c.sc, c.obs, c.appear, n);
    MESSAGE(std::string(c.name) << ": solved " << f.solved << ", relaxed " << f.relaxed << ", other " << f.other << ", T in ["
                   << f.Tlo << ", " << f.Thi << "], min h " << f.h_min << ", worst solved row "
                   << f.worst_solved_violation);
    INFO(std::string(c.name));
    CHECK(f.steps == n);
    CHECK(f.non_finite == 0);
    CHECK(f.out_of_limits == 0);
    CHECK(f.untruthful == 0);
    CHECK(f.relaxed_without_slack == 0);
    // An obstacle that appears inside the robot: "Solved" still means every row of eq. 21 held
    // (the QP pushes away), and the penetration is reported, not hidden: h_min < 0.
    if (std::string(c.name) == "obstacle appears on the robot") CHECK(f.h_min < 0.0);
    if (std::string(c.name) == "none") CHECK(f.h_min > 0.0);
  }
}
