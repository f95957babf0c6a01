// Bit-level fingerprint of DenseQP results on seeded random problems (not a test: a tool to show
// that a refactoring of the solver leaves every bit of its results unchanged).
//
// Build it against two source trees and compare the outputs line by line:
//
//   g++ -std=c++17 -O2 -I<tree>/cpp/include -I/usr/include/eigen3 benchmarks/qp_fingerprint.cpp -o fp
//   ./fp 4000 > fp_<tree>.txt     (cases [4000], seed [1])
//   diff fp_before.txt fp_after.txt && echo identical
//
// One line per solve: case, solve index, status, iterations, active-set size and a 64-bit FNV-1a
// hash of every result bit (x, y, z, slack over the leading n / m entries, the Info fields except
// the solve time, the error, and the returned working set). Cases cover DenseQP<16, 256> and
// DenseQP<9, 252>: dense and diagonal P, hard and soft rows (l1 and l1 + l2), bounds, duplicate,
// parallel and zero rows, infeasible hard rows, iteration caps, NaN rows, and sequences of warm
// starts (solve_warm on slowly drifting data with some rows unchanged, so the factor is reused,
// and arbitrary user working sets with out-of-range, duplicate and relaxed entries).
#include "fnv_hash.hpp"
#include <sqam/detail/dense_qp_impl.hpp>

#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <random>

template class sqam::DenseQP<9, 252>;
template class sqam::DenseQP<16, 256>;
template sqam::ValidationError sqam::validate<16, 256>(const sqam::DenseQPProblem<16, 256>&) noexcept;
template sqam::ValidationError sqam::validate<9, 252>(const sqam::DenseQPProblem<9, 252>&) noexcept;

namespace {

// A generator whose output does not depend on the standard library's distributions.
struct Rng {
  std::mt19937_64 e;
  explicit Rng(std::uint64_t s) : e(s) {}
  double uni() { return double(e() >> 11) * (1.0 / 9007199254740992.0); }
  double uni(double a, double b) { return a + (b - a) * uni(); }
  int integer(int lo, int hi) { return lo + int(e() % std::uint64_t(hi - lo + 1)); }
  bool coin(double p) { return uni() < p; }
  double gauss() {
    const double u1 = std::max(uni(), 1e-300), u2 = uni();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
};

using Hash = sqam_bench::FnvHash;

template <int N, int M>
void random_problem(Rng& r, sqam::DenseQP<N, M>& qp, int& n, int& m) {
  auto& p = qp.problem();
  n = r.integer(1, N);
  m = r.coin(0.1) ? 0 : r.integer(1, M);
  sqam::DenseQPSettings s;
  if (r.coin(0.1)) s.max_iterations = r.integer(1, 12);
  qp.setup(n, m, s);
  p.diagonal_P = r.coin(0.5);
  const double cond = std::pow(10.0, r.uni(0.0, 6.0));
  if (p.diagonal_P) {
    for (int j = 0; j < n; ++j) p.P(j, j) = std::pow(cond, r.uni()) * r.uni(0.5, 2.0);
  } else {
    Eigen::MatrixXd A(n, n);
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b) A(a, b) = r.gauss();
    Eigen::MatrixXd P = A * A.transpose() / n;
    for (int a = 0; a < n; ++a) P(a, a) += 1.0 / std::sqrt(cond);
    p.P.topLeftCorner(n, n) = P;
  }
  Eigen::VectorXd xf(n);
  for (int j = 0; j < n; ++j) xf[j] = r.uni(-1, 1);
  for (int j = 0; j < n; ++j) p.q[j] = 5.0 * r.gauss();
  const bool infeasible = r.coin(0.08);
  for (int i = 0; i < m; ++i) {
    const double kind = r.uni();
    if (i > 0 && kind < 0.05) {
      p.G.row(i) = p.G.row(r.integer(0, i - 1));  // duplicate
    } else if (i > 0 && kind < 0.1) {
      p.G.row(i) = r.uni(0.1, 10.0) * p.G.row(r.integer(0, i - 1));  // parallel
    } else if (kind < 0.105) {
      p.G.row(i).setZero();  // zero row
    } else {
      for (int j = 0; j < n; ++j) p.G(i, j) = r.gauss() * (r.coin(0.2) ? 0.0 : 1.0);
      if (r.coin(0.05)) p.G.row(i) *= std::pow(10.0, r.uni(-6.0, 6.0));
    }
    double gx = 0.0;
    for (int j = 0; j < n; ++j) gx += p.G(i, j) * xf[j];
    p.h[i] = gx + (r.coin(0.03) ? 0.0 : r.uni(0.0, 2.0)) - (r.coin(0.01) ? r.uni(0.0, 1.0) : 0.0);
    p.soft[i] = r.coin(0.3);
    if (p.soft[i]) {
      p.rho_linear[i] = std::pow(10.0, r.uni(-2.0, 3.0));
      p.rho_quadratic[i] = r.coin(0.5) ? 0.0 : std::pow(10.0, r.uni(-2.0, 6.0));
    }
  }
  if (infeasible && m >= 2) {
    const int a = r.integer(0, m - 1), b = r.integer(0, m - 1);
    if (a != b) {
      p.G.row(b) = -p.G.row(a);
      p.h[b] = -p.h[a] - r.uni(0.1, 1.0);
      p.soft[a] = p.soft[b] = false;
    }
  }
  p.has_bounds = r.coin(0.3);
  if (p.has_bounds)
    for (int j = 0; j < n; ++j) {
      const double inf = std::numeric_limits<double>::infinity();
      p.lb[j] = r.coin(0.2) ? -inf : xf[j] - r.uni(0.0, 1.0);
      p.ub[j] = r.coin(0.2) ? inf : xf[j] + r.uni(0.0, 1.0);
    }
  if (r.coin(0.01) && m > 0) p.G(r.integer(0, m - 1), r.integer(0, n - 1)) = std::nan("");
}

// The controller's QP: 9 variables, diagonal P, 12 hard thrust rows, soft barrier rows.
template <int N, int M>
void controller_problem(Rng& r, sqam::DenseQP<N, M>& qp, int& n, int& m) {
  auto& p = qp.problem();
  n = 9;
  m = std::min(M, 12 + r.integer(0, 240));
  qp.setup(n, m);
  p.diagonal_P = true;
  for (int j = 0; j < 9; ++j) p.P(j, j) = j < 3 ? 1.0 : (j < 6 ? 3.0 : r.uni(0.5, 2.0));
  for (int j = 0; j < 9; ++j) p.q[j] = -p.P(j, j) * r.uni(-3.0, 3.0);
  Eigen::Matrix<double, 6, 6> A;
  for (int a = 0; a < 6; ++a)
    for (int b = 0; b < 6; ++b) A(a, b) = (a == b ? r.uni(2.0, 4.0) : 0.0) + 0.6 * r.gauss();
  for (int a = 0; a < 6; ++a) {
    const double c = r.uni(-0.5, 0.5);
    for (int j = 0; j < 6; ++j) {
      p.G(a, j) = A(a, j);
      p.G(6 + a, j) = -A(a, j);
    }
    p.h[a] = r.uni(1.0, 4.0) - c;
    p.h[6 + a] = r.uni(1.0, 4.0) + c;
  }
  const double rho1 = std::pow(10.0, r.uni(0.0, 3.0)), rho2 = r.coin(0.5) ? 0.0 : std::pow(10.0, r.uni(0.0, 5.0));
  for (int i = 12; i < m; ++i) {
    for (int j = 0; j < 9; ++j) p.G(i, j) = r.gauss() * (j < 6 ? 1.0 : 0.3);
    p.h[i] = r.uni(-1.0, 3.0);
    p.soft[i] = true;
    p.rho_linear[i] = rho1;
    p.rho_quadratic[i] = rho2;
  }
}

template <int N, int M>
void record(int cas, int k, const sqam::DenseQPResult<N, M>& out, int n, int m) {
  Hash h;
  h.i(int(out.status));
  h.i(int(out.error.code));
  h.bytes(out.error.field, std::strlen(out.error.field));
  h.i(out.error.index);
  h.d(out.error.value);
  for (int j = 0; j < n; ++j) h.d(out.x[j]);
  for (int j = 0; j < n; ++j) h.d(out.z[j]);
  for (int i = 0; i < m; ++i) h.d(out.y[i]);
  for (int i = 0; i < m; ++i) h.d(out.slack[i]);
  const auto& info = out.info;
  h.i(info.iterations);
  h.i(info.active_set);
  h.d(info.max_slack);
  h.d(info.primal_residual);
  h.d(info.dual_residual);
  h.d(info.complementarity);
  h.d(info.objective);
  h.i(out.active_set.size);
  for (int a = 0; a < out.active_set.size; ++a) {
    h.i(out.active_set.rows[a]);
    h.i(out.active_set.relaxed[a]);
  }
  std::printf("%d %d %s %d %d %016" PRIx64 "\n", cas, k, sqam::to_string(out.status), info.iterations,
              out.active_set.size, h.h);
}

// A few data changes between warm solves: small drift of q and h, some G rows changed.
template <int N, int M>
void drift(Rng& r, sqam::DenseQP<N, M>& qp, int n, int m) {
  auto& p = qp.problem();
  const double eps = std::pow(10.0, r.uni(-6.0, -1.0));
  for (int j = 0; j < n; ++j) p.q[j] += eps * r.gauss();
  for (int i = 0; i < m; ++i) p.h[i] += eps * r.gauss();
  const int changed = r.coin(0.5) ? 0 : r.integer(0, std::max(1, m / 4));
  for (int c = 0; c < changed && m > 0; ++c) {
    const int i = r.integer(0, m - 1);
    for (int j = 0; j < n; ++j) p.G(i, j) += eps * r.gauss();
  }
  if (r.coin(0.1))
    for (int j = 0; j < n; ++j) p.P(j, j) *= 1.0 + eps;  // P changes: the factor is not reusable
}

template <int N, int M>
void run(int cas, Rng& r, sqam::DenseQP<N, M>& qp, sqam::DenseQPResult<N, M>& out) {
  int n = 0, m = 0;
  if (r.coin(0.3)) controller_problem(r, qp, n, m);
  else random_problem(r, qp, n, m);
  qp.solve(out);
  record(cas, 0, out, n, m);
  const int steps = r.integer(1, 4);
  for (int k = 1; k <= steps; ++k) {
    drift(r, qp, n, m);
    if (r.coin(0.2)) {
      // An arbitrary working set: random rows (some out of range or duplicated), some relaxed.
      sqam::DenseQPWarmStart<N, M> w;
      w.size = r.integer(0, std::min(40, sqam::DenseQPWarmStart<N, M>::kRowsMax));
      for (int a = 0; a < w.size; ++a) {
        w.rows[a] = static_cast<std::int16_t>(r.integer(-2, m + 2 * n + 2));
        w.relaxed[a] = r.coin(0.3);
      }
      qp.solve(out, &w);
    } else if (r.coin(0.2)) {
      qp.solve(out, &out.active_set);  // aliasing the output
    } else {
      qp.solve_warm(out);
    }
    record(cas, k, out, n, m);
  }
}

}  // namespace

int main(int argc, char** argv) {
  const int cases = argc > 1 ? std::atoi(argv[1]) : 3000;
  const std::uint64_t seed = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 1;
  auto qa = std::make_unique<sqam::DenseQP<16, 256>>();
  auto qb = std::make_unique<sqam::DenseQP<9, 252>>();
  auto ra = std::make_unique<sqam::DenseQPResult<16, 256>>();
  auto rb = std::make_unique<sqam::DenseQPResult<9, 252>>();
  for (int c = 0; c < cases; ++c) {
    Rng r(seed * 1000003ull + std::uint64_t(c));
    if (c % 2 == 0) run(c, r, *qa, *ra);
    else run(c, r, *qb, *rb);
  }
  return 0;
}
