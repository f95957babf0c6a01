// Rigid-body model of the aerial manipulator: eq. 1-2 and the allocation of MATH.md 3.
#include <sqam/detail/no_alloca.hpp>  // first, before Eigen: init()'s stack has a static bound
#include <sqam/am_model.hpp>
#include <sqam/detail/float_compare.hpp>

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <cmath>

namespace sqam {
namespace {

inline bool fin(double v) noexcept { return std::isfinite(v); }
inline bool pos(double v) noexcept { return std::isfinite(v) && v > 0.0; }

template <class V>
ValidationError all_positive(const V& v, const char* field) noexcept {
  for (int k = 0; k < v.size(); ++k)
    if (!pos(v[k])) return {Error::InvalidParameter, field, k, v[k]};
  return {};
}
template <class V>
ValidationError all_finite_v(const V& v, const char* field) noexcept {
  for (int k = 0; k < v.size(); ++k)
    if (!fin(v[k])) return {Error::NonFiniteInput, field, k, v[k]};
  return {};
}
#define SQAM_TRY(expr)                  \
  do {                                  \
    const ValidationError e_ = (expr);  \
    if (!e_.ok()) return e_;            \
  } while (0)

}  // namespace

ValidationError validate(const AMSettings& s) noexcept {
  const auto& v = s.vehicle;
  if (!pos(v.mass)) return {Error::InvalidParameter, "vehicle.mass", -1, v.mass};
  SQAM_TRY(all_positive(v.inertia, "vehicle.inertia"));
  if (!pos(v.gravity)) return {Error::InvalidParameter, "vehicle.gravity", -1, v.gravity};
  if (!pos(v.arm_length)) return {Error::InvalidParameter, "vehicle.arm_length", -1, v.arm_length};
  if (!fin(v.tilt) || std::fabs(v.tilt) >= 0.5 * kPi) return {Error::InvalidParameter, "vehicle.tilt", -1, v.tilt};
  if (!fin(v.drag_coefficient) || v.drag_coefficient < 0.0)
    return {Error::InvalidParameter, "vehicle.drag_coefficient", -1, v.drag_coefficient};
  SQAM_TRY(all_finite_v(v.rotor_azimuth, "vehicle.rotor_azimuth"));
  for (int k = 0; k < 6; ++k)
    if (!detail::exactly_equal(v.rotor_spin[k], 1.0) && !detail::exactly_equal(v.rotor_spin[k], -1.0))  // sigma_i = +-1
      return {Error::InvalidParameter, "vehicle.rotor_spin", k, v.rotor_spin[k]};
  if (!fin(v.thrust_min) || v.thrust_min < 0.0) return {Error::InvalidParameter, "vehicle.thrust_min", -1, v.thrust_min};
  if (!fin(v.thrust_max) || v.thrust_max <= v.thrust_min)
    return {Error::InvalidParameter, "vehicle.thrust_max", -1, v.thrust_max};
  if (!fin(v.gimbal_cos_min) || v.gimbal_cos_min <= 0.0 || v.gimbal_cos_min >= 0.5)
    return {Error::InvalidParameter, "vehicle.gimbal_cos_min", -1, v.gimbal_cos_min};

  const auto& p = s.propellers;
  SQAM_TRY(all_positive(p.semi_axes, "propellers.semi_axes"));
  for (int k = 0; k < 2; ++k)
    if (!fin(p.eps[k]) || p.eps[k] < kEpsMin || p.eps[k] > kEpsMax)
      return {Error::InvalidExponent, "propellers.eps", k, p.eps[k]};
  if (!fin(p.height)) return {Error::NonFiniteInput, "propellers.height", -1, p.height};

  const auto& a = s.arm;
  SQAM_TRY(all_finite_v(a.mount, "arm.mount"));
  SQAM_TRY(all_positive(a.link_lengths, "arm.link_lengths"));
  SQAM_TRY(all_positive(a.link_half_widths, "arm.link_half_widths"));
  for (int k = 0; k < 2; ++k)
    if (!fin(a.link_eps[k]) || a.link_eps[k] < kEpsMin || a.link_eps[k] > kEpsMax)
      return {Error::InvalidExponent, "arm.link_eps", k, a.link_eps[k]};
  for (int k = 0; k < 2; ++k)
    if (!fin(a.link_masses[k]) || a.link_masses[k] < 0.0) return {Error::InvalidParameter, "arm.link_masses", k, a.link_masses[k]};
  if (!fin(a.eef_mass) || a.eef_mass < 0.0) return {Error::InvalidParameter, "arm.eef_mass", -1, a.eef_mass};
  if (a.link_masses.sum() + a.eef_mass >= v.mass)
    return {Error::InvalidParameter, "arm.link_masses (arm mass must be < vehicle.mass)", -1, a.link_masses.sum() + a.eef_mass};
  SQAM_TRY(all_finite_v(a.joint_min, "arm.joint_min"));
  for (int k = 0; k < 3; ++k)
    if (!fin(a.joint_max[k]) || a.joint_max[k] <= a.joint_min[k])
      return {Error::InvalidParameter, "arm.joint_max", k, a.joint_max[k]};
  SQAM_TRY(all_positive(a.joint_speed_max, "arm.joint_speed_max"));

  const auto& c = s.controller;
  if (!pos(c.rate_hz)) return {Error::InvalidParameter, "controller.rate_hz", -1, c.rate_hz};
  SQAM_TRY(all_positive(c.Kp, "controller.Kp"));
  SQAM_TRY(all_positive(c.Kd, "controller.Kd"));
  SQAM_TRY(all_positive(c.dob_a0, "controller.dob_a0"));
  SQAM_TRY(all_positive(c.dob_a1, "controller.dob_a1"));
  for (int k = 0; k < 6; ++k) {  // eq. 15 conditions: a0/a1^2 > 1/2 (strict mode), 0 < eps < 1
    const double r = c.dob_a0[k] / (c.dob_a1[k] * c.dob_a1[k]);
    if (c.dob_strict_conditions && !(r > 0.5)) return {Error::InvalidParameter, "controller.dob_a0 / dob_a1^2 (must be > 1/2)", k, r};
    if (!fin(c.dob_eps[k]) || c.dob_eps[k] <= 0.0 || c.dob_eps[k] >= 1.0)
      return {Error::InvalidParameter, "controller.dob_eps", k, c.dob_eps[k]};
  }
  if (!pos(c.alpha_co)) return {Error::InvalidParameter, "controller.alpha_co", -1, c.alpha_co};
  if (!fin(c.sigma_co) || c.sigma_co < 0.0) return {Error::InvalidParameter, "controller.sigma_co", -1, c.sigma_co};
  SQAM_TRY(all_positive(c.Q_q, "controller.Q_q"));
  SQAM_TRY(all_positive(c.Q_theta_ddot, "controller.Q_theta_ddot"));
  SQAM_TRY(all_positive(c.Gamma_q, "controller.Gamma_q"));
  SQAM_TRY(all_positive(c.Gamma_theta, "controller.Gamma_theta"));

  const auto& pl = s.planner;
  if (!pos(pl.alpha)) return {Error::InvalidParameter, "planner.alpha", -1, pl.alpha};
  if (!pos(pl.T_d)) return {Error::InvalidParameter, "planner.T_d", -1, pl.T_d};
  if (!pos(pl.d0)) return {Error::InvalidParameter, "planner.d0", -1, pl.d0};
  if (!pos(pl.k_min)) return {Error::InvalidParameter, "planner.k_min", -1, pl.k_min};
  if (!pos(pl.k_max)) return {Error::InvalidParameter, "planner.k_max", -1, pl.k_max};
  SQAM_TRY(all_positive(pl.K_tgt, "planner.K_tgt"));
  if (!fin(pl.hover_height)) return {Error::NonFiniteInput, "planner.hover_height", -1, pl.hover_height};
  return {};
}

EulerTrig::EulerTrig(const Vec3& phi) noexcept
    : cr(std::cos(phi[0])), sr(std::sin(phi[0])), cp(std::cos(phi[1])), sp(std::sin(phi[1])),
      cy(std::cos(phi[2])), sy(std::sin(phi[2])) {}

Mat3 rotation_zyx(const EulerTrig& t) noexcept {
  const double cr = t.cr, sr = t.sr, cp = t.cp, sp = t.sp, cy = t.cy, sy = t.sy;
  Mat3 R;
  R << cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,  //
      sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,   //
      -sp, cp * sr, cp * cr;
  return R;
}
Mat3 rotation_zyx(const Vec3& phi) noexcept { return rotation_zyx(EulerTrig(phi)); }

Mat3 euler_rate_matrix(const EulerTrig& t) noexcept {
  Mat3 Q;
  Q << 1.0, 0.0, -t.sp, 0.0, t.cr, t.sr * t.cp, 0.0, -t.sr, t.cr * t.cp;
  return Q;
}
Mat3 euler_rate_matrix(const Vec3& phi) noexcept { return euler_rate_matrix(EulerTrig(phi)); }

Mat3 euler_rate_matrix_dot(const EulerTrig& t, const Vec3& phi_dot) noexcept {
  const double cr = t.cr, sr = t.sr, cp = t.cp, sp = t.sp;
  const double dr = phi_dot[0], dp = phi_dot[1];
  Mat3 Qd;
  Qd << 0.0, 0.0, -cp * dp,  //
      0.0, -sr * dr, cr * cp * dr - sr * sp * dp,  //
      0.0, -cr * dr, -sr * cp * dr - cr * sp * dp;
  return Qd;
}
Mat3 euler_rate_matrix_dot(const Vec3& phi, const Vec3& phi_dot) noexcept {
  return euler_rate_matrix_dot(EulerTrig(phi), phi_dot);
}

Error euler_rate_matrix_inverse(const EulerTrig& t, double cos_min, Mat3& out) noexcept {
  if (!(std::isfinite(t.cr) && std::isfinite(t.sr) && std::isfinite(t.cp) && std::isfinite(t.sp)))
    return Error::NonFiniteInput;
  const double cp = t.cp;
  if (!(std::fabs(cp) >= cos_min)) return Error::GimbalLock;
  const double cr = t.cr, sr = t.sr;
  const double tp = t.sp / cp, ic = 1.0 / cp;
  out << 1.0, sr * tp, cr * tp, 0.0, cr, -sr, 0.0, sr * ic, cr * ic;
  return Error::None;
}
Error euler_rate_matrix_inverse(const Vec3& phi, double cos_min, Mat3& out) noexcept {
  if (!all_finite(phi)) return Error::NonFiniteInput;
  return euler_rate_matrix_inverse(EulerTrig(phi), cos_min, out);
}

Vec3 euler_zyx(const Mat3& R) noexcept {
  const double sp = std::fmax(-1.0, std::fmin(1.0, -R(2, 0)));
  return {std::atan2(R(2, 1), R(2, 2)), std::asin(sp), std::atan2(R(1, 0), R(0, 0))};
}

Mat3 rotation_from_quaternion(const Eigen::Vector4d& q) noexcept {
  return Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
}

void euler_state(const Mat3& R, const Vec3& omega, const double* prev_yaw, Vec3& phi, Vec3& phi_dot) noexcept {
  phi = euler_zyx(R);
  constexpr double two_pi = 6.283185307179586476925286766559;
  if (prev_yaw) phi[2] += two_pi * std::round((*prev_yaw - phi[2]) / two_pi);
  // Q^-1 omega (euler_rate_matrix_inverse) from R's last row, R(2, :) = (-sin p, cos p sin r,
  // cos p cos r) with cos p >= 0 (pitch = asin).
  phi_dot.setZero();
  const double cp = std::sqrt(R(2, 1) * R(2, 1) + R(2, 2) * R(2, 2));
  if (cp >= 1e-9) {
    const double ic = 1.0 / cp, sr = R(2, 1) * ic, cr = R(2, 2) * ic, tp = std::fmax(-1.0, std::fmin(1.0, -R(2, 0))) * ic;
    const Vec3& w = omega;
    phi_dot << w[0] + (sr * w[1] + cr * w[2]) * tp, cr * w[1] - sr * w[2], (sr * w[1] + cr * w[2]) * ic;
  }
}

ValidationError AerialManipulator::init(const AMSettings& settings) noexcept {
  SQAM_TRY(validate(settings));
  const auto& v = settings.vehicle;
  const double s = std::sin(v.tilt), c = std::cos(v.tilt);
  Mat6 Xi;
  std::array<Vec3, kNumRotors> rr{}, nn{};
  std::array<Pose3, kNumRotors> pb{};
  for (int i = 0; i < kNumRotors; ++i) {
    // MATH.md 3: n_i is e_z tilted by alpha_p about the rotor's arm a_i, sign alternating
    // (-sigma_i); tau_i = r_i x n_i + sigma_i k_f n_i. Reproduces MATH.md's explicit Xi.
    const Vec3 arm_dir(std::cos(v.rotor_azimuth[i]), std::sin(v.rotor_azimuth[i]), 0.0);
    const Vec3 side = arm_dir.cross(Vec3::UnitZ());
    const Vec3 n = c * Vec3::UnitZ() - v.rotor_spin[i] * s * side;
    rr[i] = v.arm_length * arm_dir;
    nn[i] = n;
    Xi.col(i).head<3>() = n;
    Xi.col(i).tail<3>() = rr[i].cross(n) + v.rotor_spin[i] * v.drag_coefficient * n;
    pb[i].R.col(0) = arm_dir;
    pb[i].R.col(1) = n.cross(arm_dir);
    pb[i].R.col(2) = n;
    pb[i].t = rr[i] + Vec3(0.0, 0.0, settings.propellers.height);
  }
  Eigen::FullPivLU<Mat6> lu(Xi);
  if (lu.rank() < 6) return {Error::InvalidParameter, "vehicle (allocation Xi is singular)", -1, 0.0};

  std::array<Superquadric3, kNumRobotSQs> sq3{};
  std::array<Superquadric2, kNumRobotSQs> sq2{};
  const auto& p = settings.propellers;
  for (int i = 0; i < kNumRotors; ++i) {
    SQAM_TRY(sq3[i].init(p.semi_axes, p.eps[0], p.eps[1]));
    SQAM_TRY(sq2[i].init(p.semi_axes.head<2>(), p.eps[1]));  // top-view cross-section
  }
  const auto& a = settings.arm;
  for (int k = 0; k < 2; ++k) {
    const Vec3 ax(0.5 * a.link_lengths[k], a.link_half_widths[k], a.link_half_widths[k]);
    SQAM_TRY(sq3[6 + k].init(ax, a.link_eps[0], a.link_eps[1]));
    SQAM_TRY(sq2[6 + k].init(ax.head<2>(), a.link_eps[1]));
  }

  s_ = settings;
  J_ = v.inertia.asDiagonal();
  J_inv_ = v.inertia.cwiseInverse().asDiagonal();
  Xi_ = Xi;
  Xi_inv_ = lu.inverse();
  rotor_r_ = rr;
  rotor_n_ = nn;
  prop_body_ = pb;
  sq3_ = sq3;
  sq2_ = sq2;
  return {};
}

namespace {

// The formulas of eq. 2 and of T = B^-1 tau, written once for the per-function API and for
// dynamics_terms (so both give the same result bit for bit).
inline void mass_matrix_of(double mass, const Mat3& J, const Mat3& Q, Mat6& M) noexcept {
  M.setZero();
  M.topLeftCorner<3, 3>().diagonal().setConstant(mass);
  M.bottomRightCorner<3, 3>().noalias() = Q.transpose() * J * Q;
}
// C's attitude part Q^T (J Q_dot phi_dot + w x J w), w = Q phi_dot, wd = Q_dot phi_dot.
inline void coriolis_of(const Mat3& J, const Mat3& Q, const Vec3& w, const Vec3& wd, Vec6& C) noexcept {
  C.tail<3>().noalias() = Q.transpose() * (J * wd + w.cross(J * w));
}
// T = Xi^-1 [R^T tau_p; Q^-T tau_phi].
inline void thrusts_of(const Mat6& Xi_inv, const Mat3& R, const Mat3& Qinv, const Vec6& tau, Vec6& T) noexcept {
  Vec6 w;  // body wrench [f_b; tau_b] = blkdiag(R^T, Q^-T) tau
  w.head<3>().noalias() = R.transpose() * tau.head<3>();
  w.tail<3>().noalias() = Qinv.transpose() * tau.tail<3>();
  T.noalias() = Xi_inv * w;
}
// M^-1 tau = [tau_p / m; Q^-1 J^-1 Q^-T tau_phi].
inline void solve_mass_of(double mass, const Mat3& J_inv, const Mat3& Qinv, const Vec6& tau, Vec6& out) noexcept {
  out.head<3>() = tau.head<3>() / mass;
  out.tail<3>().noalias() = Qinv * (J_inv * (Qinv.transpose() * tau.tail<3>()));
}

}  // namespace

Mat6 AerialManipulator::mass_matrix(const Vec3& phi) const noexcept {
  Mat6 M;
  mass_matrix_of(s_.vehicle.mass, J_, euler_rate_matrix(phi), M);
  return M;
}

Vec6 AerialManipulator::coriolis(const Vec3& phi, const Vec3& phi_dot) const noexcept {
  const Mat3 Q = euler_rate_matrix(phi);
  const Vec3 wd = euler_rate_matrix_dot(phi, phi_dot) * phi_dot;
  const Vec3 w = Q * phi_dot;
  Vec6 C;
  C.head<3>().setZero();
  coriolis_of(J_, Q, w, wd, C);
  return C;
}

Vec6 AerialManipulator::gravity() const noexcept {
  Vec6 G = Vec6::Zero();
  G[2] = s_.vehicle.mass * s_.vehicle.gravity;
  return G;
}

Mat6 AerialManipulator::allocation(const Vec3& phi) const noexcept {
  Mat6 B;
  B.topRows<3>().noalias() = rotation_zyx(phi) * Xi_.topRows<3>();
  B.bottomRows<3>().noalias() = euler_rate_matrix(phi).transpose() * Xi_.bottomRows<3>();
  return B;
}

Error AerialManipulator::thrusts(const Vec3& phi, const Vec6& tau, Vec6& T) const noexcept {
  if (!all_finite(tau)) return Error::NonFiniteInput;
  Mat3 Qinv;
  const Error e = euler_rate_matrix_inverse(phi, s_.vehicle.gimbal_cos_min, Qinv);
  if (e != Error::None) return e;
  thrusts_of(Xi_inv_, rotation_zyx(phi), Qinv, tau, T);
  return Error::None;
}

Error AerialManipulator::solve_mass(const Vec3& phi, const Vec6& tau, Vec6& out) const noexcept {
  if (!all_finite(tau)) return Error::NonFiniteInput;
  Mat3 Qinv;
  const Error e = euler_rate_matrix_inverse(phi, s_.vehicle.gimbal_cos_min, Qinv);
  if (e != Error::None) return e;
  solve_mass_of(s_.vehicle.mass, J_inv_, Qinv, tau, out);
  return Error::None;
}

Error AerialManipulator::dynamics_terms(const Vec6& q, const Vec6& q_dot, DynamicsTerms& t) const noexcept {
  if (!all_finite(q) || !all_finite(q_dot)) return Error::NonFiniteInput;
  const Vec3 phi = q.tail<3>(), phi_dot = q_dot.tail<3>();
  const EulerTrig trig(phi);
  const Error e = euler_rate_matrix_inverse(trig, s_.vehicle.gimbal_cos_min, t.Qinv);
  if (e != Error::None) return e;
  t.R = rotation_zyx(trig);
  t.Q = euler_rate_matrix(trig);
  t.w = t.Q * phi_dot;
  t.wd = euler_rate_matrix_dot(trig, phi_dot) * phi_dot;
  mass_matrix_of(s_.vehicle.mass, J_, t.Q, t.M);
  t.CG = gravity();
  coriolis_of(J_, t.Q, t.w, t.wd, t.CG);
  t.Binv.leftCols<3>().noalias() = Xi_inv_.leftCols<3>() * t.R.transpose();
  t.Binv.rightCols<3>().noalias() = Xi_inv_.rightCols<3>() * t.Qinv.transpose();
  return Error::None;
}

void AerialManipulator::thrusts(const DynamicsTerms& t, const Vec6& tau, Vec6& T) const noexcept {
  thrusts_of(Xi_inv_, t.R, t.Qinv, tau, T);
}

void AerialManipulator::solve_mass(const DynamicsTerms& t, const Vec6& tau, Vec6& out) const noexcept {
  solve_mass_of(s_.vehicle.mass, J_inv_, t.Qinv, tau, out);
}

}  // namespace sqam
