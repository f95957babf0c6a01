// Superquadric kernels: eq. 3 (F), eq. 4 (surface), eq. 14 (h = ln G) in log space.
#include <sqam/superquadric.hpp>
#include <sqam/detail/float_compare.hpp>

#include <Eigen/LU>

#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

namespace sqam {
namespace {

constexpr double kLogMax = 709.0;  // exp() overflows beyond ~709.78

// Branch-free helpers: signs and orderings of the coordinates of successive points are
// unpredictable, and a mispredicted branch costs about as much as an exp. (GCC turns
// `double(v > 0)` into a branch, so these work on the bits.)
inline std::uint64_t bits_of(double v) noexcept {
  std::uint64_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}
inline double double_of(std::uint64_t b) noexcept {
  double v;
  std::memcpy(&v, &b, sizeof v);
  return v;
}
// c ? a : b without a branch.
inline double select(bool c, double a, double b) noexcept {
  const std::uint64_t m = std::uint64_t{0} - static_cast<std::uint64_t>(c);
  return double_of((bits_of(a) & m) | (bits_of(b) & ~m));
}
// sign with sgn(+-0) = 0: +-1.0 carries the sign bit of v, zeroed when v is +-0.
inline double sgn(double v) noexcept {
  const std::uint64_t b = bits_of(v);
  const std::uint64_t nonzero = std::uint64_t{0} - static_cast<std::uint64_t>((b << 1) != 0);
  return double_of(nonzero & (0x3FF0000000000000ull | (b & 0x8000000000000000ull)));
}
// max(a, b) as one maxsd (std::fmax is a libm call); max(NaN, b) = b like std::fmax.
inline double max2(double a, double b) noexcept { return a > b ? a : b; }

// Max-shifted log-sum-exp of two terms with their softmax weights, branch-free: with
// r = e^-|t0 - t1| in (0, 1], LSE = max + ln(1 + r) and the weights are 1/(1+r), r/(1+r).
// ln(1 + r) instead of log1p(r): the absolute error stays ~1e-16, which is all h needs (its
// own rounding is |h| 1e-16), and log is about twice as fast as log1p here.
struct Lse2 {
  double value, w_first, w_second;
};
inline Lse2 lse2(double t0, double t1) noexcept {
  const double d = t0 - t1;
  const double r = std::exp(-std::fabs(d));
  const double s = 1.0 + r;
  const double w_big = 1.0 / s, w_small = r * w_big;
  const bool first = d >= 0.0;  // t0 is the larger
  return {max2(t0, t1) + std::log(s), select(first, w_big, w_small), select(first, w_small, w_big)};
}

// G = e^h and F = G - 1, saturated at the largest double past h = 709 (not representable).
// F = G - 1 (not expm1): F's absolute error is then ~1e-16 G, the same as that of h.
inline void fill_values(double h, double& G, double& F) noexcept {
  if (h > kLogMax) {
    G = DBL_MAX;
    F = DBL_MAX;
  } else {
    G = std::exp(h);
    F = G - 1.0;
  }
}

// b^n for a small integer n >= 1 by repeated squaring (relative error a few ulp).
inline double ipow(double b, int n) noexcept {
  double r = (n & 1) ? b : 1.0;
  for (n >>= 1; n != 0; n >>= 1) {
    b *= b;
    if (n & 1) r *= b;
  }
  return r;
}
// u^p on the power path: repeated squaring when p is the integer n, else exp(p ln u).
inline double term(double u, int n, double p) noexcept { return n > 0 ? ipow(u, n) : std::exp(p * std::log(u)); }
// The exponent as an integer when the double p is one (and small), else 0.
inline int integer_exponent(double p) noexcept {
  return (p >= 1.0 && p <= 64.0 && detail::exactly_equal(p, std::floor(p))) ? static_cast<int>(p) : 0;
}
// Power-path range: every term stays below e^kPowLog and the sums stay normal (> e^-kPowLog).
constexpr double kPowLog = 690.0;

// w * (s*p1*w + p2*(1-w) - 1) without cancellation when w (or 1 - w) is tiny.
// Both forms are computed and selected without a branch.
// t = s2p1 - p2 and u = s2p1 - 1 come in cancellation-free (see the 3D kernel).
inline double diag_factor(double w, double w_other, double t, double u, double p2) noexcept {
  return select(w <= w_other, (p2 - 1.0) + w * t, u - w_other * t);
}

inline bool finite_pos(double v) noexcept { return std::isfinite(v) && v > 0.0; }
inline bool eps_ok(double e) noexcept { return std::isfinite(e) && e >= kEpsMin && e <= kEpsMax; }

// Signed power sign(c)|c|^e with |c| floored so that derivatives stay finite.
inline double spow(double c, double e) noexcept { return sgn(c) * std::pow(std::fabs(c), e); }
inline double dspow_abs(double c, double e) noexcept {  // e |c|^(e-1)
  return e * std::pow(std::fmax(std::fabs(c), 1e-300), e - 1.0);
}

// Dual-norm kernel of the support functions: for y1, y2 >= 0, value = ||(y1, y2)||_q and the
// maximizer (w1, w2) of y . w over the unit l_p ball (1/p + 1/q = 1): w_k = (y_k / value)^(q-1).
// Ratios to the largest entry keep q up to inf (eps = 2) finite: t^q -> 0 or 1, and a tie
// splits the weight (any convex combination of tied vertices is a maximizer).
struct DualNorm {
  double value, w1, w2;
};
inline DualNorm dual_norm(double y1, double y2, double q) noexcept {
  const double m = max2(y1, y2);
  if (!(m > 0.0)) return {0.0, 0.0, 0.0};
  if (detail::exactly_equal(q, 2.0)) {  // eps = 1: Euclidean
    const double v = std::sqrt(y1 * y1 + y2 * y2), iv = 1.0 / v;
    return {v, y1 * iv, y2 * iv};
  }
  const bool first = y1 >= y2;
  const double t1 = first ? 1.0 : y1 / m, t2 = first ? y2 / m : 1.0;  // the larger is exactly 1
  const double e1 = t1 < 1.0 ? std::pow(t1, q) : 1.0, e2 = t2 < 1.0 ? std::pow(t2, q) : 1.0;
  const double S = e1 + e2;                          // in [1, 2]
  const double root = std::isinf(q) ? 1.0 : std::pow(S, 1.0 / q);  // ||t||_q
  // w_k = t_k^(q-1) / root^(q-1) = (e_k / t_k) * root / S
  const double f = root / S;
  return {m * root, t1 > 0.0 ? e1 / t1 * f : 0.0, t2 > 0.0 ? e2 / t2 * f : 0.0};
}
inline double dual_exponent(double eps) noexcept {
  return eps >= 2.0 ? std::numeric_limits<double>::infinity() : 2.0 / (2.0 - eps);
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
  n_ = integer_exponent(p_);
  // u^p <= e^kPowLog / 2 for the largest u; G >= (max u)^p normal.
  u_hi_ = std::exp((kPowLog - std::log(2.0)) / p_);
  u_lo_ = std::exp(-kPowLog / p_);
  return {};
}

void Superquadric2::eval(const Vec2& x, SQEval2& out, int order) const noexcept {
  const double ax = std::fabs(x[0]), ay = std::fabs(x[1]);
  const double ux = max2(ax * inv_a_[0], kAxisFloor);
  const double uy = max2(ay * inv_a_[1], kAxisFloor);
  const double um = max2(ux, uy);
  double wu, wv;
  if (um >= u_lo_ && um <= u_hi_) {  // power path: G = u1^p + u2^p (eq. 3), h = ln G
    const double ex = term(ux, n_, p_), ey = term(uy, n_, p_);
    const double G = ex + ey, iG = 1.0 / G;
    out.G = G;
    out.F = G - 1.0;
    out.h = std::log(G);
    wu = ex * iG;
    wv = ey * iG;
  } else {  // log path
    const Lse2 L = lse2(p_ * std::log(ux), p_ * std::log(uy));
    out.h = L.value;
    fill_values(out.h, out.G, out.F);
    wu = L.w_first;
    wv = L.w_second;
  }
  if (order < 1) return;
  const double xc = ux * a_[0], yc = uy * a_[1];  // floored |x|, |y|
  const double sx = sgn(x[0]), sy = sgn(x[1]);
  const double ix = 1.0 / xc, iy = 1.0 / yc;
  out.grad_h[0] = sx * p_ * wu * ix;
  out.grad_h[1] = sy * p_ * wv * iy;
  if (order < 2) return;
  out.hess_h(0, 0) = p_ * wu * diag_factor(wu, wv, -p_, -1.0, p_) * ix * ix;
  out.hess_h(1, 1) = p_ * wv * diag_factor(wv, wu, -p_, -1.0, p_) * iy * iy;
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

double Superquadric2::support(const Vec2& v, Vec2* point) const noexcept {
  const double y1 = a_[0] * v[0], y2 = a_[1] * v[1];
  // the dual exponent is recomputed (one division), not stored: sizeof(Superquadric3) counts 30 times
  // in the Controller (issue 14's 64 KiB)
  const DualNorm n = dual_norm(std::fabs(y1), std::fabs(y2), dual_exponent(eps_));
  if (point) *point = Vec2(a_[0] * sgn(y1) * n.w1, a_[1] * sgn(y2) * n.w2);
  return n.value;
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
  n1_ = integer_exponent(p1_);
  n2_ = integer_exponent(p2_);
  nr_ = integer_exponent(ratio_);
  // Transcendentals per point: log path 8 (3 ln u, 2 x (exp, ln) in the LSEs, exp for G);
  // power path 1 (ln G) + 2 per non-integer term of u1^p2, u2^p2, u3^p1, A^ratio (ratio = 1
  // is free). It wins unless both exponents are non-integers and eps1 != eps2.
  power_path_ = n1_ > 0 || n2_ > 0 || nr_ == 1;  // nr_ == 1 <=> ratio_ is exactly 1
  // With m = max u_k: A <= 2 m^p2, A^ratio <= 2^ratio m^p1, u3^p1 <= m^p1; all below
  // e^kPowLog / 2. G >= m^p1 and A >= max(u1, u2)^p2 must stay normal.
  const double ln2 = std::log(2.0);
  u_hi_ = std::exp(std::fmin((kPowLog - ln2) / p2_, (kPowLog - (1.0 + ratio_) * ln2) / p1_));
  u_lo_ = std::exp(-kPowLog / p1_);
  u_lo_xy_ = std::exp(-kPowLog / p2_);
  return {};
}

void Superquadric3::eval(const Vec3& x, SQEval3& out, int order) const noexcept {
  const double ux = max2(std::fabs(x[0]) * inv_a_[0], kAxisFloor);
  const double uy = max2(std::fabs(x[1]) * inv_a_[1], kAxisFloor);
  const double uz = max2(std::fabs(x[2]) * inv_a_[2], kAxisFloor);
  const double uxy = max2(ux, uy), um = max2(uxy, uz);
  double wu, wv, s1, s2;
  if (power_path_ && um >= u_lo_ && um <= u_hi_ && uxy >= u_lo_xy_) {
    // power path: A = u1^p2 + u2^p2, G = A^(eps2/eps1) + u3^p1 (eq. 3), h = ln G
    const double ex = term(ux, n2_, p2_), ey = term(uy, n2_, p2_);
    const double A = ex + ey, iA = 1.0 / A;
    const double B = nr_ == 1 ? A : (nr_ > 0 ? ipow(A, nr_) : std::exp(ratio_ * std::log(A)));  // A^1 = A
    const double ez = term(uz, n1_, p1_);
    const double G = B + ez, iG = 1.0 / G;
    out.G = G;
    out.F = G - 1.0;
    out.h = std::log(G);
    wu = ex * iA;
    wv = ey * iA;
    s1 = B * iG;
    s2 = ez * iG;
  } else {  // log path
    const Lse2 A = lse2(p2_ * std::log(ux), p2_ * std::log(uy));  // ln A, weights wu, wv
    const Lse2 L = lse2(ratio_ * A.value, p1_ * std::log(uz));    // ln G, weights s1, s2
    out.h = L.value;
    fill_values(out.h, out.G, out.F);
    wu = A.w_first;
    wv = A.w_second;
    s1 = L.w_first;
    s2 = L.w_second;
  }
  if (order < 1) return;
  const double sx = sgn(x[0]), sy = sgn(x[1]), sz = sgn(x[2]);
  const double ix = inv_a_[0] / ux, iy = inv_a_[1] / uy, iz = inv_a_[2] / uz;  // 1/floored|x_k|
  const double p1 = p1_, p2 = p2_;
  const double gx = p1 * s1 * wu, gy = p1 * s1 * wv, gz = p1 * s2;  // dh/d ln|x_k|
  out.grad_h[0] = sx * gx * ix;
  out.grad_h[1] = sy * gy * iy;
  out.grad_h[2] = sz * gz * iz;
  if (order < 2) return;
  const double s2p1 = s2 * p1;
  // s2 p1 - p2, s2 p1 - 1 and s1 p1 - 1 through the smaller of s1, s2 (s1 + s2 = 1): e.g. for
  // eps1 = 2 (p1 = 1) on the z = 0 plane s1 - 1 is exactly -s2, which 1 - s1 rounds to 0 or to
  // an ulp, and the z-z entry multiplies it by 1/z^2 (floored: 1e200 / a3^2).
  const bool s1_small = s1 <= s2;
  const double t = select(s1_small, (p1 - p2) - p1 * s1, s2p1 - p2);
  const double u = select(s1_small, (p1 - 1.0) - p1 * s1, s2p1 - 1.0);
  const double fz = select(s1_small, p1 * s1 - 1.0, (p1 - 1.0) - p1 * s2);
  Mat3& H = out.hess_h;
  H(0, 0) = gx * diag_factor(wu, wv, t, u, p2) * ix * ix;
  H(1, 1) = gy * diag_factor(wv, wu, t, u, p2) * iy * iy;
  H(2, 2) = gz * fz * iz * iz;
  H(0, 1) = H(1, 0) = sx * sy * gx * wv * t * ix * iy;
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
double Superquadric3::support(const Vec3& v, Vec3* point) const noexcept {
  const double y1 = a_[0] * v[0], y2 = a_[1] * v[1], y3 = a_[2] * v[2];
  // dual exponents recomputed, not stored (see the 2D support)
  const DualNorm in = dual_norm(std::fabs(y1), std::fabs(y2), dual_exponent(eps2_));  // x-y level
  const DualNorm out = dual_norm(in.value, std::fabs(y3), dual_exponent(eps1_));      // (rho, z) level
  if (point)
    *point = Vec3(a_[0] * sgn(y1) * in.w1 * out.w1, a_[1] * sgn(y2) * in.w2 * out.w1, a_[2] * sgn(y3) * out.w2);
  return out.value;
}
Vec3 Superquadric3::normal(const Vec3& x) const noexcept {
  SQEval3 ev;
  eval(x, ev, 1);
  return ev.grad_h.normalized();
}

}  // namespace sqam
