#pragma once
/// \file superquadric.hpp
/// Superquadric (SQ) inside-outside function, its log form h = ln(F + 1), derivatives,
/// surface parameterizations and poses, for 2D SQs (a1, a2, eps) and 3D SQs
/// (a1, a2, a3, eps1, eps2). Paper eq. 3 (F), eq. 4 (surface point), eq. 14 (h).
///
/// Numerics. With u_k = |x_k| / a_k (floored at kAxisFloor), p = 2/eps, p1 = 2/eps1,
/// p2 = 2/eps2, the kernels need h and the softmax weights of the two sums of eq. 3
///   2D:  G = u1^p + u2^p                   weights wu, wv
///   3D:  A = u1^p2 + u2^p2, G = A^(eps2/eps1) + u3^p1,   weights wu, wv of A and s1, s2 of G,
/// from which the gradient and Hessian of h follow in closed form (no further powers).
/// Two ways to get them, chosen per point:
/// * power path: the terms themselves, by repeated squaring when the exponent (the double
///   2/eps) is an integer (eps = 0.1, 0.2, 0.5, 1, 2, ...: the robot's and the scenes' shapes)
///   and by exp(p ln u) otherwise; h = ln G. Used when the largest u_k is in a range where no
///   term overflows and G and A stay normal numbers (e.g. 1e-15 < u < 1e14 for eps = 0.1);
///   used in 3D when an exponent is an integer or eps1 = eps2 (then it needs fewer
///   transcendentals than the log path).
/// * log path: ln A = LSE(p2 ln u1, p2 ln u2), ln G = LSE((eps2/eps1) ln A, p1 ln u3) with a
///   max-shifted log-sum-exp; exact for every finite point, including the floored centre.
/// Both are branch-free apart from the path choice; u_k is floored so points on the coordinate
/// planes and at the centre give finite values.
/// G = exp(h) and F = expm1(h) saturate at the largest double once h > ln(DBL_MAX) ~ 709
/// (e.g. |x|/a > 1e15 with eps = 0.1): those values are not representable.
///
/// Supported exponents: kEpsMin <= eps <= kEpsMax (0.1 ... 2). Every shape in that range is
/// convex, which the proximity routines rely on. For eps > 1 the Hessian is unbounded on
/// the coordinate planes (exponent 2/eps < 2); it stays finite through the floor.
///
/// All member functions after init() are noexcept and allocation-free.

#include <Eigen/Core>

#include <sqam/status.hpp>

namespace sqam {

using Vec2 = Eigen::Matrix<double, 2, 1>;
using Vec3 = Eigen::Matrix<double, 3, 1>;
using Mat2 = Eigen::Matrix<double, 2, 2>;
using Mat3 = Eigen::Matrix<double, 3, 3>;

constexpr double kEpsMin = 0.1;   ///< smallest supported shape exponent [-]
constexpr double kEpsMax = 2.0;   ///< largest supported shape exponent [-] (convexity limit)
constexpr double kAxisFloor = 1e-100;  ///< floor on |x_k|/a_k inside the log-space kernels

/// Rigid pose in the plane: x_world = R * x_local + t.
struct Pose2 {
  Mat2 R = Mat2::Identity();  ///< rotation local -> world
  Vec2 t = Vec2::Zero();      ///< origin of the local frame in world [m]
};

/// Rigid pose in space: x_world = R * x_local + t.
struct Pose3 {
  Mat3 R = Mat3::Identity();  ///< rotation local -> world
  Vec3 t = Vec3::Zero();      ///< origin of the local frame in world [m]
};

/// Validate a pose: finite, R orthonormal with det +1 (to 1e-9).
ValidationError validate_pose(const Pose2& pose) noexcept;
ValidationError validate_pose(const Pose3& pose) noexcept;

/// Result of evaluating an SQ at a point (local or world frame, as produced).
template <int D>
struct SQEval {
  using Vec = Eigen::Matrix<double, D, 1>;
  using Mat = Eigen::Matrix<double, D, D>;
  double h = 0.0;              ///< ln G = ln(F + 1)  [-], always finite
  double G = 1.0;              ///< F + 1 [-]
  double F = 0.0;              ///< inside-outside function (eq. 3) [-]
  Vec grad_h = Vec::Zero();    ///< dh/dx [1/m]   (order >= 1)
  Mat hess_h = Mat::Zero();    ///< d2h/dx2 [1/m^2] (order >= 2)

  /// dF/dx = G dh/dx  [1/m]
  Vec grad_F() const noexcept { return G * grad_h; }
  /// d2F/dx2 = G (d2h/dx2 + dh dh^T)  [1/m^2]
  Mat hess_F() const noexcept { return G * (hess_h + grad_h * grad_h.transpose()); }
  /// dG/dx = dF/dx
  Vec grad_G() const noexcept { return grad_F(); }
  Mat hess_G() const noexcept { return hess_F(); }
};
using SQEval2 = SQEval<2>;
using SQEval3 = SQEval<3>;

/// 2D superquadric |x/a1|^(2/eps) + |y/a2|^(2/eps) = 1 (top view of a 3D SQ, eps = eps2).
class Superquadric2 {
 public:
  static constexpr int Dim = 2;
  using Vec = Vec2;
  using Mat = Mat2;
  using Pose = Pose2;
  using Eval = SQEval2;
  using Gamma = Eigen::Matrix<double, 1, 1>;

  /// Set the shape. Returns the first invalid field (a[0], a[1], eps) if any; on error the
  /// object keeps its previous (valid) shape.
  ValidationError init(const Vec2& a, double eps) noexcept;

  const Vec2& a() const noexcept { return a_; }
  double eps() const noexcept { return eps_; }
  /// Exponent of the gauge: N(x) = G(x)^(gauge_exponent) is homogeneous of degree 1.
  double gauge_exponent() const noexcept { return 0.5 * eps_; }
  double max_semi_axis() const noexcept { return a_.maxCoeff(); }

  /// Evaluate at a point in the SQ's own frame. order 0: h, G, F; 1: + grad_h; 2: + hess_h.
  void eval(const Vec2& x, SQEval2& out, int order = 2) const noexcept;
  /// Evaluate at a world point for a posed SQ; derivatives are with respect to the world point.
  void eval_world(const Pose2& pose, const Vec2& x_world, SQEval2& out, int order = 2) const noexcept;

  /// Surface point of eq. 4 (2D): [a1 cos^eps g, a2 sin^eps g] with signed powers.
  Vec2 surface(double gamma) const noexcept;
  /// d p / d gamma (finite everywhere: |cos| and |sin| are floored at 1e-300).
  Vec2 surface_derivative(double gamma) const noexcept;
  /// Smooth radial surface point along a (nonzero) direction d: d * G(d)^(-eps/2).
  Vec2 surface_radial(const Vec2& d) const noexcept;
  /// Parameter gamma of a surface point (inverse of surface()).
  double gamma_of(const Vec2& p) const noexcept;
  /// Unit outward normal at (or, by homogeneity, along the ray of) a point, local frame.
  Vec2 normal(const Vec2& x) const noexcept;
  /// Support function max over the SQ of v . x (local frame, any v; 0 for v = 0) and, if
  /// `point` is given, a maximizer on the surface. Closed form: the dual norm of the gauge,
  /// an l_q norm of (a1 v1, a2 v2) with q = 2 / (2 - eps) (q = inf at eps = 2: the vertices).
  double support(const Vec2& v, Vec2* point = nullptr) const noexcept;

 private:
  Vec2 a_{1.0, 1.0};
  Vec2 inv_a_{1.0, 1.0};
  double eps_ = 1.0;
  double p_ = 2.0;  // 2 / eps
  int n_ = 2;       // p_ if it is an integer, else 0 (power path by repeated squaring)
  double u_lo_ = 0.0, u_hi_ = 0.0;  // power path range of max_k u_k
};

/// 3D superquadric of eq. 3 with semi-axes a1, a2, a3 and exponents eps1 (latitude, z) and
/// eps2 (longitude, x-y).
class Superquadric3 {
 public:
  static constexpr int Dim = 3;
  using Vec = Vec3;
  using Mat = Mat3;
  using Pose = Pose3;
  using Eval = SQEval3;
  using Gamma = Vec2;

  /// Set the shape. Returns the first invalid field (a[0..2], eps1, eps2) if any; on error the
  /// object keeps its previous (valid) shape.
  ValidationError init(const Vec3& a, double eps1, double eps2) noexcept;

  const Vec3& a() const noexcept { return a_; }
  double eps1() const noexcept { return eps1_; }
  double eps2() const noexcept { return eps2_; }
  double gauge_exponent() const noexcept { return 0.5 * eps1_; }
  double max_semi_axis() const noexcept { return a_.maxCoeff(); }

  void eval(const Vec3& x, SQEval3& out, int order = 2) const noexcept;
  void eval_world(const Pose3& pose, const Vec3& x_world, SQEval3& out, int order = 2) const noexcept;

  /// Surface point of eq. 4 with the a2 erratum:
  /// [a1 c1^e1 c2^e2, a2 c1^e1 s2^e2, a3 s1^e1], gamma = (g1 in [-pi/2, pi/2], g2 in [-pi, pi]).
  Vec3 surface(const Vec2& gamma) const noexcept;
  /// 3x2 Jacobian d p / d gamma.
  Eigen::Matrix<double, 3, 2> surface_derivative(const Vec2& gamma) const noexcept;
  /// Smooth radial surface point along a (nonzero) direction: d * G(d)^(-eps1/2).
  Vec3 surface_radial(const Vec3& d) const noexcept;
  /// (g1, g2) of a surface point (inverse of surface()).
  Vec2 gamma_of(const Vec3& p) const noexcept;
  Vec3 normal(const Vec3& x) const noexcept;
  /// Support function max over the SQ of v . x and (optionally) a maximizer on the surface.
  /// The gauge is a nested l_p norm (inner p2 = 2/eps2 over x-y, outer p1 = 2/eps1), so the
  /// support function is the nested l_q norm of a o v with q_k = 2 / (2 - eps_k).
  double support(const Vec3& v, Vec3* point = nullptr) const noexcept;

 private:
  Vec3 a_{1.0, 1.0, 1.0};
  Vec3 inv_a_{1.0, 1.0, 1.0};
  double eps1_ = 1.0, eps2_ = 1.0;
  double p1_ = 2.0, p2_ = 2.0, ratio_ = 1.0;  // 2/eps1, 2/eps2, eps2/eps1
  int n1_ = 2, n2_ = 2, nr_ = 1;  // p1_, p2_, ratio_ if integers, else 0
  bool power_path_ = true;        // the power path is cheaper than the log path for this shape
  double u_lo_ = 0.0, u_lo_xy_ = 0.0, u_hi_ = 0.0;  // power path range (max u_k, max(u1, u2))
};

/// Validate shape parameters without constructing (used by loaders).
ValidationError validate_superquadric(const Vec2& a, double eps) noexcept;
ValidationError validate_superquadric(const Vec3& a, double eps1, double eps2) noexcept;

/// True iff every entry is finite.
template <class Derived>
inline bool all_finite(const Eigen::MatrixBase<Derived>& m) noexcept {
  return ((m - m).array() == (m - m).array()).all();
}

}  // namespace sqam
