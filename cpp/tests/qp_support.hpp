#pragma once
// Problem generators and an independent KKT checker for the dense QP suites.
#include <sqam/dense_qp.hpp>

#include <algorithm>
#include <cmath>

#include "test_support.hpp"

namespace sqam_test {

using QP = sqam::DenseQP<16, 256>;

inline double gauss() { return std::normal_distribution<double>(0.0, 1.0)(rng()); }
inline int uniform_int(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng()); }

/// Random SPD matrix with condition number about `cond`.
inline void random_spd(QP::Problem& p, int n, double cond) {
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) A(i, j) = gauss();
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(A);
  const Eigen::MatrixXd Q = qr.householderQ();
  Eigen::VectorXd ev(n);
  for (int i = 0; i < n; ++i) ev[i] = std::pow(cond, n == 1 ? 0.0 : double(i) / (n - 1));
  const Eigen::MatrixXd P = Q * ev.asDiagonal() * Q.transpose();
  p.P.setIdentity();
  p.P.topLeftCorner(n, n) = 0.5 * (P + P.transpose());
}

/// The controller's outer-loop QP (MATH.md §6): x = [qdot_d (6); thetaddot_d (3)], diagonal
/// P, 12 thrust rows T_min <= A x_6 + c <= T_max with a well-conditioned 6x6 A (B^-1 M K_d-like),
/// then `n_col` collision rows over all 9 variables whose offsets make a few of them active.
/// x = 0 is strictly feasible, so the problem is feasible.
inline void controller_qp(QP::Problem& p, int n_col) {
  p = QP::Problem{};
  p.n = 9;
  p.m = 12 + n_col;
  p.diagonal_P = true;
  p.P.setZero();
  for (int j = 0; j < 6; ++j) p.P(j, j) = j < 3 ? 1.0 : 3.0;
  for (int j = 6; j < 9; ++j) p.P(j, j) = uniform(0.5, 2.0);
  for (int j = 0; j < 9; ++j) p.q[j] = -p.P(j, j) * uniform(-3.0, 3.0);  // pull towards a reference
  Eigen::Matrix<double, 6, 6> A;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) A(i, j) = (i == j ? uniform(2.0, 4.0) : 0.0) + 0.6 * gauss();
  for (int r = 0; r < 6; ++r) {
    const double c = uniform(-0.5, 0.5);  // T_min = -1 - c' < 0 < T_max = 1 - c': x = 0 strictly inside
    for (int j = 0; j < 6; ++j) {
      p.G(r, j) = A(r, j);
      p.G(6 + r, j) = -A(r, j);
    }
    p.h[r] = uniform(1.0, 4.0) - c;
    p.h[6 + r] = uniform(1.0, 4.0) + c;
  }
  for (int i = 12; i < p.m; ++i) {
    for (int j = 0; j < 9; ++j) p.G(i, j) = gauss() * (j < 6 ? 1.0 : 0.3);
    p.G.row(i) /= std::max(1e-3, p.G.row(i).head(9).norm());
    p.G.row(i) *= uniform(0.5, 2.0);
    p.h[i] = uniform(0.05, 3.0);
  }
}

/// General problem: dense or diagonal P, random rows through a feasible point x_f with margins,
/// optionally bounds around x_f.
inline void general_qp(QP::Problem& p, int n, int m, bool diag, bool bounds, double cond = 1e3) {
  p = QP::Problem{};
  p.n = n;
  p.m = m;
  p.diagonal_P = diag;
  if (diag) {
    p.P.setZero();
    for (int j = 0; j < n; ++j) p.P(j, j) = std::pow(10.0, uniform(-1.5, 1.5));
  } else {
    random_spd(p, n, cond);
  }
  Eigen::VectorXd xf(n);
  for (int j = 0; j < n; ++j) xf[j] = uniform(-1, 1);
  for (int j = 0; j < n; ++j) p.q[j] = 5.0 * gauss();
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < n; ++j) p.G(i, j) = gauss();
    const double scale = std::pow(10.0, uniform(-1, 1));
    p.G.row(i) *= scale;
    p.h[i] = p.G.row(i).head(n).dot(xf.transpose()) + scale * uniform(0.0, 1.0);
  }
  if (bounds) {
    p.has_bounds = true;
    for (int j = 0; j < n; ++j) {
      p.lb[j] = uniform(0, 1) < 0.2 ? -INFINITY : xf[j] - uniform(0.0, 1.0);
      p.ub[j] = uniform(0, 1) < 0.2 ? INFINITY : xf[j] + uniform(0.0, 1.0);
    }
  }
}

struct Kkt {
  double stationarity = 0;     // |Px + q + G'y + z|_inf / scale
  double primal = 0;           // max hard violation / row scale
  double dual = 0;             // max negative multiplier (or soft bound violation) / scale
  double complementarity = 0;  // max |y_i * r_i| / scale
};

/// KKT residuals of a result, computed from the problem data alone (independent of Info).
/// Soft rows: y_i in [0, rho1] with s = 0, or y_i = rho1 + rho2 s with s = max(0, g x - h) > 0.
inline Kkt kkt(const QP::Problem& p, const QP::Result& r) {
  const int n = p.n, m = p.m;
  Kkt k;
  Eigen::VectorXd x = r.x.head(n);
  Eigen::MatrixXd P = p.P.topLeftCorner(n, n);
  if (p.diagonal_P) P = Eigen::MatrixXd(P.diagonal().asDiagonal());
  else P = P.triangularView<Eigen::Lower>().toDenseMatrix() + P.triangularView<Eigen::StrictlyLower>().transpose().toDenseMatrix();
  Eigen::VectorXd g = P * x + p.q.head(n);
  double scale = 1.0 + p.q.head(n).cwiseAbs().maxCoeff() + (P * x).cwiseAbs().maxCoeff();
  for (int i = 0; i < m; ++i) {
    const Eigen::VectorXd gi = p.G.row(i).head(n).transpose();
    g += r.y[i] * gi;
    scale = std::max(scale, 1.0 + std::fabs(r.y[i]) * gi.cwiseAbs().maxCoeff());
  }
  if (p.has_bounds) g += r.z.head(n);
  k.stationarity = g.cwiseAbs().maxCoeff() / scale;
  for (int i = 0; i < m; ++i) {
    const double gn = p.G.row(i).head(n).norm();
    const double res = p.G.row(i).head(n).dot(x.transpose()) - p.h[i];
    const double rs = res / std::max(gn, 1e-300);  // violation as a distance
    const double ys = r.y[i] * std::max(gn, 1e-300) / scale;
    if (!p.soft[i]) {
      if (gn > 0) k.primal = std::max(k.primal, rs);
      k.dual = std::max(k.dual, -ys);
      k.complementarity = std::max(k.complementarity, std::fabs(ys * rs));
    } else {
      const double s = std::max(0.0, res);
      const double r1 = p.rho_linear[i], r2 = p.rho_quadratic[i];
      double dv = std::max(-ys, 0.0);
      // Relaxed rows: clearly violated at the solution's own accuracy (|g| |x| scale).
      if (s > 1e-8 * (1 + std::fabs(p.h[i]) + gn * x.cwiseAbs().maxCoeff())) {
        dv = std::max(dv, std::fabs(r.y[i] - (r1 + r2 * s)) / (1 + r1 + r2 * s));
      } else {
        dv = std::max(dv, (r.y[i] - r1) / (1 + r1) - 1e-9);
        k.complementarity = std::max(k.complementarity, std::fabs(ys * std::min(0.0, rs)));
      }
      k.dual = std::max(k.dual, dv);
    }
  }
  if (p.has_bounds)
    for (int j = 0; j < n; ++j) {
      k.primal = std::max({k.primal, x[j] - p.ub[j], p.lb[j] - x[j]});
      const double zu = std::max(0.0, r.z[j]), zl = std::max(0.0, -r.z[j]);
      if (zu > 0) k.complementarity = std::max(k.complementarity, zu * std::fabs(x[j] - p.ub[j]) / scale);
      if (zl > 0) k.complementarity = std::max(k.complementarity, zl * std::fabs(x[j] - p.lb[j]) / scale);
    }
  return k;
}

inline bool kkt_ok(const Kkt& k, double tol = 1e-8) {
  return k.stationarity <= tol && k.primal <= tol && k.dual <= tol && k.complementarity <= tol;
}

}  // namespace sqam_test
