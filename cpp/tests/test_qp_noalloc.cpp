// Dense QP real-time contract: solve() performs no heap allocation. Global operator new /
// delete are replaced by counting versions; set-up (problem generation, setup()) is excluded.
#include <doctest/doctest.h>

#include <Eigen/Dense>

#include <sqam/dense_qp.hpp>

#include <atomic>
#include <cstdlib>
#include <memory>
#include <new>
#include <vector>

#include "qp_support.hpp"

#include "alloc_counter.hpp"

using namespace sqam;
using namespace sqam_test;

TEST_CASE("the counter sees allocations") {
  g_news = 0;
  g_counting = true;
  auto* v = new std::vector<int>(100);
  g_counting = false;
  delete v;
  CHECK(g_news.load() >= 2);
}

TEST_CASE("solve() allocates nothing: cold, warm, soft, degenerate, infeasible, invalid") {
  auto s = std::make_unique<QP>();
  REQUIRE(s->setup(1, 0).ok());
  QP::Result r;
  long solves = 0;
  const int cases = std::max(50, g_cases / 10);
  for (int c = 0; c < cases; ++c) {
    const int kind = c % 5;
    QP::Problem& p = s->problem();
    if (kind == 0 || kind == 1) {
      controller_qp(p, uniform_int(24, 96));
      if (kind == 1)
        for (int i = 12; i < p.m; ++i) {
          p.soft[i] = true;
          p.rho_linear[i] = uniform(0.1, 10.0);
          p.rho_quadratic[i] = uniform_int(0, 1) ? 0.0 : uniform(0.1, 10.0);
          p.h[i] -= uniform(0.0, 2.0);
        }
    } else if (kind == 2) {
      general_qp(p, uniform_int(1, 16), uniform_int(0, 256), uniform_int(0, 1) == 1, true);
      const int m = p.m;
      for (int i = 0; i + 1 < m; i += 7) p.G.row(i + 1) = p.G.row(i);  // duplicates
    } else if (kind == 3) {
      general_qp(p, 4, 3, false, true);
      p.lb[0] = 1.0;
      p.ub[0] = 0.0;  // infeasible
    } else {
      general_qp(p, 4, 3, false, false);
      p.q[0] = NAN;  // invalid
    }
    g_news = 0;
    g_counting = true;
    s->solve(r);
    s->solve_warm(r);
    s->solve(r, &r.active_set);
    g_counting = false;
    solves += 3;
    INFO("case " << c << " kind " << kind << " status " << to_string(r.status));
    CHECK(g_news.load() == 0);
  }
  CHECK(solves >= 150);
}
