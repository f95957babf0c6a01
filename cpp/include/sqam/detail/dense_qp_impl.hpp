#pragma once
/// \file detail/dense_qp_impl.hpp
/// Definitions of DenseQP's members (the API and the method are in dense_qp.hpp). dense_qp.cpp
/// instantiates DenseQP<16, 256> and DenseQP<9, 252>; to use other capacities include this header in exactly one
/// translation unit and write `template class sqam::DenseQP<N, M>;` there.
///
/// Reading order: solve() -> solve_impl(), the dual active-set loop over named phases
/// (stationary_point, dual_unbounded, remove_blocking, most_violated, move_quadratic_row,
/// add_constraint / dependent_step); build(), transform() and seed() set a solve up; the LDL'
/// upkeep of the working set (append_column, append_row, remove_position) and finish(), which
/// writes the result and its certificate, surround it.

#include <sqam/dense_qp.hpp>
#include <sqam/detail/float_compare.hpp>

#include <algorithm>
#ifndef SQAM_PHASE_TIMERS  // CMake option of the same name (docs/firmware.md); hosted default on
#define SQAM_PHASE_TIMERS 1
#endif
#if SQAM_PHASE_TIMERS
#include <chrono>
#endif
#include <cmath>
#include <cstring>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#ifdef SQAM_QP_TRACE  // developer tracing of the working set; never in production builds
#include <cstdio>
#endif

#ifdef EIGEN_RUNTIME_NO_MALLOC
#define SQAM_QP_NO_MALLOC_GUARD ::sqam::detail::QPNoMallocGuard sqam_qp_no_malloc_guard_
#else
#define SQAM_QP_NO_MALLOC_GUARD
#endif

namespace sqam {
namespace detail {

#ifdef EIGEN_RUNTIME_NO_MALLOC
/// Makes Eigen assert on heap use for the guarded scope (restored on every exit path).
struct QPNoMallocGuard {
  QPNoMallocGuard() noexcept { Eigen::internal::set_is_malloc_allowed(false); }
  ~QPNoMallocGuard() { Eigen::internal::set_is_malloc_allowed(true); }
};
#endif

#if defined(__SSE2__)
/// Dot product in two lanes (even / odd k), lanes added, then the odd tail entry: the same
/// order in dot() and dot4(), so four dot() calls and one dot4() give identical bits.
inline double dot(const double* a, const double* b, int n) noexcept {
  __m128d s = _mm_setzero_pd();
  int k = 0;
  for (; k + 2 <= n; k += 2) s = _mm_add_pd(s, _mm_mul_pd(_mm_loadu_pd(a + k), _mm_loadu_pd(b + k)));
  double r = _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
  if (k < n) r += a[k] * b[k];
  return r;
}

/// Four dot products a_r . b (rows a + r * stride, r = 0..3) at once, each in dot()'s order;
/// the four independent chains overlap (the row residual pass is the solver's main cost).
/// NFix > 0: n = NFix known at compile time (the loop unrolls; same operations, same bits).
template <int NFix = 0>
inline void dot4(const double* a, int stride, const double* b, int n_rt, double* out) noexcept {
  const int n = NFix > 0 ? NFix : n_rt;
  const double* a0 = a;
  const double* a1 = a + stride;
  const double* a2 = a + 2 * stride;
  const double* a3 = a + 3 * stride;
  __m128d s0 = _mm_setzero_pd(), s1 = _mm_setzero_pd(), s2 = _mm_setzero_pd(), s3 = _mm_setzero_pd();
  int k = 0;
  for (; k + 2 <= n; k += 2) {
    const __m128d bk = _mm_loadu_pd(b + k);
    s0 = _mm_add_pd(s0, _mm_mul_pd(_mm_loadu_pd(a0 + k), bk));
    s1 = _mm_add_pd(s1, _mm_mul_pd(_mm_loadu_pd(a1 + k), bk));
    s2 = _mm_add_pd(s2, _mm_mul_pd(_mm_loadu_pd(a2 + k), bk));
    s3 = _mm_add_pd(s3, _mm_mul_pd(_mm_loadu_pd(a3 + k), bk));
  }
  __m128d r01 = _mm_add_pd(_mm_unpacklo_pd(s0, s1), _mm_unpackhi_pd(s0, s1));
  __m128d r23 = _mm_add_pd(_mm_unpacklo_pd(s2, s3), _mm_unpackhi_pd(s2, s3));
  if (k < n) {
    const __m128d bk = _mm_set1_pd(b[k]);
    r01 = _mm_add_pd(r01, _mm_mul_pd(_mm_set_pd(a1[k], a0[k]), bk));
    r23 = _mm_add_pd(r23, _mm_mul_pd(_mm_set_pd(a3[k], a2[k]), bk));
  }
  _mm_storeu_pd(out, r01);
  _mm_storeu_pd(out + 2, r23);
}
#else
inline double dot(const double* a, const double* b, int n) noexcept {
  double s0 = 0.0, s1 = 0.0;
  int k = 0;
  for (; k + 2 <= n; k += 2) {
    s0 += a[k] * b[k];
    s1 += a[k + 1] * b[k + 1];
  }
  double r = s0 + s1;
  if (k < n) r += a[k] * b[k];
  return r;
}

template <int NFix = 0>
inline void dot4(const double* a, int stride, const double* b, int n_rt, double* out) noexcept {
  const int n = NFix > 0 ? NFix : n_rt;
  for (int r = 0; r < 4; ++r) out[r] = dot(a + r * stride, b, n);
}
#endif

inline bool finite(double v) noexcept { return std::isfinite(v); }

/// For a 4-bit mask of flagged rows: the offsets 0..3 of its set bits, in order, as four int16
/// (little-endian, unused lanes 0), and their count (the residual pass's compressed append).
constexpr std::uint64_t cand_offsets(unsigned mk) noexcept {
  std::uint64_t o = 0;
  int lane = 0;
  for (unsigned r = 0; r < 4; ++r)
    if (mk & (1u << r)) o |= std::uint64_t(r) << (16 * lane++);
  return o;
}
constexpr std::uint64_t kCandOffsets[16] = {
    cand_offsets(0),  cand_offsets(1),  cand_offsets(2),  cand_offsets(3),  cand_offsets(4),  cand_offsets(5),
    cand_offsets(6),  cand_offsets(7),  cand_offsets(8),  cand_offsets(9),  cand_offsets(10), cand_offsets(11),
    cand_offsets(12), cand_offsets(13), cand_offsets(14), cand_offsets(15)};
constexpr std::uint8_t kCandCount[16] = {0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4};

/// Lower Cholesky P = L L' of the leading n x n block (lower triangle read). False if P is not
/// numerically positive definite: a pivot below 1e-14 of its diagonal entry (condition ~1e14).
/// Only the lower triangle of L's leading block is written (only the diagonal for a diagonal
/// P); the solves below read nothing else. On failure L(j, j) = 0 at the failing column j.
template <class Mat>
bool cholesky(const Mat& P, Mat& L, int n, bool diagonal) noexcept {
  if (diagonal) {
    for (int j = 0; j < n; ++j) {
      if (!(P(j, j) > 0.0)) {
        L(j, j) = 0.0;
        return false;
      }
      L(j, j) = std::sqrt(P(j, j));
    }
    return true;
  }
  for (int j = 0; j < n; ++j) {
    double a = P(j, j);
    for (int k = 0; k < j; ++k) a -= L(j, k) * L(j, k);
    if (!(a > 1e-14 * P(j, j)) || !(P(j, j) > 0.0)) {
      L(j, j) = 0.0;
      return false;
    }
    const double ljj = std::sqrt(a);
    L(j, j) = ljj;
    for (int i = j + 1; i < n; ++i) {
      double b = P(i, j);
      for (int k = 0; k < j; ++k) b -= L(i, k) * L(j, k);
      L(i, j) = b / ljj;
    }
  }
  return true;
}

/// Solve L y = b in place (L lower, column-major fixed matrix), leading n entries.
template <class Mat>
void forward(const Mat& L, double* b, int n, bool diagonal) noexcept {
  if (diagonal) {
    for (int i = 0; i < n; ++i) b[i] /= L(i, i);
    return;
  }
  for (int i = 0; i < n; ++i) {
    double s = b[i];
    for (int k = 0; k < i; ++k) s -= L(i, k) * b[k];
    b[i] = s / L(i, i);
  }
}

/// Solve L' y = b in place.
template <class Mat>
void backward(const Mat& L, double* b, int n, bool diagonal) noexcept {
  if (diagonal) {
    for (int i = 0; i < n; ++i) b[i] /= L(i, i);
    return;
  }
  for (int i = n - 1; i >= 0; --i) {
    double s = b[i];
    for (int k = i + 1; k < n; ++k) s -= L(k, i) * b[k];
    b[i] = s / L(i, i);
  }
}

}  // namespace detail

namespace detail {
/// validate() with the Cholesky factor as output; `rows` = false skips the O(mn) scan of G and
/// h (solve() detects non-finite rows from their norms and only then rescans).
template <int NMax, int MMax, int RhoRows>
ValidationError validate_core(const DenseQPProblem<NMax, MMax, RhoRows>& p, typename DenseQPProblem<NMax, MMax, RhoRows>::MatN& L,
                              bool rows) noexcept {
  using VE = ValidationError;
  if (p.n < 1 || p.n > NMax) return VE{Error::InvalidDimension, "n", -1, double(p.n)};
  if (p.m < 0 || p.m > MMax) return VE{Error::InvalidDimension, "m", -1, double(p.m)};
  const int n = p.n;
  for (int i = 0; i < n; ++i)
    for (int j = p.diagonal_P ? i : 0; j <= i; ++j)  // a diagonal P: only the diagonal is read
      if (!detail::finite(p.P(i, j))) return VE{Error::NonFiniteInput, "P", i * n + j, p.P(i, j)};
  for (int j = 0; j < n; ++j)
    if (!detail::finite(p.q[j])) return VE{Error::NonFiniteInput, "q", j, p.q[j]};
  // Without the row scan only soft rows are read: start at the first one (memchr: a bool is
  // one byte, 0 or 1), and with shared penalties (RhoRows = 1) the first one is the only check.
  static_assert(sizeof(bool) == 1, "soft flags are scanned as bytes");
  int i0 = 0;
  if (!rows) {
    const void* first = std::memchr(p.soft.data(), 1, static_cast<std::size_t>(p.m));
    i0 = first == nullptr ? p.m : int(static_cast<const bool*>(first) - p.soft.data());
  }
  const int i_end = !rows && RhoRows == 1 ? std::min(p.m, i0 + 1) : p.m;
  for (int i = i0; i < i_end; ++i) {
    if (rows) {
      for (int j = 0; j < n; ++j)
        if (!detail::finite(p.G(i, j))) return VE{Error::NonFiniteInput, "G", i * n + j, p.G(i, j)};
      if (!detail::finite(p.h[i])) return VE{Error::NonFiniteInput, "h", i, p.h[i]};
    }
    if (p.soft[i]) {
      const double r1 = p.penalty_l1(i), r2 = p.penalty_l2(i);
      if (!detail::finite(r1) || r1 < 0.0) return VE{Error::InvalidParameter, "rho_linear", i, r1};
      if (!detail::finite(r2) || r2 < 0.0) return VE{Error::InvalidParameter, "rho_quadratic", i, r2};
    }
  }
  if (p.has_bounds)
    for (int j = 0; j < n; ++j) {
      // -inf / +inf mean "no bound"; NaN and a bound on the wrong infinity are misuse.
      if (!(p.lb[j] < std::numeric_limits<double>::infinity()))  // NaN or +inf
        return VE{Error::NonFiniteInput, "lb", j, p.lb[j]};
      if (!(p.ub[j] > -std::numeric_limits<double>::infinity()))  // NaN or -inf
        return VE{Error::NonFiniteInput, "ub", j, p.ub[j]};
    }
  if (!detail::cholesky(p.P, L, n, p.diagonal_P)) {
    int j = 0;
    for (; j < n; ++j)
      if (!(L(j, j) > 0.0)) break;
    const int jj = std::min(j, n - 1);
    return VE{Error::NotPositiveDefinite, "P", jj * n + jj, p.P(jj, jj)};
  }
  return VE{};
}
}  // namespace detail

template <int NMax, int MMax, int RhoRows>
ValidationError validate(const DenseQPProblem<NMax, MMax, RhoRows>& p) noexcept {
  typename DenseQPProblem<NMax, MMax, RhoRows>::MatN L;
  return detail::validate_core(p, L, true);
}

template <int NMax, int MMax, int RhoRows>
ValidationError DenseQP<NMax, MMax, RhoRows>::setup(int n, int m, const DenseQPSettings& s) noexcept {
  if (n < 1 || n > NMax) return {Error::InvalidDimension, "n", -1, double(n)};
  if (m < 0 || m > MMax) return {Error::InvalidDimension, "m", -1, double(m)};
  if (s.max_iterations < 1) return {Error::InvalidParameter, "max_iterations", -1, double(s.max_iterations)};
  if (!(s.primal_tol > 0.0) || !detail::finite(s.primal_tol)) return {Error::InvalidParameter, "primal_tol", -1, s.primal_tol};
  if (!(s.dual_tol > 0.0) || !detail::finite(s.dual_tol)) return {Error::InvalidParameter, "dual_tol", -1, s.dual_tol};
  if (!(s.singular_tol > 0.0) || !(s.singular_tol < 1.0)) return {Error::InvalidParameter, "singular_tol", -1, s.singular_tol};
  if (!(s.zero_row_tol >= 0.0) || !detail::finite(s.zero_row_tol)) return {Error::InvalidParameter, "zero_row_tol", -1, s.zero_row_tol};
  set_ = s;
  // The fields are reset in place to DenseQPProblem's defaults: `prob_ = Problem{}` would build
  // a whole Problem (25 kB at <9, 252>) on the caller's stack first.
  Problem& p = prob_;
  p.n = n;
  p.m = m;
  p.diagonal_P = false;
  p.has_bounds = false;
  p.P.setIdentity();
  p.q.setZero();
  p.G.setZero();
  p.h.setZero();
  p.lb.setConstant(-std::numeric_limits<double>::infinity());
  p.ub.setConstant(std::numeric_limits<double>::infinity());
  p.soft.fill(false);
  p.rho_linear.setZero();
  p.rho_quadratic.setZero();
  last_.size = 0;
  cache_n_ = 0;
  return {};
}

// ------------------------------------------------------------------ per-solve transformation
// Only the Cholesky factor of P and L^-1 q are computed up front. Everything per row is lazy:
// the x-space norm |g_i| (scale of the primal check, zero-row test) is computed the first time
// row i is violated or seeded, and the normalized least-distance form (transform()) the first
// time it enters the working set. A row that is never violated costs one dot product per
// primal check and nothing else. Non-finite rows are caught by the first residual pass (a NaN
// or Inf entry of G or h makes h_i - g_i x non-finite for any finite x) and by seed().
template <int NMax, int MMax, int RhoRows>
bool DenseQP<NMax, MMax, RhoRows>::build(Result& out) noexcept {
  const ValidationError e = detail::validate_core(prob_, Lp_, false);
  if (!e.ok()) {
    out.error = e;
    return false;
  }
  out.error = ValidationError{};
  const Problem& p = prob_;
  const int n = p.n, m = p.m;
  n_ = n;
  rows_ = m + (p.has_bounds ? 2 * n : 0);
  for (int j = 0; j < n; ++j) inv_diag_[j] = 1.0 / Lp_(j, j);
  for (int j = 0; j < n; ++j) v_[j] = p.q[j];
  detail::forward(Lp_, v_.data(), n, p.diagonal_P);
  lam_scale_ = 1.0;
  for (int j = 0; j < n; ++j) lam_scale_ = std::max(lam_scale_, 1.0 + std::fabs(v_[j]));
  zero_row_relaxed_ = false;
  zero_row_infeasible_ = false;
  input_bad_ = false;
  rows_checked_ = false;
  n_off_ = 0;
  // Whole-byte stores (the bit-field members one by one were read-modify-writes): the two
  // possible bytes are formed once and selected per row (a loop the compiler vectorizes).
  {
    static_assert(sizeof(RowBits) == 1, "one flag byte a row");
    const RowBits hard = row_bits(kHard, 0), soft = row_bits(kSoft, 0);
    unsigned char hb, sb;
    std::memcpy(&hb, &hard, 1);
    std::memcpy(&sb, &soft, 1);
    unsigned char* bits = reinterpret_cast<unsigned char*>(rb_.data());
    const bool* is_soft = p.soft.data();
    for (int i = 0; i < m; ++i) bits[i] = is_soft[i] ? sb : hb;
  }
  std::fill_n(state_.begin(), rows_, std::uint8_t(kInactive));
  if (p.has_bounds) {
    const double inf = std::numeric_limits<double>::infinity();
    for (int j = 0; j < n; ++j) {
      const int iu = m + j, il = m + n + j;
      rb_[iu] = row_bits(p.ub[j] >= inf ? kOff : kHard, 1);  // ub = +inf: no upper bound
      rb_[il] = row_bits(p.lb[j] <= -inf ? kOff : kHard, 1);
      gn2_[iu] = gn2_[il] = 1.0;
    }
  }
  return true;
}

// |g_i|^2 of row i < m on first use, and the zero-row test: 0 x <= h holds for every x if
// h >= 0 and for none if h < 0 (hard: infeasible; soft: relaxed by -h). False if the row is
// off (zero) or not finite (input_bad_).
template <int NMax, int MMax, int RhoRows>
bool DenseQP<NMax, MMax, RhoRows>::ensure_norm(int i) noexcept {
  if (rb_[i].normed) return rb_[i].kind != kOff;
  rb_[i].normed = 1;
  const Problem& p = prob_;
  const double* g = p.G.data() + i * NMax;
  const double g2 = detail::dot(g, g, n_);
  gn2_[i] = g2;
  if (!detail::finite(g2) || !detail::finite(p.h[i])) {
    input_bad_ = true;
    rb_[i].kind = kOff;
    ++n_off_;
    return false;
  }
  const double zero = set_.zero_row_tol;
  if (!(g2 > zero * zero)) {
    rb_[i].kind = kOff;
    ++n_off_;
    if (p.h[i] < 0.0) (p.soft[i] ? zero_row_relaxed_ : zero_row_infeasible_) = true;
    return false;
  }
  return true;
}

// Why the rows were rejected: validate() names a NaN / Inf entry; a finite row whose product
// with x overflows is named by its residual.
template <int NMax, int MMax, int RhoRows>
Status DenseQP<NMax, MMax, RhoRows>::reject(Result& out) noexcept {
  out.error = validate(prob_);
  if (out.error.ok()) {
    int bad = 0;
    for (int i = 0; i < prob_.m; ++i)
      if (!detail::finite(res_[i]) || (rb_[i].normed && !detail::finite(gn2_[i]))) {
        bad = i;
        break;
      }
    out.error = ValidationError{Error::NonFiniteInput, "G", bad * n_, res_[bad]};
  }
  cache_n_ = 0;
  return invalid_result(out);
}

template <int NMax, int MMax, int RhoRows>
Status DenseQP<NMax, MMax, RhoRows>::invalid_result(Result& out) noexcept {
  out.status = Status::InvalidInput;
  out.x.setZero();
  out.y.setZero();
  out.z.setZero();
  out.slack.setZero();
  out.info = DenseQPInfo{};
  out.active_set.size = 0;
  return out.status;
}

// Row i in u-space, unnormalized: a = L^-1 g_i' (g_i of a bound row is +-e_j); returns |a|^2.
// transform() and every later reader of the normalized row m_i = a / |a| (row_m) go through
// here, so the row is recomputed with the same operations in the same order (same bits).
template <int NMax, int MMax, int RhoRows>
double DenseQP<NMax, MMax, RhoRows>::row_raw(int i, double* a) const noexcept {
  const Problem& p = prob_;
  const int n = n_, m = p.m;
  double e_j[NMax];
  const double* g;
  if (i < m) {
    g = p.G.data() + i * NMax;
  } else {
    const bool upper = i < m + n;
    const int j = upper ? i - m : i - m - n;
    for (int k = 0; k < n; ++k) e_j[k] = 0.0;
    e_j[j] = upper ? 1.0 : -1.0;
    g = e_j;
  }
  double nrm2 = 0.0;
  if (p.diagonal_P) {
    for (int k = 0; k < n; ++k) {
      const double ak = g[k] * inv_diag_[k];
      a[k] = ak;
      nrm2 += ak * ak;
    }
  } else {
    for (int k = 0; k < n; ++k) {
      double ak = g[k];
      for (int l = 0; l < k; ++l) ak -= Lp_(k, l) * a[l];
      ak *= inv_diag_[k];
      a[k] = ak;
      nrm2 += ak * ak;
    }
  }
  return nrm2;
}

// The normalized row m_i (|m_i| = 1) of a transform()ed row: a * (1 / w_i), w_i = |a|. Returns
// |a|^2. O(n) for a diagonal P, O(n^2 / 2) for a dense one; nothing per row is stored.
template <int NMax, int MMax, int RhoRows>
double DenseQP<NMax, MMax, RhoRows>::row_m(int i, double* mi) const noexcept {
  const double nrm2 = row_raw(i, mi);
  const double inv = 1.0 / w_[i];
  for (int k = 0; k < n_; ++k) mi[k] *= inv;
  return nrm2;
}

// Normalized rho2 of a transform()ed row (0 unless soft): rho2_i w_i^2, rounded as it was
// first formed (transform(): rho2 |a|^2 with nrm2 = |a|^2 from row_raw / row_m; a row taken over
// from the last factor in seed(): rho2 w w). rho2(i) recomputes |a|^2 when it is needed.
template <int NMax, int MMax, int RhoRows>
double DenseQP<NMax, MMax, RhoRows>::rho2(int i, double nrm2) const noexcept {
  if (rb_[i].kind != kSoft) return 0.0;
  const double r = prob_.penalty_l2(i);
  return rb_[i].ready == kReadyReused ? r * w_[i] * w_[i] : r * nrm2;
}

template <int NMax, int MMax, int RhoRows>
double DenseQP<NMax, MMax, RhoRows>::rho2(int i) const noexcept {
  if (rb_[i].kind != kSoft) return 0.0;
  if (rb_[i].ready == kReadyReused) return rho2(i, 0.0);
  double a[NMax];
  return rho2(i, row_raw(i, a));
}

// m_i' = L^-1 g_i', normalized to |m_i| = 1; d_i = (h_i + m_i v) / |m_i| (unnormalized m_i).
template <int NMax, int MMax, int RhoRows>
bool DenseQP<NMax, MMax, RhoRows>::transform(int i, double* mi_out) noexcept {
  if (rb_[i].ready) return false;
  const Problem& p = prob_;
  const int n = n_, m = p.m;
  double hi;
  if (i < m) {
    hi = p.h[i];
  } else {
    const bool upper = i < m + n;
    const int j = upper ? i - m : i - m - n;
    hi = upper ? p.ub[j] : -p.lb[j];
  }
  double mi[NMax];
  const double nrm2 = row_raw(i, mi);
  const double nrm = std::sqrt(nrm2);  // > 0: g != 0 and L is nonsingular
  const double inv = 1.0 / nrm;
  double mv = 0.0;
  for (int k = 0; k < n; ++k) {
    mi[k] *= inv;
    mv += mi[k] * v_[k];
  }
  d_[i] = hi * inv + mv;
  lam_scale_ = std::max(lam_scale_, 1.0 + std::fabs(d_[i]));
  w_[i] = nrm;
  rb_[i].ready = kReadyTransformed;
  // m_i as row_m() recomputes it (a * (1 / w_i), w_i = nrm: the same multiplications).
  if (mi_out != nullptr)
    for (int k = 0; k < n; ++k) mi_out[k] = mi[k];
  return true;
}

// x = L^-T (u - v) and the residuals h_i - g_i x of every enabled row.
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::primal_residuals() noexcept {
  const Problem& p = prob_;
  const int n = n_, m = p.m;
  for (int c = 0; c < n; ++c) x_[c] = u_[c] - v_[c];
  detail::backward(Lp_, x_.data(), n, p.diagonal_P);
  // Residuals, and the rows the primal check has to look at (in index order): violated ones
  // (r < 0) and soft rows at their bound. Branch-free append (most rows hold); the row's kind
  // and state are read before the stores (byte arrays may alias them otherwise).
  int nc = 0;
  const double* G = p.G.data();
  const double* h = p.h.data();
  int i = 0;
  if (n_off_ == 0) {
    // No zero rows (the usual case): every row of G is enabled, no kind to read.
    i = n == 9 ? residual_rows<9>(0, nc) : residual_rows<0>(0, nc);
  }
  for (; i + 4 <= m; i += 4) {
    std::uint8_t kd[4], sa[4];
    for (int r = 0; r < 4; ++r) {
      kd[r] = rb_[i + r].kind;
      sa[r] = state_[i + r];
    }
    double gx[4];
    detail::dot4(G + i * NMax, NMax, x_.data(), n, gx);
    double v[4];
    for (int r = 0; r < 4; ++r) v[r] = kd[r] == kOff ? 0.0 : h[i + r] - gx[r];
    for (int r = 0; r < 4; ++r) res_[i + r] = v[r];
    for (int r = 0; r < 4; ++r) {
      cand_[nc] = static_cast<std::int16_t>(i + r);
      nc += (v[r] < 0.0) | (sa[r] == kAtBound);
    }
  }
  for (; i < m; ++i) {
    const std::uint8_t kd = rb_[i].kind, sa = state_[i];
    const double v = kd == kOff ? 0.0 : h[i] - detail::dot(G + i * NMax, x_.data(), n);
    res_[i] = v;
    cand_[nc] = static_cast<std::int16_t>(i);
    nc += (v < 0.0) | (sa == kAtBound);
  }
  if (p.has_bounds)
    for (int j = 0; j < n; ++j) {
      const int iu = m + j, il = m + n + j;
      res_[iu] = rb_[iu].kind == kOff ? 0.0 : p.ub[j] - x_[j];
      res_[il] = rb_[il].kind == kOff ? 0.0 : x_[j] - p.lb[j];
      cand_[nc] = static_cast<std::int16_t>(iu);
      nc += res_[iu] < 0.0;
      cand_[nc] = static_cast<std::int16_t>(il);
      nc += res_[il] < 0.0;
    }
  nc_ = nc;
  if (!rows_checked_) {
    // First pass of the solve: a NaN / Inf entry of G or h shows as a non-finite residual
    // (r - r is 0 for finite r, NaN otherwise); four sums keep the chain short.
    rows_checked_ = true;
    double acc[4] = {0.0, 0.0, 0.0, 0.0};
    int k = 0;
    for (; k + 4 <= m; k += 4)
      for (int r = 0; r < 4; ++r) acc[r] += res_[k + r] - res_[k + r];
    for (; k < m; ++k) acc[0] += res_[k] - res_[k];
    if (std::isnan(acc[0] + acc[1] + acc[2] + acc[3])) input_bad_ = true;  // the sum is 0 or NaN
  }
}

// Residuals h_i - g_i x of the rows of G from `i` on in blocks of four, appending the
// candidates to cand_ from position nc; all rows enabled (n_off_ == 0). Returns the first row
// not done (m rounded down to a block). NFix: n at compile time (0: n_).
template <int NMax, int MMax, int RhoRows>
template <int NFix>
int DenseQP<NMax, MMax, RhoRows>::residual_rows(int i, int& nc_io) noexcept {
  const Problem& p = prob_;
  const int n = n_, m = p.m;
  const double* G = p.G.data();
  const double* h = p.h.data();
  // x in a local copy: the stores to res_ and cand_ below cannot alias it, so it stays in registers.
  double x[NMax];
  for (int c = 0; c < n; ++c) x[c] = x_[c];
  double* res = res_.data();
  std::int16_t* cand = cand_.data();
  const std::uint8_t* state = state_.data();
  int nc = nc_io;
#if defined(__SSE2__)
  for (; i + 4 <= m; i += 4) {
    double gx[4];
    detail::dot4<NFix>(G + i * NMax, NMax, x, n, gx);
    const __m128d v01 = _mm_sub_pd(_mm_loadu_pd(h + i), _mm_loadu_pd(gx));
    const __m128d v23 = _mm_sub_pd(_mm_loadu_pd(h + i + 2), _mm_loadu_pd(gx + 2));
    _mm_storeu_pd(res + i, v01);
    _mm_storeu_pd(res + i + 2, v23);
    const __m128d zero = _mm_setzero_pd();
    unsigned mk = unsigned(_mm_movemask_pd(_mm_cmplt_pd(v01, zero))) |
                  (unsigned(_mm_movemask_pd(_mm_cmplt_pd(v23, zero))) << 2);
    std::uint32_t st4;
    std::memcpy(&st4, state + i, 4);
    if ((st4 & 0x02020202u) != 0u)  // a soft row at its bound (kAtBound = 2; kRelaxedQuad = 3 is not one)
      for (int r = 0; r < 4; ++r) mk |= unsigned(state[i + r] == kAtBound) << r;
    // Compressed append of the flagged rows (offsets of the set bits, four int16 in one store;
    // cand_ has room: nc <= i).
    const std::uint64_t offs = detail::kCandOffsets[mk] + std::uint64_t(i) * 0x0001000100010001ull;
    std::memcpy(cand + nc, &offs, 8);
    nc += detail::kCandCount[mk];
  }
#endif
  for (; i + 4 <= m; i += 4) {
    double gx[4];
    detail::dot4<NFix>(G + i * NMax, NMax, x, n, gx);
    double v[4];
    for (int r = 0; r < 4; ++r) v[r] = h[i + r] - gx[r];
    for (int r = 0; r < 4; ++r) res[i + r] = v[r];
    // A row is a candidate if it is violated or a soft row at its bound (state kAtBound = 2,
    // kRelaxedQuad = 3: both have bit 1 set, so four states with no such bit need no test each).
    std::uint32_t st4;
    std::memcpy(&st4, state + i, 4);
    const bool any_v = (v[0] < 0.0) | (v[1] < 0.0) | (v[2] < 0.0) | (v[3] < 0.0);
    if (!any_v && (st4 & 0x02020202u) == 0u) continue;  // the usual case: four rows that hold
    for (int r = 0; r < 4; ++r) {
      cand[nc] = static_cast<std::int16_t>(i + r);
      nc += (v[r] < 0.0) | (state[i + r] == kAtBound);
    }
  }
  nc_io = nc;
  return i;
}

template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::clear_working_set() noexcept {
  nf_ = 0;
  n_quad_ = 0;
  metric_identity_ = true;
  f_.setZero();
  ft_.setZero();
  // C_ is only read while the metric is not the identity; factor_metric() sets it.
}

// ------------------------------------------------------------------ metric and factor upkeep
template <int NMax, int MMax, int RhoRows>
bool DenseQP<NMax, MMax, RhoRows>::factor_metric() noexcept {
  const int n = n_;
  n_quad_ = 0;
  MatN H = MatN::Identity();
  for (int i = 0; i < rows_; ++i) {
    if (state_[i] != kRelaxedQuad) continue;
    ++n_quad_;
    double mi[NMax];
    const double r = rho2(i, row_m(i, mi));
    for (int a = 0; a < n; ++a)
      for (int b = 0; b <= a; ++b) H(a, b) += r * mi[a] * mi[b];
  }
  metric_identity_ = n_quad_ == 0;
  if (metric_identity_) {
    C_.setIdentity();
    return true;
  }
  // H >= I, so the factorization cannot fail.
  return detail::cholesky(H, C_, n, false);
}

template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::row_tilde(int i, double* out) const noexcept {
  row_m(i, out);
  if (!metric_identity_) detail::forward(C_, out, n_, false);
}

template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::refactor_working_set() noexcept {
  sync_ft();
  const int nf = nf_;
  nf_ = 0;
  for (int p = 0; p < nf; ++p) {
    const int i = fidx_[p];
    const double lam = lam_[p];
    double y[NMax];
    double dpiv = append_column(i, y);
    if (!(dpiv > 0.0)) dpiv = set_.singular_tol * K_(nf_, nf_);  // safeguard: set was independent
    append_row(i, y, dpiv, lam);
  }
}

// Gram column of row i against the working set, forward-solved: returns the new pivot.
template <int NMax, int MMax, int RhoRows>
double DenseQP<NMax, MMax, RhoRows>::append_column(int i, double* y) noexcept {
  const int k = nf_;
  double* nt = Nt_.data() + k * NMax;
  // A row transformed just now hands over m_i (row_tilde() would recompute the same bits).
  if (!transform(i, nt)) row_tilde(i, nt);
  else if (!metric_identity_) detail::forward(C_, nt, n_, false);
  {
    int p = 0;
    for (; p + 4 <= k; p += 4) detail::dot4(Nt_.data() + p * NMax, NMax, nt, n_, y + p);
    for (; p < k; ++p) y[p] = detail::dot(Nt_.data() + p * NMax, nt, n_);
  }
  for (int p = 0; p < k; ++p) {
    K_(k, p) = y[p];
    K_(p, k) = y[p];
  }
  const double kkk = detail::dot(nt, nt, n_);
  K_(k, k) = kkk;
  double dpiv = kkk;
  for (int p = 0; p < k; ++p) {
    double s = y[p];
    const double* lp = Lf_.data() + p * kK;
    for (int c = 0; c < p; ++c) s -= lp[c] * y[c];
    y[p] = s;
    dpiv -= s * s * iDf_[p];
  }
  if (dpiv < 1e-4 * kkk && k > 0) {
    // K_kk - sum y^2/D cancels badly when the working set is ill-conditioned: recompute the
    // pivot as the squared distance of the row to the span, |nt - Nt' K^-1 kcol|^2.
    double alpha[NMax];
    for (int p = 0; p < k; ++p) alpha[p] = K_(k, p);
    ldl_solve(alpha);
    double r[NMax];
    for (int c = 0; c < n_; ++c) r[c] = nt[c];
    for (int p = 0; p < k; ++p) {
      const double* np = Nt_.data() + p * NMax;
      for (int c = 0; c < n_; ++c) r[c] -= alpha[p] * np[c];
    }
    dpiv = detail::dot(r, r, n_);
  }
  return dpiv;
}

template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::append_row(int i, const double* y, double dpiv, double lam) noexcept {
  const int k = nf_;
  double* lk = Lf_.data() + k * kK;
  for (int p = 0; p < k; ++p) lk[p] = y[p] * iDf_[p];
  Df_[k] = dpiv;
  iDf_[k] = 1.0 / dpiv;
  fidx_[k] = i;
  lam_[k] = lam;
  state_[i] = kFree;
  ++nf_;
}

// Drop working-set position p; LDL' rows above p are unchanged, the rest is recomputed from K.
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::remove_position(int p) noexcept {
  const int k = nf_ - 1;
  const int n = n_;
  for (int a = p; a < k; ++a) {
    fidx_[a] = fidx_[a + 1];
    lam_[a] = lam_[a + 1];
    double* dst = Nt_.data() + a * NMax;
    const double* src = dst + NMax;
    for (int c = 0; c < n; ++c) dst[c] = src[c];
    for (int c = 0; c < p; ++c) Lf_(a, c) = Lf_(a + 1, c);
  }
  for (int a = p; a < k; ++a) {
    for (int b = 0; b <= k; ++b) K_(a, b) = K_(a + 1, b);
  }
  for (int b = p; b < k; ++b)
    for (int a = 0; a < k; ++a) K_(a, b) = K_(a, b + 1);
  nf_ = k;
  for (int a = p; a < k; ++a) {
    double* la = Lf_.data() + a * kK;
    for (int c = p; c < a; ++c) {
      double s = K_(a, c);
      const double* lc = Lf_.data() + c * kK;
      for (int l = 0; l < c; ++l) s -= la[l] * Df_[l] * lc[l];
      la[c] = s * iDf_[c];
    }
    double dd = K_(a, a);
    for (int l = 0; l < a; ++l) dd -= la[l] * la[l] * Df_[l];
    // A subset of independent rows stays independent; guard against round-off only.
    Df_[a] = std::max(dd, set_.singular_tol * 1e-3 * K_(a, a));
    iDf_[a] = 1.0 / Df_[a];
  }
}

template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::ldl_solve(double* b) const noexcept {
  const int k = nf_;
  for (int a = 0; a < k; ++a) {
    const double* la = Lf_.data() + a * kK;
    double s = b[a];
    for (int c = 0; c < a; ++c) s -= la[c] * b[c];
    b[a] = s;
  }
  for (int a = 0; a < k; ++a) b[a] *= iDf_[a];
  for (int a = k - 1; a >= 0; --a) {
    double s = b[a];
    for (int r = a + 1; r < k; ++r) s -= Lf_(r, a) * b[r];
    b[a] = s;
  }
}

// u = -H^-1 (M_F' lambda + f) = -C^-T (Nt' lambda + ft).
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::compute_u(const double* lam, double* u) const noexcept {
  const int n = n_;
  for (int c = 0; c < n; ++c) u[c] = ft_[c];
  for (int p = 0; p < nf_; ++p) {
    const double* nt = Nt_.data() + p * NMax;
    const double l = lam[p];
    for (int c = 0; c < n; ++c) u[c] += l * nt[c];
  }
  if (!metric_identity_) detail::backward(C_, u, n, false);
  for (int c = 0; c < n; ++c) u[c] = -u[c];
}

// ------------------------------------------------------------------ iterative refinement
// The working-set point u = -H^-1 (M_F' lambda + f) is formed from terms that can be far larger
// than u: with relaxed rows of large quadratic weight, f = sum (rho1 - rho2 d) m reaches 1e8 and
// more while u stays O(10), so u (and x) carry an absolute error of eps |f| and the rows of the
// working set, which hold exactly in exact arithmetic, are violated by up to ~1e-7 (found by the
// controller fuzz next to relaxed barrier rows with slack 1e6). One step of iterative
// refinement of the equality-constrained KKT system of the current working set fixes this:
// the residuals are formed in x-space from the caller's data (the rows' residuals exactly to
// rounding of g x - h), the correction is solved with the factors in hand (L of P, C of the
// metric, LDL' of K), and the rows of F then hold to rounding of |g||x| + |h|:
//   x-space stationarity s = P x + q + sum_F y_i g_i + sum_relaxed y_i g_i  (y as in finish())
//   in u-space (u = L'x + L^-1 q): rho_u = L^-1 s, e_i = (g_i x - h_i) / w_i  (i in F)
//   H du + M_F' dl = -rho_u,  M_F du = -e   =>   K dl = e - Nt C^-1 rho_u,
//   du = -C^-T (C^-1 rho_u + Nt' dl).
// Triggered when a working-set row is off by more than primal_tol (O(|F|) check per pass), and
// every pass while rows are relaxed quadratically (the metric is not the identity).
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::refine_if_needed() noexcept {
  const double ptol2 = set_.primal_tol * set_.primal_tol;
  for (int round = 0; round < 2; ++round) {
    bool off = !metric_identity_ && round == 0;
    for (int a = 0; a < nf_ && !off; ++a) {
      const int i = fidx_[a];
      const double r = res_[i];
      off = r * r > ptol2 * gn2_[i];
    }
    if (!off) return;
    refine();
    primal_residuals();
  }
}

template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::refine() noexcept {
  const Problem& p = prob_;
  const int n = n_, m = p.m;
  double s[NMax];
  for (int a = 0; a < n; ++a) {
    double v = p.q[a];
    if (p.diagonal_P) {
      v += p.P(a, a) * x_[a];
    } else {
      for (int b = 0; b < n; ++b) v += (a >= b ? p.P(a, b) : p.P(b, a)) * x_[b];
    }
    s[a] = v;
  }
  // Adds y * g_i (row i of G, or the signed unit row of a bound).
  auto add_row = [&](int i, double y) {
    if (i < m) {
      const double* g = p.G.data() + i * NMax;
      for (int a = 0; a < n; ++a) s[a] += y * g[a];
    } else if (i < m + n) {
      s[i - m] += y;
    } else {
      s[i - m - n] -= y;
    }
  };
  for (int a = 0; a < nf_; ++a) add_row(fidx_[a], lam_[a] / w_[fidx_[a]]);
  for (int i = 0; i < m; ++i) {
    const std::uint8_t sti = state_[i];
    if (sti == kAtBound) add_row(i, p.penalty_l1(i));
    else if (sti == kRelaxedQuad) add_row(i, p.penalty_l1(i) + p.penalty_l2(i) * -res_[i]);
  }
  detail::forward(Lp_, s, n, p.diagonal_P);     // rho_u
  if (!metric_identity_) detail::forward(C_, s, n, false);  // C^-1 rho_u
  double dl[NMax];
  for (int a = 0; a < nf_; ++a) {
    const int i = fidx_[a];
    dl[a] = -res_[i] / w_[i] - detail::dot(Nt_.data() + a * NMax, s, n);
  }
  ldl_solve(dl);
  double du[NMax];
  for (int c = 0; c < n; ++c) du[c] = s[c];
  for (int a = 0; a < nf_; ++a) {
    const double* nt = Nt_.data() + a * NMax;
    for (int c = 0; c < n; ++c) du[c] += dl[a] * nt[c];
  }
  if (!metric_identity_) detail::backward(C_, du, n, false);
  for (int c = 0; c < n; ++c) u_[c] -= du[c];
  for (int a = 0; a < nf_; ++a) lam_[a] += dl[a];
}

template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::seed(const WarmStart& w) noexcept {
  // Relaxed rows first (they fix the metric), then the free rows with zero multipliers,
  // which is dual feasible; dependent rows are skipped. A non-finite seeded row stops the
  // seeding (input_bad_; solve_impl rejects the problem).
  const int m = prob_.m;
  bool quad = false;
  for (int k = 0; k < w.size && k < kRowsMax; ++k) {
    const int i = w.rows[k];
    if (i < 0 || i >= rows_ || !w.relaxed[k] || (i < m && !ensure_norm(i))) {
      if (input_bad_) return;
      continue;
    }
    if (rb_[i].kind != kSoft || state_[i] != kInactive) continue;
    transform(i);
    if (!detail::finite(d_[i])) {
      input_bad_ = true;
      return;
    }
    const double r2 = rho2(i);
    if (r2 > 0.0) {
      state_[i] = kRelaxedQuad;
      quad = true;
      add_fixed(i, rho1(i) - r2 * d_[i], nullptr);
    } else {
      state_[i] = kAtBound;
      add_fixed(i, rho1(i), nullptr);
    }
  }
  if (quad) factor_metric();
  sync_ft();
  // Rows whose data did not change since the last solve keep their factor: the leading
  // positions of the last factor are taken over as they are (only d_i, which depends on h_i
  // and q, is recomputed), and the other unchanged rows are appended first so that they lead
  // the factor next time. Rows that changed are appended after them.
  const int k_end = std::min(w.size, kRowsMax);
  // unchanged[k]: 1 if seed entry k is a free row whose data did not change, 2 once taken
  // over. Kept in cand_, which is free until primal_residuals() rebuilds it (no kRowsMax-sized
  // local on the stack).
  std::int16_t* unchanged = cand_.data();
  const bool reuse = metric_identity_ && cache_usable();
  for (int k = 0; k < k_end; ++k) {
    const int i = w.rows[k];
    unchanged[k] = reuse && !w.relaxed[k] && i >= 0 && i < m && cache_position(i) >= 0 ? 1 : 0;
  }
  if (reuse)
    while (nf_ < cache_n_) {
      // The next cached position must be the next unchanged free row in the seed's order.
      int k = 0;
      for (; k < k_end; ++k)
        if (unchanged[k] && w.rows[k] == cache_rows_[nf_]) break;
      if (k == k_end) break;
      const int i = cache_rows_[nf_];
      if (rb_[i].kind == kOff || state_[i] != kInactive) break;
      unchanged[k] = 2;  // taken over
      rb_[i].normed = 1;    // gn2_[i] is that of the identical row
      // In the identity metric the factor's row nf_ (kept from the last solve) is m_i itself.
      const double* mi = Nt_.data() + nf_ * NMax;
      d_[i] = prob_.h[i] / w_[i] + detail::dot(mi, v_.data(), n_);
      if (!detail::finite(d_[i])) {
        input_bad_ = true;
        return;
      }
      lam_scale_ = std::max(lam_scale_, 1.0 + std::fabs(d_[i]));
      rb_[i].ready = kReadyReused;  // w_[i] is that of the identical row
      state_[i] = kFree;
      lam_[nf_] = 0.0;
      ++nf_;
    }
  for (int pass = 0; pass < 2; ++pass)
    for (int k = 0; k < k_end; ++k) {
      if (unchanged[k] == 2 || (pass == 0) != (unchanged[k] == 1)) continue;
      const int i = w.rows[k];
      if (i < 0 || i >= rows_ || (i < m && !ensure_norm(i))) {
        if (input_bad_) return;
        continue;
      }
      if (rb_[i].kind == kOff || state_[i] != kInactive) continue;
      if (nf_ >= n_) break;
      double y[NMax];
      const double dpiv = append_column(i, y);
      if (!detail::finite(d_[i])) {
        input_bad_ = true;
        return;
      }
      if (dpiv > set_.singular_tol * K_(nf_, nf_)) append_row(i, y, dpiv, 0.0);
    }
}

// The factor of the last solve can be reused if P and n are the same (the rows' normalized
// form depends on P only through its factor) and that factor was built in the identity metric.
template <int NMax, int MMax, int RhoRows>
bool DenseQP<NMax, MMax, RhoRows>::cache_usable() const noexcept {
  const Problem& p = prob_;
  if (cache_n_ == 0 || cache_vars_ != p.n || cache_diag_ != p.diagonal_P) return false;
  const int n = p.n;
  if (p.diagonal_P) {
    for (int j = 0; j < n; ++j)
      if (!detail::exactly_equal(cache_P_(j, j), p.P(j, j))) return false;
  } else {
    for (int a = 0; a < n; ++a)
      for (int b = 0; b <= a; ++b)
        if (!detail::exactly_equal(cache_P_(a, b), p.P(a, b))) return false;
  }
  return true;
}

// Position of row i in the last factor if its G row is bit-identical to the cached copy, else -1.
template <int NMax, int MMax, int RhoRows>
int DenseQP<NMax, MMax, RhoRows>::cache_position(int i) const noexcept {
  for (int a = 0; a < cache_n_; ++a) {
    if (cache_rows_[a] != i) continue;
    const double* g = prob_.G.data() + i * NMax;
    const double* c = cache_g_.data() + a * NMax;
    for (int k = 0; k < n_; ++k)
      if (!detail::exactly_equal(g[k], c[k])) return -1;
    return a;
  }
  return -1;
}

// Remember the factor's rows (leading G rows only; a bound row ends the reusable prefix).
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::save_cache() noexcept {
  const Problem& p = prob_;
  const int n = n_;
  cache_n_ = 0;
  if (!metric_identity_) return;
  cache_vars_ = n;
  cache_diag_ = p.diagonal_P;
  if (p.diagonal_P) {
    for (int j = 0; j < n; ++j) cache_P_(j, j) = p.P(j, j);
  } else {
    for (int a = 0; a < n; ++a)
      for (int b = 0; b <= a; ++b) cache_P_(a, b) = p.P(a, b);
  }
  int a = 0;
  for (; a < nf_; ++a) {
    const int i = fidx_[a];
    if (i >= p.m) break;
    cache_rows_[a] = static_cast<std::int16_t>(i);
    const double* g = p.G.data() + i * NMax;
    double* c = cache_g_.data() + a * NMax;
    for (int k = 0; k < n; ++k) c[k] = g[k];
  }
  cache_n_ = a;
}

// ------------------------------------------------------------------ the dual active-set loop
template <int NMax, int MMax, int RhoRows>
Status DenseQP<NMax, MMax, RhoRows>::solve(Result& out, const WarmStart* warm) noexcept {
  SQAM_QP_NO_MALLOC_GUARD;
#if SQAM_PHASE_TIMERS
  const auto t0 = std::chrono::steady_clock::now();
#endif
  // `warm` may alias out.active_set or last_: it is read by seed() only, before finish() (or
  // reject()) writes either.
  const Status st = solve_impl(out, warm);
#if SQAM_PHASE_TIMERS
  out.info.solve_time_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0).count();
#else
  out.info.solve_time_ns = 0;  // SQAM_PHASE_TIMERS=0: no clock call
#endif
  return st;
}

// The loop (one working-set change or step per iteration, like DAQP's daqp_ldp):
//   1. stationary_point: the minimizer lambda* of the dual over the working set;
//      dual_unbounded: a diverging lambda* undoes a narrow add or reports Infeasible;
//   2. remove_blocking: step towards lambda* up to the first multiplier that leaves;
//   3. most_violated: at lambda*, the primal check picks the row to add; none left: a quadratic
//      slack row moves in or out of the metric (move_quadratic_row), else Solved;
//   4. add_constraint: add the row, or for a dependent row the null-space step
//      (dependent_step), which finds a leaving multiplier or a Farkas certificate.
template <int NMax, int MMax, int RhoRows>
Status DenseQP<NMax, MMax, RhoRows>::solve_impl(Result& out, const WarmStart* warm) noexcept {
  if (!build(out)) return invalid_result(out);
  clear_working_set();
  if (warm != nullptr) seed(*warm);
  if (input_bad_) return reject(out);
  double lstar[NMax];
  int iters = 0;
  int last_add = -1;  // row appended by the previous pass (regular add), else -1
  bool last_add_release = false;
  while (true) {
    if (iters >= set_.max_iterations) {
      finish(out, Status::IterationLimit, iters);
      return out.status;
    }
    ++iters;
#ifdef SQAM_QP_TRACE
    std::printf("it %d nf %d:", iters, nf_);
    for (int p = 0; p < nf_; ++p) std::printf(" %d(%.3g,D%.2g)", fidx_[p], lam_[p], Df_[p]);
    std::printf("\n");
#endif
    stationary_point(lstar);
    const DualCheck dc = dual_unbounded(lstar, last_add, last_add_release);
    last_add = -1;
    if (dc == DualCheck::kUndone) continue;
    if (dc == DualCheck::kUnbounded) {
      finish(out, Status::Infeasible, iters);
      return out.status;
    }
    if (remove_blocking(lstar)) continue;
    for (int p = 0; p < nf_; ++p) lam_[p] = lstar[p];
    compute_u(lam_.data(), u_.data());
    primal_residuals();
    if (input_bad_) return reject(out);
    refine_if_needed();
    const int best = most_violated();
    if (best < 0) {
      if (move_quadratic_row()) continue;
      // Zero rows with h < 0 hold for no x; one that was never violated along the way (only
      // possible for |g| x of the order of |h|) is still found here.
      // (h first: most rows have h >= 0, and the test of a double needs no bit-field read.)
      const double* h = prob_.h.data();
      for (int i = 0; i < prob_.m; ++i)
        if (h[i] < 0.0 && !rb_[i].normed) ensure_norm(i);
      finish(out, Status::Solved, iters, true);
      return out.status;
    }
    const bool release = state_[best] == kAtBound;
    const AddOutcome ao = add_constraint(best);
    if (ao == AddOutcome::kFarkas) {
      finish(out, Status::Infeasible, iters);
      return out.status;
    }
    if (ao == AddOutcome::kAdded) {
      last_add = best;
      last_add_release = release;
    }
  }
}

// f += a m_i and, with nt = C^-1 m_i (row i's Nt_ row), ft += a nt: the fixed part f of M' lambda
// when row i's multiplier is pinned (a = rho1 at the bound, rho1 - rho2 d_i relaxed in the
// metric) or unpinned (a negative).
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::add_fixed(int i, double a, const double* nt) noexcept {
  // In the identity metric nt is m_i (row_tilde() copies it), else m_i is recomputed.
  double buf[NMax];
  const double* mi = nt;
  if (nt == nullptr || !metric_identity_) {
    row_m(i, buf);
    mi = buf;
  }
  for (int c = 0; c < n_; ++c) f_[c] += a * mi[c];
  if (nt != nullptr)
    for (int c = 0; c < n_; ++c) ft_[c] += a * nt[c];
}

// ft = C^-1 f after f or the metric changed as a whole.
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::sync_ft() noexcept {
  for (int c = 0; c < n_; ++c) ft_[c] = f_[c];
  if (!metric_identity_) detail::forward(C_, ft_.data(), n_, false);
}

// 1) Minimizer of the dual over the working set: K lambda* = -(d_F + Nt ft).
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::stationary_point(double* lstar) const noexcept {
  int p = 0;
  for (; p + 4 <= nf_; p += 4) detail::dot4(Nt_.data() + p * NMax, NMax, ft_.data(), n_, lstar + p);
  for (; p < nf_; ++p) lstar[p] = detail::dot(Nt_.data() + p * NMax, ft_.data(), n_);
  for (p = 0; p < nf_; ++p) lstar[p] = -(d_[fidx_[p]] + lstar[p]);
  ldl_solve(lstar);
}

// A dual iterate this large only arises from an (almost) unbounded dual: the hard rows are
// infeasible, or so close to it that no meaningful x exists.
template <int NMax, int MMax, int RhoRows>
typename DenseQP<NMax, MMax, RhoRows>::DualCheck DenseQP<NMax, MMax, RhoRows>::dual_unbounded(const double* lstar, int last_add,
                                                                            bool last_add_release) noexcept {
  bool diverged = false;
  for (int p = 0; p < nf_; ++p) diverged |= !(std::fabs(lstar[p]) <= kLambdaMax * lam_scale_);
  if (!diverged) return DualCheck::kBounded;
  if (last_add < 0 || nf_ == 0 || fidx_[nf_ - 1] != last_add) return DualCheck::kUnbounded;
  // The row just added passed the dependence test only narrowly: undo the add and let the
  // next pass treat it as dependent (null-space step) instead.
  const int i = last_add;
  if (last_add_release) add_fixed(i, rho1(i), Nt_.data() + (nf_ - 1) * NMax);
  remove_position(nf_ - 1);
  state_[i] = last_add_release ? kAtBound : kInactive;
  rb_[i].dep = 1;
  return DualCheck::kUndone;
}

// 2) Ratio test: the first multiplier to reach 0 (or rho1 for soft rows) on the way to
// lambda*; if one does, step there and drop it from the working set.
template <int NMax, int MMax, int RhoRows>
bool DenseQP<NMax, MMax, RhoRows>::remove_blocking(const double* lstar) noexcept {
  const double dtol = set_.dual_tol;
  double t = 1.0;
  int blk = -1;
  std::uint8_t blk_to = kInactive;
  double most_neg = 0.0;
  for (int p = 0; p < nf_; ++p) {
    const int i = fidx_[p];
    const double l = lam_[p], ls = lstar[p];
    if (ls < -dtol) {
      const double tp = std::max(0.0, l) / (std::max(0.0, l) - ls);
      // Ties (typically t = 0 after a warm start) go to the most negative target.
      if (tp < t || (detail::exactly_equal(tp, t) && (blk < 0 || ls < most_neg))) {
        t = tp;
        blk = p;
        blk_to = kInactive;
        most_neg = ls;
      }
    } else if (rb_[i].kind == kSoft && ls > rho1(i) + dtol) {
      const double tp = std::max(0.0, rho1(i) - l) / (ls - std::min(l, rho1(i)));
      if (tp < t || (detail::exactly_equal(tp, t) && blk < 0)) {
        t = tp;
        blk = p;
        blk_to = kAtBound;
      }
    }
  }
  if (blk < 0) return false;
  for (int p = 0; p < nf_; ++p) lam_[p] += t * (lstar[p] - lam_[p]);
  leave_working_set(blk, blk_to);
  return true;
}

// Working-set position p leaves: to kInactive (multiplier 0) or to kAtBound (multiplier
// pinned at rho1, which moves into f).
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::leave_working_set(int p, std::uint8_t to) noexcept {
  const int i = fidx_[p];
  lam_[p] = to == kAtBound ? rho1(i) : 0.0;
  state_[i] = to;
  if (to == kAtBound) add_fixed(i, rho1(i), Nt_.data() + p * NMax);
  remove_position(p);
}

// 3) Primal check in x-space: the most violated inactive row (distance |h - g x| / |g|), or an
// at-bound soft row that now holds; -1 if none. Scores are compared as fractions num / den.
template <int NMax, int MMax, int RhoRows>
int DenseQP<NMax, MMax, RhoRows>::most_violated() noexcept {
  const double ptol = set_.primal_tol, ptol2 = ptol * ptol;
  int best = -1;
  double best_num = 0.0, best_den = 1.0;
  for (int c = 0; c < nc_; ++c) {
    // Candidates from primal_residuals(); off rows have r = 0 and never enter the working set.
    const int i = cand_[c];
    const double r = res_[i];
    const std::uint8_t sti = state_[i];
    double num, den;
    if (sti == kInactive) {
      if (!(r < 0.0)) continue;
      if (!rb_[i].normed && !ensure_norm(i)) continue;  // a zero row: off from now on
      const double g2 = gn2_[i];
      if (!(r * r > ptol2 * g2)) continue;
      num = r * r;
      den = g2;
    } else if (sti == kAtBound) {
      if (!(r > ptol * w_[i])) continue;
      num = r * r;
      den = w_[i] * w_[i];
    } else {
      continue;
    }
    if (best < 0 || num * best_den > best_num * den) {
      best = i;
      best_num = num;
      best_den = den;
    }
  }
#ifdef SQAM_QP_TRACE
  if (best >= 0) std::printf("  most violated %d viol2 %.3g\n", best, best_num / best_den);
#endif
  return best;
}

// Rows with a quadratic slack weight: relaxed ones move into the metric and back, one row per
// pass (the most violated), which keeps the outer loop from oscillating. True if one moved.
template <int NMax, int MMax, int RhoRows>
bool DenseQP<NMax, MMax, RhoRows>::move_quadratic_row() noexcept {
  const double ptol = set_.primal_tol;
  int qbest = -1;
  double qworst = 0.0;
  auto consider = [&](int i) {
    if (rb_[i].kind != kSoft) return;
    double v = 0.0;
    if (state_[i] == kAtBound) v = -res_[i] / w_[i];
    else if (state_[i] == kRelaxedQuad) v = res_[i] / w_[i];
    else return;
    if (v > ptol && v > qworst && rho2(i) > 0.0) {
      qworst = v;
      qbest = i;
    }
  };
  // Without rows in the metric only at-bound rows can move, and they are all candidates
  // (primal_residuals lists them in index order): no pass over every row.
  if (n_quad_ > 0)
    for (int i = 0; i < rows_; ++i) consider(i);
  else
    for (int c = 0; c < nc_; ++c) consider(cand_[c]);
  if (qbest < 0) return false;
  const bool to_quad = state_[qbest] == kAtBound;
  state_[qbest] = to_quad ? kRelaxedQuad : kAtBound;
  const double sgn = to_quad ? -1.0 : 1.0;
  add_fixed(qbest, sgn * rho2(qbest) * d_[qbest], nullptr);
  factor_metric();
  refactor_working_set();
  return true;
}

// 4) Add row `best` to the working set (an at-bound row is released: its pinned multiplier
// leaves f and becomes free). A row dependent on the working set takes the null-space step.
template <int NMax, int MMax, int RhoRows>
typename DenseQP<NMax, MMax, RhoRows>::AddOutcome DenseQP<NMax, MMax, RhoRows>::add_constraint(int best) noexcept {
  const bool release = state_[best] == kAtBound;
  const double lam0 = release ? rho1(best) : 0.0;
  double y[NMax];
  const double dpiv = append_column(best, y);
  if (release) add_fixed(best, -rho1(best), Nt_.data() + nf_ * NMax);
#ifdef SQAM_QP_TRACE
  std::printf("  add %d dpiv %.3g release %d\n", best, dpiv, int(release));
#endif
  if (nf_ < n_ && !rb_[best].dep && dpiv > set_.singular_tol * K_(nf_, nf_)) {
    append_row(best, y, dpiv, lam0);
    return AddOutcome::kAdded;
  }
  return dependent_step(best, release, y) ? AddOutcome::kStepped : AddOutcome::kFarkas;
}

// Dependent row: m_best = sum alpha_p m_p. Along p = sigma (e_best - alpha) the dual is linear
// with slope -|violation| < 0 and u does not move: step until a multiplier leaves (true), or
// find that none can (a Farkas certificate: false, the release undone).
template <int NMax, int MMax, int RhoRows>
bool DenseQP<NMax, MMax, RhoRows>::dependent_step(int best, bool release, double* y) noexcept {
  const double sigma = release ? -1.0 : 1.0;
  const double lam0 = release ? rho1(best) : 0.0;
  double alpha[NMax];
  for (int p = 0; p < nf_; ++p) alpha[p] = K_(nf_, p);
  ldl_solve(alpha);
  double ts = std::numeric_limits<double>::infinity();
  int sblk = -2;  // -2 none, -1 the new row itself, >= 0 a working-set position
  std::uint8_t sto = kInactive;
  // Coefficients at round-off level relative to the largest are not part of the dependency.
  double amax = 0.0;
  for (int p = 0; p < nf_; ++p) amax = std::max(amax, std::fabs(alpha[p]));
  const double azero = 1e-9 * amax;
  for (int p = 0; p < nf_; ++p) {
    const int i = fidx_[p];
    const double dp = -sigma * alpha[p];
    if (dp < -azero) {
      const double tp = std::max(0.0, lam_[p]) / -dp;
      if (tp < ts) { ts = tp; sblk = p; sto = kInactive; }
    } else if (dp > azero && rb_[i].kind == kSoft) {
      const double tp = std::max(0.0, rho1(i) - lam_[p]) / dp;
      if (tp < ts) { ts = tp; sblk = p; sto = kAtBound; }
    }
  }
  if (rb_[best].kind == kSoft && rho1(best) < ts) {
    ts = rho1(best);  // 0 -> rho1 (add) or rho1 -> 0 (release)
    sblk = -1;
    sto = release ? kInactive : kAtBound;
  }
  // A leaving multiplier only found after a step this long is round-off in a coefficient
  // that is zero in exact arithmetic: the ray is unbounded. Feasible problems keep the
  // multipliers below ~scale / sqrt(singular_tol) (working sets are that well conditioned),
  // orders of magnitude under kRayMax * scale.
  if (sblk != -2 && ts * std::max(1.0, amax) > kRayMax * lam_scale_) sblk = -2;
  if (sblk == -2) {
    // No multiplier can leave: sigma*(e_best - alpha) >= 0 is a Farkas certificate.
    if (release) {
      add_fixed(best, rho1(best), nullptr);
      sync_ft();
    }
    return false;
  }
  for (int p = 0; p < nf_; ++p) lam_[p] += ts * (-sigma * alpha[p]);
  const double lam_best = lam0 + sigma * ts;
  if (sblk == -1) {
    state_[best] = sto;
    if (sto == kAtBound) add_fixed(best, rho1(best), Nt_.data() + nf_ * NMax);
    return true;
  }
  const int j = fidx_[sblk];
  state_[j] = sto;
  if (sto == kAtBound) add_fixed(j, rho1(j), Nt_.data() + sblk * NMax);
  remove_position(sblk);
  const double dpiv = append_column(best, y);
  // Independent in exact arithmetic; if round-off says otherwise, drop the row's multiplier
  // (a small dual perturbation; the primal check at the end still certifies the answer).
  if (nf_ < n_ && dpiv > set_.singular_tol * K_(nf_, nf_)) append_row(best, y, dpiv, lam_best);
  else state_[best] = kInactive;
  return true;
}

// ------------------------------------------------------------------ recovery and diagnostics
// finish() reports the solve: x, the multipliers y / z and slacks in the user's scaling, the
// KKT residuals and objective in Info, the working set for the next warm start, the status. Its
// phases accumulate into one KktTally (the operations and their order are those of the single
// function it was: benchmarks/qp_fingerprint.cpp is bit-identical across the split).
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::finish(Result& out, Status st, int iters, bool residuals_current) noexcept {
  const Problem& p = prob_;
  const int n = n_, m = p.m;
  if (!residuals_current) {
    compute_u(lam_.data(), u_.data());
    primal_residuals();
  }
  for (int c = 0; c < n; ++c) out.x[c] = x_[c];
  for (int c = n; c < NMax; ++c) out.x[c] = 0.0;
  DenseQPInfo& info = out.info;
  info = DenseQPInfo{};
  info.iterations = iters;

  KktTally t;
  objective_gradient(out.x.data(), t);
  t.relaxed = zero_row_relaxed_;
  std::fill_n(out.y.data(), m, 0.0);  // entries beyond m are not written (see DenseQPResult)
  std::fill_n(out.slack.data(), m, 0.0);
  // The working set's normalized multipliers, by row: G rows in out.y (replaced by y_i in
  // row_duals), bound rows in lam_b (upper bounds at j, lower at n + j).
  double lam_b[2 * NMax];
  if (p.has_bounds) std::fill_n(lam_b, 2 * n, 0.0);
  for (int a = 0; a < nf_; ++a) {
    const int i = fidx_[a];
    if (i < m) out.y[i] = lam_[a];
    else lam_b[i - m] = lam_[a];
  }
  const int n_relaxed = row_duals(out, t);
  out.z.setZero();
  if (p.has_bounds) bound_duals(out, lam_b, t);
  double dual = 0.0;
  for (int a = 0; a < n; ++a) dual = std::max(dual, std::fabs(t.grad[a]));
  info.max_slack = t.max_slack;
  info.primal_residual = std::max(0.0, t.primal);
  info.dual_residual = dual;
  info.complementarity = t.compl_;
  info.objective = t.obj;

  // Working set for the next solve: the free rows in factor order, then the relaxed ones
  // (row_duals listed those after position nf_).
  WarmStart& ws = out.active_set;
  for (int a = 0; a < nf_; ++a) {
    ws.rows[a] = static_cast<std::int16_t>(fidx_[a]);
    ws.relaxed[a] = false;
  }
  ws.size = nf_ + n_relaxed;
  info.active_set = ws.size;
  copy_warm(ws, last_);
  save_cache();

  if (st == Status::Solved && zero_row_infeasible_) st = Status::Infeasible;
  if (st == Status::Solved && t.relaxed) st = Status::SolvedRelaxed;
  out.status = st;
}

/// grad = P x + q and the quadratic part of the objective, 1/2 x'P x + q'x.
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::objective_gradient(const double* x, KktTally& t) const noexcept {
  const Problem& p = prob_;
  const int n = n_;
  for (int a = 0; a < n; ++a) {
    double s = p.q[a];
    if (p.diagonal_P) {
      s += p.P(a, a) * x[a];
    } else {
      for (int b = 0; b < n; ++b) s += (a >= b ? p.P(a, b) : p.P(b, a)) * x[b];
    }
    t.grad[a] = s;
  }
  double obj = 0.0;
  for (int a = 0; a < n; ++a) obj += 0.5 * (t.grad[a] + p.q[a]) * x[a];
  t.obj = obj;
}

/// The G rows: y_i and the slack of each row (out.y holds the working set's normalized
/// multipliers on entry), their terms in grad, the soft rows' penalties in the objective, the
/// primal residual and complementarity. Rows outside the working set have y = 0 and no slack:
/// only hard rows' feasibility is read (one pass); working-set, relaxed and zero rows take the
/// full path. Lists the relaxed rows in out.active_set after its nf_ free rows; returns how many.
template <int NMax, int MMax, int RhoRows>
int DenseQP<NMax, MMax, RhoRows>::row_duals(Result& out, KktTally& t) noexcept {
  const Problem& p = prob_;
  const int n = n_, m = p.m;
  WarmStart& ws = out.active_set;
  int n_relaxed = 0;
  auto visit = [&](int i) {
    const std::uint8_t sti = state_[i], kd = rb_[i].kind;
    if (sti == kInactive && kd == kHard) {
      t.primal = std::max(t.primal, -res_[i]);
      return;
    }
    if (sti == kInactive && kd == kSoft) return;
    const double* gi = p.G.data() + i * NMax;
    const double r = kd == kOff ? -p.h[i] : -res_[i];  // g_i x - h_i
    double l = 0.0;  // normalized multiplier
    if (sti == kFree) l = out.y[i];
    else if (sti == kAtBound) l = rho1(i);
    else if (sti == kRelaxedQuad) {
      double mi[NMax];
      const double r2 = rho2(i, row_m(i, mi));
      const double sn = detail::dot(mi, u_.data(), n) - d_[i];
      l = rho1(i) + r2 * std::max(0.0, sn);
    }
    if (sti == kAtBound || sti == kRelaxedQuad) {
      ws.rows[nf_ + n_relaxed] = static_cast<std::int16_t>(i);
      ws.relaxed[nf_ + n_relaxed++] = true;
    }
    const double y = sti == kInactive ? 0.0 : l / w_[i];
    out.y[i] = y;
    if (!detail::exactly_equal(y, 0.0))  // inactive rows (y = 0) add nothing, not even -0.0 -> +0.0
      for (int a = 0; a < n; ++a) t.grad[a] += y * gi[a];
    double s = 0.0;
    if (p.soft[i]) {
      // Only rows the solver relaxed carry slack: a held row's round-off is not a relaxation.
      const bool rel = sti == kAtBound || sti == kRelaxedQuad;
      s = rel ? std::max(0.0, r) : 0.0;
      if (kd == kOff) s = std::max(0.0, -p.h[i]);
      if (kd != kOff && s > set_.primal_tol * w_[i]) t.relaxed = true;
      t.obj += p.penalty_l1(i) * s + 0.5 * p.penalty_l2(i) * s * s;
      t.max_slack = std::max(t.max_slack, s);
    } else {
      t.primal = std::max(t.primal, r);
    }
    out.slack[i] = s;
    t.compl_ = std::max(t.compl_, std::fabs(y * (r - s)));
  };
  if (n_off_ > 0 || n_quad_ > 0) {
    for (int i = 0; i < m; ++i) visit(i);
    return n_relaxed;
  }
  // Without zero rows and rows in the metric, a row adds something only if it is in the working
  // set, at its bound or violated (an inactive row that holds has y = 0, and -res_i <= 0 leaves
  // the primal residual as it is). The last residual pass listed the violated and at-bound rows
  // in index order (cand_, the G rows first); merged with the sorted free rows, they are visited
  // in the order of the pass over every row above, so every sum is the same.
  int fr[NMax];
  int nfr = 0;
  for (int a = 0; a < nf_; ++a) {
    const int i = fidx_[a];
    if (i >= m) continue;
    int b = nfr++;
    for (; b > 0 && fr[b - 1] > i; --b) fr[b] = fr[b - 1];
    fr[b] = i;
  }
  int c = 0, f = 0;
  while (true) {
    const int ic = c < nc_ && cand_[c] < m ? cand_[c] : m;
    const int iff = f < nfr ? fr[f] : m;
    const int i = std::min(ic, iff);
    if (i >= m) break;
    c += ic == i;
    f += iff == i;
    visit(i);
  }
  return n_relaxed;
}

/// The bound rows: z = y_upper - y_lower from their normalized multipliers lam_b (upper at j,
/// lower at n + j), their terms in grad, the bounds' primal residual and complementarity.
template <int NMax, int MMax, int RhoRows>
void DenseQP<NMax, MMax, RhoRows>::bound_duals(Result& out, const double* lam_b, KktTally& t) const noexcept {
  const Problem& p = prob_;
  const int n = n_, m = p.m;
  for (int j = 0; j < n; ++j) {
    const int iu = m + j, il = m + n + j;
    const double yu = state_[iu] == kFree ? lam_b[j] / w_[iu] : 0.0;
    const double yl = state_[il] == kFree ? lam_b[n + j] / w_[il] : 0.0;
    out.z[j] = yu - yl;
    t.grad[j] += yu - yl;
    const double ru = out.x[j] - p.ub[j], rl = p.lb[j] - out.x[j];
    t.primal = std::max(t.primal, std::max(ru, rl));
    if (yu > 0.0) t.compl_ = std::max(t.compl_, std::fabs(yu * ru));
    if (yl > 0.0) t.compl_ = std::max(t.compl_, std::fabs(yl * rl));
  }
}

}  // namespace sqam
