// DOB-based inner loop (eq. 15) with exactly discretized (ZOH) Q-filters.
#include <sqam/detail/no_alloca.hpp>  // first, before Eigen: init()'s stack has a static bound
#include <sqam/dob.hpp>

#include <unsupported/Eigen/MatrixFunctions>

#include <cmath>

namespace sqam {

ValidationError DobInnerLoop::init(const AerialManipulator& model) noexcept {
  const ValidationError v = validate(model.settings());
  if (!v.ok()) return v;
  const auto& c = model.settings().controller;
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
  return reset(model, Vec6::Zero(), Vec6::Zero()) == Error::None
             ? ValidationError{}
             : ValidationError{Error::InvalidParameter, "reset", -1, 0.0};
}

Error DobInnerLoop::reset(const AerialManipulator& model, const Vec6& q, const Vec6& q_dot) noexcept {
  if (!all_finite(q) || !all_finite(q_dot)) return Error::NonFiniteInput;
  return reset(model, q, q_dot, model.coriolis(q.tail<3>(), q_dot.tail<3>()) + model.gravity());
}

Error DobInnerLoop::reset(const AerialManipulator& model, const Vec6& q, const Vec6& q_dot,
                          const Vec6& tau_hold) noexcept {
  return reset(model, q, q_dot, tau_hold, Vec6::Zero());
}

Error DobInnerLoop::reset(const AerialManipulator& model, const Vec6& q, const Vec6& q_dot, const Vec6& tau_hold,
                          const Vec6& w0) noexcept {
  if (!ready_) return Error::InvalidParameter;
  if (!all_finite(q) || !all_finite(q_dot) || !all_finite(tau_hold) || !all_finite(w0)) return Error::NonFiniteInput;
  const Vec3 phi = q.tail<3>();
  Vec6 a, T;
  Error e = model.solve_mass(phi, tau_hold - w0, a);
  if (e == Error::None) e = model.thrusts(phi, tau_hold, T);
  if (e != Error::None) return e;
  qx1_ = q;
  qx2_ = q_dot;
  px1_ = a;
  px2_.setZero();
  last_tau_ = tau_hold;
  last_T_ = T;
  return Error::None;
}

Vec6 DobInnerLoop::d_hat(const Vec6& q, const DynamicsTerms& t) const noexcept {
  // Filtered q_ddot from the state equation: x2_dot = k0 (q - x1) - k1 x2.
  const Vec6 qdd_f = k0_.cwiseProduct(q - qx1_) - k1_.cwiseProduct(qx2_);
  return -t.M * (px1_ - qdd_f) + t.CG;  // eq. 15
}

bool DobInnerLoop::accepts(const Vec6& q, const Vec6& q_dot, const Vec6& q_d, const Vec6& q_dot_d, double dt,
                           DobOutput& out) const noexcept {
  out.tau = last_tau_;
  out.thrust = last_T_;
  if (!ready_) {
    out.status = Status::NotInitialized;
    return false;
  }
  out.status = Status::InvalidInput;
  if (!all_finite(q) || !all_finite(q_dot) || !all_finite(q_d) || !all_finite(q_dot_d) || !std::isfinite(dt)) {
    out.error = Error::NonFiniteInput;
    return false;
  }
  if (std::fabs(dt - dt_) > 1e-9 * dt_) {
    out.error = Error::InvalidParameter;
    return false;
  }
  return true;
}

DobOutput DobInnerLoop::step(const AerialManipulator& model, const DynamicsTerms& t, const Vec6& d_hat,
                             const Vec6& q, const Vec6& q_dot, const Vec6& q_d, const Vec6& q_dot_d,
                             double dt, const Vec6& q_ddot_ff, const Vec6& w_model) noexcept {
  DobOutput out;
  if (!accepts(q, q_dot, q_d, q_dot_d, dt, out)) return out;  // out.status = InvalidInput until the end
  if (!all_finite(q_ddot_ff) || !all_finite(w_model)) {
    out.error = Error::NonFiniteInput;
    return out;
  }
  const Vec6 u = q_ddot_ff + Kd_.cwiseProduct(q_dot_d - q_dot) + Kp_.cwiseProduct(q_d - q);
  Vec6 tau = t.M * u + t.CG;  // eq. 15
  tau += w_model;
  if (dob_enabled_) tau -= d_hat;
  if (!all_finite(tau)) {
    out.error = Error::NonFiniteInput;
    return out;
  }
  Vec6 T, Minv_tau;
  model.thrusts(t, tau, T);  // T = B^-1 tau
  model.solve_mass(t, tau - w_model, Minv_tau);  // the filter sees what the model with w_model does not give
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
  const auto& v = model.settings().vehicle;
  for (int i = 0; i < 6; ++i) out.saturated += (T[i] < v.thrust_min || T[i] > v.thrust_max) ? 1 : 0;
  return out;
}

ValidationError DobController::init(const AerialManipulator& model) noexcept {
  const ValidationError v = loop_.init(model);
  if (!v.ok()) return v;
  model_ = model;
  return {};
}

DobOutput DobController::step(const Vec6& q, const Vec6& q_dot, const Vec6& q_d, const Vec6& q_dot_d,
                              double dt) noexcept {
  DobOutput out;
  if (!loop_.accepts(q, q_dot, q_d, q_dot_d, dt, out)) return out;
  // The attitude trigonometry and every model term once per step (am_model.hpp DynamicsTerms).
  DynamicsTerms t;
  const Error e = model_.dynamics_terms(q, q_dot, t);
  if (e != Error::None) {
    out.error = e;  // GimbalLock (status InvalidInput, last command)
    return out;
  }
  return loop_.step(model_, t, loop_.d_hat(q, t), q, q_dot, q_d, q_dot_d, dt);
}

Mat2 DobInnerLoop::Phi(int i) const noexcept {
  Mat2 P;
  P << f00_[i], f01_[i], f10_[i], f11_[i];
  return P;
}
Vec2 DobInnerLoop::Gamma(int i) const noexcept { return {g0_[i], g1_[i]}; }
Eigen::Matrix<double, 12, 1> DobInnerLoop::q_dob() const noexcept {
  Eigen::Matrix<double, 12, 1> x;
  x << qx1_, qx2_;
  return x;
}
Eigen::Matrix<double, 12, 1> DobInnerLoop::p_dob() const noexcept {
  Eigen::Matrix<double, 12, 1> x;
  x << px1_, px2_;
  return x;
}

}  // namespace sqam
