#pragma once
/// \file dense_qp.hpp
/// Small dense strictly convex QP, solved by a dual active-set method (Goldfarb-Idnani family):
///
///     min_x  1/2 x' P x + q' x
///     s.t.   G x <= h                (m rows; rows flagged soft may be relaxed, see below)
///            lb <= x <= ub           (optional simple bounds, +-inf = absent; always hard)
///
/// P is dense SPD (only its lower triangle is read), or diagonal (`diagonal_P`: only the
/// diagonal is read, the factorization is a square root). This is the outer-loop QP of the
/// controller (MATH.md §6, paper eq. 22): 9 variables, 12 hard thrust rows plus 8 soft
/// collision rows per obstacle.
///
/// Method. With P = L L' and u = L' x + L^-1 q the problem is a least-distance problem
/// min 1/2 |u|^2 s.t. M u <= d, M = G L^-T; every row is normalized to |m_i| = 1 so slacks are
/// distances in the P-metric and the working-set Gram matrix has a unit diagonal. The dual,
/// min_lambda 1/2 |M' lambda|^2 + d' lambda over lambda >= 0, is solved by an active-set
/// method that keeps lambda dual feasible: solve the Gram system of the working set for the
/// equality-constrained minimizer lambda*, step towards it until a multiplier hits a bound,
/// and once there add the most violated primal row (DAQP's scheme). The primal check runs in
/// x-space on the caller's rows (violation (g_i x - h_i) / |g_i|); a row is mapped to the
/// normalized form only when it first enters the working set, so inactive rows cost one dot
/// product per check (its norm |g_i| too is computed only once it is violated or seeded). Per
/// row only w_i = |L^-1 g_i|, d_i, |g_i|^2 and the residual are stored: m_i is recomputed from
/// G and L where it is read (n multiplies for a diagonal P) with the operations that first
/// formed it, so the results are those of a solver that stores M. When
/// the working set's rows are off by more than primal_tol at its point (cancellation: relaxed
/// rows with large quadratic weights make f ~1e9 |x|), one step of iterative refinement of the
/// working set's KKT system, with residuals formed in x-space, restores them to rounding. A
/// warm start keeps the factor positions of rows that are bit-identical to the last solve's
/// (same P) and refactors the rest. The Gram matrix is kept
/// as an LDL' factor, appended in O(kn) and repaired from the removed position on removal.
/// A row that is linearly dependent on the working set (squared distance to its span below
/// `singular_tol`) is not factored: the dual objective is linear along the null direction, so
/// the multipliers move along it until one leaves; if none can, the hard rows are infeasible
/// (a Farkas certificate, `Status::Infeasible`).
///
/// Soft rows. Row i flagged soft is g_i x - s_i <= h_i, s_i >= 0, with cost
/// rho1_i s_i + 1/2 rho2_i s_i^2. In the dual this bounds the multiplier: 0 <= y_i <= rho1_i
/// while the row holds (s_i = 0), and y_i = rho1_i + rho2_i s_i once it is relaxed. A row at
/// its bound leaves the working set with a fixed multiplier (pure l1, rho2 = 0) or, for rho2 > 0,
/// joins the objective as a quadratic term (the P-metric is updated by rho2 g_i' g_i and
/// refactored, an O(n^3) event that only happens while relaxing). The l1 part makes the penalty
/// exact: if the problem with all rows hard is feasible and its multipliers are below rho1,
/// every slack is 0 and the status is Solved; otherwise SolvedRelaxed and `slack` reports s.
///
/// Real-time contract: `solve()` is noexcept, does not allocate (checked by a counting test
/// and by the EIGEN_RUNTIME_NO_MALLOC build), does no I/O and stops after
/// `max_iterations` working-set changes. Capacities NMax (variables) and MMax (rows of G) are
/// compile-time; the runtime sizes are Problem::n and Problem::m.
///
/// This header is the API; the member definitions are in detail/dense_qp_impl.hpp (compiled once
/// in dense_qp.cpp for DenseQP<16, 256> and DenseQP<9, 252>).

#include <Eigen/Core>

#include <sqam/status.hpp>

#include <array>
#include <cstdint>
#include <limits>

namespace sqam {

/// Solver controls.
struct DenseQPSettings {
  int max_iterations = 1000;     ///< cap on working-set changes per solve [-] (a fully relaxed
                                 ///< soft set needs about 2 per relaxed row)
  double primal_tol = 1e-10;     ///< accepted row violation at the solution, as a distance
                                 ///< (h_i - g_i x) / |g_i| [x]; soft rows at their bound: in
                                 ///< the P-metric [sqrt(cost)]
  double dual_tol = 1e-12;       ///< accepted multiplier sign/bound violation, normalized rows
                                 ///< (y_i |L^-1 g_i|) [sqrt(cost)]
  double singular_tol = 1e-11;   ///< squared distance of a new row to the working-set span
                                 ///< (rows have unit norm) below which it counts as dependent [-]
  double zero_row_tol = 1e-13;   ///< rows with |g_i| below this are treated as 0 x <= h [h / x]
};

/// Problem data, filled in place (the controller writes rows directly). Only the leading
/// n x n / m x n / n / m blocks are read. RhoRows: MMax (default), a penalty pair per row; 1,
/// one pair for every soft row (rho_linear[0], rho_quadratic[0]: the controller's, whose soft rows
/// share the safety settings' penalties; 4 kB less at <9, 252>).
template <int NMax, int MMax, int RhoRows = MMax>
struct DenseQPProblem {
  static_assert(NMax > 0 && MMax >= 0, "capacities must be positive");
  static_assert(RhoRows == MMax || RhoRows == 1, "penalties per row (RhoRows = MMax) or shared (RhoRows = 1)");
  using VecN = Eigen::Matrix<double, NMax, 1>;
  using MatN = Eigen::Matrix<double, NMax, NMax>;
  using MatG = Eigen::Matrix<double, MMax == 0 ? 1 : MMax, NMax, Eigen::RowMajor>;
  using VecM = Eigen::Matrix<double, MMax == 0 ? 1 : MMax, 1>;
  using VecRho = Eigen::Matrix<double, RhoRows == 0 ? 1 : RhoRows, 1>;

  int n = 0;                  ///< number of variables, 1 <= n <= NMax [-]
  int m = 0;                  ///< number of rows of G, 0 <= m <= MMax [-]
  bool diagonal_P = false;    ///< P is diagonal: only its diagonal is read (fast path)
  bool has_bounds = false;    ///< lb / ub are read (entries may be -inf / +inf)
  MatN P = MatN::Identity();  ///< Hessian, SPD; lower triangle read [cost / x^2]
  VecN q = VecN::Zero();      ///< linear cost [cost / x]
  MatG G = MatG::Zero();      ///< constraint rows [h / x]
  VecM h = VecM::Zero();      ///< right-hand sides [h]
  VecN lb = VecN::Constant(-std::numeric_limits<double>::infinity());  ///< lower bounds on x (-inf = none) [x]
  VecN ub = VecN::Constant(std::numeric_limits<double>::infinity());   ///< upper bounds on x (+inf = none) [x]
  std::array<bool, (MMax == 0 ? 1 : MMax)> soft{};  ///< row i may be relaxed
  VecRho rho_linear = VecRho::Zero();     ///< l1 weight rho1 of a soft row's slack [cost / h]
  VecRho rho_quadratic = VecRho::Zero();  ///< l2 weight rho2 of a soft row's slack [cost / h^2]
  /// The penalties of row i (the shared pair when RhoRows = 1).
  double penalty_l1(int i) const noexcept { return rho_linear[RhoRows == 1 ? 0 : i]; }
  double penalty_l2(int i) const noexcept { return rho_quadratic[RhoRows == 1 ? 0 : i]; }
};

/// Working set of a solve, in the combined row numbering: i < m is row i of G,
/// m + j is the upper bound of x_j, m + n + j the lower bound of x_j.
template <int NMax, int MMax>
struct DenseQPWarmStart {
  static constexpr int kRowsMax = MMax + 2 * NMax;
  static_assert(kRowsMax <= 32767, "row indices are stored as int16");
  int size = 0;                                   ///< entries in use [-]
  std::array<std::int16_t, kRowsMax> rows{};      ///< combined row indices
  std::array<bool, kRowsMax> relaxed{};           ///< soft row relaxed (multiplier >= rho1)
};

/// Diagnostics attached to every result.
struct DenseQPInfo {
  int iterations = 0;             ///< working-set changes and steps performed [-]
  int active_set = 0;             ///< rows in the final working set (incl. relaxed) [-]
  double max_slack = 0.0;         ///< largest soft-row slack s_i [h]
  long long solve_time_ns = 0;    ///< wall time of solve(), steady_clock; 0 with SQAM_PHASE_TIMERS=0 [ns]
  double primal_residual = 0.0;   ///< max violation of hard rows and bounds [h], [x]
  double dual_residual = 0.0;     ///< |P x + q + G' y + z|_inf [cost / x]
  double complementarity = 0.0;   ///< max |y_i (g_i x - h_i - s_i)| over rows [cost]
  double objective = 0.0;         ///< 1/2 x'Px + q'x + soft-slack penalties [cost]
};

/// Result of one solve. x is always finite: for Infeasible / IterationLimit it is the primal
/// point of the last dual iterate; for InvalidInput it is zero. Only the leading m entries of
/// y and slack (n of x, z) are results; a solve does not write y and slack beyond m.
template <int NMax, int MMax>
struct DenseQPResult {
  using VecN = Eigen::Matrix<double, NMax, 1>;
  using VecM = Eigen::Matrix<double, MMax == 0 ? 1 : MMax, 1>;
  Status status = Status::NotInitialized;
  ValidationError error;               ///< why the input was rejected (InvalidInput)
  VecN x = VecN::Zero();               ///< solution [x]
  VecM y = VecM::Zero();               ///< multipliers of G rows, >= 0 [cost / h]
  VecN z = VecN::Zero();               ///< bound multipliers: >0 upper active, <0 lower [cost / x]
  VecM slack = VecM::Zero();           ///< soft-row slacks s_i >= 0 (0 for hard rows) [h]
  DenseQPInfo info;
  DenseQPWarmStart<NMax, MMax> active_set;  ///< feed to the next solve() to warm-start
};

/// Check a problem without solving it: sizes, finiteness, signs of the penalties, lb <= ub,
/// and positive definiteness of P (Cholesky). O(n^3 + m n); may be called from set-up code.
template <int NMax, int MMax, int RhoRows>
ValidationError validate(const DenseQPProblem<NMax, MMax, RhoRows>& p) noexcept;

/// The solver: problem data plus a fixed-size workspace. sizeof (x86-64 and Cortex-M7 alike):
/// DenseQP<9, 252, 1>, the controller's (shared penalties), 37,584 B of which the Problem is
/// 21,312 B and the Result (a separate object) 5,104 B; DenseQP<9, 252> 41,600 B; DenseQP<16, 256>
/// 69,232 B, Problem 41,616 B. Allocate it once,
/// e.g. with std::make_unique, at set-up. Not thread-safe; use one instance per thread.
template <int NMax = 16, int MMax = 256, int RhoRows = MMax>
class DenseQP {
 public:
  static constexpr int kNMax = NMax;
  static constexpr int kMMax = MMax;
  static constexpr int kRowsMax = MMax + 2 * NMax;
  /// Normalized multipliers beyond kLambdaMax times the problem's own scale (1 + max(|L^-1 q|,
  /// |normalized h|)) mean the dual is (numerically) unbounded: reported as Infeasible.
  static constexpr double kLambdaMax = 1e13;
  /// A null-space step of a dependent row longer than kRayMax times that scale is a Farkas ray.
  static constexpr double kRayMax = 1e10;
  using Problem = DenseQPProblem<NMax, MMax, RhoRows>;
  using Result = DenseQPResult<NMax, MMax>;
  using WarmStart = DenseQPWarmStart<NMax, MMax>;
  using VecN = Eigen::Matrix<double, NMax, 1>;
  using MatN = Eigen::Matrix<double, NMax, NMax>;

  /// Set the sizes and settings and reset the data to P = I, everything else empty.
  /// Returns InvalidDimension / InvalidParameter on misuse (the object is then unchanged).
  ValidationError setup(int n, int m, const DenseQPSettings& settings = {}) noexcept;

  Problem& problem() noexcept { return prob_; }
  const Problem& problem() const noexcept { return prob_; }
  const DenseQPSettings& settings() const noexcept { return set_; }
  DenseQPSettings& settings() noexcept { return set_; }

  /// Solve the current problem. `warm` (may alias out.active_set) seeds the working set; rows
  /// of it that are out of range, disabled or dependent are skipped. Returns out.status.
  Status solve(Result& out, const WarmStart* warm = nullptr) noexcept;
  /// Solve warm-started from the working set of the previous solve() of this object.
  Status solve_warm(Result& out) noexcept { return solve(out, &last_); }

 private:
  using VecR = Eigen::Matrix<double, kRowsMax, 1>;
  // One spare row/column: a candidate row is factored tentatively before it is accepted.
  using MatK = Eigen::Matrix<double, NMax + 1, NMax + 1, Eigen::RowMajor>;
  using MatNt = Eigen::Matrix<double, NMax + 1, NMax, Eigen::RowMajor>;
  using VecK = Eigen::Matrix<double, NMax + 1, 1>;
  static constexpr int kK = NMax + 1;
  enum RowKind : std::uint8_t { kOff = 0, kHard, kSoft };
  enum RowState : std::uint8_t { kInactive = 0, kFree, kAtBound, kRelaxedQuad };
  // rb_[i].ready: how row i's w_ / d_ were formed this solve (rho2() rounds accordingly).
  enum RowReady : std::uint8_t { kNotReady = 0, kReadyTransformed, kReadyReused };

  Status solve_impl(Result& out, const WarmStart* warm) noexcept;
  // The phases of solve_impl's loop (detail/dense_qp_impl.hpp).
  enum class DualCheck : std::uint8_t { kBounded, kUndone, kUnbounded };
  enum class AddOutcome : std::uint8_t { kAdded, kStepped, kFarkas };
  void stationary_point(double* lstar) const noexcept;
  DualCheck dual_unbounded(const double* lstar, int last_add, bool last_add_release) noexcept;
  bool remove_blocking(const double* lstar) noexcept;
  void leave_working_set(int p, std::uint8_t to) noexcept;
  int most_violated() noexcept;
  bool move_quadratic_row() noexcept;
  AddOutcome add_constraint(int best) noexcept;
  bool dependent_step(int best, bool release, double* y) noexcept;
  void add_fixed(int i, double a, const double* nt) noexcept;
  void sync_ft() noexcept;
  bool build(Result& out) noexcept;
  bool transform(int i, double* mi = nullptr) noexcept;
  double row_raw(int i, double* a) const noexcept;
  double row_m(int i, double* mi) const noexcept;
  double rho2(int i, double nrm2) const noexcept;
  double rho2(int i) const noexcept;
  /// Normalized rho1 of a transform()ed row (0 unless soft): rho1_i w_i.
  double rho1(int i) const noexcept { return rb_[i].kind == kSoft ? prob_.penalty_l1(i) * w_[i] : 0.0; }
  void primal_residuals() noexcept;
  template <int NFix>
  int residual_rows(int i, int& nc) noexcept;
  bool ensure_norm(int i) noexcept;
  Status reject(Result& out) noexcept;
  Status invalid_result(Result& out) noexcept;  // InvalidInput with a zero, finite result
  void refine_if_needed() noexcept;
  void refine() noexcept;
  bool cache_usable() const noexcept;
  int cache_position(int i) const noexcept;
  void save_cache() noexcept;
  void clear_working_set() noexcept;
  void seed(const WarmStart& w) noexcept;
  bool factor_metric() noexcept;
  void refactor_working_set() noexcept;
  void row_tilde(int i, double* out) const noexcept;
  double append_column(int i, double* y) noexcept;
  void append_row(int i, const double* y, double dpiv, double lam) noexcept;
  void remove_position(int p) noexcept;
  void ldl_solve(double* b) const noexcept;
  void compute_u(const double* lam, double* u) const noexcept;
  void finish(Result& out, Status st, int iters, bool residuals_current = false) noexcept;
  // finish()'s phases and what they accumulate (detail/dense_qp_impl.hpp).
  struct KktTally {
    double grad[NMax];  // P x + q + G'y + z
    double obj = 0.0, max_slack = 0.0, primal = 0.0, compl_ = 0.0;
    bool relaxed = false;
  };
  void objective_gradient(const double* x, KktTally& t) const noexcept;
  int row_duals(Result& out, KktTally& t) noexcept;
  void bound_duals(Result& out, const double* lam_b, KktTally& t) const noexcept;
  /// Copies the entries in use only (the arrays hold kRowsMax).
  static void copy_warm(const WarmStart& from, WarmStart& to) noexcept {
    const int k = from.size < 0 ? 0 : (from.size > kRowsMax ? kRowsMax : from.size);
    to.size = from.size;
    for (int a = 0; a < k; ++a) {
      to.rows[a] = from.rows[a];
      to.relaxed[a] = from.relaxed[a];
    }
  }

  Problem prob_;
  DenseQPSettings set_;
  WarmStart last_;

  // Per solve: the normalized least-distance form.
  int n_ = 0, rows_ = 0;
  MatN Lp_ = MatN::Identity();   // Cholesky factor of P (lower)
  VecN v_ = VecN::Zero();        // L^-1 q
  // Per row only what cannot be recomputed cheaply: the normalized rows m_i = g_i L^-T / w_i
  // (row_m), rho1 w_i and rho2 w_i^2 are recomputed where they are read. |g_i|^2 is kept:
  // recomputing it for every violated candidate of every primal check cost ~10% of a cold
  // controller-shaped solve.
  VecR d_ = VecR::Zero();        // normalized right-hand sides
  VecR w_ = VecR::Zero();        // |g_i L^-T|: y_i = lambda_i / w_i, s_i = w_i * normalized slack
  VecR res_ = VecR::Zero();      // h_i - g_i x at the current iterate (x-space)
  VecR gn2_ = VecR::Zero();      // |g_i|^2 (x-space), scales the primal check (lazy, rb_[i].normed)
  VecN inv_diag_ = VecN::Zero(); // 1 / L_jj
  VecN x_ = VecN::Zero();        // primal iterate
  // Per-row flags in one byte (sizeof: 1 B a row instead of 4): kind (RowKind), ready (how row i
  // was transform()ed this solve, RowReady), dep (treated as dependent this solve), normed (gn2_[i]
  // and the zero-row test are current).
  struct RowBits {
    std::uint8_t kind : 2;
    std::uint8_t ready : 2;
    std::uint8_t dep : 1;
    std::uint8_t normed : 1;
  };
  std::array<RowBits, kRowsMax> rb_{};
  static RowBits row_bits(std::uint8_t kind, std::uint8_t normed) noexcept {
    RowBits b{};
    b.kind = kind & 3u;
    b.normed = normed & 1u;
    return b;
  }
  int n_off_ = 0;  // rows of G made kOff this solve (zero or non-finite): the fast passes assume none
  // The last solve's factor rows (a warm start reuses the leading positions whose rows are
  // bit-identical, with the same P): row indices and copies of their G rows, and P.
  int cache_n_ = 0;
  int cache_vars_ = 0;
  bool cache_diag_ = false;
  std::array<std::int16_t, NMax> cache_rows_{};
  Eigen::Matrix<double, NMax, NMax, Eigen::RowMajor> cache_g_ = Eigen::Matrix<double, NMax, NMax, Eigen::RowMajor>::Zero();
  MatN cache_P_ = MatN::Zero();
  std::array<std::int16_t, kRowsMax> cand_{};  // rows the primal check looks at (primal_residuals)
  int nc_ = 0;
  bool input_bad_ = false;    // a non-finite row (or an overflowing product) was met
  bool rows_checked_ = false; // the first residual pass of this solve checked every row
  std::array<std::uint8_t, kRowsMax> state_{};
  double lam_scale_ = 1.0;            // natural size of the normalized multipliers
  bool zero_row_relaxed_ = false;     // a soft 0 x <= h row with h < 0
  bool zero_row_infeasible_ = false;  // a hard 0 x <= h row with h < 0

  // Working set (free multipliers), in factor order.
  int nf_ = 0;
  std::array<int, NMax> fidx_{};
  VecN lam_ = VecN::Zero();
  MatK K_ = MatK::Zero();        // Gram matrix of the working set in the current metric
  MatK Lf_ = MatK::Zero();       // unit lower LDL' factor of K_
  VecK Df_ = VecK::Zero();
  VecK iDf_ = VecK::Zero();      // 1 / Df_ (the factor's solves multiply)
  MatNt Nt_ = MatNt::Zero();      // rows C^-1 m_i of the working set (metric-transformed)

  // Metric H = I + sum_relaxed rho2 m m' (Cholesky C) and the fixed part f of M'lambda.
  bool metric_identity_ = true;
  int n_quad_ = 0;
  MatN C_ = MatN::Identity();
  VecN f_ = VecN::Zero();
  VecN ft_ = VecN::Zero();       // C^-1 f
  VecN u_ = VecN::Zero();
};

extern template class DenseQP<16, 256>;
extern template ValidationError validate<16, 256>(const DenseQPProblem<16, 256>&) noexcept;
extern template class DenseQP<9, 252>;
extern template ValidationError validate<9, 252>(const DenseQPProblem<9, 252>&) noexcept;
extern template class DenseQP<9, 252, 1>;
extern template ValidationError validate<9, 252, 1>(const DenseQPProblem<9, 252, 1>&) noexcept;

}  // namespace sqam
