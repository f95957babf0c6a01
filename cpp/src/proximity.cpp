// Proximity between posed superquadrics: critical proxy (min h_B over A's surface, used by the
// collision HOCBF of eq. 13-14 and 21) and closest points. See proximity.hpp for the method.
#include <sqam/proximity.hpp>
#include <sqam/detail/noinline.hpp>
#include <sqam/detail/float_compare.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>

namespace sqam {
namespace {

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

/// Cholesky factor of a small symmetric matrix (n <= 4: the tangent Hessians), written out
/// because Eigen's generic LLT loop dominated a warm closest-point update (25 % of its time).
/// Returns false unless every pivot is positive; min_pivot receives the smallest L(j, j)^2.
template <int n>
struct SmallCholesky {
  Eigen::Matrix<double, n, n> L;
  Eigen::Matrix<double, n, 1> inv_diag;  // 1 / L(j, j)
  bool factor(const Eigen::Matrix<double, n, n>& A, double& min_pivot) noexcept {
    min_pivot = std::numeric_limits<double>::infinity();
    for (int j = 0; j < n; ++j) {
      double d = A(j, j);
      for (int k = 0; k < j; ++k) d -= L(j, k) * L(j, k);
      if (!(d > 0.0)) return false;  // also rejects NaN
      min_pivot = std::min(min_pivot, d);
      const double ljj = std::sqrt(d), inv = 1.0 / ljj;
      L(j, j) = ljj;
      inv_diag[j] = inv;
      for (int i = j + 1; i < n; ++i) {
        double v = A(i, j);
        for (int k = 0; k < j; ++k) v -= L(i, k) * L(j, k);
        L(i, j) = v * inv;
      }
    }
    return true;
  }
  /// x = A^-1 b
  Eigen::Matrix<double, n, 1> solve(const Eigen::Matrix<double, n, 1>& b) const noexcept {
    Eigen::Matrix<double, n, 1> y;
    for (int i = 0; i < n; ++i) {
      double v = b[i];
      for (int k = 0; k < i; ++k) v -= L(i, k) * y[k];
      y[i] = v * inv_diag[i];
    }
    for (int i = n - 1; i >= 0; --i) {
      double v = y[i];
      for (int k = i + 1; k < n; ++k) v -= L(k, i) * y[k];
      y[i] = v * inv_diag[i];
    }
    return y;
  }
};

/// Solve (H + mu I) s = -g with the smallest mu >= 0 that makes H + mu I positive definite;
/// `shift` (optional) receives that mu.
template <int n>
Eigen::Matrix<double, n, 1> newton_step(const Eigen::Matrix<double, n, n>& H, const Eigen::Matrix<double, n, 1>& g,
                                        double& decrement, double* shift = nullptr) noexcept {
  using M = Eigen::Matrix<double, n, n>;
  const double scale = std::max(H.diagonal().cwiseAbs().maxCoeff(), 1e-300);
  double mu = 0.0;
  SmallCholesky<n> llt;
  for (int k = 0; k < 60; ++k) {
    const M Hm = H + mu * M::Identity();
    double dmin = 0.0;
    if (llt.factor(Hm, dmin)) {
      if (dmin > 1e-14 * scale) {
        const Eigen::Matrix<double, n, 1> s = -llt.solve(g);
        decrement = -g.dot(s);
        if (shift) *shift = mu;
        return s;
      }
    }
    mu = mu > 0.0 ? mu * 10.0 : 1e-10 * scale;  // mu starts at 0 and only grows
  }
  decrement = g.squaredNorm() / scale;
  if (shift) *shift = scale;
  return -g / scale;
}

/// A step of norm below `cap`: s = -(H + (shift + lambda) I)^-1 g with lambda = |g| / cap, where
/// H + shift I is positive definite (newton_step), so |s| < |g| / lambda = cap. Unlike scaling
/// the Newton step down, this keeps its components along well-curved directions and shortens
/// those along nearly flat ones (a Levenberg-Marquardt / trust-region step): a warm start on
/// the flat side wall of an eps1 = 0.1 disc has a near-singular H along the wall, and the
/// uniformly scaled step left the well-conditioned (round) direction uncorrected.
template <int n>
Eigen::Matrix<double, n, 1> capped_step(const Eigen::Matrix<double, n, n>& H, const Eigen::Matrix<double, n, 1>& g,
                                        double shift, double cap) noexcept {
  using M = Eigen::Matrix<double, n, n>;
  const double gn = g.norm();
  if (!(gn > 0.0) || !(cap > 0.0)) return Eigen::Matrix<double, n, 1>::Zero();
  SmallCholesky<n> llt;
  double dmin = 0.0;
  if (llt.factor(H + (shift + gn / cap) * M::Identity(), dmin)) {
    const Eigen::Matrix<double, n, 1> s = -llt.solve(g);
    if (s.norm() <= cap) return s;
  }
  return g * (-cap / gn);  // not reached for finite input; steepest descent of length cap
}

/// A fixed unit direction off every coordinate plane (and off the diagonals).
template <int D>
Eigen::Matrix<double, D, 1> off_axis() noexcept {
  if constexpr (D == 2) return Vec2(0.6, -0.8);
  else return Vec3(0.48, -0.6, 0.64);
}

/// Below this many Newton iterations a solve is a truncated tracking step (the controller's warm
/// proxy takes 1): no certificate fallback is run for it.
constexpr int kMinFallbackBudget = 4;
/// GJK runs (Dinkelbach steps on the scale of B) of the critical proxy's fallback (proxy_fallback).
constexpr int kScaleSteps = 10;
/// First relative step back from the scale's lower bound when GJK cannot separate A and the scaled B
/// (touching to rounding); x10 per further step back.
constexpr double kScaleBackoff = 1e-7;
/// The critical proxy is Solved when B scaled to the proxy's level (N_B = e^(c h), c = eps1/2)
/// and B scaled to the certified lower bound differ by at most kProxyTolerance *
/// certificate_tolerance * L on B's largest semi-axis: (ln N - ln N_lower) N a_max. Near contact
/// the scale search's closest points certify d(s) > 0 only down to d ~ 1e-9 L at kinked shapes,
/// hence the factor (1e-8 L by default).
constexpr double kProxyTolerance = 10.0;

template <class SQ>
bool finite_pose(const typename SQ::Pose& p) noexcept {
  return all_finite(p.R) && all_finite(p.t);
}

/// Newton steps shorter than this fraction of the radius also try the safeguard steps below.
constexpr double kKinkStep = 1e-2;
/// ... but only while the gradient is not small (relative, see the two uses): a converging
/// Newton iteration also takes short steps, and must not pay for the safeguard searches.
constexpr double kKinkGradient = 1e-4;

/// Acceleration: when the Newton decrement falls by less than this factor per iteration the
/// iteration converges linearly, i.e. the objective is flatter than quadratic along the step.
/// That is the near-flat faces and rims of small-eps shapes: along a face of an eps = 0.1 box
/// the distance varies like t^20, where Newton's step is 1/19 of the way to the minimum (seen:
/// 8-12 iterations per warm update, the decrement falling by 0.3 per iteration). Then a full
/// step accepted by the line search is followed by longer trial steps (x2, x4, ... up to
/// kMaxExpand, within the step cap) as long as they keep decreasing the objective.
constexpr double kLinearRate = 0.05;
constexpr double kMaxExpand = 32.0;

/// Cold-start seed grid of the critical proxy (unit directions, scaled by A's semi-axes by the
/// caller): 2D a ring of 64; 3D a latitude x longitude grid of 8 x 16 (no poles).
constexpr double kPi = 3.14159265358979323846;
constexpr int kSeedRing = 64, kSeedLat = 8, kSeedLon = 16;
template <int D>
struct SeedGrid;
template <>
struct SeedGrid<2> {
  static constexpr int count = kSeedRing;
  static Vec2 direction(int k) noexcept {
    const double th = k * (2.0 * kPi / kSeedRing);
    return {std::cos(th), std::sin(th)};
  }
  /// Neighbours of seed k on the grid; returns their number.
  static int neighbours(int k, int* nb) noexcept {
    nb[0] = (k + kSeedRing - 1) % kSeedRing;
    nb[1] = (k + 1) % kSeedRing;
    return 2;
  }
};
template <>
struct SeedGrid<3> {
  static constexpr int count = kSeedLat * kSeedLon;
  static Vec3 direction(int k) noexcept {
    const int i = k / kSeedLon, j = k % kSeedLon;
    const double lat = -kPi / 2 + kPi * (i + 0.5) / kSeedLat;
    const double lon = j * (2.0 * kPi / kSeedLon);
    return {std::cos(lat) * std::cos(lon), std::cos(lat) * std::sin(lon), std::sin(lat)};
  }
  static int neighbours(int k, int* nb) noexcept {  // 4-neighbourhood, longitude wraps
    const int i = k / kSeedLon, j = k % kSeedLon;
    int n = 0;
    nb[n++] = i * kSeedLon + (j + kSeedLon - 1) % kSeedLon;
    nb[n++] = i * kSeedLon + (j + 1) % kSeedLon;
    if (i > 0) nb[n++] = (i - 1) * kSeedLon + j;
    if (i < kSeedLat - 1) nb[n++] = (i + 1) * kSeedLon + j;
    return n;
  }
};

template <class SQ>
struct ProxyLocal {
  RadialPoint<SQ> rp;
  typename Types<SQ>::Vec grad_b;  // grad h_B at M rp.r + o (B frame), the last evaluation
  double psi = 0.0;
  Status status = Status::IterationLimit;
  int it = 0;
  double dec = 0.0;
};

/// Tangent-plane Newton for min h_B over A's surface, started from direction d. Not inlined: its
/// frame and cold_starts' are never on the stack together (docs/firmware.md "Stack").
template <class SQ>
SQAM_NOINLINE void proxy_local(const SQ& a, const SQ& b, const typename Types<SQ>::Mat& M, const typename Types<SQ>::Vec& o,
                 const typename Types<SQ>::Vec& d0, const ProximitySettings& st, ProxyLocal<SQ>& out) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  constexpr int T = Ty::T;
  using TVec = typename Ty::TVec;
  using TMat = typename Ty::TMat;
  auto hb_of = [&](const Vec& r) {
    typename SQ::Eval e;
    b.eval(M * r + o, e, 0);
    return e.h;
  };
  const Vec d = d0;
  RadialPoint<SQ>& rp = out.rp;
  typename SQ::Eval eb;
  radial_point(a, d, rp);
  double psi = 0.0;
  int it = 0;
  Status status = Status::IterationLimit;
  double dec = 0.0, dec_prev = -1.0;
  for (;; ++it) {
    const Vec y = M * rp.r + o;
    b.eval(y, eb, 2);
    psi = eb.h;
    const Eigen::Matrix<double, Ty::D, T> K = M * rp.jac * rp.basis;
    const TVec g = K.transpose() * eb.grad_h;
    const Vec w = M.transpose() * eb.grad_h;
    const TMat H = K.transpose() * eb.hess_h * K + rp.basis.transpose() * radial_curvature(rp, w) * rp.basis;
    double shift = 0.0;
    TVec s = newton_step<T>(H, g, dec, &shift);
    if (0.5 * dec <= st.tolerance * (1.0 + std::fabs(psi))) {
      status = Status::Solved;
      break;
    }
    if (it >= st.max_iterations) break;
    const double rn = rp.r.norm();
    double sn = s.norm();
    if (sn > 0.5 * rn) {  // keep the step within half the radius
      s = capped_step<T>(H, g, shift, 0.5 * rn);
      sn = s.norm();
    }
    double alpha = 1.0;
    const double slope = g.dot(s);
    bool accepted = false;
    Vec d_new;
    double v_new = 0.0;
    for (int ls = 0; ls < st.max_line_search; ++ls, alpha *= 0.5) {
      d_new = rp.r + alpha * (rp.basis * s);
      const double v = hb_of(radial(a, d_new));
      if (v <= psi + 1e-4 * alpha * slope) {
        accepted = true;
        v_new = v;
        break;
      }
    }
    // alpha >= 1: the full step was accepted (the line search only halves it).
    if (accepted && alpha >= 1.0 && dec_prev > 0.0 && dec > kLinearRate * dec_prev) {
      // Linear convergence (see kLinearRate): try longer steps while they keep decreasing h_B.
      const double al_max = std::min(kMaxExpand, sn > 0.0 ? 0.5 * rn / sn : 1.0);
      for (double al = 2.0; al <= al_max; al *= 2.0) {
        const Vec d2 = rp.r + al * (rp.basis * s);
        const double v2 = hb_of(radial(a, d2));
        if (!(v2 < v_new)) break;
        v_new = v2;
        d_new = d2;
      }
    }
    dec_prev = dec;
    const double gn = g.norm();
    // The crawl test starts at the second iteration: a short first step is what a good warm
    // start gives (tracking), not a stall, and must not pay for the safeguard searches.
    if ((!accepted || (it > 0 && alpha * s.norm() < kKinkStep * rn && gn * rn > kKinkGradient * (1.0 + std::fabs(psi)))) &&
        gn > 0.0) {
      // Newton failed or crawled: near a (near-)vertex of an eps -> 2 shape the curvature of the
      // radial map is unbounded and Newton steps vanish. Try steepest descent too, keep the better.
      const TVec sg = g * (-0.25 * rn / gn);
      const double slope_g = g.dot(sg);
      double al = 1.0;
      for (int ls = 0; ls < st.max_line_search; ++ls, al *= 0.5) {
        const Vec d2 = rp.r + al * (rp.basis * sg);
        const double v2 = hb_of(radial(a, d2));
        if (v2 <= psi + 1e-4 * al * slope_g) {
          if (!accepted || v2 < v_new) {
            accepted = true;
            v_new = v2;
            d_new = d2;
          }
          break;
        }
      }
    }
    if (!accepted) {  // no descent at machine precision: the point is optimal to rounding
      status = Status::Solved;
      break;
    }
    radial_point(a, d_new, rp);
  }

  out.grad_b = eb.grad_h;  // every exit is right after the evaluation at rp.r
  out.psi = psi;
  out.status = status;
  out.it = it;
  out.dec = dec;
}

/// The kN lowest-valued items offered (earlier wins ties); values must not be NaN (+inf is skipped).
template <class V, int kN>
struct BestStarts {
  V item[kN];
  double value[kN];
  int n = 0;
  void offer(const V& e, double v) noexcept {
    if (!(v < std::numeric_limits<double>::infinity())) return;
    int pos = n;
    while (pos > 0 && v < value[pos - 1]) --pos;
    if (pos >= kN) return;
    for (int k = std::min(n, kN - 1); k > pos; --k) {
      value[k] = value[k - 1];
      item[k] = item[k - 1];
    }
    value[pos] = v;
    item[pos] = e;
    n = std::min(n + 1, kN);
  }
};

/// Offer the discrete local minima of vals over the seed grid (one start per basin); item(k) is the
/// start of grid point k (recomputed for the minima only: no array of Grid::count vectors on the stack).
template <class Grid, class V, int kN, class Item>
void offer_grid_minima(const double* vals, const Item& item, BestStarts<V, kN>& best) noexcept {
  for (int k = 0; k < Grid::count; ++k) {
    int nb[4];
    const int n = Grid::neighbours(k, nb);
    bool local_min = true;
    for (int j = 0; j < n; ++j) local_min = local_min && vals[k] <= vals[nb[j]];
    if (local_min && vals[k] < std::numeric_limits<double>::infinity()) best.offer(item(k), vals[k]);  // offer skips +inf
  }
}

/// The gauge N = G^(eps1/2) of sq at x (homogeneous of degree 1; N = 1 on the surface).
template <class SQ>
double gauge(const SQ& sq, const typename Types<SQ>::Vec& x) noexcept {
  typename SQ::Eval ev;
  sq.eval(x, ev, 0);
  return std::exp(sq.gauge_exponent() * ev.h);
}

/// gauge() in its own frame (critical_proxy_impl's stack, docs/firmware.md).
template <class SQ>
SQAM_NOINLINE double gauge_noinline(const SQ& sq, const typename Types<SQ>::Vec& x) noexcept {
  return gauge(sq, x);
}

/// Newton iterations of ray_crossing (each one order-1 kernel call): quadratic convergence once
/// close, and a seed needs only the crossing's neighbourhood (the proxy's Newton polishes it).
constexpr int kRayIterations = 6;

/// First crossing y = c + t w (t > 0) of a ray with the surface of `a` (all in a's frame), by
/// Newton on phi(t) = N(c + t w), which is convex (N is a gauge). `n_c` = N(c). Inside (n_c < 1):
/// from t = (1 + n_c) / N(w) >= the root (the triangle inequality of the gauge), the iterates
/// decrease monotonically to it. Outside: from t = 0 they increase monotonically to the first
/// crossing while phi' < 0; phi' >= 0 above the surface means the ray misses (returns false).
/// After kRayIterations the last iterate is returned (a seed, not an answer).
template <class SQ>
bool ray_crossing(const SQ& a, const typename Types<SQ>::Vec& c, const typename Types<SQ>::Vec& w, double n_c,
                  double& t_out) noexcept {
  const double k = a.gauge_exponent();
  double t = 0.0;
  if (n_c < 1.0) {
    const double n_w = gauge(a, w);
    if (!(n_w > 0.0)) return false;
    t = (1.0 + n_c) / n_w;
  }
  typename SQ::Eval ev;
  for (int it = 0; it < kRayIterations; ++it) {
    const typename Types<SQ>::Vec x = c + t * w;
    a.eval(x, ev, 1);
    const double phi = std::exp(k * ev.h);
    const double dphi = k * phi * ev.grad_h.dot(w);
    if (!(std::fabs(phi - 1.0) > 1e-12)) break;
    if (phi > 1.0 && n_c >= 1.0 && !(dphi < 0.0)) return false;  // outside and not approaching
    if (detail::exactly_equal(dphi, 0.0)) break;  // a zero slope (NaN goes on, as before)
    t -= (phi - 1.0) / dphi;
  }
  t_out = t;
  const typename Types<SQ>::Vec y = c + t * w;
  return all_finite(y) && y.squaredNorm() > 0.0;
}

/// The cold starts of critical_proxy_impl (see the comment there), at most kCriticalProxyColdStarts,
/// written to `starts`; returns their number. Its own frame (the seed grid's values), not the
/// proxy solver's: the two are never on the stack together (docs/firmware.md "Stack").
template <class SQ>
SQAM_NOINLINE int cold_starts(const SQ& a, const SQ& b, const typename Types<SQ>::Mat& M, const typename Types<SQ>::Vec& o,
                              typename Types<SQ>::Vec* starts) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  auto hb_of = [&](const Vec& r) {
    typename SQ::Eval e;
    b.eval(M * r + o, e, 0);
    return e.h;
  };
  using Grid = SeedGrid<Ty::D>;
  constexpr int kProxyStarts = 3, kMaxStarts = kCriticalProxyColdStarts, kRayStarts = kMaxStarts - kProxyStarts;
  static_assert(kRayStarts > 0, "both seed families");
  int n_starts = 0;
  const Vec centre_b = M.transpose() * (-o);  // B's centre in A's frame
  Vec towards = centre_b;
  if (!(towards.squaredNorm() > 0.0)) towards = Vec::Unit(0);  // concentric
  // A-centred family
  BestStarts<Vec, kProxyStarts> fam_a;
  fam_a.offer(towards, hb_of(radial(a, towards)));
  double vals[Grid::count];  // reused by both families (the stack of a real-time step: docs/firmware.md)
  auto dir_a = [&](int k) { return Vec(a.a().cwiseProduct(Grid::direction(k))); };
  for (int k = 0; k < Grid::count; ++k) vals[k] = hb_of(radial(a, dir_a(k)));
  offer_grid_minima<Grid>(vals, dir_a, fam_a);
  // B-centred family (rays from B's centre; a ray that misses A gets +inf)
  BestStarts<Vec, kRayStarts> fam_b;
  const double n_c = gauge(a, centre_b);
  auto ray = [&](int k) { return Vec(M.transpose() * b.a().cwiseProduct(Grid::direction(k))); };
  // The crossing of ray k, recomputed for the grid's minima only (the same iteration, so the
  // same point) rather than kept for every ray.
  auto crossing = [&](int k) {
    double t = 0.0;
    ray_crossing(a, centre_b, ray(k), n_c, t);
    return Vec(centre_b + t * ray(k));
  };
  for (int k = 0; k < Grid::count; ++k) {
    double t = 0.0;
    vals[k] = ray_crossing(a, centre_b, ray(k), n_c, t) ? hb_of(radial(a, Vec(centre_b + t * ray(k))))
                                                        : std::numeric_limits<double>::infinity();
  }
  offer_grid_minima<Grid>(vals, crossing, fam_b);
  for (int k = 0; k < fam_a.n; ++k) starts[n_starts++] = fam_a.item[k];
  for (int k = 0; k < fam_b.n; ++k) {  // skip a ray seed on the ray of an A-centred start
    bool dup = false;
    for (int j = 0; j < fam_a.n; ++j) dup = dup || (fam_b.item[k].normalized() - starts[j].normalized()).norm() < 1e-6;
    if (!dup) starts[n_starts++] = fam_b.item[k];
  }
  return n_starts;
}

// ----------------------------------------------------------------------------- certificates
/// Support-function view of the pair (world frame): for a unit n (from A towards B),
///   phi(n) = min_{y in B} n.y - max_{x in A} n.x = n.(t_B - t_A) - h_A(R_A^T n) - h_B(-R_B^T n)
/// is a lower bound on the distance for every n, equal to it at the optimal normal (convex
/// bodies, disjoint); h_A, h_B are the closed-form support functions (Superquadric*::support).
template <class SQ>
struct PairSupport {
  using Vec = typename Types<SQ>::Vec;
  const SQ& a;
  const typename SQ::Pose& pa;
  const SQ& b;
  const typename SQ::Pose& pb;
  double sb = 1.0;  // B scaled about its centre by sb >= 0 (the critical proxy's fallback)
  double lower_bound(const Vec& n) const noexcept {
    return n.dot(pb.t - pa.t) - a.support(Vec(pa.R.transpose() * n)) - sb * b.support(Vec(-(pb.R.transpose() * n)));
  }
  /// lower_bound along n = R_A ga, A's outward unit normal (local ga) at its surface point ra, with
  /// one support function: a convex body's support along its normal at a boundary point is attained
  /// there, h_A(ga) = ga.ra (Euler: grad N_A(ra).ra = N_A(ra) = 1).
  double lower_bound_normal_a(const Vec& ga, const Vec& ra) const noexcept {
    const Vec n = pa.R * ga;
    return n.dot(pb.t - pa.t) - ga.dot(ra) - sb * b.support(Vec(-(pb.R.transpose() * n)));
  }
  /// lower_bound along n = -R_B gb, minus B's outward unit normal gb at its surface point rb: h_B(gb) = gb.rb.
  double lower_bound_normal_b(const Vec& gb, const Vec& rb) const noexcept {
    const Vec n = -(pb.R * gb);
    return n.dot(pb.t - pa.t) - a.support(Vec(pa.R.transpose() * n)) - sb * gb.dot(rb);
  }
  /// Support points: xa maximizes v.x over A, xb minimizes v.y over B (world frame).
  void points(const Vec& v, Vec& xa, Vec& xb) const noexcept {
    Vec la, lb;
    a.support(Vec(pa.R.transpose() * v), &la);
    b.support(Vec(-(pb.R.transpose() * v)), &lb);
    xa = pa.R * la + pa.t;
    xb = pb.R * (sb * lb) + pb.t;
  }
};

/// GJK on the Minkowski difference C = B - A (Gilbert-Johnson-Keerthi), with the closest point of
/// each simplex found by enumerating its faces. Used as the fallback of closest_points where the
/// Newton iteration cannot converge: at the edges and vertices of eps = 2 shapes (and their
/// near-2 neighbours) the gauge is not differentiable, while GJK needs only support points.
/// Stops when the duality gap |v| - phi(v/|v|) is below `tol` [m].
template <int D>
struct GjkResult {
  using Vec = Eigen::Matrix<double, D, 1>;
  Vec xa = Vec::Zero(), xb = Vec::Zero();  // witnesses (convex combinations of support points)
  double upper = 0.0;                      // |xb - xa| [m]
  double lower = -std::numeric_limits<double>::infinity();  // best support-function bound [m]
  Vec lower_dir = Vec::Zero();                              // the unit n of that bound
  bool intersecting = false;               // the origin is in C (to rounding)
  bool converged = false;
  int iterations = 0;
};

/// Closest point to the origin of the affine hull of a facet (2D: segment z0 z1; 3D: triangle
/// z0 z1 z2, z2 ignored in 2D) and its barycentric weights; false if the facet is degenerate or the
/// point is not inside it (some weight <= 0).
inline bool facet_projection(const Vec2& z0, const Vec2& z1, const Vec2&, Vec2& v, double* lam) noexcept {
  const Vec2 t = z1 - z0;
  const Vec2 n(-t[1], t[0]);
  const double nn = n.squaredNorm();
  if (!(nn > 0.0)) return false;
  v = n * (n.dot(z0) / nn);
  lam[1] = (v - z0).dot(t) / nn;
  lam[0] = (z1 - v).dot(t) / nn;
  return lam[0] > 0.0 && lam[1] > 0.0;
}
inline bool facet_projection(const Vec3& z0, const Vec3& z1, const Vec3& z2, Vec3& v, double* lam) noexcept {
  const Vec3 n = (z1 - z0).cross(z2 - z0);
  const double nn = n.squaredNorm();
  if (!(nn > 1e-26 * (z1 - z0).squaredNorm() * (z2 - z0).squaredNorm())) return false;  // degenerate
  v = n * (n.dot(z0) / nn);
  const Vec3 a = z0 - v, b = z1 - v, c = z2 - v;
  lam[0] = n.dot(b.cross(c)) / nn;
  lam[1] = n.dot(c.cross(a)) / nn;
  lam[2] = n.dot(a.cross(b)) / nn;
  return lam[0] > 0.0 && lam[1] > 0.0 && lam[2] > 0.0;
}

template <int D>
struct Simplex {
  using Vec = Eigen::Matrix<double, D, 1>;
  Vec z[D + 1], xa[D + 1], xb[D + 1];
  int n = 0;
  /// Replace the simplex by the face holding its point closest to the origin; v receives it.
  /// Returns false if no face has a valid projection (not reached for finite input).
  bool reduce(Vec& v, double* lam_out) noexcept {
    double best = std::numeric_limits<double>::infinity();
    int best_mask = 0;
    double best_lam[D + 1] = {};
    for (int mask = 1; mask < (1 << n); ++mask) {
      int idx[D + 1], k = 0;
      for (int i = 0; i < n; ++i)
        if (mask & (1 << i)) idx[k++] = i;
      double lam[D + 1] = {};
      Vec cand;
      if (k == 1) {
        cand = z[idx[0]];
        lam[0] = 1.0;
      } else if (k == D) {
        // A facet (2D segment, 3D triangle): the closest point of its hull is along its normal,
        // v = n (n.z0) / |n|^2, with n from differences of the points. Its direction is then exact
        // to rounding however small |v| is against |z|; the Gram-matrix solve below loses
        // eps |z|^2 / |v| of it, which near touching (|v| ~ 1e-7 |z|) turned v's direction by
        // ~1e-4 and stalled GJK at gaps ~1e-7.
        if (!facet_projection(z[idx[0]], z[idx[1]], z[idx[D - 1]], cand, lam)) continue;
      } else {
        // min |z0 + E mu| over the affine hull: (E^T E) mu = -E^T z0, lambda_0 = 1 - sum mu
        Eigen::Matrix<double, D, D> E = Eigen::Matrix<double, D, D>::Zero();
        for (int j = 1; j < k; ++j) E.col(j - 1) = z[idx[j]] - z[idx[0]];
        Eigen::Matrix<double, D, D> M = Eigen::Matrix<double, D, D>::Identity();
        const int m = k - 1;
        M.topLeftCorner(m, m) = E.leftCols(m).transpose() * E.leftCols(m);
        const double det = M.determinant();
        double scale = 1.0;
        for (int j = 0; j < m; ++j) scale *= M(j, j);
        if (!(det > 1e-13 * scale)) continue;  // degenerate face: its lower faces cover it
        Eigen::Matrix<double, D, 1> rhs = Eigen::Matrix<double, D, 1>::Zero();
        rhs.head(m) = -(E.leftCols(m).transpose() * z[idx[0]]);
        const Eigen::Matrix<double, D, 1> mu = M.inverse() * rhs;
        double sum = 0.0;
        bool inside = true;
        for (int j = 0; j < m; ++j) {
          lam[j + 1] = mu[j];
          sum += mu[j];
          inside = inside && mu[j] > 0.0;
        }
        lam[0] = 1.0 - sum;
        if (!inside || !(lam[0] > 0.0)) continue;
        cand = z[idx[0]] + E.leftCols(m) * mu.head(m);
        if (k == D + 1) cand.setZero();  // a full simplex with the origin inside
      }
      const double nn = cand.squaredNorm();
      if (nn < best) {
        best = nn;
        best_mask = mask;
        v = cand;
        for (int j = 0; j < k; ++j) best_lam[j] = lam[j];
      }
    }
    if (best_mask == 0) return false;
    int k = 0;
    for (int i = 0; i < n; ++i)
      if (best_mask & (1 << i)) {
        z[k] = z[i];
        xa[k] = xa[i];
        xb[k] = xb[i];
        lam_out[k] = best_lam[k];
        ++k;
      }
    n = k;
    return true;
  }
};

template <class SQ>
SQAM_NOINLINE GjkResult<SQ::Dim> gjk(const PairSupport<SQ>& ps, typename Types<SQ>::Vec v, double tol, int max_iterations) noexcept {
  constexpr int D = SQ::Dim;
  using Vec = typename Types<SQ>::Vec;
  GjkResult<D> out;
  Simplex<D> S;
  double lam[D + 1] = {1.0};
  if (!(v.squaredNorm() > 0.0)) v = Vec::Unit(0);
  double best_upper = std::numeric_limits<double>::infinity();
  for (int it = 0; it < max_iterations; ++it) {
    out.iterations = it + 1;
    const double vn = v.norm();
    Vec xa, xb;
    ps.points(v, xa, xb);  // minimizes v.(y - x) over C
    const Vec w = xb - xa;
    const double lb = v.dot(w) / vn;
    if (lb > out.lower) {
      out.lower = lb;
      out.lower_dir = v / vn;
    }
    if (S.n > 0 && vn - out.lower <= tol) {
      out.converged = true;
      break;
    }
    bool repeated = false;
    for (int i = 0; i < S.n; ++i) repeated = repeated || (S.z[i] - w).squaredNorm() <= 1e-30 * w.squaredNorm();
    if (repeated) break;  // no new support point: v is optimal to rounding
    S.z[S.n] = w;
    S.xa[S.n] = xa;
    S.xb[S.n] = xb;
    ++S.n;
    Vec vnew = v;
    if (!S.reduce(vnew, lam)) break;
    const double un = vnew.norm();
    v = vnew;
    if (!(un < best_upper)) break;  // no strict progress: rounding level reached
    best_upper = un;
    if (S.n == D + 1 || un <= 1e-14 * (S.z[0].norm() + 1e-300)) {
      // The origin in the simplex (or within rounding of it) means overlap, unless a separating
      // direction was already found (a positive support-function bound proves disjointness): then
      // a flat simplex fooled the barycentric test and this is only the rounding level.
      out.intersecting = !(out.lower > 0.0);
      break;
    }
  }
  out.xa.setZero();
  out.xb.setZero();
  for (int i = 0; i < S.n; ++i) {
    out.xa += lam[i] * S.xa[i];
    out.xb += lam[i] * S.xb[i];
  }
  out.upper = (out.xb - out.xa).norm();
  return out;
}

// ----------------------------------------------------------------------------- critical proxy
template <class SQ>
ClosestPointsResult<SQ::Dim> closest_points_impl(const SQ& a, const typename SQ::Pose& pa, const SQ& b,
                                                 const typename SQ::Pose& pb,
                                                 const ProximityWarmStart<SQ::Dim>* warm,
                                                 const ProximitySettings& st) noexcept;

/// Lower bound on min over A of N_B (B's gauge about its centre, N_B = G_B^(eps1/2)) from a unit
/// direction n (world, from B's centre towards A): for every x in A, N_B(x - t_B) >= n.(x - t_B) /
/// h_B(R_B^T n) (gauge duality: N_B(z) = max_m m.z / h_B(m)), so
///   min_A N_B >= [n.(t_A - t_B) - h_A(-R_A^T n)] / h_B(R_B^T n),
/// with equality at the optimal n (convex A, B's centre outside A). 0 when the numerator is not
/// positive (no information).
template <class SQ>
double proxy_lower_bound(const SQ& a, const typename SQ::Pose& pa, const SQ& b, const typename SQ::Pose& pb,
                         const typename Types<SQ>::Vec& n) noexcept {
  using Vec = typename Types<SQ>::Vec;
  const double nn = n.norm();
  if (!(nn > 0.0)) return 0.0;
  const Vec u = n / nn;
  const double num = u.dot(pa.t - pb.t) - a.support(Vec(-(pa.R.transpose() * u)));
  const double den = b.support(Vec(pb.R.transpose() * u));
  return (num > 0.0 && den > 0.0) ? num / den : 0.0;
}

/// The best proxy lower bound found so far and its direction (CriticalProxyResult::certificate).
template <class SQ>
struct ProxyBound {
  double value = 0.0;                                       // min_A N_B >= value
  typename Types<SQ>::Vec dir = Types<SQ>::Vec::Zero();     // its unit n (world, B's centre -> A)
  void offer(const SQ& a, const typename SQ::Pose& pa, const SQ& b, const typename SQ::Pose& pb,
             const typename Types<SQ>::Vec& n) noexcept {
    const double v = proxy_lower_bound(a, pa, b, pb, n);
    if (v > value) {
      value = v;
      dir = n.normalized();
    }
  }
  /// Offer num / den (proxy_lower_bound's p(u) / q(u), 0 unless both are positive) along unit u.
  void offer_ratio(double num, double den, const typename Types<SQ>::Vec& u) noexcept {
    const double v = (num > 0.0 && den > 0.0) ? num / den : 0.0;
    if (v > value) {
      value = v;
      dir = u;
    }
  }
  /// Offer the two normals at a proxy r (A frame, on A's surface) from what a solve ends with: y = M r
  /// + o (r in B's frame), s = N_B(y), B's gradient gb = grad h_B(y) and A's ga = grad h_A(r) (any
  /// positive multiples of the gauges' gradients). Minus A's outward normal u2 = -R_A ga^ (exact where
  /// A is smooth at the minimizer: a vertex or edge of B's level set touching a face of A) and B's
  /// level-set normal u1 = R_B gb^ (exact where B's gauge is smooth there), each with one support
  /// function: the other factor is the body's own support along its normal at a boundary point,
  /// attained there (Euler, grad N.x = N): h_A(ga^) = ga^.r, h_B(gb^) = gb^.y / s (the level set
  /// through y is s B). The second is skipped once value >= enough (the caller's certificate is
  /// met). Not inlined (critical_proxy_impl's frame, docs/firmware.md "Stack").
  SQAM_NOINLINE void offer_normals_at(const SQ& a, const typename SQ::Pose& pa, const SQ& b, const typename SQ::Pose& pb,
                                      const typename Types<SQ>::Vec& r, const typename Types<SQ>::Vec& y, double s,
                                      const typename Types<SQ>::Vec& gb, const typename Types<SQ>::Vec& ga,
                                      double enough = std::numeric_limits<double>::infinity()) noexcept {
    using Vec = typename Types<SQ>::Vec;
    if (ga.squaredNorm() > 0.0) {
      const Vec g = ga.normalized();
      const Vec u = -(pa.R * g);
      offer_ratio(u.dot(pa.t - pb.t) - g.dot(r), b.support(Vec(pb.R.transpose() * u)), u);
      if (value >= enough) return;
    }
    if (gb.squaredNorm() > 0.0 && s > 0.0) {
      const Vec g = gb.normalized();
      const Vec u = pb.R * g;
      offer_ratio(u.dot(pa.t - pb.t) - a.support(Vec(-(pa.R.transpose() * u))), g.dot(y) / s, u);
    }
  }
  /// offer_normals_at a proxy r on A's surface, evaluating both bodies there. Not inlined: its
  /// evaluations stay off critical_proxy_impl's frame (docs/firmware.md "Stack").
  SQAM_NOINLINE void offer_normals(const SQ& a, const typename SQ::Pose& pa, const SQ& b, const typename SQ::Pose& pb,
                     const typename Types<SQ>::Mat& M, const typename Types<SQ>::Vec& o,
                     const typename Types<SQ>::Vec& r) noexcept {
    using Vec = typename Types<SQ>::Vec;
    typename SQ::Eval eb, ea;
    const Vec y = M * r + o;
    b.eval(y, eb, 1);
    a.eval(r, ea, 1);
    offer_normals_at(a, pa, b, pb, r, y, std::exp(b.gauge_exponent() * eb.h), Vec(eb.grad_h), Vec(ea.grad_h));
  }
};

/// Outcome of the proxy's certified fallback.
template <class SQ>
struct ProxyFallback {
  typename Types<SQ>::Vec r = Types<SQ>::Vec::Zero();  // best proxy on A's surface, A frame
  double n_upper = std::numeric_limits<double>::infinity();  // N_B there
  ProxyBound<SQ> lower;                                      // certified: min_A N_B >= lower.value
  int iterations = 0;
};

/// Offer a point x (world) near A's surface as a proxy: projected radially onto A's surface and
/// polished by the proxy's Newton iteration; the better of the two lowers fb.n_upper (and, at
/// the new proxy, raises fb.lower through its two normals).
template <class SQ>
void offer_proxy(const SQ& a, const typename SQ::Pose& pa, const SQ& b, const typename SQ::Pose& pb,
                 const typename Types<SQ>::Mat& M, const typename Types<SQ>::Vec& o, const typename Types<SQ>::Vec& x,
                 const ProximitySettings& st, ProxyLocal<SQ>& run, ProxyFallback<SQ>& fb) noexcept {
  using Vec = typename Types<SQ>::Vec;
  const Vec xa = pa.R.transpose() * (x - pa.t);
  if (!(xa.squaredNorm() > 0.0)) return;
  const double c = b.gauge_exponent();
  const Vec rw = radial(a, xa);  // onto A's surface
  typename SQ::Eval e;
  b.eval(M * rw + o, e, 0);
  double nw = std::exp(c * e.h);
  Vec best = rw;
  proxy_local(a, b, M, o, rw, st, run);
  fb.iterations += run.it;
  const double np = std::exp(c * run.psi);
  if (np < nw) {
    nw = np;
    best = run.rp.r;
  }
  if (nw < fb.n_upper) {
    fb.n_upper = nw;
    fb.r = best;
    fb.lower.offer_normals(a, pa, b, pb, M, o, best);
  }
}

/// Fallback of critical_proxy when B's centre is outside A and the Newton proxy is not certified
/// (edges and vertices of eps -> 2 shapes): Dinkelbach's iteration on s* = min_A N_B = max_n
/// p(n) / q(n) (proxy_lower_bound: p(n) = n.(t_A - t_B) - h_A(-R_A^T n), q(n) = h_B(R_B^T n)). At a
/// certified s <= s*, GJK between A and B scaled by s (disjoint or touching) returns the direction n
/// maximizing p(n) - s q(n), their support gap; the next s is p(n) / q(n), again a certified lower
/// bound and >= s (superlinear on smooth pairs). GJK's witness on A, projected radially onto A's
/// surface and polished by the proxy's Newton iteration (offer_proxy), is the upper bound. Stops when
/// the two meet within `tol_n` (in N units) or after kScaleSteps GJK runs (each <=
/// settings.fallback_iterations, each polish <= max_iterations). Not inlined, nor is gjk: the
/// controller's step never runs it (fallback_iterations = 0) and its frames stay off
/// critical_proxy_impl's (docs/firmware.md "Stack").
template <class SQ>
SQAM_NOINLINE ProxyFallback<SQ> proxy_fallback(const SQ& a, const typename SQ::Pose& pa, const SQ& b, const typename SQ::Pose& pb,
                                 const typename Types<SQ>::Mat& M, const typename Types<SQ>::Vec& o,
                                 const typename Types<SQ>::Vec& r0, double n_upper, const ProxyBound<SQ>& lower,
                                 double tol_n, const ProximitySettings& st) noexcept {
  using Vec = typename Types<SQ>::Vec;
  ProxyFallback<SQ> out;
  out.r = r0;
  out.n_upper = n_upper;
  out.lower = lower;
  const double L = std::max(a.max_semi_axis(), b.max_semi_axis());
  ProxyLocal<SQ> run;
  double s = out.lower.value;
  double backoff = kScaleBackoff;
  Vec v = pb.t - (pa.R * r0 + pa.t);  // from A's proxy towards B's centre
  auto open = [&]() { return out.n_upper - out.lower.value > tol_n; };
  for (int k = 0; k < kScaleSteps && open(); ++k) {
    const PairSupport<SQ> ps{a, pa, b, pb, s};
    const GjkResult<SQ::Dim> g = gjk(ps, v, 0.25 * st.certificate_tolerance * L, st.fallback_iterations);
    out.iterations += g.iterations;
    // Overlap at a certified s <= s*: touching to rounding (no new bound); the witness is still a
    // point of A near s B's surface.
    const double s_new = g.intersecting ? s : proxy_lower_bound(a, pa, b, pb, Vec(-g.lower_dir));
    if (!g.intersecting) out.lower.offer(a, pa, b, pb, Vec(-g.lower_dir));
    offer_proxy(a, pa, b, pb, M, o, g.xa, st, run, out);
    if (!open()) break;
    if (g.intersecting || !(s_new > s) || (!g.converged && !(g.lower > 0.0))) {
      // At (or within rounding of) touching GJK cannot separate the sets: step back from s* by a
      // relative backoff (x10 each time), where the sets are clearly apart and the next Dinkelbach
      // step lands within GJK's gap of s*.
      s = std::max(0.0, out.lower.value * (1.0 - backoff));
      backoff *= 10.0;
      continue;
    }
    s = s_new;
    v = g.xb - g.xa;
    if (!(v.squaredNorm() > 0.0)) v = pb.t - (pa.R * out.r + pa.t);
  }
  return out;
}

/// The Newton runs from the starts, the certificate and (kFallback) the certified fallback, into res
/// (critical_proxy_impl). Not inlined: its frame (the runs' radial points) and cold_starts' (the seed
/// grid's values) are siblings under critical_proxy_impl, never stacked (docs/firmware.md "Stack").
template <class SQ, bool kFallback>
SQAM_NOINLINE void proxy_solve(const SQ& a, const typename SQ::Pose& pa, const SQ& b, const typename SQ::Pose& pb,
                               const typename Types<SQ>::Mat& M, const typename Types<SQ>::Vec& o,
                               const typename Types<SQ>::Vec* starts, int n_starts, const ProximitySettings& st,
                               CriticalProxyResult<SQ::Dim>& res) noexcept {
  using Vec = typename Types<SQ>::Vec;
  // The best run keeps only what the result reads (its point, not the whole RadialPoint).
  ProxyLocal<SQ> run;
  Vec best_r = Vec::Zero();
  double psi = 0.0, dec = 0.0;
  Status status = Status::IterationLimit;
  int it_total = 0;
  bool best_is_last = false;  // run still holds the best run's radial point and gradients
  for (int k = 0; k < n_starts; ++k) {
    proxy_local(a, b, M, o, starts[k], st, run);
    it_total += run.it;
    best_is_last = k == 0 || run.psi < psi;
    if (best_is_last) {
      best_r = run.rp.r;
      psi = run.psi;
      status = run.status;
      dec = run.dec;
    }
  }
  int it = it_total;
  // Certificate (not for truncated tracking solves, max_iterations < kMinFallbackBudget): with B's
  // centre outside A, min over A's surface of h_B = (1/c) ln N_B (c = eps1_B / 2) is the convex
  // min of N_B over A, bounded below by proxy_lower_bound; Solved = the proxy's N_B within tol_n of
  // that bound, else the certified fallback (proxy_fallback), else IterationLimit. B's centre inside
  // A (a deep overlap, the nonconvex case) has no certificate: the multi-start's local convergence.
  // A positive bound already proves B's centre outside A (at t_B inside A, p(n) <= 0 for every n), so
  // the bound at the best run's normals comes first and B's centre is tested only where it is not positive.
  if (st.max_iterations >= kMinFallbackBudget) {
    const double c = b.gauge_exponent();
    const double n_upper = std::exp(c * psi);
    // (N - N_lower) times B's largest semi-axis: how far B, scaled to the proxy's level, is from a
    // scale certified not to touch A [m]
    const double tol_n = kProxyTolerance * st.certificate_tolerance * std::max(a.max_semi_axis(), b.max_semi_axis()) /
                         b.max_semi_axis();
    ProxyBound<SQ> lower;
    if (best_is_last) {  // the run's own last evaluations (A's gauge gradient at r, B's gradient at y)
      lower.offer_normals_at(a, pa, b, pb, best_r, Vec(M * best_r + o), n_upper, run.grad_b, run.rp.grad_n,
                             n_upper - tol_n);
    } else {
      lower.offer_normals(a, pa, b, pb, M, o, best_r);
    }
    if (lower.value > 0.0 || gauge_noinline(a, Vec(M.transpose() * (-o))) > 1.0) {  // B's centre (in A's frame) outside A
      status = (n_upper - lower.value <= tol_n) ? Status::Solved : Status::IterationLimit;
      if constexpr (kFallback) {
        if (status != Status::Solved && st.fallback_iterations > 0) {
          const ProxyFallback<SQ> fb = proxy_fallback(a, pa, b, pb, M, o, best_r, n_upper, lower, tol_n, st);
          it += fb.iterations;
          if (fb.n_upper < n_upper) {
            best_r = fb.r;
            typename SQ::Eval e;
            b.eval(M * best_r + o, e, 0);
            psi = e.h;
          }
          lower = fb.lower;
          if (fb.n_upper - lower.value <= tol_n) status = Status::Solved;
        }
      }
      if (lower.value > 0.0) {
        res.h_lower = std::log(lower.value) / c;
        res.certificate = lower.dir;
      }
    }
  }

  res.status = status;
  res.iterations = it;
  res.decrement = dec;
  res.h = psi;
  res.point_local = best_r;
  res.point = pa.R * best_r + pa.t;
  res.point_in_b = M * best_r + o;
  if (st.compute_gamma) {
    if constexpr (SQ::Dim == 2) {
      res.gamma[0] = a.gamma_of(best_r);
    } else {
      res.gamma = a.gamma_of(best_r);
    }
  }
}

/// kFallback = false: no certified fallback in the call graph (critical_proxy_newton, the
/// controller's step: its stack bound, docs/firmware.md, and work bound count the Newton solves only).
/// A script over two phases (cold_starts or the warm point, then proxy_solve), each in its own frame.
template <class SQ, bool kFallback = true>
CriticalProxyResult<SQ::Dim> critical_proxy_impl(const SQ& a, const typename SQ::Pose& pa, const SQ& b,
                                                 const typename SQ::Pose& pb,
                                                 const typename Types<SQ>::Vec* warm,
                                                 const ProximitySettings& st) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  using Mat = typename Ty::Mat;

  CriticalProxyResult<SQ::Dim> res;
  res.gamma.setZero();
  if (!finite_pose<SQ>(pa) || !finite_pose<SQ>(pb) || (warm && !all_finite(*warm))) {
    res.status = Status::InvalidInput;
    res.error = Error::NonFiniteInput;
    return res;
  }
  const Mat M = pb.R.transpose() * pa.R;          // A local -> B local
  const Vec o = pb.R.transpose() * (pa.t - pb.t);  // A's centre in B's frame

  // Starts: the warm point; cold, two families of seeds, each ranked by h_B at its surface point:
  //  * A-centred: the direction to B's centre and the discrete local minima of h_B over a seed grid
  //    of A-scaled directions (SeedGrid: one start per basin), best kProxyStarts;
  //  * B-centred: rays from B's centre along a grid of B-scaled directions, each to its first
  //    crossing with A's surface (ray_crossing), discrete local minima, best kRayStarts.
  // min h_B over A's surface has several local minima when B is elongated or box-like (a thin B
  // pointing at A makes the far side of A a second basin); the earlier single start from the
  // best of 2D+1 seeds fell into them. The A-centred grid alone misses a basin narrower than its
  // spacing: a thin B whose centre lies in A (a deep overlap) dips into A's surface only around
  // where its long axis leaves A (seen: h -1.74 vs -2.67 at eps <= 1). Along a ray from B's centre
  // h_B grows monotonically, so the global minimizer is the first crossing of some ray: the
  // B-centred grid samples exactly the part of A's surface where it can lie, at B's own scale.
  constexpr int kMaxStarts = kCriticalProxyColdStarts;
  Vec starts[kMaxStarts];
  int n_starts = 0;
  if (warm && warm->squaredNorm() > 0.0) {
    starts[0] = *warm;
    n_starts = 1;
  } else {
    n_starts = cold_starts(a, b, M, o, starts);
  }

  proxy_solve<SQ, kFallback>(a, pa, b, pb, M, o, starts, n_starts, st, res);
  return res;
}

// ----------------------------------------------------------------------------- closest points
template <class SQ>
struct DistanceSolve {
  using Ty = Types<SQ>;
  typename Ty::Vec ra, rb;  // local surface points
  typename Ty::Vec ga, gb;  // grad h of each body at its point, local frame (outward normals)
  double dist = 0.0;
  bool converged = false;
  int iterations = 0;
};

/// Newton on f = |x_A - x_B|^2 / 2 over the two surfaces, each point the radial map of a direction
/// in its body's frame and stepped in the tangent plane of its direction sphere: the bodies, their
/// poses, the settings and the current points (A, B), shared by the pieces of one iteration
/// (model, cap_step, search, expand, rescue); distance_newton runs the loop.
template <class SQ>
struct DistanceIteration {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  using Pose = typename SQ::Pose;
  static constexpr int T = Ty::T;
  static constexpr int N = 2 * T;  // joint tangent coordinates, A's first
  using NVec = Eigen::Matrix<double, N, 1>;
  using NMat = Eigen::Matrix<double, N, N>;

  /// The local model at the current points: f, its gradient g and Hessian H.
  struct Model {
    double f;
    NVec g;
    NMat H;
  };
  /// The best trial of an iteration's line searches (the directions of its points).
  struct Trial {
    bool accepted = false;
    double f_new = 0.0;
    Vec na, nb;
  };

  const SQ& a;
  const Pose& pa;
  const SQ& b;
  const Pose& pb;
  const ProximitySettings& st;
  const double L;
  RadialPoint<SQ> A, B;

  DistanceIteration(const SQ& sa, const Pose& qa, const SQ& sb, const Pose& qb, const ProximitySettings& s) noexcept
      : a(sa), pa(qa), b(sb), pb(qb), st(s), L(std::max(sa.max_semi_axis(), sb.max_semi_axis())) {}

  /// x_A - x_B in the world for local points ra, rb (an expression, evaluated where it is used).
  auto gap(const Vec& ra, const Vec& rb) const noexcept { return (pa.R * ra + pa.t) - (pb.R * rb + pb.t); }
  /// f at the surface points along directions ta, tb.
  double objective(const Vec& ta, const Vec& tb) const noexcept {
    return 0.5 * gap(radial(a, ta), radial(b, tb)).squaredNorm();
  }

  /// The model at A, B: with delta = x_A - x_B and K = R * jac * basis each point's Jacobian in
  /// tangent coordinates, g = (KA^T delta, -KB^T delta) and H the Gauss-Newton blocks plus each
  /// radial map's curvature term in the diagonal blocks.
  Model model() const noexcept {
    Model m;
    const Vec delta = gap(A.r, B.r);
    m.f = 0.5 * delta.squaredNorm();
    const Eigen::Matrix<double, Ty::D, T> KA = pa.R * A.jac * A.basis;
    const Eigen::Matrix<double, Ty::D, T> KB = pb.R * B.jac * B.basis;
    m.g.template head<T>() = KA.transpose() * delta;
    m.g.template tail<T>() = -KB.transpose() * delta;
    m.H.template topLeftCorner<T, T>() =
        KA.transpose() * KA + A.basis.transpose() * radial_curvature(A, Vec(pa.R.transpose() * delta)) * A.basis;
    m.H.template bottomRightCorner<T, T>() =
        KB.transpose() * KB + B.basis.transpose() * radial_curvature(B, Vec(-(pb.R.transpose() * delta))) * B.basis;
    m.H.template topRightCorner<T, T>() = -KA.transpose() * KB;
    m.H.template bottomLeftCorner<T, T>() = -KB.transpose() * KA;
    return m;
  }

  /// The largest multiple of step s within the caps of cap_step.
  double step_limit(const NVec& s) const noexcept {
    const double sa = s.template head<T>().norm(), sb = s.template tail<T>().norm();
    return std::min(sa > 0 ? 0.5 * A.r.norm() / sa : 1e300, sb > 0 ? 0.5 * B.r.norm() / sb : 1e300);
  }

  /// Keep each body's step within half its current radius (the radial map is global, but
  /// large steps waste line-search halvings). Returns step_limit of the step kept in s.
  double cap_step(const Model& m, double shift, NVec& s) const noexcept {
    double lim = step_limit(s);
    if (lim < 1.0) {
      s = capped_step<N>(m.H, m.g, shift, 0.5 * std::min(A.r.norm(), B.r.norm()));
      lim = step_limit(s);
      if (lim < 1.0) s *= lim;  // not reached: capped_step satisfies both caps
    }
    return lim;
  }

  /// Armijo backtracking along step `step`; keeps the trial in tr if it is the best so far.
  void search(const Model& m, const NVec& step, double& alpha, Trial& tr) const noexcept {
    const double slope = m.g.dot(step);
    alpha = 1.0;
    for (int ls = 0; ls < st.max_line_search; ++ls, alpha *= 0.5) {
      const Vec ta = A.r + alpha * (A.basis * step.template head<T>());
      const Vec tb = B.r + alpha * (B.basis * step.template tail<T>());
      const double fn = objective(ta, tb);
      if (fn <= m.f + 1e-4 * alpha * slope) {
        if (!tr.accepted || fn < tr.f_new) {
          tr.accepted = true;
          tr.f_new = fn;
          tr.na = ta;
          tr.nb = tb;
        }
        return;
      }
    }
  }

  /// Linear convergence (see kLinearRate): try longer steps along s (x2, x4, ... up to al_max)
  /// while they keep decreasing f.
  void expand(const NVec& s, double al_max, Trial& tr) const noexcept {
    for (double al = 2.0; al <= al_max; al *= 2.0) {
      const Vec ta = A.r + al * (A.basis * s.template head<T>());
      const Vec tb = B.r + al * (B.basis * s.template tail<T>());
      const double fn = objective(ta, tb);
      if (!(fn < tr.f_new)) break;
      tr.f_new = fn;
      tr.na = ta;
      tr.nb = tb;
    }
  }

  /// Newton failed or crawled: near a vertex of an eps -> 2 shape one body's kink blocks the
  /// joint step. Also try steepest descent and a Newton step of each body alone.
  void rescue(const Model& m, double rmin, double gn, Trial& tr) const noexcept {
    double al = 1.0, dec_blk = 0.0;
    search(m, NVec(m.g * (-0.25 * rmin / gn)), al, tr);
    NVec sa_only = NVec::Zero(), sb_only = NVec::Zero();
    sa_only.template head<T>() =
        newton_step<T>(m.H.template topLeftCorner<T, T>(), m.g.template head<T>(), dec_blk);
    sb_only.template tail<T>() =
        newton_step<T>(m.H.template bottomRightCorner<T, T>(), m.g.template tail<T>(), dec_blk);
    const double na_len = sa_only.norm(), nb_len = sb_only.norm();
    if (na_len > 0.5 * A.r.norm()) sa_only *= 0.5 * A.r.norm() / na_len;
    if (nb_len > 0.5 * B.r.norm()) sb_only *= 0.5 * B.r.norm() / nb_len;
    search(m, sa_only, al, tr);
    search(m, sb_only, al, tr);
  }
};

template <class SQ>
DistanceSolve<SQ> distance_newton(const SQ& a, const typename SQ::Pose& pa, const SQ& b,
                                  const typename SQ::Pose& pb, const typename Types<SQ>::Vec& da,
                                  const typename Types<SQ>::Vec& db, const ProximitySettings& st) noexcept {
  using It = DistanceIteration<SQ>;
  constexpr int N = It::N;
  using NVec = typename It::NVec;

  DistanceSolve<SQ> out;
  It nt(a, pa, b, pb, st);
  RadialPoint<SQ>& A = nt.A;
  RadialPoint<SQ>& B = nt.B;
  radial_point(a, da, A);
  radial_point(b, db, B);
  const double L = nt.L;

  int it = 0;
  double dec_prev = -1.0;
  for (;; ++it) {
    const typename It::Model m = nt.model();
    double dec = 0.0;
    double shift = 0.0;
    NVec s = newton_step<N>(m.H, m.g, dec, &shift);
    const double dnow = std::sqrt(2.0 * m.f);
    if (0.5 * dec <= st.tolerance * L * std::max(dnow, 1e-6 * L)) {
      out.converged = true;
      break;
    }
    if (it >= st.max_iterations) break;
    const double al_max = std::min(kMaxExpand, nt.cap_step(m, shift, s));  // expansion stays within the caps
    typename It::Trial tr;
    double alpha = 1.0;
    nt.search(m, s, alpha, tr);
    // alpha >= 1: the full step was accepted (the line search only halves it).
    if (tr.accepted && alpha >= 1.0 && dec_prev > 0.0 && dec > kLinearRate * dec_prev) nt.expand(s, al_max, tr);
    dec_prev = dec;
    const double rmin = std::min(A.r.norm(), B.r.norm());
    const double gn = m.g.norm();
    // Crawl test from the second iteration on (see proxy_local).
    if ((!tr.accepted || (it > 0 && alpha * s.norm() < kKinkStep * rmin && gn * rmin > kKinkGradient * L * std::max(dnow, 1e-6 * L))) &&
        gn > 0.0)
      nt.rescue(m, rmin, gn, tr);
    if (!tr.accepted) {
      out.converged = true;  // stationary to rounding
      break;
    }
    radial_point(a, tr.na, A);
    radial_point(b, tr.nb, B);
  }
  out.ra = A.r;
  out.rb = B.r;
  out.ga = A.ev.grad_h;
  out.gb = B.ev.grad_h;
  out.dist = nt.gap(A.r, B.r).norm();
  out.iterations = it;
  return out;
}

// ----------------------------------------------------------------------------- ellipsoid pairs
/// Every exponent exactly 1: the support function is Euclidean, h(n) = |diag(a) R^T n|.
inline bool is_ellipsoid(const Superquadric2& s) noexcept { return detail::exactly_equal(s.eps(), 1.0); }
inline bool is_ellipsoid(const Superquadric3& s) noexcept {
  return detail::exactly_equal(s.eps1(), 1.0) && detail::exactly_equal(s.eps2(), 1.0);
}

/// Closest points of two ellipsoids (ellipses) by the dual problem: maximize
///   f(n) = n.(t_B - t_A) - h_A(n) - h_B(-n),  h(n) = sqrt(n^T Q n), Q = R diag(a^2) R^T,
/// the support-function lower bound, over unit n. f is concave on the unit ball and positively
/// homogeneous, so for disjoint bodies every local maximum on the sphere with f > 0 is the global
/// one (scaling a better point of the chord back to the sphere would beat a non-global one): no
/// multi-start and no dependence on axis alignment. Its gradient is the gap of the two support
/// points, grad f = x_B(n) - x_A(n) (x_A = t_A + Q_A n / h_A, x_B = t_B - Q_B n / h_B, both exactly on
/// the surfaces), so every iterate carries the certificate: |grad f| - f(n) is the duality gap.
/// Newton on the sphere (tangent step, Riemannian Hessian T^T (-hess f) T + f I), Armijo
/// backtracking; D - 1 unknowns and no transcendental but sqrt (the primal solve has 2 (D - 1)
/// unknowns and exp / log in every radial point). Returns true, with res filled and Solved, when the
/// gap is within tol; false (overlap, touching to rounding, or no convergence in max_iterations)
/// leaves res alone and the general solver runs. iterations receives the Newton iterations.
template <class SQ>
SQAM_NOINLINE bool ellipsoid_distance(const SQ& a, const typename SQ::Pose& pa, const SQ& b, const typename SQ::Pose& pb,
                                      typename Types<SQ>::Vec n, double tol, const ProximitySettings& st,
                                      ClosestPointsResult<SQ::Dim>& res, int& iterations) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  using Mat = typename Ty::Mat;
  constexpr int T = Ty::T;
  using TVec = typename Ty::TVec;
  using TMat = typename Ty::TMat;
  const Mat QA = pa.R * a.a().array().square().matrix().asDiagonal() * pa.R.transpose();
  const Mat QB = pb.R * b.a().array().square().matrix().asDiagonal() * pb.R.transpose();
  const Vec c = pb.t - pa.t;
  struct Point {
    Vec n, ga, gb;  // unit n; Q_A n / h_A and Q_B n / h_B (support offsets)
    double ha, hb, f;
  };
  auto at = [&](const Vec& m) {
    Point p;
    p.n = m.normalized();
    const Vec qa = QA * p.n, qb = QB * p.n;
    p.ha = std::sqrt(p.n.dot(qa));
    p.hb = std::sqrt(p.n.dot(qb));
    p.ga = qa / p.ha;
    p.gb = qb / p.hb;
    p.f = p.n.dot(c) - p.ha - p.hb;
    return p;
  };
  if (!(n.squaredNorm() > 0.0)) n = Vec::Unit(0);
  Point p = at(n), best = p;
  double best_gap = std::numeric_limits<double>::infinity();  // of a point with f > 0
  iterations = 0;
  for (int it = 0;; ++it) {
    const Vec g = c - p.ga - p.gb;  // grad f = x_B - x_A
    const double gap = g.norm() - p.f;
    if (p.f > 0.0 && gap < best_gap) {
      best = p;
      best_gap = gap;
    }
    // certified: polish while it is cheap (quadratic convergence), down to 1e-3 of the tolerance
    if (best_gap <= 1e-3 * tol) break;
    if (it >= st.max_iterations) break;
    iterations = it + 1;
    const Eigen::Matrix<double, Ty::D, T> B = tangent_basis<Ty::D>(p.n);
    // -hess f = (Q_A - g_A g_A^T) / h_A + (Q_B - g_B g_B^T) / h_B (positive semidefinite; hess of
    // sqrt(n^T Q n) is Q / h - (Q n)(Q n)^T / h^3)
    const Mat Hn = (QA - p.ga * p.ga.transpose()) / p.ha + (QB - p.gb * p.gb.transpose()) / p.hb;
    const TMat H = B.transpose() * Hn * B + p.f * TMat::Identity();
    const TVec gt = -(B.transpose() * g);  // gradient of -f in the tangent plane
    double dec = 0.0;
    TVec s = newton_step<T>(H, gt, dec);
    const double sn = s.norm();
    if (sn > 0.5) s *= 0.5 / sn;  // at most ~0.5 rad a step
    const double slope = gt.dot(s);  // < 0
    bool accepted = false;
    double alpha = 1.0;
    for (int ls = 0; ls < st.max_line_search; ++ls, alpha *= 0.5) {
      const Point q = at(Vec(p.n + alpha * (B * s)));
      if (-q.f <= -p.f + 1e-4 * alpha * slope) {
        p = q;
        accepted = true;
        break;
      }
    }
    if (!accepted) break;  // stationary to rounding
  }
  if (!(best_gap <= tol)) return false;
  p = best;
  const Vec xa = pa.t + p.ga, xb = pb.t - p.gb;
  const Vec g = xb - xa;
  res.status = Status::Solved;
  res.distance = g.norm();
  res.point_a = xa;
  res.point_b = xb;
  res.normal = g / res.distance;
  res.iterations = iterations;
  res.lower_bound = p.f;
  res.certificate = p.n;
  res.warm.dir_a = pa.R.transpose() * p.ga;
  res.warm.dir_b = -(pb.R.transpose() * p.gb);
  res.warm.valid = true;
  return true;
}

/// The first Newton solve's start: the warm points, else the centre direction in each body's frame.
template <class SQ>
void start_directions(const typename SQ::Pose& pa, const typename SQ::Pose& pb, const ProximityWarmStart<SQ::Dim>* warm,
                      typename Types<SQ>::Vec& da, typename Types<SQ>::Vec& db) noexcept {
  using Ty = Types<SQ>;
  using Vec = typename Ty::Vec;
  if (warm && warm->valid && warm->dir_a.squaredNorm() > 0 && warm->dir_b.squaredNorm() > 0) {
    da = warm->dir_a;
    db = warm->dir_b;
    return;
  }
  const Vec c = pb.t - pa.t;
  da = pa.R.transpose() * c;
  db = -(pb.R.transpose() * c);
  if (da.squaredNorm() <= 0.0) {  // coincident centres (a squared norm is >= 0 or NaN)
    da = Vec::Unit(0);
    db = pb.R.transpose() * (-(pa.R * da));
  }
  // Off the coordinate planes: for eps > 1 the gauge's curvature across a coordinate plane is
  // unbounded, so a start exactly on one (an unrotated body, the other centre on its axis)
  // gets no Newton step off it and stalls there.
  da += (1e-2 * da.norm()) * off_axis<Ty::D>();
  db += (1e-2 * db.norm()) * off_axis<Ty::D>();
}

/// closest_points' answer and its certificate, shared by the phases of closest_points_impl: the
/// pair, the tolerance tol = certificate_tolerance * L, and the result being filled.
template <class SQ>
struct DistanceAnswer {
  using Vec = typename Types<SQ>::Vec;
  using Pose = typename SQ::Pose;
  const SQ& a;
  const Pose& pa;
  const SQ& b;
  const Pose& pb;
  const PairSupport<SQ> ps;
  const double tol;
  ClosestPointsResult<SQ::Dim>& res;
  Vec lb_dir = Vec::Zero();  ///< unit n of the best bound (ClosestPointsResult::certificate)

  DistanceAnswer(const SQ& sa, const Pose& qa, const SQ& sb, const Pose& qb, double t,
                 ClosestPointsResult<SQ::Dim>& r) noexcept
      : a(sa), pa(qa), b(sb), pb(qb), ps{sa, qa, sb, qb}, tol(t), res(r) {}

  /// Best support-function lower bound at a solve's points (its direction in dir), stopping at the
  /// first that certifies: along A's outward normal, along minus B's (one support function each: the
  /// body's own support there is its point, PairSupport::lower_bound_normal_a / _b), then along the gap
  /// vector (two). On a near-flat face of a small-eps shape the gap vector is tilted by the slack
  /// along the face, the face normal is not.
  double lower_at(const DistanceSolve<SQ>& ds, Vec& dir) const noexcept {
    double lb = -std::numeric_limits<double>::infinity();
    auto keep = [&](double v, const Vec& cand) {
      if (v > lb) {
        lb = v;
        dir = cand;
      }
    };
    if (ds.ga.squaredNorm() > 0.0) {
      const Vec g = ds.ga.normalized();
      keep(ps.lower_bound_normal_a(g, ds.ra), Vec(pa.R * g));
      if (ds.dist - lb <= tol) return lb;
    }
    if (ds.gb.squaredNorm() > 0.0) {
      const Vec g = ds.gb.normalized();
      keep(ps.lower_bound_normal_b(g, ds.rb), Vec(-(pb.R * g)));
      if (ds.dist - lb <= tol) return lb;
    }
    const Vec u = (pb.R * ds.rb + pb.t) - (pa.R * ds.ra + pa.t);
    const double n = u.norm();
    if (n > 0.0) keep(ps.lower_bound(Vec(u / n)), Vec(u / n));
    return lb;
  }
  /// The answer at a solve's points.
  void fill(const DistanceSolve<SQ>& ds) noexcept {
    res.point_a = pa.R * ds.ra + pa.t;
    res.point_b = pb.R * ds.rb + pb.t;
    res.warm.dir_a = ds.ra;
    res.warm.dir_b = ds.rb;
    res.warm.valid = true;
    res.distance = ds.dist;
    res.normal = ds.dist > 0.0 ? Vec((res.point_b - res.point_a) / ds.dist) : Vec(pa.R * a.normal(ds.ra));
  }
  void set_bound(double value) noexcept {
    res.lower_bound = value;
    res.certificate = lb_dir;
  }
  /// Records the bound at d2; true when it certifies d2 (positive and within tol of its distance).
  bool certify(const DistanceSolve<SQ>& d2) noexcept {
    const double l2 = lower_at(d2, lb_dir);
    set_bound(l2);
    return l2 > 0.0 && d2.dist - l2 <= tol;
  }

  /// Fallback (not for truncated tracking solves, see ProximitySettings::fallback_iterations):
  /// GJK certifies disjointness or finds the overlap; its witnesses, projected radially onto the
  /// surfaces, restart the Newton iteration, and the better of the two surface pairs is kept.
  /// True when it answered (disjoint: Solved, or IterationLimit above its bound).
  bool gjk_fallback(const DistanceSolve<SQ>& ds, const ProximitySettings& st) noexcept {
    const Vec v0 = ds.dist > 0.0 ? Vec((pb.R * ds.rb + pb.t) - (pa.R * ds.ra + pa.t)) : Vec(pb.t - pa.t);
    const GjkResult<SQ::Dim> g = gjk(ps, v0, 0.25 * tol, st.fallback_iterations);
    res.iterations += g.iterations;
    if (g.intersecting || !(g.lower > 0.0)) return false;
    const DistanceSolve<SQ> ds2 = distance_newton(a, pa, b, pb, Vec(pa.R.transpose() * (g.xa - pa.t)),
                                                  Vec(pb.R.transpose() * (g.xb - pb.t)), st);
    res.iterations += ds2.iterations;
    const DistanceSolve<SQ>& best = (ds2.dist < ds.dist) ? ds2 : ds;
    Vec dir2 = Vec::Zero();
    const double lb2 = lower_at(best, dir2);
    double lb = g.lower;
    lb_dir = g.lower_dir;
    if (lb2 > g.lower) {
      lb = lb2;
      lb_dir = dir2;
    }
    fill(best);
    set_bound(lb);
    res.status = (best.dist - lb <= tol) ? Status::Solved : Status::IterationLimit;
    return true;
  }

  /// Classify with the two critical proxies (A's surface in B, B's surface in A), into cab / cba.
  /// A centre inside the other body is an interior point of both: overlap. This also covers one
  /// body wholly inside the other, where no surface point of either lies inside the other. True
  /// (res filled, Intersecting) on overlap.
  bool overlapping(const ProximitySettings& st, CriticalProxyResult<SQ::Dim>& cab,
                   CriticalProxyResult<SQ::Dim>& cba) noexcept {
    cab = critical_proxy_impl(a, pa, b, pb, static_cast<const Vec*>(nullptr), st);
    cba = critical_proxy_impl(b, pb, a, pa, static_cast<const Vec*>(nullptr), st);
    res.iterations += cab.iterations + cba.iterations;
    auto centre_in = [](const SQ& body, const Pose& pose, const Vec& x) {
      typename SQ::Eval e;
      body.eval_world(pose, x, e, 0);
      return e.h < 0.0;
    };
    const bool b_centre_in_a = centre_in(a, pa, pb.t), a_centre_in_b = centre_in(b, pb, pa.t);
    if (!(cab.h < 0.0 || cba.h < 0.0 || b_centre_in_a || a_centre_in_b)) return false;
    // Radial depth: distance from x to body's surface along the ray from body's centre.
    auto depth = [](const SQ& body, const Pose& pose, const Vec& x) {
      const Vec d = pose.R.transpose() * (x - pose.t);
      const double dn = d.norm();
      if (!(dn > 0.0)) return body.a().minCoeff();
      return std::max(0.0, body.surface_radial(d).norm() - dn);
    };
    double pen = std::max(cab.h < 0.0 ? depth(b, pb, cab.point) : 0.0, cba.h < 0.0 ? depth(a, pa, cba.point) : 0.0);
    if (b_centre_in_a) pen = std::max(pen, depth(a, pa, pb.t));
    if (a_centre_in_b) pen = std::max(pen, depth(b, pb, pa.t));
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
    return true;
  }

  /// Disjoint (or touching) but the first solve did not certify: restart from the proxies and keep
  /// the closest of the surface pairs found.
  void restart_from_proxies(const DistanceSolve<SQ>& ds, const CriticalProxyResult<SQ::Dim>& cab,
                            const CriticalProxyResult<SQ::Dim>& cba, const ProximitySettings& st) noexcept {
    const DistanceSolve<SQ> ds2 = distance_newton(a, pa, b, pb, cab.point_local, cba.point_local, st);
    res.iterations += ds2.iterations;
    // Both are distances between actual surface points, so the smaller is the better answer; the
    // earlier rule also took ds2 whenever ds had not converged, even when ds2 was farther (seen:
    // 0.590 instead of 0.454 for a near-diamond A whose first solve stalled at its vertex).
    // At (near) touching both solves stop short of the contact (the distance is not differentiable
    // there, and GJK cannot resolve it), while each certified proxy is a point of one body on the
    // other's surface to within its level: the proxy and its radial projection onto the other body
    // are two surface points ~1e-12 apart (the Newton solves stopped at ~1e-9).
    auto proxy_pair = [&](const Vec& ra, const Vec& rb) {
      DistanceSolve<SQ> p;
      p.ra = ra;
      p.rb = rb;
      typename SQ::Eval e;
      a.eval(ra, e, 1);
      p.ga = e.grad_h;
      b.eval(rb, e, 1);
      p.gb = e.grad_h;
      p.dist = ((pb.R * rb + pb.t) - (pa.R * ra + pa.t)).norm();
      return p;
    };
    const DistanceSolve<SQ> pab = proxy_pair(cab.point_local, b.surface_radial(cab.point_in_b));
    const DistanceSolve<SQ> pba = proxy_pair(a.surface_radial(cba.point_in_b), cba.point_local);
    const DistanceSolve<SQ>* best = (ds2.dist < ds.dist) ? &ds2 : &ds;
    if (pab.dist < best->dist) best = &pab;
    if (pba.dist < best->dist) best = &pba;
    fill(*best);
    if (certify(*best)) {
      res.status = Status::Solved;
    } else if (best->dist <= kProxyTolerance * tol && cab.status == Status::Solved && cba.status == Status::Solved) {
      // Touching: no direction certifies a gap this small (the normals are those of a contact), but
      // the two certified proxies find no overlap, each to within its own tolerance (kProxyTolerance
      // * certificate_tolerance * L, the same scale): the distance is within that of the gap found.
      res.status = Status::Solved;
    } else {
      res.status = Status::IterationLimit;
    }
  }
};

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
  int dual_iterations = 0;  // the ellipsoid pair's dual solve, when it did not certify
  if (is_ellipsoid(a) && is_ellipsoid(b)) {
    // the warm points' gap is the previous normal; cold: the centre direction
    const bool w = warm && warm->valid;
    const Vec n0 = w ? Vec((pb.R * warm->dir_b + pb.t) - (pa.R * warm->dir_a + pa.t)) : Vec(pb.t - pa.t);
    if (ellipsoid_distance(a, pa, b, pb, n0, st.certificate_tolerance * L, st, res, dual_iterations)) return res;
  }
  Vec da, db;
  start_directions<SQ>(pa, pb, warm, da, db);
  DistanceAnswer<SQ> ans(a, pa, b, pb, st.certificate_tolerance * L, res);

  const DistanceSolve<SQ> ds = distance_newton(a, pa, b, pb, da, db, st);
  res.iterations = dual_iterations + ds.iterations;
  // Solved = certified: a support-function lower bound within tol of the distance between the
  // two surface points (disjoint), or the two points touch to within tol.
  const double lb = ans.lower_at(ds, ans.lb_dir);
  // Two surface points that coincide do not certify anything: an overlapping pair's Newton solve
  // can converge onto a point of the intersection curve (d ~ 0). Only a positive support-function
  // bound within tol of d makes the pair disjoint here; touching and overlapping pairs go on to
  // GJK and the critical-proxy classification below.
  if (lb > 0.0 && ds.dist - lb <= ans.tol) {
    ans.fill(ds);
    ans.set_bound(lb);
    res.status = Status::Solved;
    return res;
  }
  if (st.fallback_iterations > 0 && (st.max_iterations >= kMinFallbackBudget || ds.converged) &&
      ans.gjk_fallback(ds, st))
    return res;
  CriticalProxyResult<SQ::Dim> cab, cba;
  if (!ans.overlapping(st, cab, cba)) ans.restart_from_proxies(ds, cab, cba, st);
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
CriticalProxy3 critical_proxy_newton(const Superquadric3& a, const Pose3& pa, const Superquadric3& b, const Pose3& pb,
                                     const Vec3* warm, const ProximitySettings& st) noexcept {
  return critical_proxy_impl<Superquadric3, false>(a, pa, b, pb, warm, st);
}

double box_distance_bound(const Vec3& a, const Pose3& pa, const Vec3& b, const Pose3& pb) noexcept {
  const Vec3 d = pb.t - pa.t;
  double lb = d.norm() - a.norm() - b.norm();
  const Mat3 C = pa.R.transpose() * pb.R;  // B's axes in A's frame
  const Vec3 dA = pa.R.transpose() * d, dB = pb.R.transpose() * d;
  for (int k = 0; k < 3; ++k) {
    lb = std::max(lb, std::fabs(dA[k]) - a[k] - C.row(k).cwiseAbs().dot(b));  // A's face normal k
    lb = std::max(lb, std::fabs(dB[k]) - b[k] - C.col(k).cwiseAbs().dot(a));  // B's face normal k
  }
  return lb;
}

BoxSeparation box_separation(const Vec3& a, const Pose3& pa, const Vec3& b, const Pose3& pb) noexcept {
  const Vec3 d = pa.t - pb.t;
  BoxSeparation out;
  out.distance = -std::numeric_limits<double>::infinity();
  // The gap along a unit axis n (world): |n.d| - s_A(n) - s_B(n), the supports in each box's frame.
  auto consider = [&](const Vec3& n) {
    const Vec3 na = pa.R.transpose() * n, nb = pb.R.transpose() * n;
    const double nd = n.dot(d);
    const double gap = std::fabs(nd) - box_support(a, na) - box_support(b, nb);
    if (gap > out.distance) {
      out.distance = gap;
      out.axis = nd < 0.0 ? Vec3(-n) : n;
    }
  };
  for (int k = 0; k < 3; ++k) {
    consider(pa.R.col(k));
    consider(pb.R.col(k));
  }
  const double dn = d.norm();
  if (dn > 1e-12) consider(d / dn);
  const Vec3 na = pa.R.transpose() * out.axis;
  for (int k = 0; k < 3; ++k) out.vertex_a[k] = na[k] > 0.0 ? -a[k] : a[k];
  return out;
}

SetClearance set_clearance(const Superquadric3* A, const Pose3* pa, int na, const Superquadric3* B,
                           const Pose3* pb, int nb, double exact_below) noexcept {
  SetClearance out;
  out.distance = std::numeric_limits<double>::infinity();
  if (na <= 0 || nb <= 0) return out;
  // A pair whose boxes may overlap (bound <= 0) is always solved: an intersecting pair's -penetration
  // is not bounded by its box separation, so it may not be culled either.
  exact_below = std::max(exact_below, 0.0);
  auto bound = [&](int i, int j) { return box_distance_bound(A[i].a(), pa[i], B[j].a(), pb[j]); };
  auto solve = [&](int i, int j) {
    const ClosestPoints3 c = closest_points(A[i], pa[i], B[j], pb[j]);
    ++out.solved_pairs;
    if (c.status != Status::Solved && c.status != Status::Intersecting) out.exact = false;
    if (c.distance < out.distance) {
      out.distance = c.distance;
      out.a = i;
      out.b = j;
      out.point_a = c.point_a;
      out.point_b = c.point_b;
    }
  };
  // The smallest bound first: a good incumbent prunes most of the others.
  int i0 = 0, j0 = 0;
  double lb0 = std::numeric_limits<double>::infinity();
  for (int i = 0; i < na; ++i)
    for (int j = 0; j < nb; ++j) {
      const double lb = bound(i, j);
      if (lb < lb0) {
        lb0 = lb;
        i0 = i;
        j0 = j;
      }
    }
  if (lb0 > exact_below) {  // every pair culled: the smallest bound is the value
    out.distance = lb0;
    return out;
  }
  solve(i0, j0);
  for (int i = 0; i < na; ++i)
    for (int j = 0; j < nb; ++j) {
      if (i == i0 && j == j0) continue;
      const double lb = bound(i, j);
      // Cannot be closer: its distance is >= lb. Not for lb <= 0: an overlapping pair's signed distance is
      // -penetration (a radial depth, proximity.hpp), which its bound does not limit from below.
      if (lb > 0.0 && lb >= out.distance) continue;
      if (lb > exact_below) {            // culled: its bound is the value unless a solved pair is closer
        out.distance = lb;
        out.a = out.b = -1;
        continue;
      }
      solve(i, j);
    }
  return out;
}

}  // namespace sqam
