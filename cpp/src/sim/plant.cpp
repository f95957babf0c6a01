// Plant (6-DOF base + moving point-mass arm, motors, servos, wind).
#include <sqam/sim/plant.hpp>

#include <sqam/kinematics.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include <cmath>

#include "../inline_math.hpp"

namespace sqam::sim {
namespace {

inline Mat3 quat_to_R(const Eigen::Vector4d& q) noexcept { return rotation_from_quaternion(q); }
inline double clampd(double v, double lo, double hi) noexcept { return v < lo ? lo : (v > hi ? hi : v); }
using detail::sin_cos;
// Plain 3-vectors and symmetric 3x3 matrices for Plant::rhs.
struct V3 {
  double x, y, z;
};
inline V3 operator+(const V3& a, const V3& b) noexcept { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator-(const V3& a, const V3& b) noexcept { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 operator*(double s, const V3& a) noexcept { return {s * a.x, s * a.y, s * a.z}; }
inline double dot(const V3& a, const V3& b) noexcept { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3 cross(const V3& a, const V3& b) noexcept {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
struct S3 {
  double xx, yy, zz, xy, xz, yz;
};
inline V3 operator*(const S3& m, const V3& v) noexcept {
  return {m.xx * v.x + m.xy * v.y + m.xz * v.z, m.xy * v.x + m.yy * v.y + m.yz * v.z,
          m.xz * v.x + m.yz * v.y + m.zz * v.z};
}
// The fan gust's turbulence: sin(2 pi f_i t' + phase_i) (plant.hpp).
constexpr double kGustFreq[3] = {0.7, 1.9, 4.3};    // [Hz]
constexpr double kGustPhase[3] = {0.0, 1.0, 2.0};  // [rad]
// Largest stage increment of a joint angle for the series in Plant::joint_trig_shifted [rad].
constexpr double kSmallAngle = 1.0 / 128.0;
// The state vector's blocks, in PlantState's order (pack / unpack).
using I = PlantIndex;
static_assert(I::p == 0 && I::v == I::p + 3 && I::quat == I::v + 3 && I::omega == I::quat + 4 &&
                  I::theta == I::omega + 3 && I::theta_dot == I::theta + 3 && I::thrust == I::theta_dot + 3 &&
                  I::size == I::thrust + kNumRotors,
              "PlantIndex: the blocks of PlantState, contiguous and in order");

}  // namespace

PlantVector pack(const PlantState& s) noexcept {
  PlantVector x;
  x << s.p, s.v, s.quat, s.omega, s.theta, s.theta_dot, s.thrust;
  return x;
}
PlantState unpack(const PlantVector& x) noexcept {
  PlantState s;
  s.p = x.segment<3>(I::p);
  s.v = x.segment<3>(I::v);
  s.quat = x.segment<4>(I::quat);
  s.omega = x.segment<3>(I::omega);
  s.theta = x.segment<3>(I::theta);
  s.theta_dot = x.segment<3>(I::theta_dot);
  s.thrust = x.segment<6>(I::thrust);
  return s;
}

ValidationError validate(const PlantSettings& pt) noexcept {
  const auto pos = [](double x) { return std::isfinite(x) && x > 0.0; };
  if (pt.substeps < 1 || pt.substeps > 1000) return {Error::InvalidParameter, "plant.substeps", -1, double(pt.substeps)};
  if (!pos(pt.motor_time_constant)) return {Error::InvalidParameter, "plant.motor_time_constant", -1, pt.motor_time_constant};
  if (!pos(pt.servo_gain)) return {Error::InvalidParameter, "plant.servo_gain", -1, pt.servo_gain};
  if (!pos(pt.servo_time_constant)) return {Error::InvalidParameter, "plant.servo_time_constant", -1, pt.servo_time_constant};
  return {};
}

ValidationError Plant::init(const AerialManipulator& model, const PlantSettings& ps, const PlantConditions& sc) noexcept {
  const ValidationError v = validate(model.settings());
  if (!v.ok()) return v;
  const ValidationError vp = validate(ps);
  if (!vp.ok()) return vp;
  if (!std::isfinite(sc.mass_error) || sc.mass_error <= -0.9 || sc.mass_error > 10.0)
    return {Error::InvalidParameter, "scenario.mass_error", -1, sc.mass_error};
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(sc.inertia_error[k]) || sc.inertia_error[k] <= -0.9 || sc.inertia_error[k] > 10.0)
      return {Error::InvalidParameter, "scenario.inertia_error", k, sc.inertia_error[k]};
  if (!all_finite(sc.wind_force)) return {Error::NonFiniteInput, "scenario.wind_force", -1, 0.0};
  if (!all_finite(sc.gust_direction) || sc.gust_direction.norm() < 1e-12)
    return {Error::InvalidParameter, "scenario.gust_direction", -1, sc.gust_direction.norm()};
  const double gust[] = {sc.gust_peak, sc.gust_start, sc.gust_duration, sc.gust_turbulence};
  const char* names[] = {"scenario.gust_peak", "scenario.gust_start", "scenario.gust_duration", "scenario.gust_turbulence"};
  for (int k = 0; k < 4; ++k)
    if (!std::isfinite(gust[k]) || gust[k] < 0.0) return {Error::InvalidParameter, names[k], -1, gust[k]};
  if (!(std::isfinite(sc.gust_rise) && sc.gust_rise > 0.0)) return {Error::InvalidParameter, "scenario.gust_rise", -1, sc.gust_rise};
  const double nz[] = {sc.noise_position, sc.noise_attitude, sc.noise_velocity, sc.noise_rate};
  const char* nn[] = {"scenario.noise_position", "scenario.noise_attitude", "scenario.noise_velocity", "scenario.noise_rate"};
  for (int k = 0; k < 4; ++k)
    if (!std::isfinite(nz[k]) || nz[k] < 0.0) return {Error::InvalidParameter, nn[k], -1, nz[k]};

  // Faults (plant.hpp).
  const double dt = 1.0 / model.settings().controller.rate_hz;
  if (!std::isfinite(sc.measurement_delay) || sc.measurement_delay < 0.0 ||
      std::round(sc.measurement_delay / dt) > kMaxMeasurementDelaySteps)
    return {Error::InvalidParameter, "scenario.measurement_delay (>= 0, at most kMaxMeasurementDelaySteps periods)", -1,
            sc.measurement_delay};
  const double ft[] = {sc.dropout_start, sc.dropout_duration, sc.rotor_fault_time, sc.servo_stuck_time};
  const char* fn[] = {"scenario.dropout_start", "scenario.dropout_duration", "scenario.rotor_fault_time",
                      "scenario.servo_stuck_time"};
  for (int k = 0; k < 4; ++k)
    if (!std::isfinite(ft[k]) || ft[k] < 0.0) return {Error::InvalidParameter, fn[k], -1, ft[k]};
  if (sc.rotor_fault_index < -1 || sc.rotor_fault_index >= kNumRotors)
    return {Error::InvalidParameter, "scenario.rotor_fault_index (-1 or 0..5)", -1, double(sc.rotor_fault_index)};
  if (!(sc.rotor_fault_efficiency >= 0.0 && sc.rotor_fault_efficiency <= 1.0))
    return {Error::InvalidParameter, "scenario.rotor_fault_efficiency (in [0, 1])", -1, sc.rotor_fault_efficiency};
  if (sc.servo_stuck_index < -1 || sc.servo_stuck_index > 2)
    return {Error::InvalidParameter, "scenario.servo_stuck_index (-1 or 0..2)", -1, double(sc.servo_stuck_index)};

  model_ = model;
  sc_ = sc;
  delay_steps_ = static_cast<int>(std::round(sc.measurement_delay / dt));
  sc_.gust_direction.normalize();
  const auto& a = model.settings().arm;
  const double m_tot = model.mass() * (1.0 + sc.mass_error);
  m_k_[0] = a.link_masses[0];
  m_k_[1] = a.link_masses[1];
  m_k_[2] = a.eef_mass;
  if (!sc.arm_dynamics) m_k_[0] = m_k_[1] = m_k_[2] = 0.0;
  m_arm_ = m_k_[0] + m_k_[1] + m_k_[2];
  m_b_ = m_tot - m_arm_;
  m_tot_ = m_b_ + m_k_[0] + m_k_[1] + m_k_[2];
  mu_m_ = 0.5 * m_k_[0] + m_k_[1] + m_k_[2];
  nu_m_ = m_k_[1] + 2.0 * m_k_[2];
  lag_h_ = -1.0;  // step() recomputes its cached factors
  ps_ = ps;
  inv_servo_tc_ = 1.0 / ps.servo_time_constant;
  inv_motor_tc_ = 1.0 / ps.motor_time_constant;
  if (!(m_b_ > 0.0)) return {Error::InvalidParameter, "scenario.mass_error (base mass <= 0)", -1, m_b_};
  J_b_ = model.inertia().diagonal().cwiseProduct(Vec3::Ones() + sc.inertia_error).asDiagonal();
  rng_.seed(sc.seed);
  normal_.reset();
  t_ = 0.0;
  have_yaw_ = false;
  PlantState s;
  reset(s);
  return {};
}

void Plant::reset(const PlantState& state) noexcept {
  x_ = state;
  x_.quat.normalize();
  t_ = 0.0;
  have_yaw_ = false;
  ring_head_ = -1;
  ring_count_ = 0;
  have_delivered_ = false;
  rotor_fault_on_ = servo_stuck_on_ = false;
}

Vec6 Plant::reset_at_rest(const Vec6& q0, const Vec3& theta0) noexcept {
  PlantState s;
  s.p = q0.head<3>();
  const Eigen::Quaterniond qr(rotation_zyx(q0.tail<3>()));
  s.quat << qr.w(), qr.x(), qr.y(), qr.z();
  s.theta = theta0;
  reset(s);  // hover_thrust reads the arm angles of the current state
  const Vec6 hover = hover_thrust(q0.tail<3>());
  const VehicleSettings& v = model_.settings().vehicle;
  for (int i = 0; i < 6; ++i) s.thrust[i] = clampd(hover[i], v.thrust_min, v.thrust_max);
  reset(s);
  return hover;
}

double Plant::gust_envelope(double t) const noexcept {
  const double t1 = t - sc_.gust_start, t2 = t - sc_.gust_start - sc_.gust_duration;
  auto ramp = [&](double tt) {
    if (tt <= 0.0) return 0.0;
    if (tt >= sc_.gust_rise) return 1.0;
    return 0.5 * (1.0 - std::cos(kPi * tt / sc_.gust_rise));
  };
  return ramp(t1) - ramp(t2);
}

Vec3 Plant::disturbance(double t) const noexcept {
  Vec3 f = sc_.wind_force;
  if (sc_.gust_peak > 0.0) {
    const double w = gust_envelope(t);
    if (w != 0.0) {
      const double t1 = t - sc_.gust_start;
      double sum = 0.0;
      for (int i = 0; i < 3; ++i) sum += std::sin(2 * kPi * kGustFreq[i] * t1 + kGustPhase[i]);
      f += sc_.gust_peak * w * (1.0 + sc_.gust_turbulence * (sum / 3.0)) * sc_.gust_direction;
    }
  }
  return f;
}

void Plant::arm_masses(const Vec3& theta, const Vec3& theta_dot, const Vec3& theta_ddot, Vec3 s[3], Vec3 sd[3],
                       Vec3 sdd[3]) const noexcept {
  // Link-1 midpoint, link-2 midpoint, end-effector; the arm frames are computed once.
  const auto& l = model_.settings().arm.link_lengths;
  const ArmFrames f = arm_frames(model_, theta);
  const Vec3 o1 = f.link[0].t, o2 = f.link[1].t;
  const Vec3 x1 = f.link[0].R.col(0), x2 = f.link[1].R.col(0);
  const Vec3 w1 = theta_dot[0] * f.axis[0] + theta_dot[1] * f.axis[1];
  const Vec3 w2 = w1 + theta_dot[2] * f.axis[2];
  const Vec3 a1 = theta_dot[1] * theta_dot[0] * f.axis[0].cross(f.axis[1]) + theta_ddot[0] * f.axis[0] +
                  theta_ddot[1] * f.axis[1];
  const Vec3 a2 = a1 + theta_dot[2] * w1.cross(f.axis[2]) + theta_ddot[2] * f.axis[2];
  const Vec3 d1 = l[0] * x1;  // o2 - o1
  const Vec3 o2d = w1.cross(d1), o2dd = a1.cross(d1) + w1.cross(o2d);
  const Vec3 r[3] = {0.5 * d1, 0.5 * l[1] * x2, l[1] * x2};  // from the link's origin
  for (int k = 0; k < 3; ++k) {
    if (k == 0) {
      s[0] = o1 + r[0];
      sd[0] = w1.cross(r[0]);
      sdd[0] = a1.cross(r[0]) + w1.cross(sd[0]);
    } else {
      const Vec3 rd = w2.cross(r[k]);
      s[k] = o2 + r[k];
      sd[k] = o2d + rd;
      sdd[k] = o2dd + a2.cross(r[k]) + w2.cross(rd);
    }
  }
}

PlantVector Plant::derivative(const PlantVector& x, const Vec6& T_cmd, const Vec3& theta_d, double t) const noexcept {
  const bool rotor = sc_.rotor_fault_index >= 0 && t >= sc_.rotor_fault_time;
  const bool servo = sc_.servo_stuck_index >= 0 && t >= sc_.servo_stuck_time;
  return derivative_with_force(x, T_cmd, theta_d, disturbance(t), rotor, servo);
}

PlantVector Plant::derivative_with_force(const PlantVector& x, const Vec6& T_cmd, const Vec3& theta_d,
                                         const Vec3& f_ext, bool rotor_fault, bool servo_stuck) const noexcept {
  Vec6 Tc;
  Vec3 target;
  limited_commands(T_cmd, theta_d, rotor_fault, Tc, target);
  JointTrig tr;
  joint_trig(x.segment<3>(I::theta), tr);
  Vec6 wrench = Vec6::Zero();
  if (sc_.motors) wrench.noalias() = model_.Xi() * x.segment<6>(I::thrust);
  PlantVector dx = rhs(x, wrench, target, f_ext, servo_stuck, tr);
  // Rotors: saturation at the physical limits (in Tc) and a first-order lag.
  dx.segment<6>(I::thrust) = (Tc - x.segment<6>(I::thrust)) * inv_motor_tc_;
  return dx;
}

void Plant::limited_commands(const Vec6& T_cmd, const Vec3& theta_d, bool rotor_fault, Vec6& Tc,
                             Vec3& target) const noexcept {
  const auto& st = model_.settings();
  for (int i = 0; i < 6; ++i) Tc[i] = clampd(T_cmd[i], st.vehicle.thrust_min, st.vehicle.thrust_max);
  if (rotor_fault) Tc[sc_.rotor_fault_index] *= sc_.rotor_fault_efficiency;  // fault: lost thrust
  for (int j = 0; j < 3; ++j) target[j] = clampd(theta_d[j], st.arm.joint_min[j], st.arm.joint_max[j]);
}

void Plant::joint_trig(const Vec3& theta, JointTrig& tr) noexcept {
  for (int j = 0; j < 3; ++j) sin_cos(theta[j], tr.s[j], tr.c[j]);
}

void Plant::joint_trig_shifted(const JointTrig& base, const Vec3& theta0, const Vec3& theta,
                               JointTrig& tr) noexcept {
  double d[3], sd[3], cd[3];
  bool small = true;
  for (int j = 0; j < 3; ++j) {
    d[j] = theta[j] - theta0[j];
    small = small && std::abs(d[j]) <= kSmallAngle;  // false for NaN too
  }
  if (!small) {  // a large increment (not within one control period of the servos): directly
    joint_trig(theta, tr);
    return;
  }
  // Taylor series of sin d to d^5 and cos d to d^6: the first omitted terms are below
  // (1/128)^7 / 7! ~ 4e-19, far under the round-off of the angle addition that follows.
  for (int j = 0; j < 3; ++j) {
    const double d2 = d[j] * d[j];
    sd[j] = d[j] * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0)));
    cd[j] = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)));
  }
  double s_out[3], c_out[3];
  for (int j = 0; j < 3; ++j) {
    s_out[j] = base.s[j] * cd[j] + base.c[j] * sd[j];
    c_out[j] = base.c[j] * cd[j] - base.s[j] * sd[j];
  }
  for (int j = 0; j < 3; ++j) {  // element stores (rhs() reads elements)
    tr.s[j] = s_out[j];
    tr.c[j] = c_out[j];
  }
}

namespace {

/// The base's accelerations of Plant::rhs: [[m I, -S], [S, Jt]] [a; alpha] = [rf; rt] (symmetric
/// positive definite, S = [c]x), by the Schur complement on the rotational block,
/// K alpha = rt - c x rf / m with K = Jt + S S / m = Jt - (|c|^2 I - c c^T) / m; then
/// a = (rf + c x alpha) / m.
inline void solve_base_accelerations(double m_tot, const V3& c, const S3& Jt, const V3& rf, const V3& rt, V3& a,
                                     V3& alpha) noexcept {
  const double im = 1.0 / m_tot;
  const V3 ci = im * c;
  const S3 K{Jt.xx - (ci.y * c.y + ci.z * c.z), Jt.yy - (ci.x * c.x + ci.z * c.z), Jt.zz - (ci.x * c.x + ci.y * c.y),
             Jt.xy + ci.x * c.y, Jt.xz + ci.x * c.z, Jt.yz + ci.y * c.z};
  // 3x3 SPD solve by the (symmetric) adjugate; K is well conditioned: J_b plus point-mass terms.
  const S3 A{K.yy * K.zz - K.yz * K.yz, K.xx * K.zz - K.xz * K.xz, K.xx * K.yy - K.xy * K.xy,
             K.xz * K.yz - K.xy * K.zz, K.xy * K.yz - K.xz * K.yy, K.xy * K.xz - K.xx * K.yz};
  const double det = K.xx * A.xx + K.xy * A.xy + K.xz * A.xz;
  alpha = (1.0 / det) * (A * (rt - cross(ci, rf)));
  a = im * rf + cross(ci, alpha);
}

}  // namespace

PlantVector Plant::rhs(const PlantVector& x, const Vec6& wrench, const Vec3& target, const Vec3& f_ext,
                       bool servo_stuck, const JointTrig& tr) const noexcept {
  // Written with plain scalar 3-vectors and symmetric 3x3 matrices (V3, S3): the compiler keeps
  // them in registers, which the 3-element Eigen types of the earlier version did not allow.
  const auto& st = model_.settings();
  const double qw = x[I::quat], qx = x[I::quat + 1], qy = x[I::quat + 2], qz = x[I::quat + 3];
  // R = rotation of q / |q| without the square root, I + (2 / |q|^2) (w [v]x + [v]x^2),
  // v = (x, y, z); by rows.
  const double q2 = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz);
  const double xs = qx * q2, ys = qy * q2, zs = qz * q2;
  const double wx = qw * xs, wy = qw * ys, wz = qw * zs, xx = qx * xs, xy = qx * ys, xz = qx * zs, yy = qy * ys,
               yz = qy * zs, zz = qz * zs;
  const V3 R0{1.0 - (yy + zz), xy - wz, xz + wy}, R1{xy + wz, 1.0 - (xx + zz), yz - wx},
      R2{xz - wy, yz + wx, 1.0 - (xx + yy)};
  const V3 w{x[I::omega], x[I::omega + 1], x[I::omega + 2]};
  double thd[3] = {x[I::theta_dot], x[I::theta_dot + 1], x[I::theta_dot + 2]}, thdd[3];
  // Servos: rate-limited position loop with a velocity lag.
  for (int j = 0; j < 3; ++j) {
    const double vmax = st.arm.joint_speed_max[j];
    const double vcmd = clampd(ps_.servo_gain * (target[j] - x[I::theta + j]), -vmax, vmax);
    thdd[j] = (vcmd - thd[j]) * inv_servo_tc_;
  }
  if (servo_stuck) {  // fault: the joint does not move, whatever it is commanded
    thd[sc_.servo_stuck_index] = 0.0;
    thdd[sc_.servo_stuck_index] = 0.0;
  }
  const double g = sc_.gravity ? st.vehicle.gravity : 0.0;
  const V3 g_b = g * R2;  // R^T g e3
  const V3 fe{f_ext[0], f_ext[1], f_ext[2]};
  // Right-hand sides of the Newton (body frame) and Euler rows: F_b + R^T f_ext, tau_b.
  V3 rf = V3{wrench[0], wrench[1], wrench[2]} + fe.x * R0 + fe.y * R1 + fe.z * R2;
  V3 rt{wrench[3], wrench[4], wrench[5]};
  double m_tot = m_b_;
  V3 c{0.0, 0.0, 0.0};
  S3 Jt{J_b_(0, 0), J_b_(1, 1), J_b_(2, 2), 0.0, 0.0, 0.0};
  if (m_arm_ > 0.0) {
    // Arm point masses (link-1 midpoint, link-2 midpoint, end-effector) in F_b, with the arm
    // frames of kinematics.cpp written out: R_1 = Rz(th1) Ry(th2), R_2 = R_1 Rz(th3); joint
    // axes e_z, y_1 = R_1 e_y, z_1 = R_1 e_z.
    const auto& l = st.arm.link_lengths;
    const V3 mount{st.arm.mount[0], st.arm.mount[1], st.arm.mount[2]};
    const double c1 = tr.c[0], s1 = tr.s[0], c2 = tr.c[1], s2 = tr.s[1], c3 = tr.c[2], s3 = tr.s[2];
    const V3 x1{c1 * c2, s1 * c2, -s2}, y1{-s1, c1, 0.0}, z1{c1 * s2, s1 * s2, c2};
    const V3 x2 = c3 * x1 + s3 * y1;
    const V3 w1{thd[1] * y1.x, thd[1] * y1.y, thd[0]};  // link-1 angular velocity: thd1 e_z + thd2 y_1
    const V3 w2 = w1 + thd[2] * z1;
    const double p01 = thd[1] * thd[0];  // e_z x y_1 = (-c1, -s1, 0)
    const V3 a1{thdd[1] * y1.x - p01 * c1, thdd[1] * y1.y - p01 * s1, thdd[0]};
    const V3 a2 = a1 + thd[2] * cross(w1, z1) + thdd[2] * z1;
    const V3 d1 = l[0] * x1;  // o2 - o1
    const V3 o2d = cross(w1, d1), o2dd = cross(a1, d1) + cross(w1, o2d);
    const V3 r1 = (0.5 * l[1]) * x2;  // link-2 midpoint from o2; the end-effector is at 2 r1
    const V3 r1d = cross(w2, r1), r1dd = cross(a2, r1) + cross(w2, r1d);
    // s_k, s_dot_k, s_ddot_k = (o1, 0, 0) + mu_k (d1, o2d, o2dd) + nu_k (r1, r1d, r1dd) with
    // mu = (1/2, 1, 1), nu = (0, 1, 2).
    const V3 s[3] = {mount + 0.5 * d1, mount + d1 + r1, mount + d1 + 2.0 * r1};
    const V3 sd[3] = {0.5 * o2d, o2d + r1d, o2d + 2.0 * r1d};
    // The arm's reaction (plant.hpp) summed over the masses with
    // w_k = omega x (omega x s_k) + 2 omega x s_dot_k + s_ddot_k + g_b:
    //   sum m_k w_k        = omega x (omega x c + 2 c_dot) + c_ddot + m_arm g_b,
    //   sum m_k s_k x w_k  = omega x (J_arm omega) + 2 (omega sum m_k s_k.s_dot_k - sum m_k (s_k.omega) s_dot_k)
    //                        + P x o2dd + N x r1dd + c x g_b,
    // with c (dot, ddot) = sum m_k s_k (dot, ddot), J_arm = sum m_k (|s_k|^2 I - s_k s_k^T),
    // P = sum mu_k m_k s_k and N = sum nu_k m_k s_k.
    V3 ms[3];
    double sig = 0.0;
    V3 v_c{0.0, 0.0, 0.0};
    for (int k = 0; k < 3; ++k) {
      ms[k] = m_k_[k] * s[k];
      c = c + ms[k];
      Jt.xx += ms[k].y * s[k].y + ms[k].z * s[k].z;
      Jt.yy += ms[k].x * s[k].x + ms[k].z * s[k].z;
      Jt.zz += ms[k].x * s[k].x + ms[k].y * s[k].y;
      Jt.xy -= ms[k].x * s[k].y;
      Jt.xz -= ms[k].x * s[k].z;
      Jt.yz -= ms[k].y * s[k].z;
      sig += dot(ms[k], sd[k]);
      v_c = v_c + dot(ms[k], w) * sd[k];
    }
    const V3 cd = mu_m_ * o2d + nu_m_ * r1d, cdd = mu_m_ * o2dd + nu_m_ * r1dd;
    const V3 P = 0.5 * ms[0] + ms[1] + ms[2], N = ms[1] + 2.0 * ms[2];
    rf = rf - (cross(w, cross(w, c) + 2.0 * cd) + cdd);
    rt = rt - (2.0 * (sig * w - v_c) + cross(P, o2dd) + cross(N, r1dd) + cross(c, g_b));
    m_tot = m_tot_;
  }
  rf = rf - m_tot * g_b;
  rt = rt - cross(w, Jt * w);  // base and arm gyroscopic terms
  V3 a, alpha;
  solve_base_accelerations(m_tot, c, Jt, rf, rt, a, alpha);
  PlantVector dx;
  for (int i = 0; i < 3; ++i) dx[I::p + i] = x[I::v + i];
  dx[I::v] = dot(R0, a);
  dx[I::v + 1] = dot(R1, a);
  dx[I::v + 2] = dot(R2, a);
  // q_dot = q (x) [0; omega] / 2
  dx[I::quat] = 0.5 * (-qx * w.x - qy * w.y - qz * w.z);
  dx[I::quat + 1] = 0.5 * (qw * w.x + qy * w.z - qz * w.y);
  dx[I::quat + 2] = 0.5 * (qw * w.y + qz * w.x - qx * w.z);
  dx[I::quat + 3] = 0.5 * (qw * w.z + qx * w.y - qy * w.x);
  dx[I::omega] = alpha.x;
  dx[I::omega + 1] = alpha.y;
  dx[I::omega + 2] = alpha.z;
  for (int j = 0; j < 3; ++j) {
    dx[I::theta + j] = thd[j];
    dx[I::theta_dot + j] = thdd[j];
  }
  for (int i = 0; i < kNumRotors; ++i) dx[I::thrust + i] = 0.0;  // the rotor lag: derivative_with_force / step()
  return dx;
}

void Plant::apply_faults(PlantVector& x, double t, double tol) noexcept {
  if (!rotor_fault_on_ && sc_.rotor_fault_index >= 0 && t + tol >= sc_.rotor_fault_time) {
    rotor_fault_on_ = true;
    x[I::thrust + sc_.rotor_fault_index] *= sc_.rotor_fault_efficiency;
  }
  if (!servo_stuck_on_ && sc_.servo_stuck_index >= 0 && t + tol >= sc_.servo_stuck_time) {
    servo_stuck_on_ = true;
    x[I::theta_dot + sc_.servo_stuck_index] = 0.0;
  }
}

void Plant::step(const Vec6& T_cmd, const Vec3& theta_d, double dt, int substeps) noexcept {
  const double h = dt / substeps;
  if (h != lag_h_) {  // exact rotor-lag factors, once per substep length
    lag_h_ = h;
    lag_half_ = std::exp(-0.5 * h * inv_motor_tc_);
    lag_full_ = lag_half_ * lag_half_;
    for (int i = 0; i < 3; ++i) sin_cos(kPi * kGustFreq[i] * h, gust_rot_s_[i], gust_rot_c_[i]);
  }
  PlantVector x = pack(x_);
  // The disturbance on the half-substep grid t_ + j h / 2 (RK4's stage times). Inside the gust
  // window the three turbulence sines are evaluated at t_ and rotated by the fixed angles
  // 2 pi f_i h / 2 from one grid point to the next (angle addition: round-off only, re-anchored
  // every step); outside it the force is the constant wind.
  const bool gust = sc_.gust_peak > 0.0 && t_ + dt > sc_.gust_start &&
                    t_ < sc_.gust_start + sc_.gust_duration + sc_.gust_rise;
  double gs[3] = {0, 0, 0}, gc[3] = {1, 1, 1};
  if (gust)
    for (int i = 0; i < 3; ++i) sin_cos(2 * kPi * kGustFreq[i] * (t_ - sc_.gust_start) + kGustPhase[i], gs[i], gc[i]);
  auto force_at = [&](double t) -> Vec3 {  // at grid time t with the sines in gs
    Vec3 f = sc_.wind_force;
    if (!gust) return f;
    const double w = gust_envelope(t);
    if (w != 0.0)
      f += sc_.gust_peak * w * (1.0 + sc_.gust_turbulence * ((gs[0] + gs[1] + gs[2]) / 3.0)) * sc_.gust_direction;
    return f;
  };
  auto advance = [&]() {  // the sines to the next grid point
    for (int i = 0; i < 3; ++i) {
      const double s = gs[i] * gust_rot_c_[i] + gc[i] * gust_rot_s_[i];
      gc[i] = gc[i] * gust_rot_c_[i] - gs[i] * gust_rot_s_[i];
      gs[i] = s;
    }
  };
  Vec3 f0 = force_at(t_);
  Vec6 Tc;
  Vec3 target;
  bool rf = rotor_fault_on_;
  limited_commands(T_cmd, theta_d, rf, Tc, target);
  const Vec3 th_base = x.segment<3>(I::theta);
  JointTrig tr_base, tr;  // at the period's start, at the stage
  joint_trig(th_base, tr_base);  // shifted to every stage's angles (joint_trig_shifted)
  Vec6 Wc = Vec6::Zero(), dW = Vec6::Zero();  // Xi Tc and Xi (T - Tc) at the substep's start
  bool wrench_ready = false;
  for (int k = 0; k < substeps; ++k) {
    const double t = t_ + k * h;
    apply_faults(x, t, 1e-6 * h);  // tolerance: t_ = sum of dt must not miss an instant on a boundary
    if (rotor_fault_on_ != rf) {
      rf = rotor_fault_on_;
      limited_commands(T_cmd, theta_d, rf, Tc, target);
      wrench_ready = false;
    }
    const bool ss = servo_stuck_on_;
    if (gust) advance();
    const Vec3 fm = force_at(t + 0.5 * h);
    if (gust) advance();
    const Vec3 f1 = force_at(t + h);
    // Rotors: T_dot = (Tc - T) / tau is linear with Tc held, so T and the body wrench Xi T are
    // integrated exactly: T(t + s) = Tc + (T(t) - Tc) e^(-s / tau); the RK4 stages of the other
    // states see the exact wrench at their times t, t + h/2, t + h. Xi (T - Tc) decays by
    // e^(-h / tau) per substep, so the products are formed once per period (and after a fault).
    const Vec6 T0 = x.segment<6>(I::thrust);
    Vec6 W0 = Vec6::Zero(), Wm = Vec6::Zero(), W1 = Vec6::Zero();
    if (sc_.motors) {
      if (!wrench_ready) {
        Wc.noalias() = model_.Xi() * Tc;
        dW.noalias() = model_.Xi() * (T0 - Tc);
        wrench_ready = true;
      }
      W0 = Wc + dW;
      Wm = Wc + lag_half_ * dW;
      W1 = Wc + lag_full_ * dW;
    }
    // Classical RK4 of the other 19 states (the rotor rows of rhs() are zero).
    if (k == 0)
      tr = tr_base;
    else
      joint_trig_shifted(tr_base, th_base, x.segment<3>(I::theta), tr);
    const PlantVector k1 = rhs(x, W0, target, f0, ss, tr);
    PlantVector xs = x + (0.5 * h) * k1;
    joint_trig_shifted(tr_base, th_base, xs.segment<3>(I::theta), tr);
    const PlantVector k2 = rhs(xs, Wm, target, fm, ss, tr);
    xs = x + (0.5 * h) * k2;
    joint_trig_shifted(tr_base, th_base, xs.segment<3>(I::theta), tr);
    const PlantVector k3 = rhs(xs, Wm, target, fm, ss, tr);
    xs = x + h * k3;
    joint_trig_shifted(tr_base, th_base, xs.segment<3>(I::theta), tr);
    const PlantVector k4 = rhs(xs, W1, target, f1, ss, tr);
    x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    x.segment<4>(I::quat).normalize();
    x.segment<6>(I::thrust) = Tc + lag_full_ * (T0 - Tc);
    dW *= lag_full_;
    f0 = f1;
  }
  x_ = unpack(x);
  t_ += dt;
}

void Plant::step_rk4(const Vec6& T_cmd, const Vec3& theta_d, double dt, int substeps) noexcept {
  const double h = dt / substeps;
  PlantVector x = pack(x_);
  for (int k = 0; k < substeps; ++k) {
    const double t = t_ + k * h;
    apply_faults(x, t, 1e-6 * h);
    const bool rf = rotor_fault_on_, ss = servo_stuck_on_;
    const Vec3 f0 = disturbance(t), fm = disturbance(t + 0.5 * h), f1 = disturbance(t + h);
    const PlantVector k1 = derivative_with_force(x, T_cmd, theta_d, f0, rf, ss);
    const PlantVector k2 = derivative_with_force(x + 0.5 * h * k1, T_cmd, theta_d, fm, rf, ss);
    const PlantVector k3 = derivative_with_force(x + 0.5 * h * k2, T_cmd, theta_d, fm, rf, ss);
    const PlantVector k4 = derivative_with_force(x + h * k3, T_cmd, theta_d, f1, rf, ss);
    x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    x.segment<4>(I::quat).normalize();
  }
  x_ = unpack(x);
  t_ += dt;
}

void Plant::measure(Vec6& q, Vec6& q_dot) noexcept {
  Vec3 phi, rates;
  euler_state(quat_to_R(x_.quat), x_.omega, have_yaw_ ? &last_yaw_ : nullptr, phi, rates);
  last_yaw_ = phi[2];
  have_yaw_ = true;
  q << x_.p, phi;
  q_dot << x_.v, rates;
  q_true_ = q;
  q_dot_true_ = q_dot;
  if (sc_.noise_position > 0.0)
    for (int k = 0; k < 3; ++k) q[k] += sc_.noise_position * normal_(rng_);
  if (sc_.noise_attitude > 0.0)
    for (int k = 3; k < 6; ++k) q[k] += sc_.noise_attitude * normal_(rng_);
  if (sc_.noise_velocity > 0.0)
    for (int k = 0; k < 3; ++k) q_dot[k] += sc_.noise_velocity * normal_(rng_);
  if (sc_.noise_rate > 0.0)
    for (int k = 3; k < 6; ++k) q_dot[k] += sc_.noise_rate * normal_(rng_);
  if (delay_steps_ == 0 && !(sc_.dropout_duration > 0.0)) return;
  // Delay line (plant.hpp): push the sample, deliver the one taken delay_steps_ calls ago.
  constexpr int cap = kMaxMeasurementDelaySteps + 1;
  ring_head_ = (ring_head_ + 1) % cap;
  ring_.col(ring_head_) << q, q_dot;
  if (ring_count_ < cap) ++ring_count_;
  const int d = delay_steps_ < ring_count_ - 1 ? delay_steps_ : ring_count_ - 1;
  const int idx = (ring_head_ - d + cap) % cap;
  // Dropout: hold the last delivered sample inside the window.
  const bool lost = have_delivered_ && t_ >= sc_.dropout_start && t_ < sc_.dropout_start + sc_.dropout_duration;
  if (!lost) {
    delivered_ = ring_.col(idx);
    have_delivered_ = true;
  }
  q = delivered_.head<6>();
  q_dot = delivered_.tail<6>();
}

double Plant::energy(const PlantState& s) const noexcept {
  const Mat3 R = quat_to_R(s.quat);
  const double g = sc_.gravity ? model_.settings().vehicle.gravity : 0.0;
  double E = 0.5 * m_b_ * s.v.squaredNorm() + 0.5 * s.omega.dot(J_b_ * s.omega) + m_b_ * g * s.p.z();
  Vec3 sk[3], sd[3], sdd[3];
  arm_masses(s.theta, s.theta_dot, Vec3::Zero(), sk, sd, sdd);
  for (int k = 0; k < 3; ++k) {
    const Vec3 xd = s.v + R * (s.omega.cross(sk[k]) + sd[k]);
    E += 0.5 * m_k_[k] * xd.squaredNorm() + m_k_[k] * g * (s.p + R * sk[k]).z();
  }
  return E;
}

Vec3 Plant::linear_momentum(const PlantState& s) const noexcept {
  const Mat3 R = quat_to_R(s.quat);
  Vec3 P = m_b_ * s.v;
  Vec3 sk[3], sd[3], sdd[3];
  arm_masses(s.theta, s.theta_dot, Vec3::Zero(), sk, sd, sdd);
  for (int k = 0; k < 3; ++k) P += m_k_[k] * (s.v + R * (s.omega.cross(sk[k]) + sd[k]));
  return P;
}

Vec3 Plant::angular_momentum(const PlantState& s) const noexcept {
  const Mat3 R = quat_to_R(s.quat);
  Vec3 L = m_b_ * s.p.cross(s.v) + R * (J_b_ * s.omega);
  Vec3 sk[3], sd[3], sdd[3];
  arm_masses(s.theta, s.theta_dot, Vec3::Zero(), sk, sd, sdd);
  for (int k = 0; k < 3; ++k) {
    const Vec3 xk = s.p + R * sk[k];
    const Vec3 xd = s.v + R * (s.omega.cross(sk[k]) + sd[k]);
    L += m_k_[k] * xk.cross(xd);
  }
  return L;
}

Vec6 Plant::hover_thrust(const Vec3& phi) const noexcept {
  const Mat3 R = rotation_zyx(phi);
  const double g = sc_.gravity ? model_.settings().vehicle.gravity : 0.0;
  const Vec3 g_b = R.transpose() * Vec3(0, 0, g);
  Vec3 sk[3], sd[3], sdd[3];
  arm_masses(x_.theta, Vec3::Zero(), Vec3::Zero(), sk, sd, sdd);
  double m_tot = m_b_;
  Vec3 torque = Vec3::Zero();
  for (int k = 0; k < 3; ++k) {
    m_tot += m_k_[k];
    torque += m_k_[k] * sk[k].cross(g_b);
  }
  Vec6 w;
  w << m_tot * g_b, torque;
  return model_.Xi_inv() * w;
}

}  // namespace sqam::sim
