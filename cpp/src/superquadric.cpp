// Superquadric kernels: eq. 3 (F), eq. 4 (surface), eq. 14 (h = ln G) in log space.
#include <sqam/superquadric.hpp>

#include <Eigen/LU>

#include <cfloat>
#include <cmath>

namespace sqam {
namespace {

constexpr double kLogMax = 709.0;  // exp() overflows beyond ~709.78

inline double sgn(double v) noexcept { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }

// Max-shifted log-sum-exp of two terms with their softmax weights.
struct Lse2 {
  double value, w_first, w_second;
};
inline Lse2 lse2(double t0, double t1) noexcept {
  if (t0 >= t1) {
    const double r = std::exp(t1 - t0);
    const double inv = 1.0 / (1.0 + r);
    return {t0 + std::log1p(r), inv, r * inv};
  }
  const double r = std::exp(t0 - t1);
  const double inv = 1.0 / (1.0 + r);
  return {t1 + std::log1p(r), r * inv, inv};
}

// G = e^h and F = G - 1 with one transcendental: expm1 where F is the small quantity (near
// the surface), exp where G is (near the centre, F ~ -1).
inline void fill_values(double h, double& G, double& F) noexcept {
  if (h > kLogMax) {
    G = DBL_MAX;
    F = DBL_MAX;
  } else if (h < -0.5) {
    G = std::exp(h);
    F = G - 1.0;
  } else {
    F = std::expm1(h);
    G = 1.0 + F;
  }
}

// w * (s*p1*w + p2*(1-w) - 1) without cancellation when w (or 1 - w) is tiny.
inline double diag_factor(double w, double w_other, double s2p1, double p2) noexcept {
  return (w <= w_other) ? (p2 - 1.0) + w * (s2p1 - p2) : (s2p1 - 1.0) + w_other * (p2 - s2p1);
}

inline bool finite_pos(double v) noexcept { return std::isfinite(v) && v > 0.0; }
inline bool eps_ok(double e) noexcept { return std::isfinite(e) && e >= kEpsMin && e <= kEpsMax; }

// Signed power sign(c)|c|^e with |c| floored so that derivatives stay finite.
inline double spow(double c, double e) noexcept { return sgn(c) * std::pow(std::fabs(c), e); }
inline double dspow_abs(double c, double e) noexcept {  // e |c|^(e-1)
  return e * std::pow(std::fmax(std::fabs(c), 1e-300), e - 1.0);
}

template <class Mat>
ValidationError validate_rotation(const Mat& R) noexcept {
  if (!all_finite(R)) return {Error::NonFiniteInput, "pose.R", -1, 0.0};
  const double orth = (R.transpose() * R - Mat::Identity()).cwiseAbs().maxCoeff();
  if (orth > 1e-9) return {Error::InvalidPose, "pose.R (orthonormality error)", -1, orth};
  const double det = R.determinant();
  if (det < 0.0) return {Error::InvalidPose, "pose.R (determinant)", -1, det};
  return {};
}

}  // namespace

ValidationError validate_pose(const Pose2& pose) noexcept {
  if (!all_finite(pose.t)) return {Error::NonFiniteInput, "pose.t", -1, 0.0};
  return validate_rotation(pose.R);
}
ValidationError validate_pose(const Pose3& pose) noexcept {
  if (!all_finite(pose.t)) return {Error::NonFiniteInput, "pose.t", -1, 0.0};
  return validate_rotation(pose.R);
}

ValidationError validate_superquadric(const Vec2& a, double eps) noexcept {
  for (int k = 0; k < 2; ++k)
    if (!finite_pos(a[k])) return {Error::InvalidSemiAxis, "a", k, a[k]};
  if (!eps_ok(eps)) return {Error::InvalidExponent, "eps", -1, eps};
  return {};
}
ValidationError validate_superquadric(const Vec3& a, double eps1, double eps2) noexcept {
  for (int k = 0; k < 3; ++k)
    if (!finite_pos(a[k])) return {Error::InvalidSemiAxis, "a", k, a[k]};
  if (!eps_ok(eps1)) return {Error::InvalidExponent, "eps", 0, eps1};
  if (!eps_ok(eps2)) return {Error::InvalidExponent, "eps", 1, eps2};
  return {};
}

// ------------------------------------------------------------------------------- 2D
ValidationError Superquadric2::init(const Vec2& a, double eps) noexcept {
  const ValidationError err = validate_superquadric(a, eps);
  if (!err.ok()) return err;
  a_ = a;
  inv_a_ = a.cwiseInverse();
  eps_ = eps;
  p_ = 2.0 / eps;
  return {};
}

void Superquadric2::eval(const Vec2& x, SQEval2& out, int order) const noexcept {
  const double ax = std::fabs(x[0]), ay = std::fabs(x[1]);
  const double ux = std::fmax(ax * inv_a_[0], kAxisFloor);
  const double uy = std::fmax(ay * inv_a_[1], kAxisFloor);
  const Lse2 L = lse2(p_ * std::log(ux), p_ * std::log(uy));
  out.h = L.value;
  fill_values(out.h, out.G, out.F);
  if (order < 1) return;
  const double xc = ux * a_[0], yc = uy * a_[1];  // floored |x|, |y|
  const double sx = sgn(x[0]), sy = sgn(x[1]);
  const double wu = L.w_first, wv = L.w_second;
  const double ix = 1.0 / xc, iy = 1.0 / yc;
  out.grad_h[0] = sx * p_ * wu * ix;
  out.grad_h[1] = sy * p_ * wv * iy;
  if (order < 2) return;
  out.hess_h(0, 0) = p_ * wu * diag_factor(wu, wv, 0.0, p_) * ix * ix;
  out.hess_h(1, 1) = p_ * wv * diag_factor(wv, wu, 0.0, p_) * iy * iy;
  out.hess_h(0, 1) = out.hess_h(1, 0) = -sx * sy * p_ * p_ * wu * wv * ix * iy;
}

void Superquadric2::eval_world(const Pose2& pose, const Vec2& xw, SQEval2& out, int order) const noexcept {
  eval(pose.R.transpose() * (xw - pose.t), out, order);
  if (order >= 1) out.grad_h = pose.R * out.grad_h;
  if (order >= 2) out.hess_h = pose.R * out.hess_h * pose.R.transpose();
}

Vec2 Superquadric2::surface(double g) const noexcept {
  return {a_[0] * spow(std::cos(g), eps_), a_[1] * spow(std::sin(g), eps_)};
}
Vec2 Superquadric2::surface_derivative(double g) const noexcept {
  const double c = std::cos(g), s = std::sin(g);
  return {-a_[0] * dspow_abs(c, eps_) * s, a_[1] * dspow_abs(s, eps_) * c};
}
Vec2 Superquadric2::surface_radial(const Vec2& d) const noexcept {
  SQEval2 ev;
  eval(d, ev, 0);
  return d * std::exp(-0.5 * eps_ * ev.h);
}
double Superquadric2::gamma_of(const Vec2& p) const noexcept {
  return std::atan2(spow(p[1] * inv_a_[1], 1.0 / eps_), spow(p[0] * inv_a_[0], 1.0 / eps_));
}
Vec2 Superquadric2::normal(const Vec2& x) const noexcept {
  SQEval2 ev;
  eval(x, ev, 1);
  return ev.grad_h.normalized();
}

// ------------------------------------------------------------------------------- 3D
ValidationError Superquadric3::init(const Vec3& a, double eps1, double eps2) noexcept {
  const ValidationError err = validate_superquadric(a, eps1, eps2);
  if (!err.ok()) return err;
  a_ = a;
  inv_a_ = a.cwiseInverse();
  eps1_ = eps1;
  eps2_ = eps2;
  p1_ = 2.0 / eps1;
  p2_ = 2.0 / eps2;
  ratio_ = eps2 / eps1;
  return {};
}

void Superquadric3::eval(const Vec3& x, SQEval3& out, int order) const noexcept {
  const double ux = std::fmax(std::fabs(x[0]) * inv_a_[0], kAxisFloor);
  const double uy = std::fmax(std::fabs(x[1]) * inv_a_[1], kAxisFloor);
  const double uz = std::fmax(std::fabs(x[2]) * inv_a_[2], kAxisFloor);
  const Lse2 A = lse2(p2_ * std::log(ux), p2_ * std::log(uy));   // ln A, weights wu, wv
  const Lse2 L = lse2(ratio_ * A.value, p1_ * std::log(uz));     // ln G, weights s1, s2
  out.h = L.value;
  fill_values(out.h, out.G, out.F);
  if (order < 1) return;
  const double wu = A.w_first, wv = A.w_second, s1 = L.w_first, s2 = L.w_second;
  const double sx = sgn(x[0]), sy = sgn(x[1]), sz = sgn(x[2]);
  const double ix = inv_a_[0] / ux, iy = inv_a_[1] / uy, iz = inv_a_[2] / uz;  // 1/floored|x_k|
  const double p1 = p1_, p2 = p2_;
  const double gx = p1 * s1 * wu, gy = p1 * s1 * wv, gz = p1 * s2;  // dh/d ln|x_k|
  out.grad_h[0] = sx * gx * ix;
  out.grad_h[1] = sy * gy * iy;
  out.grad_h[2] = sz * gz * iz;
  if (order < 2) return;
  const double s2p1 = s2 * p1;
  Mat3& H = out.hess_h;
  H(0, 0) = gx * diag_factor(wu, wv, s2p1, p2) * ix * ix;
  H(1, 1) = gy * diag_factor(wv, wu, s2p1, p2) * iy * iy;
  H(2, 2) = gz * (p1 * s1 - 1.0) * iz * iz;
  H(0, 1) = H(1, 0) = sx * sy * gx * wv * (s2p1 - p2) * ix * iy;
  H(0, 2) = H(2, 0) = -sx * sz * gx * s2p1 * ix * iz;
  H(1, 2) = H(2, 1) = -sy * sz * gy * s2p1 * iy * iz;
}

void Superquadric3::eval_world(const Pose3& pose, const Vec3& xw, SQEval3& out, int order) const noexcept {
  eval(pose.R.transpose() * (xw - pose.t), out, order);
  if (order >= 1) out.grad_h = pose.R * out.grad_h;
  if (order >= 2) out.hess_h = pose.R * out.hess_h * pose.R.transpose();
}

Vec3 Superquadric3::surface(const Vec2& g) const noexcept {
  const double c1 = spow(std::cos(g[0]), eps1_), s1 = spow(std::sin(g[0]), eps1_);
  const double c2 = spow(std::cos(g[1]), eps2_), s2 = spow(std::sin(g[1]), eps2_);
  return {a_[0] * c1 * c2, a_[1] * c1 * s2, a_[2] * s1};
}
Eigen::Matrix<double, 3, 2> Superquadric3::surface_derivative(const Vec2& g) const noexcept {
  const double cg1 = std::cos(g[0]), sg1 = std::sin(g[0]), cg2 = std::cos(g[1]), sg2 = std::sin(g[1]);
  const double c1 = spow(cg1, eps1_), c2 = spow(cg2, eps2_), s2 = spow(sg2, eps2_);
  const double dc1 = -dspow_abs(cg1, eps1_) * sg1, ds1 = dspow_abs(sg1, eps1_) * cg1;
  const double dc2 = -dspow_abs(cg2, eps2_) * sg2, ds2 = dspow_abs(sg2, eps2_) * cg2;
  Eigen::Matrix<double, 3, 2> J;
  J << a_[0] * dc1 * c2, a_[0] * c1 * dc2,
       a_[1] * dc1 * s2, a_[1] * c1 * ds2,
       a_[2] * ds1, 0.0;
  return J;
}
Vec3 Superquadric3::surface_radial(const Vec3& d) const noexcept {
  SQEval3 ev;
  eval(d, ev, 0);
  return d * std::exp(-0.5 * eps1_ * ev.h);
}
Vec2 Superquadric3::gamma_of(const Vec3& p) const noexcept {
  const double ux = std::fabs(p[0]) * inv_a_[0], uy = std::fabs(p[1]) * inv_a_[1];
  const double sz = spow(p[2] * inv_a_[2], 1.0 / eps1_);
  // cos(g1) = (ux^(2/e2) + uy^(2/e2))^(e2/(2 e1)), via logs for small exponents.
  double cg1 = 0.0;
  if (ux > 0.0 || uy > 0.0) {
    const double lx = ux > 0.0 ? p2_ * std::log(ux) : -1e300;
    const double ly = uy > 0.0 ? p2_ * std::log(uy) : -1e300;
    const double lA = lx >= ly ? lx + std::log1p(std::exp(ly - lx)) : ly + std::log1p(std::exp(lx - ly));
    cg1 = std::exp(lA * eps2_ / (2.0 * eps1_));
  }
  const double g1 = std::atan2(sz, cg1);
  const double g2 = std::atan2(spow(p[1] * inv_a_[1], 1.0 / eps2_), spow(p[0] * inv_a_[0], 1.0 / eps2_));
  return {g1, g2};
}
Vec3 Superquadric3::normal(const Vec3& x) const noexcept {
  SQEval3 ev;
  eval(x, ev, 1);
  return ev.grad_h.normalized();
}

}  // namespace sqam
