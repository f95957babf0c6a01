// Bound on the DOB's estimation error (MATH.md 11); see dob_bound.hpp for the derivation.
#include <sqam/detail/no_alloca.hpp>  // first, before Eigen: init()'s stack has a static bound
#include <sqam/dob_bound.hpp>

#include <unsupported/Eigen/MatrixFunctions>

#include <algorithm>
#include <cmath>
#include <limits>

namespace sqam {
namespace {

constexpr int kGainSteps = 40000;  // grid of the set-up integrals

bool valid_filter(double eps, double a0, double a1) noexcept {
  return std::isfinite(eps) && std::isfinite(a0) && std::isfinite(a1) && eps > 0.0 && a0 > 0.0 && a1 > 0.0;
}

// Exact transition of w_dot = A_e w over dt, A_e = [0 1; -k0 -k1].
Mat2 transition(double k0, double k1, double dt) noexcept {
  Mat2 A;
  A << 0.0, 1.0, -k0, -k1;
  return (A * dt).exp();
}

// Trapezoid integrals of |h| and |h'| min(r tau, Delta) over [0, 80 eps / a1].
void integrals(double eps, double a0, double a1, double r, double range, double& l1, double& by_parts) noexcept {
  const double k0 = a0 / (eps * eps), k1 = a1 / eps;
  const double horizon = 80.0 * eps / a1;
  const double step = horizon / kGainSteps;
  const Mat2 P = transition(k0, k1, step);
  Vec2 w(1.0, 0.0);  // [h; h'] at tau = 0
  auto weight = [&](double tau) { return std::min(r * tau, range); };
  double prev_h = std::fabs(w[0]), prev_b = std::fabs(w[1]) * weight(0.0);
  l1 = by_parts = 0.0;
  for (int k = 1; k <= kGainSteps; ++k) {
    w = P * w;
    const double tau = k * step;
    const double ah = std::fabs(w[0]), ab = std::fabs(w[1]) * weight(tau);
    l1 += 0.5 * step * (prev_h + ah);
    by_parts += 0.5 * step * (prev_b + ab);
    prev_h = ah;
    prev_b = ab;
  }
}

}  // namespace

double dob_error_l1(double eps, double a0, double a1) noexcept {
  if (!valid_filter(eps, a0, a1)) return std::numeric_limits<double>::quiet_NaN();
  double l1 = 0.0, bp = 0.0;
  integrals(eps, a0, a1, 0.0, 0.0, l1, bp);
  return l1;
}

double dob_error_gain(double eps, double a0, double a1, double rate_max, double range, double dt) noexcept {
  if (!valid_filter(eps, a0, a1) || !(rate_max >= 0.0) || !std::isfinite(rate_max) || !(range >= 0.0) ||
      !(dt > 0.0) || !std::isfinite(dt))
    return std::numeric_limits<double>::quiet_NaN();
  if (rate_max <= 0.0 || range <= 0.0) return 0.0;  // both >= 0 here: no rate or no range, no error
  double l1 = 0.0, bp = 0.0;
  integrals(eps, a0, a1, rate_max, range, l1, bp);
  return std::min(rate_max * l1, bp) + std::min(rate_max * dt, range);
}

ValidationError DobErrorBound::init(const ControllerSettings& c, const DisturbanceEnvelope& env) noexcept {
  using VE = ValidationError;
  for (int i = 0; i < 6; ++i) {
    if (!std::isfinite(env.rate_max[i]) || env.rate_max[i] < 0.0)
      return VE{Error::InvalidParameter, "envelope.rate_max", i, env.rate_max[i]};
    if (!(env.range[i] >= 0.0))  // +inf allowed, NaN fails
      return VE{Error::InvalidParameter, "envelope.range", i, env.range[i]};
    if (!std::isfinite(env.initial_error[i]) || env.initial_error[i] < 0.0)
      return VE{Error::InvalidParameter, "envelope.initial_error", i, env.initial_error[i]};
  }
  if (!(c.rate_hz > 0.0) || !std::isfinite(c.rate_hz)) return VE{Error::InvalidParameter, "controller.rate_hz", -1, c.rate_hz};
  const double dt = 1.0 / c.rate_hz;
  for (int i = 0; i < 6; ++i) {
    if (!valid_filter(c.dob_eps[i], c.dob_a0[i], c.dob_a1[i]))
      return VE{Error::InvalidParameter, "controller.dob_eps", i, c.dob_eps[i]};
    kappa_[i] = dob_error_gain(c.dob_eps[i], c.dob_a0[i], c.dob_a1[i], env.rate_max[i], env.range[i], dt);
    const double e = c.dob_eps[i];
    const Mat2 P = transition(c.dob_a0[i] / (e * e), c.dob_a1[i] / e, dt);
    f00_[i] = P(0, 0);
    f01_[i] = P(0, 1);
    f10_[i] = P(1, 0);
    f11_[i] = P(1, 1);
  }
  env_ = env;
  reset();
  return {};
}

void DobErrorBound::reset() noexcept {
  w1_.setOnes();
  w2_.setZero();
}

void DobErrorBound::step() noexcept {
  const Vec6 a = f00_.cwiseProduct(w1_) + f01_.cwiseProduct(w2_);
  w2_ = f10_.cwiseProduct(w1_) + f11_.cwiseProduct(w2_);
  w1_ = a;
}

}  // namespace sqam
