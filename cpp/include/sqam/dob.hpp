#pragma once
/// \file dob.hpp
/// The DOB-based inner loop of eq. 15:
///
///   e = q_d - q,  e_dot = q_dot_d - q_dot
///   tau   = M^(K_d e_dot + K_p e) + C^ + G^ - d^
///   d^    = -M^ (E1 p_dob - E2 q_dob_dot) + C^ + G^
///   q_dob_dot = A_dob q_dob + B_dob q,   p_dob_dot = A_dob p_dob + B_dob M^-1 tau,   T = B^-1 tau
///
/// Per axis i the Q-filter is a0/(eps^2 s^2 + a1 eps s + a0) in companion form, states
/// (x1, x2) = (filtered input, its rate); E1 p_dob is the filtered M^-1 tau and E2 q_dob_dot the
/// filtered q_ddot, read from the state equation (no numerical differentiation).
///
/// Discretization: exact zero-order hold at the fixed control period dt (set at init):
/// x[k+1] = Phi x[k] + Gamma u[k] with [Phi Gamma; 0 1] = expm([A b; 0 0] dt) per axis.
/// One step uses the current q (in E2 q_dob_dot) and the filter states built from samples up
/// to k-1, then advances both filters with u = q[k] and u = M^-1 tau[k] (held over the period).
/// The setting `dob_enabled = false` keeps the filters running but applies d^ = 0 (baseline).
///
/// step() is noexcept and allocation-free. On a bad input (NaN, gimbal lock, wrong dt) it
/// returns Status::InvalidInput with the Error, leaves the filter states untouched and repeats
/// the last valid tau and T (never NaN thrusts).

#include <sqam/am_model.hpp>

namespace sqam {

/// Output of one inner-loop step.
struct DobOutput {
  Vec6 tau = Vec6::Zero();     ///< generalized force [N; N m (Euler-angle coordinates)]
  Vec6 thrust = Vec6::Zero();  ///< T = B^-1 tau, not clipped [N]
  Vec6 d_hat = Vec6::Zero();   ///< estimated lumped disturbance (eq. 15) [N; N m]
  Status status = Status::NotInitialized;
  Error error = Error::None;
  int saturated = 0;           ///< number of rotors outside [T_min, T_max] (info only)
};

class DobController {
 public:
  /// Validates the controller gains (eq. 15 conditions) and precomputes the ZOH filters for
  /// dt = 1 / controller.rate_hz. The model is copied (it is small and immutable).
  ValidationError init(const AerialManipulator& model) noexcept;
  /// Filters at rest for the state (q, q_dot): q_dob = [q; q_dot], p_dob = [M^-1 (C + G); 0],
  /// so d^ = 0 at a hover.
  Error reset(const Vec6& q, const Vec6& q_dot) noexcept;
  /// Warm start: filters at rest as after a long hold with the generalized force tau_hold
  /// (p_dob = [M^-1 tau_hold; 0]), so d^ = C^ + G^ - tau_hold: the DOB has converged on the
  /// static disturbance (e.g. the arm's weight torque) before the first step.
  Error reset(const Vec6& q, const Vec6& q_dot, const Vec6& tau_hold) noexcept;
  /// One control step; dt must equal the period set at init (relative tolerance 1e-9).
  DobOutput step(const Vec6& q, const Vec6& q_dot, const Vec6& q_d, const Vec6& q_dot_d, double dt) noexcept;

  void set_dob_enabled(bool on) noexcept { dob_enabled_ = on; }
  bool dob_enabled() const noexcept { return dob_enabled_; }
  double dt() const noexcept { return dt_; }
  const AerialManipulator& model() const noexcept { return model_; }
  /// ZOH matrices of axis i: Phi (2x2) and Gamma (2x1).
  Mat2 Phi(int i) const noexcept;
  Vec2 Gamma(int i) const noexcept;
  /// Filter states [x1; x2] (12 each): q_dob (input q) and p_dob (input M^-1 tau).
  Eigen::Matrix<double, 12, 1> q_dob() const noexcept;
  Eigen::Matrix<double, 12, 1> p_dob() const noexcept;

 private:
  AerialManipulator model_;
  double dt_ = 0.0;
  bool ready_ = false, dob_enabled_ = true;
  Vec6 Kp_ = Vec6::Zero(), Kd_ = Vec6::Zero();
  Vec6 k0_ = Vec6::Zero(), k1_ = Vec6::Zero();  // a0/eps^2, a1/eps
  Vec6 f00_, f01_, f10_, f11_, g0_, g1_;        // per-axis ZOH Phi and Gamma
  Vec6 qx1_ = Vec6::Zero(), qx2_ = Vec6::Zero(), px1_ = Vec6::Zero(), px2_ = Vec6::Zero();
  Vec6 last_tau_ = Vec6::Zero(), last_T_ = Vec6::Zero();
};

}  // namespace sqam
