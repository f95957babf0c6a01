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

/// The inner loop of eq. 15 without a model of its own: gains, ZOH matrices and filter states.
/// Each step consumes the DynamicsTerms (M^, C^ + G^, R, Q^-1) that the caller's model computed
/// for the step, and the model itself for T = B^-1 tau and M^-1 tau. The Controller shares its
/// model and terms this way; DobController below owns a model for standalone use.
class DobInnerLoop {
 public:
  /// Validates the controller gains (eq. 15 conditions) and precomputes the ZOH filters for
  /// dt = 1 / controller.rate_hz. The model is read, not kept.
  ValidationError init(const AerialManipulator& model) noexcept;
  /// Filters at rest for the state (q, q_dot): q_dob = [q; q_dot], p_dob = [M^-1 (C + G); 0],
  /// so d^ = 0 at a hover.
  Error reset(const AerialManipulator& model, const Vec6& q, const Vec6& q_dot) noexcept;
  /// Warm start: filters at rest as after a long hold with the generalized force tau_hold
  /// (p_dob = [M^-1 tau_hold; 0]), so d^ = C^ + G^ - tau_hold: the DOB has converged on the
  /// static disturbance (e.g. the arm's weight torque) before the first step.
  Error reset(const AerialManipulator& model, const Vec6& q, const Vec6& q_dot, const Vec6& tau_hold) noexcept;
  /// The same with a known model wrench w0 at the reset state (step()'s w_model): p_dob =
  /// [M^-1 (tau_hold - w0); 0], so d^ = C^ + G^ + w0 - tau_hold.
  Error reset(const AerialManipulator& model, const Vec6& q, const Vec6& q_dot, const Vec6& tau_hold,
              const Vec6& w0) noexcept;
  /// d^ = -M^ (E1 p_dob - E2 q_dob_dot) + C^ + G^ (eq. 15) from the filter states and the
  /// measured q: the estimate the next step() computes (and applies when dob_enabled).
  Vec6 d_hat(const Vec6& q, const DynamicsTerms& t) const noexcept;
  /// The input checks of step(): false when not initialized, an input is not finite or dt is
  /// not the period set at init (relative tolerance 1e-9); `out` then holds the last valid
  /// command and the reason.
  bool accepts(const Vec6& q, const Vec6& q_dot, const Vec6& q_d, const Vec6& q_dot_d, double dt,
               DobOutput& out) const noexcept;
  /// One control step at the terms `t` of (q, q_dot), computed by `model`; d_hat is this step's
  /// estimate, d_hat(q, t), which the caller has already computed (the Controller needs it for
  /// the thrust rows before the inner loop runs). q_ddot_ff: the acceleration feed-forward of a
  /// timed target (ControlInput::q_ddot_t), finite:
  /// tau = M^(q_ddot_ff + K_d e_dot + K_p e) + C^ + G^ + w_model - d^; zero is eq. 15 as printed.
  /// w_model: a wrench the model knows beyond M^, C^, G^ (the Controller's arm weight wrench,
  /// kinematics.hpp), finite: fed forward, and taken out of the filter's input (p_dob filters
  /// M^-1 (tau - w_model)), so d^ estimates only what the model with w_model misses and a fast
  /// change of w_model (the arm moving) reaches tau at once instead of through the Q-filter.
  /// Zero: the same operations as without it, bit for bit.
  DobOutput step(const AerialManipulator& model, const DynamicsTerms& t, const Vec6& d_hat, const Vec6& q,
                 const Vec6& q_dot, const Vec6& q_d, const Vec6& q_dot_d, double dt,
                 const Vec6& q_ddot_ff = Vec6::Zero(), const Vec6& w_model = Vec6::Zero()) noexcept;

  void set_dob_enabled(bool on) noexcept { dob_enabled_ = on; }
  bool dob_enabled() const noexcept { return dob_enabled_; }
  double dt() const noexcept { return dt_; }
  /// ZOH matrices of axis i: Phi (2x2) and Gamma (2x1).
  Mat2 Phi(int i) const noexcept;
  Vec2 Gamma(int i) const noexcept;
  /// Filter states [x1; x2] (12 each): q_dob (input q) and p_dob (input M^-1 tau).
  Eigen::Matrix<double, 12, 1> q_dob() const noexcept;
  Eigen::Matrix<double, 12, 1> p_dob() const noexcept;

 private:
  double dt_ = 0.0;
  bool ready_ = false, dob_enabled_ = true;
  Vec6 Kp_ = Vec6::Zero(), Kd_ = Vec6::Zero();
  Vec6 k0_ = Vec6::Zero(), k1_ = Vec6::Zero();  // a0/eps^2, a1/eps
  Vec6 f00_, f01_, f10_, f11_, g0_, g1_;        // per-axis ZOH Phi and Gamma
  Vec6 qx1_ = Vec6::Zero(), qx2_ = Vec6::Zero(), px1_ = Vec6::Zero(), px2_ = Vec6::Zero();
  Vec6 last_tau_ = Vec6::Zero(), last_T_ = Vec6::Zero();
};

/// The DOB inner loop on its own (the simulator's DOB-only loop, the bindings): a copy of the
/// model (small and immutable) and a DobInnerLoop, which it feeds the model's terms each step.
class DobController {
 public:
  ValidationError init(const AerialManipulator& model) noexcept;
  Error reset(const Vec6& q, const Vec6& q_dot) noexcept { return loop_.reset(model_, q, q_dot); }
  Error reset(const Vec6& q, const Vec6& q_dot, const Vec6& tau_hold) noexcept {
    return loop_.reset(model_, q, q_dot, tau_hold);
  }
  /// One control step; dt must equal the period set at init (relative tolerance 1e-9).
  DobOutput step(const Vec6& q, const Vec6& q_dot, const Vec6& q_d, const Vec6& q_dot_d, double dt) noexcept;

  void set_dob_enabled(bool on) noexcept { loop_.set_dob_enabled(on); }
  bool dob_enabled() const noexcept { return loop_.dob_enabled(); }
  double dt() const noexcept { return loop_.dt(); }
  const AerialManipulator& model() const noexcept { return model_; }
  const DobInnerLoop& loop() const noexcept { return loop_; }
  Mat2 Phi(int i) const noexcept { return loop_.Phi(i); }
  Vec2 Gamma(int i) const noexcept { return loop_.Gamma(i); }
  Eigen::Matrix<double, 12, 1> q_dob() const noexcept { return loop_.q_dob(); }
  Eigen::Matrix<double, 12, 1> p_dob() const noexcept { return loop_.p_dob(); }

 private:
  AerialManipulator model_;
  DobInnerLoop loop_;
};

}  // namespace sqam
