// The firmware interface (flight_interface.hpp): frame conventions against independent
// conversions, the setpoint's rates against the Euler-rate kinematics, the timing checks, invalid
// input, the failure latch, the stale-setpoint Hold, the thrust curve, the validating setters.
#include <doctest/doctest.h>

#include <sqam/flight_interface.hpp>

#include <Eigen/Geometry>

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "alloc_counter.hpp"
#include "test_support.hpp"

using namespace sqam;
using sqam_test::uniform;

namespace {

const Mat3 kT = (Mat3() << 0, 1, 0, 1, 0, 0, 0, 0, -1).finished();  // ENU <-> NED
const Mat3 kD = Vec3(1, -1, -1).asDiagonal();                      // FLU <-> FRD

Eigen::Vector4d quat_of(const Mat3& R) {
  const Eigen::Quaterniond q(R);
  return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
}

// A random model-frame (ENU/FLU) state and its NED/FRD twin, at time t_us.
struct TwinState {
  VehicleState enu, ned;
  Vec3 phi;  // its ZYX Euler angles (model frames)
};
TwinState random_state(std::uint64_t t_us) {
  TwinState s;
  s.phi = Vec3(uniform(-0.5, 0.5), uniform(-0.5, 0.5), uniform(-3.0, 3.0));
  const Mat3 R = rotation_zyx(s.phi);
  VehicleState& e = s.enu;
  e.timestamp_us = t_us;
  e.position = Vec3(uniform(-2, 2), uniform(-2, 2), uniform(0.5, 2));
  e.velocity = Vec3(uniform(-0.5, 0.5), uniform(-0.5, 0.5), uniform(-0.3, 0.3));
  e.attitude = quat_of(R);
  e.body_rates = Vec3(uniform(-0.5, 0.5), uniform(-0.5, 0.5), uniform(-0.5, 0.5));
  e.joint_angles = Vec3(uniform(-1, 1), uniform(-0.5, 0.5), uniform(-1, 1));
  e.joint_rates = Vec3(uniform(-0.3, 0.3), uniform(-0.3, 0.3), uniform(-0.3, 0.3));
  VehicleState& n = s.ned;
  n = e;
  n.position = kT * e.position;
  n.velocity = kT * e.velocity;
  n.attitude = quat_of(kT * R * kD);
  n.body_rates = kD * e.body_rates;
  return s;
}

WholeBodySetpoint hover_setpoint(const Vec3& p, double yaw, std::uint64_t t_us, bool ned) {
  WholeBodySetpoint sp;
  sp.timestamp_us = t_us;
  const Mat3 R = rotation_zyx(Vec3(0, 0, yaw));
  sp.position = ned ? Vec3(kT * p) : p;
  sp.attitude = quat_of(ned ? Mat3(kT * R * kD) : R);
  return sp;
}

std::unique_ptr<FlightInterface> make(FrameConvention f, int latch = 50) {
  auto fi = std::make_unique<FlightInterface>();
  FlightInterfaceSettings s;
  s.frame = f;
  s.failure_latch_steps = latch;
  REQUIRE(fi->init(AMSettings{}, SafetySettings{}, s).ok());
  return fi;
}

constexpr std::uint64_t kDtUs = 1000;  // the default 1 kHz controller

// Arm both interfaces at s (ENU and its NED twin) and step each once, a period later, towards the
// same hover setpoint 0.1 / -0.1 / 0.05 m off (heading 0.4 rad), each in its own convention.
void twin_step(FlightInterface& enu, FlightInterface& ned, const TwinState& s, ActuatorCommand& a,
               ActuatorCommand& b, FlightStatus& fa, FlightStatus& fb) {
  REQUIRE(enu.reset(s.enu) == FlightStatus::Ok);
  REQUIRE(ned.reset(s.ned) == FlightStatus::Ok);
  TwinState s1 = s;
  s1.enu.timestamp_us = s1.ned.timestamp_us = kDtUs;
  const Vec3 p_t = s.enu.position + Vec3(0.1, -0.1, 0.05);
  fa = enu.step(s1.enu, hover_setpoint(p_t, 0.4, kDtUs, false), kDtUs, a);
  fb = ned.step(s1.ned, hover_setpoint(p_t, 0.4, kDtUs, true), kDtUs, b);
}

}  // namespace

TEST_CASE("settings are validated, naming the field; nothing changes on error") {
  FlightInterface fi;
  AMSettings am;
  FlightInterfaceSettings s;
  CHECK(validate(s, am).ok());
  auto bad = [&](auto mutate, const char* field) {
    FlightInterfaceSettings b;
    mutate(b);
    const ValidationError v = validate(b, am);
    CHECK_FALSE(v.ok());
    CHECK(std::string(v.field) == field);
  };
  bad([](FlightInterfaceSettings& b) { b.dt_tolerance = 0.0; }, "flight.dt_tolerance");
  bad([](FlightInterfaceSettings& b) { b.dt_tolerance = std::nan(""); }, "flight.dt_tolerance");
  bad([](FlightInterfaceSettings& b) { b.max_state_age_us = 0; }, "flight.max_state_age_us");
  bad([](FlightInterfaceSettings& b) { b.failure_latch_steps = 0; }, "flight.failure_latch_steps");
  bad([](FlightInterfaceSettings& b) { b.thrust_full = 10.0; }, "flight.thrust_full");  // below thrust_max 15
  bad([](FlightInterfaceSettings& b) { b.thrust_model_factor = 1.5; }, "flight.thrust_model_factor");
  bad([](FlightInterfaceSettings& b) { b.quaternion_tolerance = -1; }, "flight.quaternion_tolerance");
  REQUIRE(fi.init(am).ok());
  FlightInterfaceSettings b;
  b.dt_tolerance = 2.0;
  CHECK_FALSE(fi.set_settings(b).ok());
  CHECK(fi.settings().dt_tolerance == 0.25);
  // the controller's safety settings: only through the validating setter
  SafetySettings ss;
  ss.slack_l1 = -1.0;
  const ValidationError v = fi.set_safety(ss);
  CHECK_FALSE(v.ok());
  CHECK(fi.controller().safety().slack_l1 == SafetySettings{}.slack_l1);
}

TEST_CASE("FRD/NED and FLU/ENU inputs give the same model input and command; the model input is exact") {
  auto enu = make(FrameConvention::FluEnu), ned = make(FrameConvention::FrdNed);
  Obstacle o;
  REQUIRE(o.shape.init(Vec3(0.3, 0.3, 0.5), 0.2, 0.2).ok());
  o.pose.R = rotation_zyx(Vec3(0.1, -0.2, 0.7));
  o.pose.t = Vec3(0.8, 0.3, 1.2);
  Obstacle on = o;
  on.pose.R = kT * o.pose.R;
  on.pose.t = kT * o.pose.t;
  REQUIRE(enu->set_obstacles(&o, 1).ok());
  REQUIRE(ned->set_obstacles(&on, 1).ok());
  const int cases = std::max(50, sqam_test::g_cases / 10);
  int compared = 0;
  for (int c = 0; c < cases; ++c) {
    const TwinState s = random_state(0);
    ActuatorCommand a, b;
    FlightStatus fa, fb;
    twin_step(*enu, *ned, s, a, b, fa, fb);
    INFO("case ", c, " ", to_string(fa), " ", to_string(fb));
    REQUIRE(fa == fb);
    const ControlInput &ia = enu->last_input(), &ib = ned->last_input();
    // independent conversion: q = [p; phi], q_dot = [v; Q(phi)^-1 omega] (euler_rate_matrix_inverse)
    Mat3 Qi;
    REQUIRE(euler_rate_matrix_inverse(s.phi, 1e-6, Qi) == Error::None);
    CHECK((ia.q.head<3>() - s.enu.position).norm() == 0.0);
    CHECK((ia.q.tail<3>() - s.phi).norm() <= 1e-12);
    CHECK((ia.q_dot.tail<3>() - Qi * s.enu.body_rates).norm() <= 1e-12);
    CHECK((ia.q - ib.q).norm() <= 1e-12);
    CHECK((ia.q_dot - ib.q_dot).norm() <= 1e-12);
    CHECK((ia.q_t - ib.q_t).norm() <= 1e-12);
    CHECK(std::fabs(std::remainder(ia.q_t[5] - 0.4, 2 * kPi)) <= 1e-12);  // a branch of 0.4 ...
    CHECK(std::fabs(ia.q_t[5] - ia.q[5]) <= kPi + 1e-12);  // ... the one nearest the measured yaw
    if (fa == FlightStatus::Ok || fa == FlightStatus::Degraded) {
      // rounding-level input differences (the quaternion round trip) move a near-degenerate QP's
      // solution by up to ~2e-8 N; a frame error moves it by newtons
      CHECK((a.thrust - b.thrust).cwiseAbs().maxCoeff() <= 1e-6);
      ++compared;
    }
  }
  CHECK(compared > cases / 2);
}

TEST_CASE("a scene in NED: set_scene converts the poses into the caller's array; the same commands as in ENU") {
  auto enu = make(FrameConvention::FluEnu), ned = make(FrameConvention::FrdNed);
  // 60 SQs (beyond kMaxObstacles): a ring of crates 0.7-1.6 m round the states of random_state
  // and a far field; their NED twins by the independent kT (the obstacles' own frames kept)
  const int n = 60;
  std::vector<Superquadric3> shapes(n);
  std::vector<Pose3> poses(n), poses_ned(n), model_poses(n);
  std::vector<SceneBound> be(n), bn(n);
  for (int j = 0; j < n; ++j) {
    REQUIRE(shapes[size_t(j)].init(Vec3(uniform(0.1, 0.3), uniform(0.1, 0.3), uniform(0.2, 0.6)), uniform(0.1, 1.0),
                                   uniform(0.1, 1.0)).ok());
    const double r = j < 30 ? uniform(2.7, 3.6) : uniform(8.0, 30.0), w = uniform(-kPi, kPi);
    poses[size_t(j)].R = rotation_zyx(Vec3(uniform(-0.3, 0.3), uniform(-0.3, 0.3), uniform(-3.0, 3.0)));
    poses[size_t(j)].t = Vec3(r * std::cos(w), r * std::sin(w), uniform(0.3, 2.0));
    poses_ned[size_t(j)].R = kT * poses[size_t(j)].R;
    poses_ned[size_t(j)].t = kT * poses[size_t(j)].t;
  }
  const ObstacleScene se{shapes.data(), poses.data(), be.data(), n}, sn{shapes.data(), poses_ned.data(), bn.data(), n};
  const ValidationError missing = ned->set_scene(sn);
  CHECK(missing.code == Error::InvalidDimension);
  CHECK(std::string(missing.field) == "model_poses");
  REQUIRE(enu->set_scene(se).ok());
  REQUIRE(ned->set_scene(sn, model_poses.data()).ok());
  for (int j = 0; j < n; ++j) {
    CHECK((model_poses[size_t(j)].t - poses[size_t(j)].t).norm() <= 1e-15);
    CHECK((model_poses[size_t(j)].R - poses[size_t(j)].R).norm() <= 1e-15);
  }
  const int cases = std::max(30, sqam_test::g_cases / 20);
  int compared = 0;
  for (int c = 0; c < cases; ++c) {
    const TwinState s = random_state(0);
    ActuatorCommand a, b;
    FlightStatus fa, fb;
    twin_step(*enu, *ned, s, a, b, fa, fb);
    INFO("case ", c, " ", to_string(fa), " ", to_string(fb));
    REQUIRE(fa == fb);
    const ControlInfo &ia = enu->last_output().info, &ib = ned->last_output().info;
    CHECK(ia.scene_candidates == ib.scene_candidates);
    if (fa == FlightStatus::Ok || fa == FlightStatus::Degraded) {
      CHECK((a.thrust - b.thrust).cwiseAbs().maxCoeff() <= 1e-6);  // as the set_obstacles case above
      compared += ia.scene_candidates > 0;
    }
  }
  CHECK(compared > cases / 3);  // the ring is within the selection's reach on most states
}

TEST_CASE("setpoint body rates and accelerations become the Euler rates and accelerations") {
  auto fi = make(FrameConvention::FrdNed);
  const int cases = std::max(50, sqam_test::g_cases / 10);
  for (int c = 0; c < cases; ++c) {
    const TwinState s = random_state(0);
    REQUIRE(fi->reset(s.ned) == FlightStatus::Ok);
    // phi(t) with phi_dot, phi_ddot: omega = Q phi_dot, omega_dot = Q_dot phi_dot + Q phi_ddot
    const Vec3 phi(uniform(-0.4, 0.4), uniform(-0.4, 0.4), uniform(-3, 3));
    const Vec3 phid(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1)), phidd(uniform(-2, 2), uniform(-2, 2), uniform(-2, 2));
    const Vec3 w = euler_rate_matrix(phi) * phid;
    const Vec3 wd = euler_rate_matrix_dot(phi, phid) * phid + euler_rate_matrix(phi) * phidd;
    WholeBodySetpoint sp;
    sp.timestamp_us = kDtUs;
    sp.position = Vec3(1, 2, -1);
    sp.velocity = Vec3(0.1, 0.2, -0.3);
    sp.acceleration = Vec3(0.01, -0.02, 0.03);
    sp.attitude = quat_of(kT * rotation_zyx(phi) * kD);
    sp.angular_velocity = kD * w;
    sp.angular_acceleration = kD * wd;
    sp.joint_angles = Vec3(0.1, 0.2, 0.3);
    TwinState s1 = s;
    s1.ned.timestamp_us = kDtUs;
    ActuatorCommand out;
    fi->step(s1.ned, sp, kDtUs, out);
    const ControlInput& in = fi->last_input();
    INFO("case ", c);
    CHECK((in.q_t.head<3>() - kT * sp.position).norm() <= 1e-15);
    CHECK((in.q_dot_t.head<3>() - kT * sp.velocity).norm() <= 1e-15);
    CHECK((in.q_ddot_t.head<3>() - kT * sp.acceleration).norm() <= 1e-15);
    CHECK(std::fabs(std::remainder(in.q_t[5] - phi[2], 2 * kPi)) <= 1e-12);
    CHECK((in.q_t.segment<2>(3) - phi.head<2>()).norm() <= 1e-12);
    CHECK((in.q_dot_t.tail<3>() - phid).norm() <= 1e-10);
    CHECK((in.q_ddot_t.tail<3>() - phidd).norm() <= 1e-10);
    CHECK((in.theta_t - sp.joint_angles).norm() == 0.0);
  }
}

TEST_CASE("stale, early, late and repeated samples give their status and the safe command") {
  auto fi = make(FrameConvention::FluEnu);
  TwinState s = random_state(0);
  s.enu.velocity.setZero();
  s.enu.body_rates.setZero();
  REQUIRE(fi->reset(s.enu) == FlightStatus::Ok);
  const Vec3 p = s.enu.position;
  const Vec6 safe = fi->controller().safe_thrust(s.phi);
  ActuatorCommand out;
  std::uint64_t t = 0;
  auto next = [&](std::uint64_t state_t, std::uint64_t now) {
    VehicleState v = s.enu;
    v.timestamp_us = state_t;
    return fi->step(v, hover_setpoint(p, s.phi[2], now, false), now, out);
  };
  t += kDtUs;
  CHECK(next(t, t) != FlightStatus::StaleState);
  // stale: sampled 30 ms before the step (limit 20 ms)
  CHECK(next(t + kDtUs, t + kDtUs + 30000) == FlightStatus::StaleState);
  CHECK(out.action == FlightAction::Warn);
  CHECK(out.source == CommandSource::SafeThrust);
  CHECK((out.thrust - safe).norm() <= 1e-12);
  // from the future
  CHECK(next(t + 5 * kDtUs, t + kDtUs) == FlightStatus::StaleState);
  // repeated sample (dt = 0), then one 2 periods late: timing errors with the safe command
  CHECK(next(t, t + 10) == FlightStatus::TimingError);
  CHECK((out.thrust - safe).norm() <= 1e-12);
  CHECK(next(t + 3 * kDtUs, t + 3 * kDtUs) == FlightStatus::TimingError);
  // back in cadence from the late sample: the controller runs again
  t += 3 * kDtUs;
  const FlightStatus st = next(t + kDtUs, t + kDtUs);
  CHECK((st == FlightStatus::Ok || st == FlightStatus::Degraded));
  CHECK(out.source == CommandSource::Qp);
  // a jitter within the tolerance (+20 %) is accepted
  t += kDtUs;
  CHECK(next(t + 1200, t + 1200) != FlightStatus::TimingError);
  const FlightCounters& c = fi->counters();
  CHECK(c.by_status[static_cast<int>(FlightStatus::StaleState)] == 2);
  CHECK(c.by_status[static_cast<int>(FlightStatus::TimingError)] == 2);
}

TEST_CASE("NaN, a non-unit quaternion and gimbal lock: InvalidInput with the error and a safe command") {
  auto fi = make(FrameConvention::FrdNed);
  TwinState s = random_state(0);
  REQUIRE(fi->reset(s.ned) == FlightStatus::Ok);
  const Vec6 safe = fi->controller().safe_thrust(s.phi);
  const WholeBodySetpoint sp = hover_setpoint(s.enu.position, 0.0, kDtUs, true);
  ActuatorCommand out;
  std::uint64_t t = kDtUs;
  auto check = [&](VehicleState v, Error e) {
    v.timestamp_us = t;
    CHECK(fi->step(v, sp, t, out) == FlightStatus::InvalidInput);
    CHECK(out.error == e);
    CHECK(out.source == CommandSource::SafeThrust);
    CHECK(all_finite(out.thrust));
    CHECK((out.thrust - safe).norm() <= 1e-12);
    CHECK(all_finite(out.normalized));
    t += kDtUs;
  };
  VehicleState v = s.ned;
  v.position[1] = std::nan("");
  check(v, Error::NonFiniteInput);
  v = s.ned;
  v.attitude *= 1.1;
  check(v, Error::InvalidParameter);
  v = s.ned;
  v.attitude[2] = std::numeric_limits<double>::infinity();
  check(v, Error::NonFiniteInput);
  v = s.ned;
  v.attitude = quat_of(kT * rotation_zyx(Vec3(0.2, 0.5 * kPi, 0.3)) * kD);  // pitch 90 deg
  check(v, Error::GimbalLock);
  // a NaN setpoint likewise
  WholeBodySetpoint bad = sp;
  bad.joint_angles[0] = std::nan("");
  VehicleState ok = s.ned;
  ok.timestamp_us = t;
  CHECK(fi->step(ok, bad, t, out) == FlightStatus::InvalidInput);
  CHECK(out.error == Error::NonFiniteInput);
}

TEST_CASE("consecutive failures latch Failsafe until reset(); a good step clears the count") {
  auto fi = make(FrameConvention::FluEnu, 5);
  TwinState s = random_state(0);
  s.enu.velocity.setZero();
  s.enu.body_rates.setZero();
  REQUIRE(fi->reset(s.enu) == FlightStatus::Ok);
  ActuatorCommand out;
  std::uint64_t t = 0;
  auto step = [&](bool nan) {
    t += kDtUs;
    VehicleState v = s.enu;
    v.timestamp_us = t;
    if (nan) v.velocity[0] = std::nan("");
    return fi->step(v, hover_setpoint(s.enu.position, s.phi[2], t, false), t, out);
  };
  for (int k = 0; k < 4; ++k) CHECK(step(true) == FlightStatus::InvalidInput);
  CHECK(fi->counters().consecutive_failures == 4);
  CHECK(step(false) != FlightStatus::InvalidInput);  // a good step resets the count
  CHECK(fi->counters().consecutive_failures == 0);
  for (int k = 0; k < 4; ++k) CHECK(step(true) == FlightStatus::InvalidInput);
  CHECK(step(true) == FlightStatus::Failsafe);  // the 5th in a row
  CHECK(out.action == FlightAction::Failsafe);
  CHECK(fi->latched());
  CHECK(step(false) == FlightStatus::Failsafe);  // latched: valid input changes nothing
  CHECK(out.source == CommandSource::SafeThrust);
  VehicleState v = s.enu;
  v.timestamp_us = t;
  REQUIRE(fi->reset(v) == FlightStatus::Ok);
  CHECK_FALSE(fi->latched());
  CHECK(step(false) != FlightStatus::Failsafe);
}

TEST_CASE("a stale setpoint holds the vehicle (barrier kept) until a fresh one arrives") {
  auto fi = make(FrameConvention::FluEnu);
  TwinState s = random_state(0);  // level hover at 1 m (no supervisor trigger of its own)
  s.phi = Vec3(0, 0, 0.3);
  s.enu.position = Vec3(0, 0, 1);
  s.enu.velocity.setZero();
  s.enu.body_rates.setZero();
  s.enu.joint_angles.setZero();
  s.enu.joint_rates.setZero();
  s.enu.attitude = quat_of(rotation_zyx(s.phi));
  REQUIRE(fi->reset(s.enu) == FlightStatus::Ok);
  ActuatorCommand out;
  std::uint64_t t = 0;
  auto step = [&](std::uint64_t sp_t) {
    t += kDtUs;
    VehicleState v = s.enu;
    v.timestamp_us = t;
    return fi->step(v, hover_setpoint(s.enu.position + Vec3(0.05, 0, 0), s.phi[2], sp_t, false), t, out);
  };
  // the setpoint stream stops at t = 1 ms; states keep coming at 1 kHz
  const std::uint64_t sp_t = kDtUs;
  int k = 0;
  while (fi->controller().mode() == FlightMode::Track && k < 700) {
    step(sp_t);
    ++k;
  }
  const std::uint64_t limit = fi->settings().max_setpoint_age_us;
  CHECK(t - sp_t > limit);             // not before the limit ...
  CHECK(t - sp_t <= limit + kDtUs);    // ... and at the first step past it
  CHECK(fi->controller().hold_reason() == HoldReason::Requested);
  CHECK(out.status == FlightStatus::Degraded);
  CHECK(out.source == CommandSource::Qp);  // the controller still flies (Hold keeps the barrier)
  step(sp_t);
  CHECK(fi->controller().mode() == FlightMode::Hold);
  step(t + kDtUs);  // a fresh setpoint: resumed
  CHECK(fi->controller().mode() == FlightMode::Track);
}

TEST_CASE("thrust curve: normalized commands invert the curve; linear at f = 0") {
  for (double f : {0.0, 0.3, 1.0}) {
    FlightInterface fi;
    FlightInterfaceSettings s;
    s.thrust_model_factor = f;
    s.thrust_full = 16.0;
    REQUIRE(fi.init(AMSettings{}, SafetySettings{}, s).ok());
    double prev = -1.0;
    for (int k = 0; k <= 160; ++k) {
      const double T = 0.1 * k, u = fi.normalized_command(T);
      CHECK(u >= 0.0);
      CHECK(u <= 1.0);
      CHECK(u > prev);
      prev = u;
      CHECK(std::fabs(fi.thrust_of_command(u) - T) <= 1e-12 * 16.0);
      if (f == 0.0) CHECK(std::fabs(u - T / 16.0) <= 1e-15);
    }
    CHECK(fi.normalized_command(20.0) == 1.0);  // beyond the curve: clamped (never > 1)
    CHECK(fi.normalized_command(-1.0) == 0.0);
  }
}

TEST_CASE("set_safety takes effect: the QP's iteration cap and the skip distances") {
  auto c = std::make_unique<Controller>();
  REQUIRE(c->init(AMSettings{}).ok());
  Obstacle o;
  REQUIRE(o.shape.init(Vec3(0.2, 0.2, 0.5), 0.1, 0.1).ok());
  o.pose.R.setIdentity();
  o.pose.t = Vec3(0.9, 0.0, 1.0);
  REQUIRE(c->set_obstacles(&o, 1).ok());
  Vec6 q0;
  q0 << 0, 0, 1, 0, 0, 0;
  REQUIRE(c->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  ControlInput in;
  in.q = q0;
  in.q_dot[0] = 1.0;  // fast towards the obstacle: barrier rows active
  in.q_t = q0;
  in.q_t[0] = 1.0;
  ControlOutput out;
  c->step(in, out);
  REQUIRE(out.info.qp_iterations > 1);
  CHECK(out.info.source == CommandSource::Qp);
  SafetySettings s = c->safety();
  s.qp_max_iterations = 1;
  REQUIRE(c->set_safety(s).ok());
  CHECK(c->safety().qp_max_iterations == 1);
  REQUIRE(c->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  c->step(in, out);
  CHECK(out.info.qp_status == Status::IterationLimit);  // the new cap is the QP's
  CHECK(out.info.source != CommandSource::Qp);
}

TEST_CASE("FlightInterface::step does not allocate") {
  auto fi = make(FrameConvention::FrdNed);
  TwinState s = random_state(0);
  REQUIRE(fi->reset(s.ned) == FlightStatus::Ok);
  ActuatorCommand out;
  sqam_test::g_news = 0;
  sqam_test::g_counting = true;
  for (int k = 1; k <= 200; ++k) {
    VehicleState v = s.ned;
    v.timestamp_us = k * kDtUs;
    if (k % 17 == 0) v.position[0] = std::nan("");
    if (k % 23 == 0) v.timestamp_us += 5000;
    fi->step(v, hover_setpoint(s.enu.position, 0.0, k * kDtUs, true), k * kDtUs, out);
  }
  sqam_test::g_counting = false;
  CHECK(sqam_test::g_news.load() == 0);
}

TEST_CASE("not initialized or not armed: motors off, Failsafe; a failed reset changes nothing") {
  FlightInterface none;  // never initialized
  ActuatorCommand out;
  const TwinState s = random_state(0);
  CHECK(none.step(s.enu, hover_setpoint(s.enu.position, 0.0, 0, false), 0, out) == FlightStatus::NotInitialized);
  CHECK(out.action == FlightAction::Failsafe);
  CHECK(out.thrust.norm() == 0.0);
  CHECK(out.normalized.norm() == 0.0);
  auto fi = make(FrameConvention::FluEnu);  // initialized, not armed
  CHECK(fi->step(s.enu, hover_setpoint(s.enu.position, 0.0, 0, false), 0, out) == FlightStatus::NotInitialized);
  CHECK(out.normalized.norm() == 0.0);
  VehicleState bad = s.enu;
  bad.velocity[2] = std::nan("");
  CHECK(fi->reset(bad) == FlightStatus::InvalidInput);
  CHECK(fi->step(s.enu, hover_setpoint(s.enu.position, 0.0, 0, false), 0, out) == FlightStatus::NotInitialized);
  REQUIRE(fi->reset(s.enu) == FlightStatus::Ok);
  VehicleState v = s.enu;
  v.timestamp_us = kDtUs;
  CHECK(fi->step(v, hover_setpoint(s.enu.position, 0.0, kDtUs, false), kDtUs, out) != FlightStatus::NotInitialized);
}

TEST_CASE("FRD/NED fixed values: PX4's identity attitude faces north (model yaw pi/2); pitch up stays pitch up") {
  auto fi = make(FrameConvention::FrdNed);
  VehicleState v;
  v.position = Vec3(1.0, 2.0, -3.0);  // 1 m north, 2 m east, 3 m up
  v.velocity = Vec3(0.5, 0.0, 0.0);   // northwards
  v.body_rates = Vec3(0.0, 0.0, 0.2); // FRD z down: yawing clockwise seen from above
  REQUIRE(fi->reset(v) == FlightStatus::Ok);
  v.timestamp_us = kDtUs;
  ActuatorCommand out;
  fi->step(v, hover_setpoint(Vec3(2, 1, 3), 0.0, kDtUs, false), kDtUs, out);  // setpoint given in ENU numbers
  const ControlInput& in = fi->last_input();
  CHECK((in.q.head<3>() - Vec3(2.0, 1.0, 3.0)).norm() == 0.0);   // ENU: east 2, north 1, up 3
  CHECK((in.q_dot.head<3>() - Vec3(0.0, 0.5, 0.0)).norm() == 0.0);
  CHECK(std::fabs(in.q[5] - 0.5 * kPi) <= 1e-12);                 // facing north = ENU yaw +90 deg
  CHECK(std::fabs(in.q_dot[5] + 0.2) <= 1e-12);                   // clockwise: ENU yaw rate negative
  // PX4 pitch +0.3 (nose up, FRD y right) with roll +0.2 (right wing down), facing north
  const Eigen::Quaterniond qn = Eigen::AngleAxisd(0.0, Eigen::Vector3d::UnitZ()) *
                                Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()) *
                                Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX());
  v.attitude << qn.w(), qn.x(), qn.y(), qn.z();
  v.body_rates.setZero();
  v.timestamp_us = 2 * kDtUs;
  fi->step(v, hover_setpoint(Vec3(2, 1, 3), 0.0, 2 * kDtUs, false), 2 * kDtUs, out);
  // in the model's FLU/ENU ZYX angles: roll unchanged (right wing down is positive about x forward
  // in both), pitch negated (FLU pitch + is nose down), yaw pi/2 - psi
  CHECK(std::fabs(fi->last_input().q[3] - 0.2) <= 1e-12);
  CHECK(std::fabs(fi->last_input().q[4] + 0.3) <= 1e-12);
  CHECK(std::fabs(fi->last_input().q[5] - 0.5 * kPi) <= 1e-12);
}

TEST_CASE("a stale setpoint is not read: unset (NaN) fields while stale give Hold, not InvalidInput") {
  auto fi = make(FrameConvention::FluEnu);
  VehicleState v;
  v.position = Vec3(0, 0, 1);
  REQUIRE(fi->reset(v) == FlightStatus::Ok);
  WholeBodySetpoint unset;  // never published: timestamp 0, fields NaN
  unset.position = Vec3::Constant(std::nan(""));
  ActuatorCommand out;
  std::uint64_t t = 600000;  // the clock runs from 0.6 s: the setpoint (t = 0) is stale
  REQUIRE(fi->reset([&] { VehicleState w = v; w.timestamp_us = t; return w; }()) == FlightStatus::Ok);
  for (int k = 0; k < 60; ++k) {
    t += kDtUs;
    VehicleState w = v;
    w.timestamp_us = t;
    CHECK(fi->step(w, unset, t, out) == FlightStatus::Degraded);
  }
  CHECK(fi->controller().mode() == FlightMode::Hold);
  CHECK_FALSE(fi->latched());
  CHECK(out.source == CommandSource::Qp);
}

TEST_CASE("a clock that goes back restarts the interval instead of failing forever") {
  auto fi = make(FrameConvention::FluEnu);
  VehicleState v;
  v.position = Vec3(0, 0, 1);
  v.timestamp_us = 10000000;
  REQUIRE(fi->reset(v) == FlightStatus::Ok);
  ActuatorCommand out;
  // the host restarts its clock at 0
  for (std::uint64_t t = kDtUs; t <= 5 * kDtUs; t += kDtUs) {
    v.timestamp_us = t;
    const FlightStatus st = fi->step(v, hover_setpoint(Vec3(0, 0, 1), 0.0, t, false), t, out);
    CHECK((st == FlightStatus::Ok || st == FlightStatus::Degraded));
  }
}
