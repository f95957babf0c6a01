// WCET harness of Controller::step (controller.hpp "Work bound"): the adversarial sequences of
// wcet_sequences.hpp (every pair cold, a reset, obstacles appearing, the QP at its cap, the
// gimbal-lock neighbourhood, skip churn), each step timed by its thread CPU time
// (CLOCK_THREAD_CPUTIME_ID, so other processes' load does not count), printing per sequence the
// MAX, p50 and p99 of the time and the MAX of the work counters beside the bound the caps give
// (Controller::work_bound()). The peer in the same run is the steady step: the first step after
// set_obstacles() (every pair cold) is printed as a ratio to the cold_start sequence's steady p99
// (issue 14 asks for <= 2).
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
  std::vector<long long> t, steady, cold, newton, qp;
  long long first = -1;  // slowest first step (every pair cold) over the repeats
};

long long vmax(const std::vector<long long>& v) { return v.empty() ? 0LL : *std::max_element(v.begin(), v.end()); }

}  // namespace

int main(int argc, char** argv) {
  const int steady = argc > 1 ? std::atoi(argv[1]) : 2000;
  const int repeats = argc > 2 ? std::atoi(argv[2]) : 3;
  std::printf("bench_wcet: %d obstacles (%d pairs), steady_steps %d, %d repeats; thread CPU time per step\n",
              kMaxObstacles, kMaxPairs, steady, repeats);
  std::map<std::string, Series> by;
  std::vector<std::string> order;
  StepWorkBound bound;
  for (int r = 0; r < repeats; ++r) {
    auto c = std::make_unique<Controller>();
    if (!c->init(AMSettings{}).ok()) return 1;
    long long dt = 0;
    const bool ok = sqam_wcet::run_sequences(*c, steady, [&](const sqam_wcet::StepEvent& ev) {
      const std::string name = ev.sequence;
      if (!by.count(name)) order.push_back(name);
      Series& S = by[name];
      const ControlInfo& i = ev.out->info;
      if (ev.first_cold) S.first = std::max(S.first, dt);
      S.t.push_back(dt);
      if (ev.index >= 10) S.steady.push_back(dt);  // after the cold transient
      S.cold.push_back(i.proxy_cold_solves);
      S.newton.push_back(i.proxy_iterations);
      S.qp.push_back(i.qp_iterations);
    }, [&](auto&& f) {
      const long long t0 = thread_ns();
      f();
      dt = thread_ns() - t0;
    });
    if (!ok) return 1;
    bound = c->work_bound();
  }
  std::printf("bound from the caps: %d proxy solves, %d Newton iterations, %d QP iterations per step\n",
              bound.proxy_solves, bound.proxy_iterations, bound.qp_iterations);
  std::printf("%-14s %9s %9s %9s %9s | %5s %6s %6s | %10s\n", "sequence", "p50 us", "p99 us", "max us", "first us",
              "cold", "newton", "qp_it", "first/p99*");
  for (const std::string& n : order) {
    const Series& S = by[n];
    const double p99s = pct(S.steady, 0.99);
    std::printf("%-14s %9.1f %9.1f %9.1f %9.1f | %5lld %6lld %6lld | %10.2f\n", n.c_str(), pct(S.t, 0.5) * 1e-3,
                pct(S.t, 0.99) * 1e-3, double(vmax(S.t)) * 1e-3, S.first < 0 ? 0.0 : double(S.first) * 1e-3,
                vmax(S.cold), vmax(S.newton), vmax(S.qp), S.first < 0 || p99s <= 0.0 ? 0.0 : double(S.first) / p99s);
  }
  std::printf("* the first step (every pair cold) over the p99 of the same sequence's steps from the 10th on\n");
  return 0;
}
