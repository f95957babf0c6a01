#pragma once
/// \file dob_bound.hpp
/// A bound on the DOB's estimation error that follows the observer (MATH.md 11).
///
/// Per axis i, with a = M^-1 d the lumped disturbance in acceleration units and a^ = M^-1 d^ the
/// DOB's estimate (eq. 15), the Q-filter a0/(eps^2 s^2 + a1 eps s + a0) gives a^ = Q(s) a, so the
/// error e = a - a^ = (1 - Q(s)) a obeys the stable linear ODE driven by a_dot
///
///     e_ddot + k1 e_dot + k0 e = a_ddot + k1 a_dot,   k0 = a0 / eps^2, k1 = a1 / eps,
///
/// i.e. e = H(s) a_dot with H(s) = (s + k1) / (s^2 + k1 s + k0); impulse response h(t) (h(0) = 1).
/// With w = [e; -a^_dot]: w_dot = A_e w + [1; 0] a_dot, A_e = [0 1; -k0 -k1], e = w_1. A reset
/// leaves the filters at rest (a^_dot = 0), so the free response from an initial error e0 is
/// exactly e0 h(t). Hence, for |e(t_r)| <= e0 at the reset t_r,
///
///     |e(t)| <= e0 |h(t - t_r)| + kappa,
///     kappa  = min( r ||h||_1 ,  int_0^inf |h'(tau)| min(r tau, Delta) dtau ) + min(r dt, Delta),
///
/// where r bounds |a_dot| (the disturbance rate) and Delta bounds |a(t) - a(s)| for any t, s (the
/// disturbance range; +inf: no range bound). Derivation of the second term: with
/// U(tau) = a(t) - a(t - tau), |U(tau)| <= min(r tau, Delta), and e_driven(t) = int h(tau)
/// a_dot(t - tau) dtau = -int h'(tau) U(tau) dtau (by parts, U(0) = 0, h decays exponentially).
/// For a monotone h (a0/a1^2 <= 1/4, e.g. Table 2's critically damped filter, h = (1 + t/eps)
/// e^(-t/eps)) both terms agree when Delta = inf: kappa = r ||h||_1 = r a1 eps / a0 (= 2 eps r
/// for Table 2). The last term covers the one-sample delay of the discrete DOB (dob.hpp: d^ at
/// step k uses the p-filter built from samples up to k-1).
///
/// kappa is computed at set-up by integrating the exact 2-state response (matrix exponential of
/// A_e over a fine grid, trapezoid rule, horizon 80 eps / a1 (>= 40 time constants of the slowest
/// mode)); step() advances the free response by the control period (exact ZOH, 6 x 2x2 products).
/// step() and bound() are noexcept and allocation-free.

#include <sqam/am_model.hpp>

namespace sqam {

/// The disturbance envelope that the bound assumes (per axis of q = [p; phi]).
struct DisturbanceEnvelope {
  Vec6 rate_max = Vec6::Zero();       ///< r_i >= 0: bound on |d/dt a_i| [m/s^3; rad/s^3]
  Vec6 range = Vec6::Zero();          ///< Delta_i >= 0 (+inf allowed): bound on |a_i(t) - a_i(s)| [m/s^2; rad/s^2]
  Vec6 initial_error = Vec6::Zero();  ///< e0_i >= 0: bound on |e_i| at the reset [m/s^2; rad/s^2]
};

/// kappa of the file comment for one axis (set-up; allocation-free; bounded loop). Returns NaN for
/// invalid arguments (eps, a0, a1 not > 0, r or Delta negative or NaN, dt not > 0).
double dob_error_gain(double eps, double a0, double a1, double rate_max, double range, double dt) noexcept;
/// ||h||_1 of one axis (set-up); NaN for invalid arguments.
double dob_error_l1(double eps, double a0, double a1) noexcept;

class DobErrorBound {
 public:
  /// Validate the envelope, compute kappa_i and the per-period free-response matrices.
  ValidationError init(const ControllerSettings& c, const DisturbanceEnvelope& env) noexcept;
  /// The observer was reset now: the free response restarts from h(0) = 1.
  void reset() noexcept;
  /// Advance the free response by one control period.
  void step() noexcept;
  /// b_i = e0_i |h_i(t - t_r)| + kappa_i [m/s^2; rad/s^2].
  Vec6 bound() const noexcept { return env_.initial_error.cwiseProduct(w1_.cwiseAbs()) + kappa_; }
  const Vec6& kappa() const noexcept { return kappa_; }
  const DisturbanceEnvelope& envelope() const noexcept { return env_; }

 private:
  DisturbanceEnvelope env_;
  Vec6 kappa_ = Vec6::Zero();
  Vec6 f00_ = Vec6::Ones(), f01_ = Vec6::Zero(), f10_ = Vec6::Zero(), f11_ = Vec6::Ones();
  Vec6 w1_ = Vec6::Ones(), w2_ = Vec6::Zero();  // free response of each axis from [1; 0]
};

}  // namespace sqam
