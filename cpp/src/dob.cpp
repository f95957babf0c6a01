// DOB-based inner loop (eq. 15) with exactly discretized (ZOH) Q-filters.
#include <sqam/dob.hpp>

#include <unsupported/Eigen/MatrixFunctions>

#include <cmath>

namespace sqam {

ValidationError DobController::init(const AerialManipulator& model) noexcept {
  const ValidationError v = validate(model.settings());
  if (!v.ok()) return v;
  const auto& c = model.settings().controller;
  model_ = model;
  dt_ = 1.0 / c.rate_hz;
  Kp_ = c.Kp;
  Kd_ = c.Kd;
  for (int i = 0; i < 6; ++i) {
    const double e = c.dob_eps[i];
    k0_[i] = c.dob_a0[i] / (e * e);
    k1_[i] = c.dob_a1[i] / e;
    // Augmented exponential [[A, b], [0, 0]] dt -> [[Phi, Gamma], [0, 1]] (setup only).
    Eigen::Matrix3d Ab = Eigen::Matrix3d::Zero();
    Ab(0, 1) = 1.0;
    Ab(1, 0) = -k0_[i];
    Ab(1, 1) = -k1_[i];
    Ab(1, 2) = k0_[i];
    const Eigen::Matrix3d E = (Ab * dt_).exp();
    f00_[i] = E(0, 0);
    f01_[i] = E(0, 1);
    f10_[i] = E(1, 0);
    f11_[i] = E(1, 1);
    g0_[i] = E(0, 2);
    g1_[i] = E(1, 2);
  }
  ready_ = true;
  return reset(Vec6::Zero(), Vec6::Zero()) == Error::None ? ValidationError{}
                                                          : ValidationError{Error::InvalidParameter, "reset", -1, 0.0};
}

Error DobController::reset(const Vec6& q, const Vec6& q_dot) noexcept {
  if (!all_finite(q) || !all_finite(q_dot)) return Error::NonFiniteInput;
  return reset(q, q_dot, model_.coriolis(q.tail<3>(), q_dot.tail<3>()) + model_.gravity());
}

Error DobController::reset(const Vec6& q, const Vec6& q_dot, const Vec6& tau_hold) noexcept {
  if (!ready_) return Error::InvalidParameter;
  if (!all_finite(q) || !all_finite(q_dot) || !all_finite(tau_hold)) return Error::NonFiniteInput;
  const Vec3 phi = q.tail<3>();
  Vec6 a, T;
  Error e = model_.solve_mass(phi, tau_hold, a);
  if (e == Error::None) e = model_.thrusts(phi, tau_hold, T);
  if (e != Error::None) return e;
  qx1_ = q;
  qx2_ = q_dot;
  px1_ = a;
  px2_.setZero();
  last_tau_ = tau_hold;
  last_T_ = T;
  return Error::None;
}

DobOutput DobController::step(const Vec6& q, const Vec6& q_dot, const Vec6& q_d, const Vec6& q_dot_d,
                              double dt) noexcept {
  DobOutput out;
  out.tau = last_tau_;
  out.thrust = last_T_;
  if (!ready_) {
    out.status = Status::NotInitialized;
    return out;
  }
  out.status = Status::InvalidInput;
  if (!all_finite(q) || !all_finite(q_dot) || !all_finite(q_d) || !all_finite(q_dot_d) || !std::isfinite(dt)) {
    out.error = Error::NonFiniteInput;
    return out;
  }
  if (std::fabs(dt - dt_) > 1e-9 * dt_) {
    out.error = Error::InvalidParameter;
    return out;
  }
  const Vec3 phi = q.tail<3>();
  const auto& v = model_.settings().vehicle;
  // The attitude trigonometry and matrices once per step (the same products as
  // AerialManipulator::mass_matrix, coriolis, thrusts and solve_mass, which would each
  // re-evaluate the trigonometry).
  const EulerTrig trig(phi);
  if (!(std::fabs(trig.cp) >= v.gimbal_cos_min)) {
    out.error = Error::GimbalLock;
    return out;
  }
  const Mat3 Q = euler_rate_matrix(trig);
  const Mat3 R = rotation_zyx(trig);
  Mat3 Qinv;
  if (euler_rate_matrix_inverse(trig, v.gimbal_cos_min, Qinv) != Error::None) {
    out.error = Error::GimbalLock;
    return out;
  }
  const Mat3& J = model_.inertia();
  Mat6 M = Mat6::Zero();
  M.topLeftCorner<3, 3>().diagonal().setConstant(v.mass);
  M.bottomRightCorner<3, 3>().noalias() = Q.transpose() * J * Q;
  Vec6 CG = model_.gravity();
  {
    const Vec3 phi_dot = q_dot.tail<3>();
    const Vec3 w = Q * phi_dot;
    const Mat3 Qd = euler_rate_matrix_dot(trig, phi_dot);
    CG.tail<3>().noalias() = Q.transpose() * (J * (Qd * phi_dot) + w.cross(J * w));
  }
  // Filtered q_ddot from the state equation: x2_dot = k0 (q - x1) - k1 x2.
  const Vec6 qdd_f = k0_.cwiseProduct(q - qx1_) - k1_.cwiseProduct(qx2_);
  const Vec6 d_hat = -M * (px1_ - qdd_f) + CG;  // eq. 15
  const Vec6 u = Kd_.cwiseProduct(q_dot_d - q_dot) + Kp_.cwiseProduct(q_d - q);
  Vec6 tau = M * u + CG;
  if (dob_enabled_) tau -= d_hat;
  if (!all_finite(tau)) {
    out.error = Error::NonFiniteInput;
    return out;
  }
  // T = B^-1 tau = Xi^-1 [R^T tau_p; Q^-T tau_phi]; M^-1 tau = [tau_p / m; Q^-1 J^-1 Q^-T tau_phi].
  Vec6 wrench, T, Minv_tau;
  wrench.head<3>().noalias() = R.transpose() * tau.head<3>();
  wrench.tail<3>().noalias() = Qinv.transpose() * tau.tail<3>();
  T.noalias() = model_.Xi_inv() * wrench;
  Minv_tau.head<3>() = tau.head<3>() / v.mass;
  Minv_tau.tail<3>().noalias() = Qinv * (model_.inertia_inverse() * (Qinv.transpose() * tau.tail<3>()));
  if (!all_finite(T)) {
    out.error = Error::NonFiniteInput;
    return out;
  }
  // ZOH update of both Q-filters (inputs held over [k dt, (k+1) dt)).
  const Vec6 q1 = f00_.cwiseProduct(qx1_) + f01_.cwiseProduct(qx2_) + g0_.cwiseProduct(q);
  const Vec6 q2 = f10_.cwiseProduct(qx1_) + f11_.cwiseProduct(qx2_) + g1_.cwiseProduct(q);
  const Vec6 p1 = f00_.cwiseProduct(px1_) + f01_.cwiseProduct(px2_) + g0_.cwiseProduct(Minv_tau);
  const Vec6 p2 = f10_.cwiseProduct(px1_) + f11_.cwiseProduct(px2_) + g1_.cwiseProduct(Minv_tau);
  qx1_ = q1;
  qx2_ = q2;
  px1_ = p1;
  px2_ = p2;
  last_tau_ = tau;
  last_T_ = T;
  out.tau = tau;
  out.thrust = T;
  out.d_hat = d_hat;
  out.status = Status::Solved;
  out.error = Error::None;
  for (int i = 0; i < 6; ++i) out.saturated += (T[i] < v.thrust_min || T[i] > v.thrust_max) ? 1 : 0;
  return out;
}

Mat2 DobController::Phi(int i) const noexcept {
  Mat2 P;
  P << f00_[i], f01_[i], f10_[i], f11_[i];
  return P;
}
Vec2 DobController::Gamma(int i) const noexcept { return {g0_[i], g1_[i]}; }
Eigen::Matrix<double, 12, 1> DobController::q_dob() const noexcept {
  Eigen::Matrix<double, 12, 1> x;
  x << qx1_, qx2_;
  return x;
}
Eigen::Matrix<double, 12, 1> DobController::p_dob() const noexcept {
  Eigen::Matrix<double, 12, 1> x;
  x << px1_, px2_;
  return x;
}

}  // namespace sqam
