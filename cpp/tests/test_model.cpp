// Aerial-manipulator model, kinematics, DOB and plant: allocation (MATH.md 3), finite
// differences, Newton-Euler, conservation, DOB discretization, no heap use in the loops.
#include <doctest/doctest.h>

#include <sqam/am_model.hpp>
#include <sqam/dob.hpp>
#include <sqam/kinematics.hpp>
#include <sqam/sim/closed_loop.hpp>
#include <sqam/sim/plant.hpp>

#include <Eigen/LU>
#include <Eigen/SVD>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <vector>

#include "test_support.hpp"

// Global allocation counter: the real-time functions must not touch the heap. (GCC flags the
// malloc/free pairing inside replaced operators as mismatched; it is not.)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
static std::atomic<long> g_news{0};
void* operator new(std::size_t n) {
  ++g_news;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

using namespace sqam;
using namespace sqam::sim;
using sqam_test::uniform;

namespace {
AerialManipulator make_am() {
  AerialManipulator am;
  REQUIRE(am.init(AMSettings{}).ok());
  return am;
}
Vec3 rand_phi(double pitch = 1.3) { return {uniform(-1.2, 1.2), uniform(-pitch, pitch), uniform(-3, 3)}; }
template <int N>
Eigen::Matrix<double, N, 1> rand_vec(double s) {
  Eigen::Matrix<double, N, 1> v;
  for (int k = 0; k < N; ++k) v[k] = uniform(-s, s);
  return v;
}
PlantState state_at(const Vec3& phi) {
  PlantState s;
  const Eigen::Quaterniond q(rotation_zyx(phi));
  s.quat << q.w(), q.x(), q.y(), q.z();
  return s;
}
}  // namespace

TEST_CASE("Xi: rank 6, cond 11.05, hover 5.924 N, B B^-1 = I") {
  const AerialManipulator am = make_am();
  Eigen::JacobiSVD<Mat6> svd(am.Xi());
  const auto sv = svd.singularValues();
  CHECK(sv[5] > 1e-3);
  CHECK(sv[0] / sv[5] == doctest::Approx(11.05).epsilon(1e-3));
  Vec6 T;
  REQUIRE(am.thrusts(Vec3::Zero(), am.gravity(), T) == Error::None);
  for (int i = 0; i < 6; ++i) CHECK(T[i] == doctest::Approx(5.924).epsilon(1e-4));
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    const Vec3 phi = rand_phi();
    const Vec6 tau = rand_vec<6>(20);
    REQUIRE(am.thrusts(phi, tau, T) == Error::None);
    const Mat6 B = am.allocation(phi);
    CHECK((B * T - tau).cwiseAbs().maxCoeff() < 1e-10);
    const Vec6 Tlu = B.fullPivLu().solve(tau);
    CHECK((T - Tlu).cwiseAbs().maxCoeff() < 1e-9 * (1.0 + Tlu.cwiseAbs().maxCoeff()));
  }
}

TEST_CASE("gimbal lock and NaN are errors, never divisions by ~0") {
  const AerialManipulator am = make_am();
  Vec6 T = Vec6::Constant(7.0);
  CHECK(am.thrusts(Vec3(0, kPi / 2, 0), am.gravity(), T) == Error::GimbalLock);
  CHECK(am.thrusts(Vec3(0, -kPi / 2 + 1e-4, 0), am.gravity(), T) == Error::GimbalLock);
  CHECK(am.thrusts(Vec3(0, 0.1, std::nan("")), am.gravity(), T) == Error::NonFiniteInput);
  CHECK(T == Vec6::Constant(7.0));
  AMSettings s;
  s.vehicle.mass = 0.0;
  AerialManipulator bad;
  const ValidationError e = bad.init(s);
  CHECK(e.code == Error::InvalidParameter);
  CHECK(std::string(e.field) == "vehicle.mass");
  s = AMSettings{};
  s.vehicle.inertia[2] = -0.1;
  CHECK(std::string(bad.init(s).field) == "vehicle.inertia");
  s = AMSettings{};
  s.controller.dob_a1[3] = 1.5;  // a0/a1^2 = 0.44 < 1/2: accepted unless strict (Table 2 is 0.25)
  CHECK(bad.init(s).ok());
  s.controller.dob_strict_conditions = true;
  CHECK(bad.init(s).code == Error::InvalidParameter);
  s = AMSettings{};
  s.controller.dob_eps[0] = 1.0;
  CHECK(bad.init(s).code == Error::InvalidParameter);
}

TEST_CASE("M and C agree with a Newton-Euler computation of the same rigid body") {
  const AerialManipulator am = make_am();
  PlantConditions sc;
  sc.arm_dynamics = false;  // arm lumped at the centre: the plant is the model's rigid body
  Plant plant;
  REQUIRE(plant.init(am, PlantSettings{}, sc).ok());
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    const Vec3 phi = rand_phi(1.2), phid = rand_vec<3>(2.0);
    const Vec6 T = rand_vec<6>(7.0) + Vec6::Constant(8.0);
    PlantState s = state_at(phi);
    s.omega = euler_rate_matrix(phi) * phid;
    s.thrust = T;
    const PlantVector dx = plant.derivative(pack(s), T, Vec3::Zero(), 0.0);
    Vec6 qdd;
    REQUIRE(am.solve_mass(phi, am.allocation(phi) * T - am.coriolis(phi, phid) - am.gravity(), qdd) == Error::None);
    CHECK((dx.segment<3>(3) - qdd.head<3>()).cwiseAbs().maxCoeff() < 1e-10);
    const Vec3 wdot = euler_rate_matrix_dot(phi, phid) * phid + euler_rate_matrix(phi) * qdd.tail<3>();
    CHECK((dx.segment<3>(10) - wdot).cwiseAbs().maxCoeff() < 1e-9);
  }
}

TEST_CASE("point Jacobian and J_dot xi_dot match central differences") {
  const AerialManipulator am = make_am();
  const double h = 1e-6;
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    const RobotFrame fr = static_cast<RobotFrame>(c % 3);
    const Vec3 r = rand_vec<3>(0.4), th = rand_vec<3>(1.5), thd = rand_vec<3>(2.0);
    Vec6 q;
    q << rand_vec<3>(2.0), rand_phi();
    const Vec6 qd = rand_vec<6>(2.0);
    Eigen::Matrix<double, 9, 1> xi, xid;
    xi << q, th;
    xid << qd, thd;
    PointKinematics pk;
    REQUIRE(point_kinematics(am, fr, r, q, th, qd, thd, pk) == Error::None);
    auto at = [&](const Eigen::Matrix<double, 9, 1>& x) {
      PointKinematics o;
      point_kinematics(am, fr, r, x.head<6>(), x.tail<3>(), qd, thd, o);
      return o;
    };
    for (int k = 0; k < 9; ++k) {
      Eigen::Matrix<double, 9, 1> e = Eigen::Matrix<double, 9, 1>::Zero();
      e[k] = h;
      const Vec3 fd = (at(xi + e).position - at(xi - e).position) / (2 * h);
      CHECK((fd - pk.J.col(k)).cwiseAbs().maxCoeff() < 1e-8);
    }
    const Vec3 jd = (at(xi + h * xid).J - at(xi - h * xid).J) * xid / (2 * h);
    CHECK((jd - pk.Jdot_xidot).cwiseAbs().maxCoeff() < 1e-7 * (1.0 + jd.cwiseAbs().maxCoeff()));
    // planar Jacobian
    Vec5 z = rand_vec<5>(2.0);
    Vec2 pos;
    Mat25 J2;
    planar_point(am, fr, r.head<2>(), z, pos, J2);
    for (int k = 0; k < 5; ++k) {
      Vec5 e = Vec5::Zero();
      e[k] = h;
      Vec2 pp, pm;
      Mat25 tmp;
      planar_point(am, fr, r.head<2>(), z + e, pp, tmp);
      planar_point(am, fr, r.head<2>(), z - e, pm, tmp);
      CHECK(((pp - pm) / (2 * h) - J2.col(k)).cwiseAbs().maxCoeff() < 1e-8);
    }
  }
}

TEST_CASE("robot SQ poses: links, end-effector and discs") {
  const AerialManipulator am = make_am();
  std::array<Pose3, kNumRobotSQs> P;
  robot_sq_poses(am, Vec6::Zero(), Vec3::Zero(), P);
  CHECK((P[6].t - Vec3(0.175, 0, -0.12)).norm() < 1e-15);
  CHECK((P[7].t - Vec3(0.35 + 0.15, 0, -0.12)).norm() < 1e-15);
  CHECK((eef_pose(am, Vec6::Zero(), Vec3::Zero()).t - Vec3(0.65, 0, -0.12)).norm() < 1e-15);
  for (int i = 0; i < 6; ++i) {
    CHECK((P[i].R.col(2) - am.rotor_axis(i)).norm() < 1e-15);
    CHECK(validate_pose(P[i]).ok());
  }
  // theta2 > 0 tilts link 1 downwards (Ry), theta1 swings it to +y
  robot_sq_poses(am, Vec6::Zero(), Vec3(0, 0.3, 0), P);
  CHECK(P[6].t.z() < -0.12);
  robot_sq_poses(am, Vec6::Zero(), Vec3(0.3, 0, 0), P);
  CHECK(P[6].t.y() > 0.0);
}

TEST_CASE("DOB: ZOH matrices are exact for the critically damped Q-filter") {
  const AerialManipulator am = make_am();
  DobController c;
  REQUIRE(c.init(am).ok());
  const double eps = 0.95, dt = c.dt(), l = -1.0 / eps;  // a0 = 1, a1 = 2: double pole at -1/eps
  const double e = std::exp(l * dt);
  Mat2 P;
  P << e * (1 - l * dt), e * dt, -l * l * dt * e, e * (1 + l * dt);
  CHECK((c.Phi(0) - P).cwiseAbs().maxCoeff() < 1e-14);
  // Gamma = (I - Phi) [1; 0] for unit DC gain with state x1 = output
  CHECK(std::fabs(c.Gamma(0)[0] - (1 - P(0, 0))) < 1e-14);
  CHECK(std::fabs(c.Gamma(0)[1] + P(1, 0)) < 1e-14);
}

TEST_CASE("DOB step: a constant force is estimated with the Q-filter's step response") {
  const AerialManipulator am = make_am();
  DobController c;
  REQUIRE(c.init(am).ok());
  PlantConditions sc;
  sc.arm_dynamics = false;
  sc.wind_force = Vec3(2.0, -1.0, 1.5);
  Plant plant;
  REQUIRE(plant.init(am, PlantSettings{}, sc).ok());
  Vec6 q0 = Vec6::Zero();
  q0[2] = 1.0;
  plant.reset_at_rest(q0);
  REQUIRE(c.reset(q0, Vec6::Zero()) == Error::None);
  const int n = 6000;
  std::vector<double> qd(6 * n), qdd(6 * n, 0.0), thd(3 * n, 0.0), dh(6 * n);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < 6; ++j) qd[6 * k + j] = q0[j];
  LoopLog log;
  log.d_hat = dh.data();
  REQUIRE(run_dob_loop(plant, c, n, qd.data(), qdd.data(), thd.data(), log) == Status::Solved);
  double worst = 0.0;
  for (int k = 0; k < n; ++k) {
    const double t = k * c.dt(), y = 1.0 - (1.0 + t / 0.95) * std::exp(-t / 0.95);
    for (int j = 0; j < 3; ++j) worst = std::fmax(worst, std::fabs(dh[6 * k + j] - y * sc.wind_force[j]));
  }
  CHECK(worst < 0.1);
}

TEST_CASE("plant: reset_at_rest holds a tilted hover with the arm out (zero accelerations)") {
  // The start of every closed-loop test and of model.plant_at_rest: at q0 with the arm at theta0
  // and the rotors at hover_thrust(phi), the true plant (arm coupling included) is in equilibrium.
  const AerialManipulator am = make_am();
  Plant plant;
  REQUIRE(plant.init(am, PlantSettings{}, PlantConditions{}).ok());
  const Vec6 q0 = (Vec6() << 0.3, -0.2, 1.1, 0.05, -0.03, 2.5).finished();
  const Vec3 theta0(0.3, 0.2, -0.4);
  const Vec6 hover = plant.reset_at_rest(q0, theta0);
  const PlantState& s = plant.state();
  const VehicleSettings& v = am.settings().vehicle;
  REQUIRE(hover.minCoeff() > v.thrust_min);  // within the thrust limits here: not clamped
  REQUIRE(hover.maxCoeff() < v.thrust_max);
  CHECK(s.thrust == hover);
  CHECK(s.theta == theta0);
  CHECK((rotation_from_quaternion(s.quat) - rotation_zyx(q0.tail<3>())).cwiseAbs().maxCoeff() < 1e-15);
  CHECK(s.v.norm() == 0.0);
  CHECK(s.omega.norm() == 0.0);
  CHECK(plant.time() == 0.0);
  const PlantVector xd = plant.derivative(pack(s), s.thrust, theta0, 0.0);
  MESSAGE("|a| " << xd.segment<3>(PlantIndex::v).norm() << " m/s^2, |alpha| " << xd.segment<3>(PlantIndex::omega).norm()
                 << " rad/s^2");
  CHECK(xd.segment<3>(PlantIndex::v).norm() < 1e-12);
  CHECK(xd.segment<3>(PlantIndex::omega).norm() < 1e-12);
  CHECK(xd.segment<3>(PlantIndex::theta_dot).norm() < 1e-12);
  Vec6 q, q_dot;
  plant.measure(q, q_dot);
  CHECK((q - q0).cwiseAbs().maxCoeff() < 1e-14);
  CHECK(q_dot.norm() == 0.0);
  // Tilted further, one rotor would have to go below T_min: the state holds the clamped
  // thrusts, the return value the unclamped ones.
  const Vec6 q1 = (Vec6() << 0, 0, 1, 0.1, -0.05, 0).finished();
  const Vec6 hover1 = plant.reset_at_rest(q1, theta0);
  CHECK(hover1.minCoeff() < v.thrust_min);
  CHECK(plant.state().thrust == hover1.cwiseMax(v.thrust_min).cwiseMin(v.thrust_max));
}

TEST_CASE("DOB loop: the logged true state is the undelayed measurement, yaw continuous through pi") {
  // The loop logs the measurement's noise-free, undelayed coordinates (Plant::last_true_q): with
  // a 5-period sensor delay the measured row k is exactly the true row k - 5. A yaw ramp from 0
  // to 4 rad stays on one continuous branch, and the logged rates are the derivative of the
  // logged pose (q from the attitude, q_dot from the body rate: two derivations that must agree).
  const AerialManipulator am = make_am();
  DobController c;
  REQUIRE(c.init(am).ok());
  PlantConditions sc;
  sc.measurement_delay = 0.005;
  Plant plant;
  REQUIRE(plant.init(am, PlantSettings{}, sc).ok());
  const int d = plant.measurement_delay_steps();
  REQUIRE(d == 5);
  Vec6 q0 = Vec6::Zero();
  q0[2] = 1.0;
  const Vec6 hold = am.allocation(Vec3::Zero()) * plant.reset_at_rest(q0);
  REQUIRE(c.reset(q0, Vec6::Zero(), hold) == Error::None);
  const int n = 8000;
  const double rate = 4.0 / 6.0;  // [rad/s] for 6 s, then held
  std::vector<double> qd(6 * n, 0.0), qdd(6 * n, 0.0), thd(3 * n, 0.0), q(6 * n), qm(6 * n), qv(6 * n);
  for (int k = 0; k < n; ++k) {
    const double t = k * c.dt();
    qd[6 * k + 2] = 1.0;
    qd[6 * k + 5] = rate * std::min(t, 6.0);
    qdd[6 * k + 5] = t < 6.0 ? rate : 0.0;
  }
  LoopLog log;
  log.q = q.data();
  log.q_meas = qm.data();
  log.q_dot = qv.data();
  REQUIRE(run_dob_loop(plant, c, n, qd.data(), qdd.data(), thd.data(), log) == Status::Solved);
  double worst = 0.0, jump = 0.0, yaw_max = -1e300, rate_err = 0.0;
  for (int k = 0; k < n; ++k) {
    const int k_taken = std::max(0, k - d);  // before d samples exist: the first one
    for (int j = 0; j < 6; ++j) worst = std::fmax(worst, std::fabs(q[6 * k_taken + j] - qm[6 * k + j]));
    if (k > 0) jump = std::fmax(jump, std::fabs(q[6 * k + 5] - q[6 * (k - 1) + 5]));
    yaw_max = std::fmax(yaw_max, q[6 * k + 5]);
    if (k > 0 && k + 1 < n)
      for (int j = 0; j < 6; ++j)
        rate_err = std::fmax(rate_err, std::fabs((q[6 * (k + 1) + j] - q[6 * (k - 1) + j]) / (2 * c.dt()) - qv[6 * k + j]));
  }
  MESSAGE("max |q[k - d] - q_meas[k]| " << worst << ", largest yaw step " << jump << " rad, max yaw " << yaw_max
                                        << ", max |central difference of q - q_dot| " << rate_err);
  CHECK(worst == 0.0);
  CHECK(rate_err < 1e-3);
  CHECK(jump < 0.01);
  CHECK(yaw_max > 3.9);
  CHECK(std::fabs(qv[6 * (n / 2) + 5] - rate) < 0.05);  // the logged yaw rate follows the ramp
}

TEST_CASE("plant: energy and angular momentum conserved without forces (RK4 order)") {
  const AerialManipulator am = make_am();
  PlantConditions sc;
  sc.gravity = false;
  sc.motors = false;
  auto run = [&](double dt, const Vec3& th_d, double& dE, double& dL) {
    Plant p;
    REQUIRE(p.init(am, PlantSettings{}, sc).ok());
    PlantState s;
    s.v = Vec3(0.3, -0.2, 0.1);
    s.omega = Vec3(1.0, -2.0, 3.0);
    s.theta = Vec3(0.3, 0.2, -0.4);
    p.reset(s);
    const double E0 = p.energy(p.state());
    const Vec3 L0 = p.angular_momentum(p.state());
    for (int k = 0; k < int(std::lround(2.0 / dt)); ++k) p.step(Vec6::Zero(), th_d, dt, 1);
    dE = std::fabs(p.energy(p.state()) - E0) / E0;
    dL = (p.angular_momentum(p.state()) - L0).cwiseAbs().maxCoeff();
  };
  double e1, l1, e2, l2, e3, l3;
  run(2e-3, Vec3(0.3, 0.2, -0.4), e1, l1);
  run(1e-3, Vec3(0.3, 0.2, -0.4), e2, l2);
  CHECK(e2 < 1e-9);
  CHECK(l2 < 1e-9);
  CHECK(e1 / e2 > 10.0);
  run(1e-3, Vec3(1.5, -0.8, 1.2), e3, l3);  // moving arm: internal forces, L conserved
  CHECK(l3 < 1e-8);
}

TEST_CASE("plant: step() equals the all-state RK4 but for the exact rotor lag (shifted joint trig, gust grid)") {
  // With the rotors producing no wrench, step() (joint trig shifted from the period's start,
  // gust sines rotated along the stage grid, scalar RHS) and step_rk4() (classical RK4 of all
  // 25 states on derivative()) integrate the same equations: they agree to round-off on every
  // state but the thrusts, which step() integrates exactly.
  const AerialManipulator am = make_am();
  PlantConditions sc;
  sc.motors = false;
  sc.mass_error = 0.1;
  sc.wind_force = Vec3(0.5, -0.3, 0.1);
  sc.gust_peak = 3.0;
  sc.gust_start = 0.0;
  sc.gust_duration = 5.0;
  sc.gust_direction = Vec3(1, 1, 0);
  const double dt = 1e-3, tau = PlantSettings{}.motor_time_constant;
  for (int c = 0; c < sqam_test::g_cases; ++c) {
    Plant a, b;
    REQUIRE(a.init(am, PlantSettings{}, sc).ok());
    REQUIRE(b.init(am, PlantSettings{}, sc).ok());
    PlantState s;
    s.p = rand_vec<3>(1.0);
    s.v = rand_vec<3>(1.0);
    s.quat = rand_vec<4>(1.0) + Eigen::Vector4d(2, 0, 0, 0);
    s.omega = rand_vec<3>(2.0);
    s.theta = rand_vec<3>(1.5);
    // joint rates from slow (stage increments shifted by the series) to 400 rad/s (far beyond
    // 1/128 rad per period: evaluated directly)
    s.theta_dot = rand_vec<3>(c % 2 ? 400.0 : 3.0);
    s.thrust = rand_vec<6>(8.0) + Vec6::Constant(8.0);
    a.reset(s);
    b.reset(s);
    const Vec6 T_cmd = rand_vec<6>(10.0) + Vec6::Constant(8.0);
    const Vec3 th_d = rand_vec<3>(2.0);
    const int sub = 1 + c % 3;
    for (int k = 0; k < 20; ++k) {
      a.step(T_cmd, th_d, dt, sub);
      b.step_rk4(T_cmd, th_d, dt, sub);
    }
    const PlantVector xa = pack(a.state()), xb = pack(b.state());
    CHECK((xa.head<19>() - xb.head<19>()).cwiseAbs().maxCoeff() < 1e-11);
    Vec6 T_exact;
    for (int i = 0; i < 6; ++i) {
      const double Tc = std::fmin(std::fmax(T_cmd[i], am.settings().vehicle.thrust_min), am.settings().vehicle.thrust_max);
      T_exact[i] = Tc + (s.thrust[i] - Tc) * std::exp(-20 * dt / tau);
    }
    CHECK((a.state().thrust - T_exact).cwiseAbs().maxCoeff() < 1e-12);
    CHECK((b.state().thrust - T_exact).cwiseAbs().maxCoeff() < 1e-6);  // RK4 of the lag: close, not exact
  }
}

TEST_CASE("no heap allocation in the per-step functions") {
  const AerialManipulator am = make_am();
  DobController c;
  REQUIRE(c.init(am).ok());
  PlantConditions sc;
  sc.noise_position = 1e-3;
  sc.gust_peak = 2.0;
  Plant plant;
  REQUIRE(plant.init(am, PlantSettings{}, sc).ok());
  const int n = 50;
  std::vector<double> qd(6 * n, 0.0), qdd(6 * n, 0.0), thd(3 * n, 0.1), buf(6 * n), buf3(3 * n);
  LoopLog log;
  log.q = buf.data();
  log.theta = buf3.data();
  Vec6 q = Vec6::Zero(), v = Vec6::Zero();
  std::array<Pose3, kNumRobotSQs> P;
  std::array<Pose2, kNumRobotSQs> P2;
  PointKinematics pk;
  const long before = g_news.load();
  const DobOutput out = c.step(q, v, q, v, c.dt());
  Vec6 T;
  (void)am.thrusts(Vec3(0.1, 0.2, 0.3), out.tau, T);
  robot_sq_poses(am, q, Vec3(0.1, 0.2, 0.3), P);
  planar_poses(am, Vec5::Zero(), P2);
  (void)point_kinematics(am, RobotFrame::Link2, Vec3(0.1, 0, 0), q, Vec3(0.1, 0.2, 0.3), v, Vec3(1, 1, 1), pk);
  plant.step(out.thrust, Vec3::Zero(), c.dt(), 2);
  plant.step_rk4(out.thrust, Vec3::Zero(), c.dt(), 2);
  plant.measure(q, v);
  (void)run_dob_loop(plant, c, n, qd.data(), qdd.data(), thd.data(), log);
  CHECK(g_news.load() - before == 0);
}
