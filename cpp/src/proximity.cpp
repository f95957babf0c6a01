// Proximity between posed superquadrics: critical proxy (min h_B over A's surface, used by the
// collision HOCBF of eq. 13-14 and 21) and closest points. See proximity.hpp for the method.
#include <sqam/proximity.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>

namespace sqam {
namespace {

// Gradient norm (times the local radius) below which a stationary point is accepted [-].
// A Newton decrement that vanishes while the gradient does not marks a kink of the radial map
// (an SQ vertex for eps > 1); below this the gradient is rounding noise of the chain rule.
constexpr double kGradientTolerance = 1e-6;

template <class SQ>
struct Types {
  static constexpr int D = SQ::Dim;
  static constexpr int T = D - 1;  // tangent dimension per body
  using Vec = Eigen::Matrix<double, D, 1>;
  using Mat = Eigen::Matrix<double, D, D>;
  using Basis = Eigen::Matrix<double, D, T>;
  using TVec = Eigen::Matrix<double, T, 1>;
  using TMat = Eigen::Matrix<double, T, T>;
};

/// A boundary point r = d / N(d) with the derivatives of the radial map at d = r.
template <class SQ>
struct RadialPoint {
  using Ty = Types<SQ>;
  typename Ty::Vec r;        // surface point, local frame
  typename Ty::Vec grad_n;   // grad N at r (N(r) = 1)
  typename Ty::Mat hess_n;   // hess N at r
  typename Ty::Mat jac;      // dr/dd at d = r:  I - r grad_n^T
  typename Ty::Basis basis;  // orthonormal tangent basis of the direction sphere at r
  typename SQ::Eval ev;      // h-level evaluation at r (grad_h, hess_h at r)
};

template <int D>
Eigen::Matrix<double, D, D - 1> tangent_basis(const Eigen::Matrix<double, D, 1>& r) noexcept;

template <>
Eigen::Matrix<double, 2, 1> tangent_basis<2>(const Vec2& r) noexcept {
  const Vec2 u = r.normalized();
  return Vec2(-u[1], u[0]);
}
template <>
Eigen::Matrix<double, 3, 2> tangent_basis<3>(const Vec3& r) noexcept {
  const Vec3 u = r.normalized();
  int k = 0;
  if (std::fabs(u[1]) < std::fabs(u[k])) k = 1;
  if (std::fabs(u[2]) < std::fabs(u[k])) k = 2;
  const Vec3 b1 = u.cross(Vec3::Unit(k)).normalized();
  Eigen::Matrix<double, 3, 2> B;
  B.col(0) = b1;
  B.col(1) = u.cross(b1);
  return B;
}

/// Surface point along direction d (any positive scale), order 0 only.
template <class SQ>
typename Types<SQ>::Vec radial(const SQ& sq, const typename Types<SQ>::Vec& d) noexcept {
  typename SQ::Eval ev;
  sq.eval(d, ev, 0);
  return d * std::exp(-sq.gauge_exponent() * ev.h);
}

/// Fill the radial point along d with all derivatives (one order-2 kernel call, rescaled by
/// homogeneity: h(l x) = h(x) + (2/eps) ln l, so grad_h(r) = grad_h(d)/l, hess_h(r) = hess_h(d)/l^2).
template <class SQ>
void radial_point(const SQ& sq, const typename Types<SQ>::Vec& d, RadialPoint<SQ>& rp) noexcept {
  using Ty = Types<SQ>;
  const double c = sq.gauge_exponent();
  sq.eval(d, rp.ev, 2);
  const double lambda = std::exp(-c * rp.ev.h);
  rp.r = lambda * d;
  rp.ev.grad_h /= lambda;
  rp.ev.hess_h /= (lambda * lambda);
  rp.ev.h = 0.0;
  rp.ev.G = 1.0;
  rp.ev.F = 0.0;
  rp.grad_n = c * rp.ev.grad_h;
  rp.hess_n = c * (rp.ev.hess_h + c * rp.ev.grad_h * rp.ev.grad_h.transpose());
  rp.jac = Ty::Mat::Identity() - rp.r * rp.grad_n.transpose();
  rp.basis = tangent_basis<Ty::D>(rp.r);
}

/// sum_k w_k d2 r_k / dd dd at d = r (N(r) = 1).
template <class SQ>
typename Types<SQ>::Mat radial_curvature(const RadialPoint<SQ>& rp, const typename Types<SQ>::Vec& w) noexcept {
  const double wr = w.dot(rp.r);
  return -(w * rp.grad_n.transpose() + rp.grad_n * w.transpose()) - wr * rp.hess_n +
         2.0 * wr * rp.grad_n * rp.grad_n.transpose();
}

/// Solve (H + mu I) s = -g with the smallest mu >= 0 that makes H + mu I positive definite.
template <int n>
Eigen::Matrix<double, n, 1> newton_step(const Eigen::Matrix<double, n, n>& H, const Eigen::Matrix<double, n, 1>& g,
                                        double& decrement) noexcept {
  using M = Eigen::Matrix<double, n, n>;
  const double scale = std::max(H.diagonal().cwiseAbs().maxCoeff(), 1e-300);
  double mu = 0.0;
  for (int k = 0; k < 60; ++k) {
    const M Hm = H + mu * M::Identity();
    Eigen::LLT<M> llt(Hm);
    if (llt.info() == Eigen::Success) {
      const double dmin = (llt.matrixL().toDenseMatrix().diagonal().array().square()).minCoeff();
      if (dmin > 1e-14 * scale) {
        const Eigen::Matrix<double, n, 1> s = -llt.solve(g);
        decrement = -g.dot(s);
        return s;
      }
    }
    mu = (mu == 0.0) ? 1e-10 * scale : mu * 10.0;
  }
  decrement = g.squaredNorm() / scale;
  return -g / scale;
}

template <class SQ>
bool finite_pose(const typename SQ::Pose& p) noexcept {
  return all_finite(p.R) && all_finite(p.t);
}

// ----------------------------------------------------------------------------- critical proxy
template <class SQ>
struct ProxyContext {
  using Ty = Types<SQ>;
  const SQ& a;
  const SQ& b;
  typename Ty::Mat M;  // A local -> B local rotation
  typename Ty::Vec o;  // A's centre in B's frame
  double hb(const typename Ty::Vec& r_local_a) const noexcept {
    typename SQ::Eval e;
    b.eval(M * r_local_a + o, e, 0);
    return e.h;
  }
  /// Global optimality for convex A: at the minimizer of h_B over A, A's outward normal is
  /// anti-parallel to grad h_B (KKT of the solid problem). Stationary points of the surface
  /// problem on A's far side have them parallel instead.
  bool certified(const RadialPoint<SQ>& rp) const noexcept {
    typename SQ::Eval e;
    b.eval(M * rp.r + o, e, 1);
    const typename Ty::Vec n = M * rp.ev.grad_h;
    const double nn = n.norm() * e.grad_h.norm();
    return nn > 0.0 && n.dot(e.grad_h) <= -(1.0 - 1e-6) * nn;
  }
};

template <class SQ>
struct ProxySolve {
  RadialPoint<SQ> rp;
  double psi = 0.0;
  double dec = 0.0;
  int iterations = 0;
  Status status = Status::IterationLimit;
};

/// Newton on the direction sphere of A for psi = h_B(M r_A(d) + o), from direction d.
template <class SQ>
void proxy_newton(const ProxyContext<SQ>& cx, const typename Types<SQ>::Vec& d0, int max_iterations,
                  const ProximitySettings& st, ProxySolve<SQ>& out) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  constexpr int T = Ty::T;
  using TVec = typename Ty::TVec;
  using TMat = typename Ty::TMat;
  RadialPoint<SQ>& rp = out.rp;
  typename SQ::Eval eb;
  radial_point(cx.a, d0, rp);
  out.status = Status::IterationLimit;
  int it = 0;
  for (;; ++it) {
    cx.b.eval(cx.M * rp.r + cx.o, eb, 2);
    out.psi = eb.h;
    const double psi = out.psi;
    const Eigen::Matrix<double, Ty::D, T> K = cx.M * rp.jac * rp.basis;
    const TVec g = K.transpose() * eb.grad_h;
    const Vec w = cx.M.transpose() * eb.grad_h;
    const TMat H = K.transpose() * eb.hess_h * K + rp.basis.transpose() * radial_curvature(rp, w) * rp.basis;
    const TVec s = newton_step<T>(H, g, out.dec);
    const double rn = rp.r.norm();
    const bool flat = 0.5 * out.dec <= st.tolerance * (1.0 + std::fabs(psi));
    const bool small_gradient = g.norm() * rn <= kGradientTolerance * (1.0 + std::fabs(psi));
    if (flat && small_gradient) {
      out.status = Status::Solved;
      break;
    }
    if (it >= max_iterations) break;
    Vec d_new;
    auto try_step = [&](TVec step) {
      const double sn = step.norm();
      if (sn > 0.5 * rn) step *= 0.5 * rn / sn;
      const double slope = g.dot(step);
      double alpha = 1.0;
      for (int ls = 0; ls < st.max_line_search; ++ls, alpha *= 0.5) {
        d_new = rp.r + alpha * (rp.basis * step);
        if (cx.hb(radial(cx.a, d_new)) <= psi + 1e-4 * alpha * slope) return true;
      }
      return false;
    };
    // A vanishing Newton step with a non-vanishing gradient means a point where the radial
    // map is not twice differentiable (an SQ vertex for eps > 1): probe along -g instead.
    bool accepted = !flat && try_step(s);
    if (!accepted && !small_gradient) accepted = try_step(TVec(-g * (0.01 * rn / g.norm())));
    if (!accepted) {  // no descent at machine precision: optimal to rounding (or a kink minimum)
      out.status = Status::Solved;
      break;
    }
    radial_point(cx.a, d_new, rp);
  }
  out.iterations = it;
}

template <class SQ>
CriticalProxyResult<SQ::Dim> critical_proxy_impl(const SQ& a, const typename SQ::Pose& pa, const SQ& b,
                                                 const typename SQ::Pose& pb,
                                                 const typename Types<SQ>::Vec* warm,
                                                 const ProximitySettings& st) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  constexpr int D = Ty::D;

  CriticalProxyResult<SQ::Dim> res;
  res.gamma.setZero();
  if (!finite_pose<SQ>(pa) || !finite_pose<SQ>(pb) || (warm && !all_finite(*warm))) {
    res.status = Status::InvalidInput;
    res.error = Error::NonFiniteInput;
    return res;
  }
  const ProxyContext<SQ> cx{a, b, pb.R.transpose() * pa.R, pb.R.transpose() * (pa.t - pb.t)};

  ProxySolve<SQ> sol;
  if (warm && warm->squaredNorm() > 0.0) {
    proxy_newton(cx, *warm, st.max_iterations, st, sol);
  } else {
    // Cold start: score the direction to B's centre, the +-axes and the diagonals (nudged off
    // the coordinate planes: for eps > 1 the surface has vertices and edges there, where the
    // radial map is not twice differentiable) and run Newton from the two best seeds.
    constexpr int kSeeds = 1 + 2 * D + (1 << D);
    Vec seeds[kSeeds];
    double score[kSeeds];
    Vec towards = cx.M.transpose() * (-cx.o);
    if (towards.squaredNorm() == 0.0) towards = Vec::Unit(0);
    seeds[0] = towards;
    for (int k = 0; k < 2 * D; ++k) {
      Vec e = Vec::Constant(0.05);
      e[k / 2] = (k % 2 == 0) ? 1.0 : -1.0;
      seeds[1 + k] = e.cwiseProduct(a.a());
    }
    for (int k = 0; k < (1 << D); ++k) {
      Vec e;
      for (int j = 0; j < D; ++j) e[j] = ((k >> j) & 1) ? a.a()[j] : -a.a()[j];
      seeds[1 + 2 * D + k] = e;
    }
    // Newton from the seeds in order of score until the answer is certified globally optimal
    // (for eps <= 1 the first run virtually always is).
    for (int k = 0; k < kSeeds; ++k) score[k] = cx.hb(radial(a, seeds[k]));
    typename SQ::Eval ec;
    a.eval(-(cx.M.transpose() * cx.o), ec, 0);
    const bool centre_b_in_a = ec.F < 0.0;
    // With B's centre inside A the surface problem is multimodal and has no certificate:
    // then every seed is run and the best kept.
    const int max_starts = centre_b_in_a ? kSeeds : 4;
    bool used[kSeeds] = {};
    int total = 0;
    bool have = false;
    for (int start = 0; start < max_starts; ++start) {
      int k0 = -1;
      for (int k = 0; k < kSeeds; ++k) {
        if (used[k]) continue;
        if (k0 < 0 || score[k] < score[k0]) k0 = k;
      }
      used[k0] = true;
      ProxySolve<SQ> trial;
      proxy_newton(cx, seeds[k0], st.max_iterations, st, trial);
      total += trial.iterations;
      if (!have || trial.psi < sol.psi) {
        sol = trial;
        have = true;
      }
      if (!centre_b_in_a && cx.certified(trial.rp)) break;
    }
    sol.iterations = total;
  }

  const RadialPoint<SQ>& rp = sol.rp;
  res.status = sol.status;
  res.iterations = sol.iterations;
  res.decrement = sol.dec;
  res.h = sol.psi;
  res.point_local = rp.r;
  res.point = pa.R * rp.r + pa.t;
  res.point_in_b = cx.M * rp.r + cx.o;
  if constexpr (SQ::Dim == 2) {
    res.gamma[0] = a.gamma_of(rp.r);
  } else {
    res.gamma = a.gamma_of(rp.r);
  }
  return res;
}

// ----------------------------------------------------------------------------- closest points
template <class SQ>
struct DistanceSolve {
  using Ty = Types<SQ>;
  typename Ty::Vec ra, rb;  // local surface points
  double dist = 0.0;
  bool converged = false;
  int iterations = 0;
};

template <class SQ>
DistanceSolve<SQ> distance_newton(const SQ& a, const typename SQ::Pose& pa, const SQ& b,
                                  const typename SQ::Pose& pb, const typename Types<SQ>::Vec& da,
                                  const typename Types<SQ>::Vec& db, const ProximitySettings& st) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  constexpr int T = Ty::T;
  constexpr int N = 2 * T;
  using NVec = Eigen::Matrix<double, N, 1>;
  using NMat = Eigen::Matrix<double, N, N>;

  DistanceSolve<SQ> out;
  RadialPoint<SQ> A, B;
  radial_point(a, da, A);
  radial_point(b, db, B);
  const double L = std::max(a.max_semi_axis(), b.max_semi_axis());
  auto gap = [&](const Vec& ra, const Vec& rb) { return (pa.R * ra + pa.t) - (pb.R * rb + pb.t); };

  int it = 0;
  for (;; ++it) {
    const Vec delta = gap(A.r, B.r);
    const double f = 0.5 * delta.squaredNorm();
    const Eigen::Matrix<double, Ty::D, T> KA = pa.R * A.jac * A.basis;
    const Eigen::Matrix<double, Ty::D, T> KB = pb.R * B.jac * B.basis;
    NVec g;
    g.template head<T>() = KA.transpose() * delta;
    g.template tail<T>() = -KB.transpose() * delta;
    NMat H;
    H.template topLeftCorner<T, T>() =
        KA.transpose() * KA + A.basis.transpose() * radial_curvature(A, Vec(pa.R.transpose() * delta)) * A.basis;
    H.template bottomRightCorner<T, T>() =
        KB.transpose() * KB + B.basis.transpose() * radial_curvature(B, Vec(-(pb.R.transpose() * delta))) * B.basis;
    H.template topRightCorner<T, T>() = -KA.transpose() * KB;
    H.template bottomLeftCorner<T, T>() = -KB.transpose() * KA;
    double dec = 0.0;
    NVec s = newton_step<N>(H, g, dec);
    const double dnow = std::sqrt(2.0 * f);
    const double fscale = L * std::max(dnow, 1e-6 * L);
    const double rscale = std::max(A.r.norm(), B.r.norm());
    const bool flat = 0.5 * dec <= st.tolerance * fscale;
    const bool small_gradient = g.norm() * rscale <= kGradientTolerance * fscale;
    if (flat && small_gradient) {
      out.converged = true;
      break;
    }
    if (it >= st.max_iterations) break;
    Vec na, nb;
    auto try_step = [&](NVec step) {
      // Keep each body's step within half its current radius.
      const double sa = step.template head<T>().norm(), sb = step.template tail<T>().norm();
      const double lim = std::min(sa > 0 ? 0.5 * A.r.norm() / sa : 1e300, sb > 0 ? 0.5 * B.r.norm() / sb : 1e300);
      if (lim < 1.0) step *= lim;
      const double slope = g.dot(step);
      double alpha = 1.0;
      for (int ls = 0; ls < st.max_line_search; ++ls, alpha *= 0.5) {
        na = A.r + alpha * (A.basis * step.template head<T>());
        nb = B.r + alpha * (B.basis * step.template tail<T>());
        if (0.5 * gap(radial(a, na), radial(b, nb)).squaredNorm() <= f + 1e-4 * alpha * slope) return true;
      }
      return false;
    };
    bool accepted = !flat && try_step(s);
    if (!accepted && !small_gradient) accepted = try_step(NVec(-g * (0.01 * rscale / g.norm())));
    if (!accepted) {
      out.converged = true;  // stationary to rounding (or a kink minimum)
      break;
    }
    radial_point(a, na, A);
    radial_point(b, nb, B);
  }
  out.ra = A.r;
  out.rb = B.r;
  out.dist = gap(A.r, B.r).norm();
  out.iterations = it;
  return out;
}

template <class SQ>
ClosestPointsResult<SQ::Dim> closest_points_impl(const SQ& a, const typename SQ::Pose& pa, const SQ& b,
                                                 const typename SQ::Pose& pb,
                                                 const ProximityWarmStart<SQ::Dim>* warm,
                                                 const ProximitySettings& st) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  ClosestPointsResult<SQ::Dim> res;
  if (!finite_pose<SQ>(pa) || !finite_pose<SQ>(pb) ||
      (warm && warm->valid && (!all_finite(warm->dir_a) || !all_finite(warm->dir_b)))) {
    res.status = Status::InvalidInput;
    res.error = Error::NonFiniteInput;
    return res;
  }
  const double L = std::max(a.max_semi_axis(), b.max_semi_axis());
  Vec da, db;
  if (warm && warm->valid && warm->dir_a.squaredNorm() > 0 && warm->dir_b.squaredNorm() > 0) {
    da = warm->dir_a;
    db = warm->dir_b;
  } else {
    const Vec c = pb.t - pa.t;
    da = pa.R.transpose() * c;
    db = -(pb.R.transpose() * c);
    if (da.squaredNorm() == 0.0) {
      da = Vec::Unit(0);
      db = pb.R.transpose() * (-(pa.R * da));
    }
  }

  auto certify = [&](const DistanceSolve<SQ>& ds, Vec& normal) {
    const Vec xa = pa.R * ds.ra + pa.t, xb = pb.R * ds.rb + pb.t;
    const Vec u = xb - xa;
    const double n = u.norm();
    if (!(n > 1e-12 * L)) return false;
    normal = u / n;
    const Vec na = (pa.R * a.normal(ds.ra));
    const Vec nb = (pb.R * b.normal(ds.rb));
    return na.dot(normal) >= 1.0 - 1e-6 && nb.dot(-normal) >= 1.0 - 1e-6;
  };
  auto fill = [&](const DistanceSolve<SQ>& ds) {
    res.point_a = pa.R * ds.ra + pa.t;
    res.point_b = pb.R * ds.rb + pb.t;
    res.warm.dir_a = ds.ra;
    res.warm.dir_b = ds.rb;
    res.warm.valid = true;
  };

  DistanceSolve<SQ> ds = distance_newton(a, pa, b, pb, da, db, st);
  res.iterations = ds.iterations;
  Vec normal;
  if (ds.converged && certify(ds, normal)) {
    fill(ds);
    res.status = Status::Solved;
    res.distance = ds.dist;
    res.normal = normal;
    return res;
  }

  // Classify with the two critical proxies (A's surface in B, B's surface in A).
  const CriticalProxyResult<SQ::Dim> cab = critical_proxy_impl(a, pa, b, pb, static_cast<const Vec*>(nullptr), st);
  const CriticalProxyResult<SQ::Dim> cba = critical_proxy_impl(b, pb, a, pa, static_cast<const Vec*>(nullptr), st);
  res.iterations += cab.iterations + cba.iterations;
  // A centre inside the other body is an interior point of both: overlap (this also covers one
  // body wholly inside the other, where no surface point of either lies inside the other).
  auto inside = [](const SQ& body, const typename SQ::Pose& pose, const Vec& x) {
    typename SQ::Eval e;
    body.eval_world(pose, x, e, 0);
    return e.F < 0.0;
  };
  const bool centre_overlap = inside(a, pa, pb.t) || inside(b, pb, pa.t);
  if (cab.h < 0.0 || cba.h < 0.0 || centre_overlap) {
    // Radial depth of x in `body`: distance from x to body's surface along the ray from its centre.
    auto depth = [](const SQ& body, const typename SQ::Pose& pose, const Vec& x) {
      const Vec d = pose.R.transpose() * (x - pose.t);
      const double dn = d.norm();
      if (!(dn > 0.0)) return body.a().minCoeff();
      return std::max(0.0, body.surface_radial(d).norm() - dn);
    };
    const double pen = std::max(std::max(depth(b, pb, cab.point), depth(a, pa, cba.point)),
                                centre_overlap ? std::max(inside(a, pa, pb.t) ? depth(a, pa, pb.t) : 0.0,
                                                          inside(b, pb, pa.t) ? depth(b, pb, pa.t) : 0.0)
                                               : 0.0);
    res.status = Status::Intersecting;
    res.penetration = pen;
    res.distance = -pen;
    res.point_a = cab.point;
    res.point_b = cba.point;
    typename SQ::Eval e;
    b.eval_world(pb, cab.point, e, 1);
    res.normal = (e.grad_h.squaredNorm() > 0) ? Vec(-e.grad_h.normalized()) : Vec::Zero();
    res.warm.dir_a = cab.point_local;
    res.warm.dir_b = cba.point_local;
    res.warm.valid = true;
    return res;
  }

  // Disjoint (or touching) but the first solve did not certify: restart from the proxies.
  DistanceSolve<SQ> ds2 = distance_newton(a, pa, b, pb, cab.point_local, cba.point_local, st);
  res.iterations += ds2.iterations;
  const DistanceSolve<SQ>& best = (ds2.dist < ds.dist || !ds.converged) ? ds2 : ds;
  fill(best);
  res.distance = best.dist;
  if (certify(best, normal)) {
    res.normal = normal;
    res.status = best.converged ? Status::Solved : Status::IterationLimit;
  } else if (best.dist <= 1e-9 * L) {  // touching: normals undefined, distance ~ 0
    res.normal = pa.R * a.normal(best.ra);
    res.status = Status::Solved;
  } else {
    res.normal = (res.point_b - res.point_a).normalized();
    res.status = Status::IterationLimit;
  }
  return res;
}

}  // namespace

ClosestPoints2 closest_points(const Superquadric2& a, const Pose2& pa, const Superquadric2& b, const Pose2& pb,
                              const ProximityWarmStart<2>* warm, const ProximitySettings& st) noexcept {
  return closest_points_impl(a, pa, b, pb, warm, st);
}
ClosestPoints3 closest_points(const Superquadric3& a, const Pose3& pa, const Superquadric3& b, const Pose3& pb,
                              const ProximityWarmStart<3>* warm, const ProximitySettings& st) noexcept {
  return closest_points_impl(a, pa, b, pb, warm, st);
}
CriticalProxy2 critical_proxy(const Superquadric2& a, const Pose2& pa, const Superquadric2& b, const Pose2& pb,
                              const Vec2* warm, const ProximitySettings& st) noexcept {
  return critical_proxy_impl(a, pa, b, pb, warm, st);
}
CriticalProxy3 critical_proxy(const Superquadric3& a, const Pose3& pa, const Superquadric3& b, const Pose3& pb,
                              const Vec3* warm, const ProximitySettings& st) noexcept {
  return critical_proxy_impl(a, pa, b, pb, warm, st);
}

}  // namespace sqam
