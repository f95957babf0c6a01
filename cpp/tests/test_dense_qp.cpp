// Dense QP: KKT certificates on random and degenerate problems, infeasibility detection,
// warm == cold, soft-row exactness and relaxation, input validation.
#include <doctest/doctest.h>

#include <Eigen/Dense>

#include <sqam/dense_qp.hpp>

#include <algorithm>
#include <cmath>
#include <memory>

#include "qp_support.hpp"

using namespace sqam;
using namespace sqam_test;

namespace {

std::unique_ptr<QP> make_solver() {
  auto s = std::make_unique<QP>();
  REQUIRE(s->setup(1, 0).ok());
  return s;
}

#define CHECK_KKT(p, r, tol)                                                                \
  do {                                                                                      \
    const Kkt k_ = kkt(p, r);                                                               \
    INFO("stationarity " << k_.stationarity << " primal " << k_.primal << " dual " << k_.dual \
                         << " compl " << k_.complementarity << " iters " << (r).info.iterations); \
    CHECK(kkt_ok(k_, tol));                                                                 \
  } while (0)

double max_abs_diff(const QP::Result& a, const QP::Result& b, int n) {
  return (a.x.head(n) - b.x.head(n)).cwiseAbs().maxCoeff();
}

}  // namespace

TEST_CASE("controller-shaped QPs (9 vars, diagonal P, 12 + 24..96 rows) satisfy KKT") {
  auto s = make_solver();
  QP::Result r;
  int active_seen = 0;
  for (int c = 0; c < g_cases; ++c) {
    controller_qp(s->problem(), uniform_int(0, 1) ? 24 : uniform_int(24, 96));
    REQUIRE(s->solve(r) == Status::Solved);
    CHECK_KKT(s->problem(), r, 1e-9);
    CHECK(r.info.primal_residual <= 1e-9);
    CHECK(r.info.dual_residual <= 1e-9 * (1 + s->problem().q.cwiseAbs().maxCoeff()));
    active_seen += r.info.active_set > 0;
  }
  CHECK(active_seen > g_cases / 2);  // the generator must exercise active rows
}

TEST_CASE("Info's KKT figures are those of the returned x, y, z and slack (soft, relaxed, zero rows, bounds, warm)") {
  // The figures in Info are accumulated over the rows that can contribute (working set, rows at
  // their bound or relaxed into the metric, violated rows, zero rows); recomputed here over every
  // row from the problem data and the result alone.
  auto s = make_solver();
  QP::Result r;
  int relaxed_seen = 0, quad_seen = 0, zero_seen = 0;
  for (int c = 0; c < g_cases; ++c) {
    const int n = uniform_int(1, 12);
    const int m = uniform_int(1, 4 * n + 8);
    general_qp(s->problem(), n, m, uniform_int(0, 1) == 0, uniform_int(0, 2) == 0);
    QP::Problem& p = s->problem();
    const bool quad = uniform_int(0, 1) == 0;
    for (int i = 0; i < m; ++i) {
      const int kind = uniform_int(0, 9);
      if (kind < 3) {  // soft, cheap to relax: pushed past x_f so that some relax
        p.soft[i] = true;
        p.rho_linear[i] = std::pow(10.0, uniform(-2.0, 1.0));
        p.rho_quadratic[i] = quad ? std::pow(10.0, uniform(-1.0, 2.0)) : 0.0;
        p.h[i] -= uniform(0.0, 2.0) * p.G.row(i).head(n).norm();
      } else if (kind == 3) {  // zero row: soft with any h, hard with h >= 0
        p.G.row(i).setZero();
        p.soft[i] = uniform_int(0, 1) == 0;
        p.rho_linear[i] = 1.0;
        p.h[i] = p.soft[i] ? uniform(-1.0, 1.0) : uniform(0.0, 1.0);
        ++zero_seen;
      }
    }
    for (int pass = 0; pass < 2; ++pass) {
      if (pass == 1) {  // a warm start on drifted data
        for (int j = 0; j < n; ++j) p.q[j] += 1e-3 * gauss();
        for (int i = 0; i < m; ++i) p.h[i] += 1e-3 * gauss();
      }
      const Status st = pass == 0 ? s->solve(r) : s->solve_warm(r);
      if (st != Status::Solved && st != Status::SolvedRelaxed) continue;
      relaxed_seen += st == Status::SolvedRelaxed;
      Eigen::VectorXd x = r.x.head(n);
      Eigen::MatrixXd P = p.P.topLeftCorner(n, n);
      if (p.diagonal_P) P = Eigen::MatrixXd(P.diagonal().asDiagonal());
      else P = P.triangularView<Eigen::Lower>().toDenseMatrix() + P.triangularView<Eigen::StrictlyLower>().transpose().toDenseMatrix();
      Eigen::VectorXd grad = P * x + p.q.head(n);
      double scale = 1.0 + grad.cwiseAbs().maxCoeff();
      double obj = 0.5 * x.dot(P * x) + p.q.head(n).dot(x), primal = 0.0, compl_ = 0.0, max_slack = 0.0;
      double obj_scale = 1.0 + 0.5 * std::fabs(x.dot(P * x)) + std::fabs(p.q.head(n).dot(x));
      for (int i = 0; i < m; ++i) {
        const Eigen::VectorXd gi = p.G.row(i).head(n).transpose();
        const double res = gi.dot(x) - p.h[i];
        const double sl = r.slack[i];
        grad += r.y[i] * gi;
        scale += std::fabs(r.y[i]) * gi.cwiseAbs().sum();
        if (p.soft[i]) {
          quad_seen += sl > 0.0 && p.rho_quadratic[i] > 0.0;
          obj += p.rho_linear[i] * sl + 0.5 * p.rho_quadratic[i] * sl * sl;
          obj_scale += p.rho_linear[i] * sl + 0.5 * p.rho_quadratic[i] * sl * sl;
          max_slack = std::max(max_slack, sl);
        } else {
          primal = std::max(primal, res);
          CHECK(sl == 0.0);
        }
        compl_ = std::max(compl_, std::fabs(r.y[i] * (res - sl)));
      }
      if (p.has_bounds) {
        grad += r.z.head(n);
        for (int j = 0; j < n; ++j) {
          primal = std::max({primal, x[j] - p.ub[j], p.lb[j] - x[j]});
          if (r.z[j] != 0.0) compl_ = std::max(compl_, std::fabs(r.z[j] * (x[j] - (r.z[j] > 0.0 ? p.ub[j] : p.lb[j]))));
        }
      }
      const double xs = 1.0 + x.cwiseAbs().maxCoeff() + p.h.head(m).cwiseAbs().maxCoeff();
      INFO("case " << c << " pass " << pass << " n " << n << " m " << m << " status " << to_string(st));
      CHECK(std::fabs(r.info.dual_residual - grad.cwiseAbs().maxCoeff()) <= 1e-12 * scale);
      CHECK(std::fabs(r.info.primal_residual - primal) <= 1e-12 * xs * (1.0 + p.G.topLeftCorner(m, n).cwiseAbs().maxCoeff()));
      CHECK(std::fabs(r.info.objective - obj) <= 1e-12 * obj_scale * (1.0 + x.cwiseAbs().maxCoeff()));
      CHECK(r.info.max_slack == max_slack);
      CHECK(std::fabs(r.info.complementarity - compl_) <= 1e-10 * scale * xs);
    }
  }
  CHECK(relaxed_seen > 0);  // the generator must exercise relaxed rows, quadratic slacks and zero rows
  CHECK(quad_seen > 0);
  CHECK(zero_seen > 0);
}

TEST_CASE("general QPs: dense and diagonal P, n up to 16, m up to 256, bounds") {
  auto s = make_solver();
  QP::Result r;
  for (int c = 0; c < g_cases; ++c) {
    const int n = uniform_int(1, 16);
    const int m = uniform_int(0, uniform_int(0, 1) ? 3 * n : 256);
    const bool diag = uniform_int(0, 3) == 0;
    general_qp(s->problem(), n, m, diag, uniform_int(0, 1) == 1, std::pow(10.0, uniform(0, 4)));
    INFO("case " << c << " n " << n << " m " << m);
    REQUIRE(s->solve(r) == Status::Solved);
    CHECK_KKT(s->problem(), r, 1e-8);
  }
}

TEST_CASE("unconstrained and trivially constrained problems") {
  auto s = make_solver();
  QP::Result r;
  general_qp(s->problem(), 5, 0, false, false);
  REQUIRE(s->solve(r) == Status::Solved);
  Eigen::MatrixXd P = s->problem().P.topLeftCorner(5, 5);
  Eigen::VectorXd xs = -P.ldlt().solve(s->problem().q.head(5));
  CHECK((r.x.head(5) - xs).cwiseAbs().maxCoeff() <= 1e-10 * (1 + xs.cwiseAbs().maxCoeff()));
  CHECK(r.info.active_set == 0);
  // One row through the unconstrained optimum's far side: projection formula.
  QP::Problem& p = s->problem();
  p.m = 1;
  p.G.row(0).head(5).setOnes();
  p.h[0] = xs.sum() - 1.0;
  REQUIRE(s->solve(r) == Status::Solved);
  const Eigen::VectorXd g = Eigen::VectorXd::Ones(5);
  const Eigen::VectorXd Pg = P.ldlt().solve(g);
  const double y = 1.0 / g.dot(Pg);
  CHECK((r.x.head(5) - (xs - y * Pg)).cwiseAbs().maxCoeff() <= 1e-10);
  CHECK(r.y[0] == doctest::Approx(y).epsilon(1e-10));
}

TEST_CASE("degenerate rows: duplicates, parallel copies, zero rows, near-dependence, many active") {
  auto s = make_solver();
  QP::Result r;
  for (int c = 0; c < g_cases; ++c) {
    QP::Problem& p = s->problem();
    const int n = uniform_int(2, 12);
    const int base = uniform_int(1, 2 * n);
    general_qp(p, n, base, uniform_int(0, 1) == 1, uniform_int(0, 3) == 0);
    int m = base;
    const int extra = uniform_int(1, 3 * n);
    for (int e = 0; e < extra && m < 256; ++e, ++m) {
      const int src = uniform_int(0, base - 1);
      const int kind = uniform_int(0, 4);
      if (kind == 0) {  // exact duplicate
        p.G.row(m) = p.G.row(src);
        p.h[m] = p.h[src];
      } else if (kind == 1) {  // positive multiple
        const double a = std::pow(10.0, uniform(-3, 3));
        p.G.row(m) = a * p.G.row(src);
        p.h[m] = a * p.h[src];
      } else if (kind == 2) {  // zero row with h >= 0
        p.G.row(m).setZero();
        p.h[m] = uniform(0, 1) < 0.5 ? 0.0 : uniform(0, 1);
      } else if (kind == 3) {  // nearly dependent: perturbed copy
        p.G.row(m) = p.G.row(src);
        for (int j = 0; j < n; ++j) p.G(m, j) += 1e-9 * gauss();
        p.h[m] = p.h[src] + 1e-9 * std::fabs(gauss());
      } else {  // combination of two rows (same point feasible: margins add)
        const int s2 = uniform_int(0, base - 1);
        const double a = uniform(0.1, 2), b = uniform(0.1, 2);
        p.G.row(m) = a * p.G.row(src) + b * p.G.row(s2);
        p.h[m] = a * p.h[src] + b * p.h[s2];
      }
    }
    p.m = m;
    INFO("case " << c << " n " << n << " m " << m);
    const Status st = s->solve(r);
    REQUIRE(st == Status::Solved);
    CHECK(r.x.head(n).allFinite());
    CHECK_KKT(p, r, 1e-7);
  }
}

TEST_CASE("many rows active at one point (vertex degeneracy)") {
  auto s = make_solver();
  QP::Result r;
  for (int c = 0; c < g_cases / 4 + 1; ++c) {
    QP::Problem& p = s->problem();
    const int n = uniform_int(2, 16);
    const int m = uniform_int(n, 4 * n);
    general_qp(p, n, m, uniform_int(0, 1) == 1, false);
    // Every row passes through x0 and the cost pulls x into the cone: up to m rows tight.
    Eigen::VectorXd x0(n);
    for (int j = 0; j < n; ++j) x0[j] = uniform(-1, 1);
    for (int i = 0; i < m; ++i) p.h[i] = p.G.row(i).head(n).dot(x0.transpose());
    Eigen::VectorXd pull = Eigen::VectorXd::Zero(n);
    for (int i = 0; i < m; ++i) pull += uniform(0, 1) * p.G.row(i).head(n).transpose();
    Eigen::MatrixXd P = p.P.topLeftCorner(n, n);
    if (p.diagonal_P) P = Eigen::MatrixXd(P.diagonal().asDiagonal());
    else P = P.selfadjointView<Eigen::Lower>();
    p.q.head(n) = -P * x0 - 10.0 * pull;
    INFO("case " << c << " n " << n << " m " << m);
    REQUIRE(s->solve(r) == Status::Solved);
    CHECK((r.x.head(n) - x0).cwiseAbs().maxCoeff() <= 1e-7 * (1 + x0.cwiseAbs().maxCoeff()));
    CHECK_KKT(p, r, 1e-7);
  }
}

TEST_CASE("provably infeasible hard rows are detected") {
  auto s = make_solver();
  QP::Result r;
  int detected = 0, tried = 0;
  for (int c = 0; c < g_cases; ++c) {
    QP::Problem& p = s->problem();
    const int n = uniform_int(1, 12);
    const int m = uniform_int(1, 3 * n);
    general_qp(p, n, m, uniform_int(0, 1) == 1, false);
    // Farkas: a positive combination of k rows with a zero left-hand side and a negative
    // right-hand side: sum c_i g_i = 0 and sum c_i h_i < 0 cannot hold for any x.
    const int k = uniform_int(1, std::min(m, n + 1));
    Eigen::VectorXd gsum = Eigen::VectorXd::Zero(n);
    double hsum = 0.0;
    for (int i = 0; i < k; ++i) {
      const double ci = uniform(0.1, 2.0);
      gsum += ci * p.G.row(i).head(n).transpose();
      hsum += ci * p.h[i];
    }
    const int mm = std::min(m + 1, 256);
    const int row = mm - 1;
    const double a = uniform(0.5, 2.0);
    p.G.row(row).head(n) = -a * gsum.transpose();
    p.h[row] = -a * hsum - uniform(1e-3, 1.0) * (1.0 + std::fabs(a * hsum));
    p.m = mm;
    if (gsum.norm() < 1e-9) continue;  // degenerate draw
    INFO("case " << c << " n " << n << " m " << p.m << " k " << k);
    const Status st = s->solve(r);
    // Known limitation: on rare degenerate infeasible sets the working set cycles until the cap.
    CHECK((st == Status::Infeasible || st == Status::IterationLimit));
    detected += st == Status::Infeasible;
    ++tried;
    CHECK(r.x.head(n).allFinite());
  }
  CHECK(detected >= tried - tried / 1000);
  // Conflicting bounds and a zero row with h < 0.
  QP::Problem& p = s->problem();
  general_qp(p, 3, 2, true, true);
  p.lb[1] = 1.0;
  p.ub[1] = 0.5;
  CHECK(s->solve(r) == Status::Infeasible);
  general_qp(p, 3, 2, false, false);
  p.m = 3;
  p.G.row(2).setZero();
  p.h[2] = -1e-3;
  CHECK(s->solve(r) == Status::Infeasible);
  CHECK(r.x.head(3).allFinite());
}

TEST_CASE("warm-started sequences of slowly changing QPs give the cold answers") {
  auto cold = make_solver();
  auto warm = make_solver();
  QP::Result rc, rw;
  int fewer = 0, total = 0, solved = 0;
  for (int seq = 0; seq < g_cases / 20 + 1; ++seq) {
    QP::Problem base;
    const bool ctrl = uniform_int(0, 1) == 1;
    if (ctrl) controller_qp(base, uniform_int(24, 96));
    else general_qp(base, uniform_int(2, 16), uniform_int(4, 64), uniform_int(0, 1) == 1, uniform_int(0, 1) == 1);
    QP::Problem drift = base;
    for (int j = 0; j < base.n; ++j) drift.q[j] = 0.05 * gauss();
    for (int i = 0; i < base.m; ++i) drift.h[i] = 0.02 * gauss();
    for (int step = 0; step < 40; ++step) {
      QP::Problem p = base;
      const double tt = 0.01 * step;
      p.q.head(p.n) += tt * drift.q.head(p.n);
      p.h.head(p.m) += tt * drift.h.head(p.m);
      for (int i = 0; i < p.m; ++i)
        for (int j = 0; j < p.n; ++j) p.G(i, j) *= 1.0 + 0.01 * tt * std::sin(i + 3.0 * j);
      cold->problem() = p;
      warm->problem() = p;
      const Status sc = cold->solve(rc);
      const Status sw = warm->solve_warm(rw);
      CHECK(sw == sc);
      // Drift can close a thin random polytope (checked against an LP once): then both must
      // agree that it is infeasible.
      REQUIRE((sc == Status::Solved || sc == Status::Infeasible));
      ++total;
      if (sc != Status::Solved) continue;
      ++solved;
      CHECK(max_abs_diff(rc, rw, p.n) <= 1e-9 * (1 + rc.x.head(p.n).cwiseAbs().maxCoeff()));
      CHECK_KKT(p, rw, 1e-8);
      fewer += rw.info.iterations <= rc.info.iterations;
    }
  }
  CHECK(solved > total * 95 / 100);
  CHECK(fewer > solved * 9 / 10);  // warm start must pay off on slowly varying data
}

TEST_CASE("warm start from an arbitrary or stale working set still solves the problem") {
  auto s = make_solver();
  QP::Result r, rc;
  for (int c = 0; c < g_cases / 2 + 1; ++c) {
    general_qp(s->problem(), uniform_int(2, 16), uniform_int(4, 120), uniform_int(0, 1) == 1, uniform_int(0, 1) == 1);
    QP::WarmStart w;
    const QP::Problem& p = s->problem();
    const int rows = p.m + (p.has_bounds ? 2 * p.n : 0);
    w.size = uniform_int(0, 20);
    for (int k = 0; k < w.size; ++k) {
      w.rows[k] = static_cast<std::int16_t>(uniform_int(-3, rows + 3));  // some out of range
      w.relaxed[k] = uniform_int(0, 3) == 0;
    }
    REQUIRE(s->solve(rc) == Status::Solved);
    REQUIRE(s->solve(r, &w) == Status::Solved);
    CHECK(max_abs_diff(rc, r, p.n) <= 1e-9 * (1 + rc.x.head(p.n).cwiseAbs().maxCoeff()));
    CHECK_KKT(p, r, 1e-8);
  }
}

TEST_CASE("soft rows: exact when all rows can hold, relaxed with reported slack otherwise") {
  auto s = make_solver();
  QP::Result rh, rs;
  int relaxed_cases = 0;
  for (int c = 0; c < g_cases; ++c) {
    QP::Problem& p = s->problem();
    controller_qp(p, uniform_int(24, 96));
    REQUIRE(s->solve(rh) == Status::Solved);
    const double ymax = rh.y.head(p.m).maxCoeff();
    // Exactness: rho1 above the hard multipliers -> identical solution, zero slack.
    for (int i = 12; i < p.m; ++i) {
      p.soft[i] = true;
      p.rho_linear[i] = 2.0 * ymax + 1.0;
      p.rho_quadratic[i] = uniform_int(0, 1) ? 0.0 : uniform(0.0, 100.0);
    }
    REQUIRE(s->solve(rs) == Status::Solved);
    CHECK(max_abs_diff(rh, rs, 9) <= 1e-9 * (1 + rh.x.head(9).cwiseAbs().maxCoeff()));
    CHECK(rs.info.max_slack == 0.0);
    CHECK_KKT(p, rs, 1e-8);
    // Conflict: soft rows that the thrust rows cannot satisfy (x_0 >= far outside the box).
    // Conflict: a soft row demanding g_r x >= h_r + c of a hard thrust row g_r x <= h_r.
    const int k = uniform_int(12, p.m - 1);
    const int rt = uniform_int(0, 11);
    p.G.row(k) = -p.G.row(rt);
    p.h[k] = -(p.h[rt] + uniform(1e-2, 1e3));
    p.rho_linear[k] = uniform(1.0, 1e6);
    p.rho_quadratic[k] = uniform_int(0, 1) ? 0.0 : uniform(0.0, 1e3);
    const Status st = s->solve(rs);
    REQUIRE(st == Status::SolvedRelaxed);
    ++relaxed_cases;
    CHECK(rs.slack[k] > 0.0);
    CHECK(rs.info.max_slack >= rs.slack[k]);
    CHECK(rs.info.primal_residual <= 1e-9 * (1 + p.h.head(p.m).cwiseAbs().maxCoeff()));  // thrust rows stay hard
    CHECK_KKT(p, rs, 1e-8);
  }
  CHECK(relaxed_cases > 0);
}

TEST_CASE("soft rows agree with the explicit slack formulation solved as a hard QP") {
  auto s = make_solver();
  auto aug = make_solver();
  QP::Result r, ra;
  for (int c = 0; c < g_cases / 2 + 1; ++c) {
    const int n = uniform_int(1, 6);
    const int m = uniform_int(1, 10);
    QP::Problem& p = s->problem();
    general_qp(p, n, m, uniform_int(0, 1) == 1, false);
    for (int i = 0; i < m; ++i) p.h[i] -= uniform(0, 1) < 0.5 ? uniform(0, 3) : 0.0;  // maybe conflicting
    std::array<int, 16> soft_idx{};
    int ns = 0;
    for (int i = 0; i < m && n + ns < 16; ++i) {
      if (uniform_int(0, 2) == 0) continue;
      p.soft[i] = true;
      p.rho_linear[i] = uniform(0, 1) < 0.1 ? 0.0 : uniform(0.0, 20.0);
      p.rho_quadratic[i] = uniform(0.1, 10.0);  // > 0: the slack QP is strictly convex
      soft_idx[ns++] = i;
    }
    // Hard rows may themselves be infeasible after the shifts: keep them feasible.
    for (int i = 0; i < m; ++i)
      if (!p.soft[i]) p.h[i] = std::fabs(p.h[i]) + 0.1;
    for (int j = 0; j < n; ++j) p.q[j] *= 0.1;
    // Augmented: variables (x, s_soft), rows g x - s <= h, -s <= 0, cost rho1 s + rho2/2 s^2.
    QP::Problem& a = aug->problem();
    a = QP::Problem{};
    a.n = n + ns;
    a.m = m + ns;
    a.diagonal_P = p.diagonal_P;
    a.P.setZero();
    a.P.topLeftCorner(n, n) = p.P.topLeftCorner(n, n);
    a.q.head(n) = p.q.head(n);
    for (int k = 0; k < ns; ++k) {
      a.P(n + k, n + k) = p.rho_quadratic[soft_idx[k]];
      a.q[n + k] = p.rho_linear[soft_idx[k]];
    }
    a.G.setZero();
    for (int i = 0; i < m; ++i) {
      a.G.row(i).head(n) = p.G.row(i).head(n);
      a.h[i] = p.h[i];
    }
    for (int k = 0; k < ns; ++k) {
      a.G(soft_idx[k], n + k) = -1.0;
      a.G(m + k, n + k) = -1.0;
      a.h[m + k] = 0.0;
    }
    INFO("case " << c << " n " << n << " m " << m << " soft " << ns);
    const Status st = s->solve(r);
    REQUIRE((st == Status::Solved || st == Status::SolvedRelaxed));
    REQUIRE(aug->solve(ra) == Status::Solved);
    const double sc = 1 + ra.x.head(n).cwiseAbs().maxCoeff();
    CHECK((r.x.head(n) - ra.x.head(n)).cwiseAbs().maxCoeff() <= 1e-7 * sc);
    for (int k = 0; k < ns; ++k) CHECK(std::fabs(r.slack[soft_idx[k]] - ra.x[n + k]) <= 1e-7 * (sc + ra.x[n + k]));
    const double smax = ns > 0 ? ra.x.segment(n, ns).maxCoeff() : 0.0;
    if (smax > 1e-6 * sc) CHECK(st == Status::SolvedRelaxed);
    if (smax < 1e-12) CHECK(st == Status::Solved);
    CHECK_KKT(p, r, 1e-7);
  }
}

TEST_CASE("invalid input is reported, never solved") {
  auto s = make_solver();
  QP::Result r;
  general_qp(s->problem(), 4, 6, false, true);
  QP::Problem good = s->problem();
  s->problem().q[2] = NAN;
  CHECK(s->solve(r) == Status::InvalidInput);
  CHECK(r.error.code == Error::NonFiniteInput);
  CHECK(std::string(r.error.field) == "q");
  CHECK(r.x.isZero());
  s->problem() = good;
  s->problem().G(3, 1) = INFINITY;
  CHECK(s->solve(r) == Status::InvalidInput);
  CHECK(std::string(r.error.field) == "G");
  s->problem() = good;
  s->problem().P(2, 2) = -1.0;
  CHECK(s->solve(r) == Status::InvalidInput);
  CHECK(r.error.code == Error::NotPositiveDefinite);
  s->problem() = good;
  s->problem().lb[0] = NAN;
  CHECK(s->solve(r) == Status::InvalidInput);
  s->problem() = good;
  s->problem().soft[1] = true;
  s->problem().rho_linear[1] = -1.0;
  CHECK(s->solve(r) == Status::InvalidInput);
  CHECK(r.error.code == Error::InvalidParameter);
  s->problem() = good;
  s->problem().n = 17;
  CHECK(s->solve(r) == Status::InvalidInput);
  CHECK(r.error.code == Error::InvalidDimension);
  CHECK_FALSE(s->setup(17, 3).ok());
  CHECK_FALSE(s->setup(3, 257).ok());
  DenseQPSettings bad;
  bad.max_iterations = 0;
  CHECK(s->setup(3, 3, bad).code == Error::InvalidParameter);
  s->problem() = good;
  CHECK(s->solve(r) == Status::Solved);
}

TEST_CASE("iteration cap: IterationLimit with a finite iterate") {
  auto s = make_solver();
  DenseQPSettings st;
  st.max_iterations = 1;
  REQUIRE(s->setup(1, 0, st).ok());
  QP::Result r;
  int limited = 0;
  for (int c = 0; c < 50; ++c) {
    controller_qp(s->problem(), 96);
    const Status res = s->solve(r);
    CHECK((res == Status::IterationLimit || res == Status::Solved));
    limited += res == Status::IterationLimit;
    CHECK(r.x.head(9).allFinite());
    CHECK(r.info.iterations <= 1);
  }
  CHECK(limited > 0);
}

TEST_CASE("warm start through relaxed soft rows (l1 and l1 + l2) matches cold solves") {
  auto cold = make_solver();
  auto warm = make_solver();
  QP::Result rc, rw;
  int relaxed = 0, warm_relaxed_rows = 0;
  for (int seq = 0; seq < g_cases / 20 + 1; ++seq) {
    QP::Problem base;
    controller_qp(base, uniform_int(24, 96));
    const double r2 = uniform_int(0, 1) ? 0.0 : uniform(0.1, 50.0);
    for (int i = 12; i < base.m; ++i) {
      base.soft[i] = true;
      base.rho_linear[i] = uniform(0.5, 20.0);
      base.rho_quadratic[i] = r2;
      base.h[i] -= uniform(0.0, 3.0);  // many rows conflict with the cost, some with each other
    }
    for (int step = 0; step < 30; ++step) {
      QP::Problem p = base;
      for (int j = 0; j < p.n; ++j) p.q[j] += 0.01 * step * std::sin(1.0 + j);
      for (int i = 12; i < p.m; ++i) p.h[i] += 0.005 * step * std::cos(2.0 * i);
      cold->problem() = p;
      warm->problem() = p;
      const Status sc = cold->solve(rc);
      const Status sw = warm->solve_warm(rw);
      REQUIRE((sc == Status::Solved || sc == Status::SolvedRelaxed));
      CHECK(sw == sc);
      CHECK(max_abs_diff(rc, rw, 9) <= 1e-8 * (1 + rc.x.head(9).cwiseAbs().maxCoeff()));
      CHECK((rc.slack.head(p.m) - rw.slack.head(p.m)).cwiseAbs().maxCoeff() <= 1e-8 * (1 + rc.info.max_slack));
      CHECK_KKT(p, rw, 1e-8);
      relaxed += sc == Status::SolvedRelaxed;
      for (int k = 0; k < rw.active_set.size; ++k) warm_relaxed_rows += rw.active_set.relaxed[k];
    }
  }
  CHECK(relaxed > 0);
  CHECK(warm_relaxed_rows > 0);  // the relaxed states really were carried over
}

TEST_CASE("non-finite rows are refused cold and warm (seeded or not), naming G or h") {
  auto s = make_solver();
  QP::Result r;
  for (int c = 0; c < 50; ++c) {
    controller_qp(s->problem(), 24);
    const QP::Problem good = s->problem();
    REQUIRE(s->solve(r) == Status::Solved);
    REQUIRE(r.active_set.size > 0);
    const QP::WarmStart ws = r.active_set;
    // A row of the working set (seeded by the warm start) and a row outside it.
    const int in_ws = ws.rows[uniform_int(0, ws.size - 1)];
    int out_ws = uniform_int(0, good.m - 1);
    for (int k = 0; k < ws.size; ++k)
      if (ws.rows[k] == out_ws) out_ws = (out_ws + 1) % good.m;
    for (int row : {in_ws, out_ws})
      for (int what = 0; what < 3; ++what) {
        s->problem() = good;
        if (what == 0) s->problem().G(row, uniform_int(0, 8)) = NAN;
        if (what == 1) s->problem().G(row, uniform_int(0, 8)) = -INFINITY;
        if (what == 2) s->problem().h[row] = INFINITY;
        for (bool warm : {false, true}) {
          INFO("case " << c << " row " << row << " what " << what << " warm " << warm);
          CHECK(s->solve(r, warm ? &ws : nullptr) == Status::InvalidInput);
          CHECK(r.error.code == Error::NonFiniteInput);
          CHECK(std::string(r.error.field) == (what == 2 ? "h" : "G"));
          CHECK(r.error.index == (what == 2 ? row : r.error.index));
          CHECK(r.x.isZero());
        }
      }
    s->problem() = good;
    CHECK(s->solve(r, &ws) == Status::Solved);
  }
}

TEST_CASE("hard rows hold to primal_tol next to heavily relaxed soft rows (extreme scaling)") {
  // The controller fuzz case's scaling: thrust rows |g| ~ 25 with |h| ~ 50-300, barrier rows
  // pushed up to 5e3 past their bound, rho1 = 1e4, rho2 = 1e5. The working-set point is formed
  // from terms ~1e9 times larger than x; dense_qp refines it (detail/dense_qp_impl.hpp, refine()).
  // Before that, the thrust rows were violated by up to 2e-6 (as a distance) in 70 % of cases.
  auto s = make_solver();
  auto aug = make_solver();
  auto warm = make_solver();
  QP::Result r, ra, rw;
  int compared = 0;
  for (int c = 0; c < g_cases / 10 + 20; ++c) {
    // Up to 7 barrier rows when the explicit-slack QP (n + nc variables <= 16) is compared.
    const bool compare = c % 2 == 0;
    const int n = 9, nc = compare ? uniform_int(4, 7) : uniform_int(4, 16), m = 12 + nc;
    QP::Problem& p = s->problem();
    p = QP::Problem{};
    p.n = n;
    p.m = m;
    p.diagonal_P = true;
    p.P.setZero();
    for (int j = 0; j < n; ++j) {
      p.P(j, j) = j < 3 ? 1.0 : (j < 6 ? 3.0 : 4.0);
      p.q[j] = uniform(-1, 1);
    }
    // A thrust map as well-conditioned as the controller's (B^-1 M K_d): with cond ~1e5 the
    // relaxed optimum can lie at |x| ~ 1e8, where the dual is numerically unbounded.
    Eigen::Matrix<double, 6, 6> A;
    do {
      for (int a = 0; a < 6; ++a)
        for (int b = 0; b < 6; ++b) A(a, b) = 10.0 * ((a == b ? uniform(1, 2.5) : 0.0) + 0.5 * gauss());
    } while ([&] {
      const Eigen::JacobiSVD<Eigen::Matrix<double, 6, 6>> svd(A);
      return svd.singularValues()[0] > 100.0 * svd.singularValues()[5];
    }());
    for (int a = 0; a < 6; ++a) {
      const double T0 = uniform(-150, 150);
      p.G.row(a).head(6) = A.row(a);
      p.G.row(6 + a).head(6) = -A.row(a);
      p.h[a] = 15.0 - T0;
      p.h[6 + a] = T0 - 1.0;
    }
    for (int i = 12; i < m; ++i) {
      Eigen::Matrix<double, 9, 1> g;
      for (int j = 0; j < n; ++j) g[j] = gauss() * (j < 6 ? 1.0 : 0.05);
      p.G.row(i).head(n) = g.normalized().transpose();
      p.h[i] = -std::pow(10.0, uniform(0, 3.7));
      p.soft[i] = true;
      p.rho_linear[i] = 1e4;
      p.rho_quadratic[i] = 1e5;
    }
    INFO("case " << c);
    // Usually relaxed; Solved when every barrier row can hold with multipliers below rho1.
    const Status st = s->solve(r);
    REQUIRE((st == Status::SolvedRelaxed || st == Status::Solved));
    double worst = 0.0;
    for (int i = 0; i < 12; ++i) {
      const double gi = p.G.row(i).head(n).norm();
      worst = std::max(worst, (p.G.row(i).head(n).dot(r.x.head(n)) - p.h[i]) / gi);
    }
    CHECK(worst <= s->settings().primal_tol);
    // Warm start from the solution (seeds relaxed rows into the metric) gives the same x.
    warm->problem() = p;
    QP::WarmStart ws = r.active_set;
    REQUIRE(warm->solve(rw, &ws) == st);
    CHECK((rw.x.head(n) - r.x.head(n)).cwiseAbs().maxCoeff() <= 1e-10 * (1 + r.x.head(n).cwiseAbs().maxCoeff()));
    // The explicit-slack QP (hard, no relaxation): the same x.
    if (!compare) continue;
    QP::Problem& a = aug->problem();
    a = QP::Problem{};
    a.n = n + nc;
    a.m = m + nc;
    a.diagonal_P = true;
    a.P.setZero();
    a.P.topLeftCorner(n, n) = p.P.topLeftCorner(n, n);
    a.q.head(n) = p.q.head(n);
    a.G.setZero();
    for (int i = 0; i < m; ++i) {
      a.G.row(i).head(n) = p.G.row(i).head(n);
      a.h[i] = p.h[i];
    }
    for (int k = 0; k < nc; ++k) {
      a.P(n + k, n + k) = 1e5;
      a.q[n + k] = 1e4;
      a.G(12 + k, n + k) = -1.0;
      a.G(m + k, n + k) = -1.0;
      a.h[m + k] = 0.0;
    }
    REQUIRE(aug->solve(ra) == Status::Solved);
    ++compared;
    CHECK((r.x.head(n) - ra.x.head(n)).cwiseAbs().maxCoeff() <= 1e-9 * (1 + ra.x.head(n).cwiseAbs().maxCoeff()));
  }
  CHECK(compared >= (g_cases / 10 + 20) / 2);
}

TEST_CASE("warm starts with unchanged rows reuse the factor and still give the cold answers") {
  // Sequences where only q, h and some rows change (the bench's thrust rows stay fixed): the
  // reused leading factor positions must give the same x as cold solves, also when P changes
  // (no reuse) or the changed rows lead the working set.
  auto cold = make_solver();
  auto warm = make_solver();
  QP::Result rc, rw;
  int checked = 0;
  for (int seq = 0; seq < g_cases / 40 + 5; ++seq) {
    QP::Problem base;
    controller_qp(base, uniform_int(24, 96));
    for (int step = 0; step < 30; ++step) {
      QP::Problem p = base;
      const double tt = 0.01 * step;
      for (int j = 0; j < p.n; ++j) p.q[j] += tt * std::sin(1.0 + j);
      for (int i = 0; i < p.m; ++i) p.h[i] += 0.05 * tt * std::cos(2.0 * i);
      // Rows with odd index >= 12 drift; the others (incl. the thrust rows) stay bit-identical.
      for (int i = 13; i < p.m; i += 2)
        for (int j = 0; j < p.n; ++j) p.G(i, j) *= 1.0 + 0.02 * tt * std::sin(i + 3.0 * j);
      if (step == 15) p.P(0, 0) *= 1.5;  // a P change invalidates the cached factor
      cold->problem() = p;
      warm->problem() = p;
      REQUIRE(cold->solve(rc) == Status::Solved);
      REQUIRE(warm->solve_warm(rw) == Status::Solved);
      CHECK(max_abs_diff(rc, rw, p.n) <= 1e-9 * (1 + rc.x.head(p.n).cwiseAbs().maxCoeff()));
      CHECK_KKT(p, rw, 1e-8);
      ++checked;
    }
  }
  CHECK(checked > 100);
}

TEST_CASE("setup() resets every problem field to DenseQPProblem's defaults, in place") {
  auto s = make_solver();
  general_qp(s->problem(), 5, 7, false, true);
  QP::Problem& p = s->problem();
  p.diagonal_P = true;
  p.soft[3] = true;
  p.rho_linear[3] = 2.0;
  p.rho_quadratic[3] = 3.0;
  p.soft[255] = true;
  p.G(255, 15) = 1.0;
  REQUIRE(s->setup(4, 9).ok());
  const auto ref = std::make_unique<QP::Problem>();  // the defaults (41 kB: not on the stack)
  CHECK(p.n == 4);
  CHECK(p.m == 9);
  CHECK(p.diagonal_P == ref->diagonal_P);
  CHECK(p.has_bounds == ref->has_bounds);
  CHECK(p.P == ref->P);
  CHECK(p.q == ref->q);
  CHECK(p.G == ref->G);
  CHECK(p.h == ref->h);
  CHECK(p.lb == ref->lb);
  CHECK(p.ub == ref->ub);
  CHECK(p.soft == ref->soft);
  CHECK(p.rho_linear == ref->rho_linear);
  CHECK(p.rho_quadratic == ref->rho_quadratic);
}

TEST_CASE("DenseQP<9, 252> (the controller's capacities) gives DenseQP<16, 256>'s results") {
  // ... and DenseQP<9, 252, 1> (the controller's ControlQP: one penalty pair shared by the soft
  // rows, as the barrier rows here) gives DenseQP<9, 252>'s bit for bit.
  using QP9 = DenseQP<9, 252>;
  using QP9s = DenseQP<9, 252, 1>;
  auto big = make_solver();
  auto small = std::make_unique<QP9>();
  auto shared = std::make_unique<QP9s>();
  QP::Result rb;
  auto rs = std::make_unique<QP9::Result>();
  auto rh = std::make_unique<QP9s::Result>();
  int solved = 0, compared = 0;
  for (int c = 0; c < 60; ++c) {
    const int n_col = c % 3 == 0 ? 240 : uniform_int(0, 96);
    controller_qp(big->problem(), n_col);
    const QP::Problem& p = big->problem();
    if (c % 4 == 1)  // some barrier rows soft (l1, or l1 + l2), as in the controller
      for (int i = 12; i < p.m; ++i) {
        big->problem().soft[i] = true;
        big->problem().rho_linear[i] = 10.0;
        big->problem().rho_quadratic[i] = c % 8 == 1 ? 0.0 : 100.0;
        big->problem().h[i] -= 1.0;
      }
    REQUIRE(small->setup(p.n, p.m).ok());
    QP9::Problem& q = small->problem();
    q.diagonal_P = p.diagonal_P;
    q.P = p.P.topLeftCorner<9, 9>();
    q.q = p.q.head<9>();
    q.G.topRows(p.m) = p.G.topLeftCorner(p.m, 9);
    q.h.head(p.m) = p.h.head(p.m);
    for (int i = 0; i < p.m; ++i) q.soft[i] = p.soft[i];
    q.rho_linear.head(p.m) = p.rho_linear.head(p.m);
    q.rho_quadratic.head(p.m) = p.rho_quadratic.head(p.m);
    REQUIRE(shared->setup(p.n, p.m).ok());
    QP9s::Problem& u = shared->problem();
    u.diagonal_P = q.diagonal_P;
    u.P = q.P;
    u.q = q.q;
    u.G = q.G;
    u.h = q.h;
    u.soft = q.soft;
    // The soft rows' pair (hard rows ignore it); compared only when every soft row has it.
    bool uniform = true;
    for (int i = 0; i < p.m; ++i)
      if (p.soft[i]) {
        u.rho_linear[0] = p.rho_linear[i];
        u.rho_quadratic[0] = p.rho_quadratic[i];
      }
    for (int i = 0; i < p.m; ++i)
      if (p.soft[i]) uniform = uniform && p.rho_linear[i] == u.rho_linear[0] && p.rho_quadratic[i] == u.rho_quadratic[0];
    compared += uniform ? 1 : 0;
    for (int k = 0; k < 3; ++k) {
      const Status sb = k == 0 ? big->solve(rb) : big->solve_warm(rb);
      const Status ss = k == 0 ? small->solve(*rs) : small->solve_warm(*rs);
      if (uniform) {
        const Status sh = k == 0 ? shared->solve(*rh) : shared->solve_warm(*rh);
        CHECK(sh == ss);
        CHECK(rh->info.iterations == rs->info.iterations);
        CHECK(rh->x == rs->x);
        CHECK(rh->y.head(p.m) == rs->y.head(p.m));
        CHECK(rh->slack.head(p.m) == rs->slack.head(p.m));
        CHECK(rh->info.objective == rs->info.objective);
      }
      if (sb == Status::Solved || sb == Status::SolvedRelaxed) CHECK_KKT(p, rb, 1e-8);
      else CHECK(sb == Status::IterationLimit);  // 240 relaxed rows can take > 1000 changes
      solved += sb != Status::IterationLimit;
      CHECK(ss == sb);
      CHECK(rs->info.iterations == rb.info.iterations);
      CHECK(rs->info.active_set == rb.info.active_set);
      CHECK((rs->x - rb.x.head<9>()).cwiseAbs().maxCoeff() <= 1e-12 * (1.0 + rb.x.cwiseAbs().maxCoeff()));
      CHECK((rs->y.head(p.m) - rb.y.head(p.m)).cwiseAbs().maxCoeff() <= 1e-9 * (1.0 + rb.y.cwiseAbs().maxCoeff()));
      for (int i = 0; i < p.m; ++i) {  // drift, as between two control steps
        big->problem().h[i] += 1e-3 * gauss();
        q.h[i] = p.h[i];
        u.h[i] = p.h[i];
      }
    }
  }
  CHECK(solved >= 150);
  CHECK(compared >= 50);  // the cases give every soft row the same pair
}
