// WCET harness of Controller::step (controller.hpp "Work bound"): the adversarial sequences of
// wcet_sequences.hpp (every pair cold, a reset, obstacles appearing, the QP at its cap, the
// gimbal-lock neighbourhood, skip churn), each step timed by its thread CPU time
// (CLOCK_THREAD_CPUTIME_ID, so other processes' load does not count), printing per sequence the
// MAX, p50 and p99 of the time and the MAX of the work counters beside the bound the caps give
// (Controller::work_bound()), with proxy_cold_budget 1, 2, 4 and 8 and the unbudgeted controller as the
// named peer in the same run. The first step after set_obstacles() (every pair cold) is printed
// as a ratio to the same sequence's steady p99 (issue 14 asks for <= 2).
//
//   cmake -S . -B build/bench -G Ninja -DCMAKE_BUILD_TYPE=Release -DSQAM_BUILD_BENCHMARKS=ON
//   cmake --build build/bench --target bench_wcet && build/bench/benchmarks/bench_wcet [steady_steps=2000] [repeats=3]
#include <sqam/controller.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "wcet_sequences.hpp"

using namespace sqam;

namespace {

long long thread_ns() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<long long>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

double pct(std::vector<long long> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(p * double(v.size() - 1) + 0.5));
  return double(v[k]);
}

struct Series {
  std::vector<long long> t, steady, cold, newton, qp, wait;
  long long first = -1;  // slowest first step (every pair cold) over the repeats
  ControlInfo first_info;  // that step's info (phase times, counters)
};

long long vmax(const std::vector<long long>& v) { return v.empty() ? 0LL : *std::max_element(v.begin(), v.end()); }

struct ColdStart {
  double first_us = 0.0, steady_p99_us = 0.0;
};

ColdStart run(const char* label, int budget, int steady, int repeats) {
  std::map<std::string, Series> by;
  std::vector<std::string> order;
  StepWorkBound bound;
  for (int r = 0; r < repeats; ++r) {
    auto c = std::make_unique<Controller>();
    SafetySettings s;
    s.proxy_cold_budget = budget;
    if (!c->init(AMSettings{}, s).ok()) std::exit(1);
    long long dt = 0;
    const bool ok = sqam_wcet::run_sequences(*c, steady, [&](const sqam_wcet::StepEvent& ev) {
      const std::string name = ev.sequence;
      if (!by.count(name)) order.push_back(name);
      Series& S = by[name];
      const ControlInfo& i = ev.out->info;
      if (ev.first_cold && dt > S.first) {
        S.first = dt;
        S.first_info = i;
      }
      S.t.push_back(dt);
      // Steady: from the 10th step on, no pair waiting (the budget's amortization is over).
      if (ev.index >= 10 && i.pairs_waiting == 0) S.steady.push_back(dt);
      S.cold.push_back(i.proxy_cold_solves);
      S.newton.push_back(i.proxy_iterations);
      S.qp.push_back(i.qp_iterations);
      S.wait.push_back(i.pairs_waiting);
    }, [&](auto&& f) {
      const long long t0 = thread_ns();
      f();
      dt = thread_ns() - t0;
    });
    if (!ok) std::exit(1);
    bound = c->work_bound();
  }
  std::printf("\n%s (proxy_cold_budget = %d): bound from the caps %d proxy solves, %d Newton iterations, %d QP "
              "iterations per step\n", label, budget, bound.proxy_solves, bound.proxy_iterations, bound.qp_iterations);
  std::printf("%-14s %9s %9s %9s %9s | %5s %6s %6s %5s | %10s\n", "sequence", "p50 us", "p99 us", "max us", "first us",
              "cold", "newton", "qp_it", "wait", "first/p99*");
  for (const std::string& n : order) {
    const Series& S = by[n];
    const double p99s = pct(S.steady, 0.99);
    std::printf("%-14s %9.1f %9.1f %9.1f %9.1f | %5lld %6lld %6lld %5lld | %10.2f\n", n.c_str(), pct(S.t, 0.5) * 1e-3,
                pct(S.t, 0.99) * 1e-3, double(vmax(S.t)) * 1e-3, S.first < 0 ? 0.0 : double(S.first) * 1e-3,
                vmax(S.cold), vmax(S.newton), vmax(S.qp), vmax(S.wait),
                S.first < 0 || p99s <= 0.0 ? 0.0 : double(S.first) / p99s);
  }
  for (const std::string& n : order) {
    const Series& S = by[n];
    if (S.first < 0) continue;
    const ControlInfo& f = S.first_info;
    std::printf("  %s first step: %d live pairs, %d cold solves, %d waiting; proxies + rows %.1f us, QP %.1f us "
                "(%d iterations), steady p99 (no pair waiting) %.1f us over %zu steps\n",
                n.c_str(), f.pairs_evaluated + f.pairs_waiting, f.proxy_cold_solves, f.pairs_waiting,
                double(f.t_proxy_ns) * 1e-3, double(f.t_qp_ns) * 1e-3, f.qp_iterations, pct(S.steady, 0.99) * 1e-3,
                S.steady.size());
  }
  const Series& C = by["cold_start"];
  return {double(C.first) * 1e-3, pct(C.steady, 0.99) * 1e-3};
}

}  // namespace

int main(int argc, char** argv) {
  const int steady = argc > 1 ? std::atoi(argv[1]) : 2000;
  const int repeats = argc > 2 ? std::atoi(argv[2]) : 3;
  std::printf("bench_wcet: %d obstacles (%d pairs), steady_steps %d, %d repeats; thread CPU time per step\n",
              kMaxObstacles, kMaxPairs, steady, repeats);
  const int budgets[] = {1, 2, 4, 8};
  ColdStart cs[4];
  for (int b = 0; b < 4; ++b) cs[b] = run(("budget " + std::to_string(budgets[b])).c_str(), budgets[b], steady, repeats);
  const ColdStart peer = run("unbudgeted peer", kMaxPairs, steady, repeats);
  std::printf("\ncold_start, first step after set_obstacles() (%d obstacles) against the steady p99:\n", kMaxObstacles);
  std::printf("%-12s %10s %16s %8s %20s %8s\n", "budget", "first us", "own steady p99", "ratio", "peer's steady p99",
              "ratio");
  for (int b = 0; b < 4; ++b)
    std::printf("%-12d %10.1f %16.1f %8.2f %20.1f %8.2f\n", budgets[b], cs[b].first_us, cs[b].steady_p99_us,
                cs[b].first_us / cs[b].steady_p99_us, peer.steady_p99_us, cs[b].first_us / peer.steady_p99_us);
  std::printf("%-12s %10.1f %16.1f %8.2f\n", "off (peer)", peer.first_us, peer.steady_p99_us,
              peer.first_us / peer.steady_p99_us);
  std::printf("* the first step (every pair cold) over the p99 of the same sequence's steady steps (from the 10th "
              "on, no pair waiting)\n");
  return 0;
}
