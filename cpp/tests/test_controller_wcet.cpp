// The controller's work bound (controller.hpp "Work bound"): on every step of the adversarial
// sequences of benchmarks/wcet_sequences.hpp (all pairs cold, obstacles appearing, the QP at its
// cap, the gimbal-lock neighbourhood, skip churn) the work counters of ControlInfo are within
// Controller::work_bound() and within the caps of the solves the step reports. Counters only: no
// timing decides a test (benchmarks/bench_wcet.cpp times the same sequences).
#include <doctest/doctest.h>

#include <sqam/controller.hpp>

#include <algorithm>
#include <memory>
#include <string>

#include "wcet_sequences.hpp"

using namespace sqam;

TEST_CASE("the work bound holds on every step of the adversarial sequences") {
  auto c = std::make_unique<Controller>();
  REQUIRE(c->init(AMSettings{}).ok());
  int steps = 0, capped = 0, invalid = 0, cold_steps = 0, max_cold = 0, max_iters = 0, max_qp = 0;
  int first_cold = -1, live_first = -1;
  std::string worst;
  const bool ok = sqam_wcet::run_sequences(*c, 400, [&](const sqam_wcet::StepEvent& ev) {
    const ControlInfo& i = ev.out->info;
    const StepWorkBound b = c->work_bound();  // qp_cap changes the QP cap through set_safety
    const SafetySettings& s = c->safety();
    ++steps;
    CHECK(i.proxy_cold_solves + i.proxy_warm_solves <= b.proxy_solves);
    CHECK(i.proxy_cold_solves + i.proxy_warm_solves <= i.pairs_evaluated);
    // Each solve within its own cap: cold kCriticalProxyColdStarts starts of proxy_cold_iterations, warm one start.
    CHECK(i.proxy_iterations <= i.proxy_cold_solves * kCriticalProxyColdStarts * s.proxy_cold_iterations +
                                    i.proxy_warm_solves * s.proxy_iterations);
    CHECK(i.proxy_iterations <= b.proxy_iterations);
    CHECK(i.qp_iterations <= b.qp_iterations);
    const bool fallback = i.qp_status == Status::IterationLimit || i.qp_status == Status::Infeasible;
    CHECK(i.qp_iterations <= (fallback ? 2 : 1) * s.qp_max_iterations);
    CHECK(i.barrier_rows <= kMaxPairs);
    capped += i.qp_status == Status::IterationLimit;
    invalid += i.status == Status::InvalidInput;
    cold_steps += i.proxy_cold_solves > 0;
    max_cold = std::max(max_cold, i.proxy_cold_solves);
    max_qp = std::max(max_qp, i.qp_iterations);
    if (i.proxy_iterations > max_iters) {
      max_iters = i.proxy_iterations;
      worst = std::string(ev.sequence) + " step " + std::to_string(ev.index);
    }
    if (std::string(ev.sequence) == "cold_start" && ev.index == 0) {
      first_cold = i.proxy_cold_solves;
      live_first = i.pairs_evaluated;
    }
  }, [](auto&& f) { f(); });
  REQUIRE(ok);
  const StepWorkBound b = c->work_bound();
  MESSAGE(steps << " steps; bound: " << b.proxy_solves << " proxy solves, " << b.proxy_iterations
                << " Newton iterations, " << b.qp_iterations << " QP iterations; max seen: " << max_cold
                << " cold solves, " << max_iters << " Newton iterations (" << worst << "), " << max_qp
                << " QP iterations; QP at its cap " << capped << ", invalid " << invalid << ", steps with cold solves "
                << cold_steps);
  // The sequences reach what they are for: every live pair cold on the first step, the QP cap
  // (the thrust-only fallback then runs), gimbal lock (invalid input, no solve).
  CHECK(first_cold == live_first);
  CHECK(first_cold > 50);
  CHECK(capped > 0);
  CHECK(invalid > 0);
  CHECK(b.proxy_solves == kMaxPairs);  // the sequences end with every slot enabled
}

TEST_CASE("the bound follows the settings and the enabled obstacles") {
  auto c = std::make_unique<Controller>();
  REQUIRE(c->init(AMSettings{}).ok());
  CHECK(c->work_bound().proxy_solves == 0);
  const std::vector<Obstacle> obs = sqam_wcet::scene(5);
  REQUIRE(c->set_obstacles(obs.data(), 5).ok());
  SafetySettings s = c->safety();
  StepWorkBound b = c->work_bound();
  CHECK(b.proxy_solves == 5 * kNumRobotSQs);
  CHECK(b.proxy_iterations == 5 * kNumRobotSQs * kCriticalProxyColdStarts * s.proxy_cold_iterations);
  CHECK(b.qp_iterations == 2 * s.qp_max_iterations);
  REQUIRE(c->set_obstacle_enabled(2, false) == Error::None);
  CHECK(c->work_bound().proxy_solves == 4 * kNumRobotSQs);
  s.proxy_cold_iterations = 10;
  s.qp_max_iterations = 7;
  REQUIRE(c->set_safety(s).ok());
  b = c->work_bound();
  CHECK(b.proxy_iterations == 4 * kNumRobotSQs * kCriticalProxyColdStarts * 10);
  CHECK(b.qp_iterations == 14);
}
