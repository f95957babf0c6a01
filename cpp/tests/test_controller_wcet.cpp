// The controller's work bound (controller.hpp "Work bound"): on every step of the adversarial
// sequences of benchmarks/wcet_sequences.hpp (all pairs cold, obstacles appearing, the QP at its
// cap, the gimbal-lock neighbourhood, skip churn) the work counters of ControlInfo are within
// Controller::work_bound() and within the caps of the solves the step reports. Counters only: no
// timing decides a test (benchmarks/bench_wcet.cpp times the same sequences).
#include <doctest/doctest.h>

#include <sqam/controller.hpp>
#include <sqam/kinematics.hpp>
#include <sqam/proximity.hpp>

#include <algorithm>
#include <memory>
#include <string>

#include "wcet_sequences.hpp"

using namespace sqam;

TEST_CASE("the work bound holds on every step of the adversarial sequences") {
  auto c = std::make_unique<Controller>();
  SafetySettings unbudgeted;
  unbudgeted.proxy_cold_budget = kMaxPairs;  // every cold pair solved in its first step (the budget: below)
  REQUIRE(c->init(AMSettings{}, unbudgeted).ok());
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
    CHECK(i.qp_iterations <= ((fallback ? 2 : 1) + (i.bands_released ? 1 : 0)) * s.qp_max_iterations);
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
  SafetySettings unbudgeted;
  unbudgeted.proxy_cold_budget = kMaxPairs;
  REQUIRE(c->init(AMSettings{}, unbudgeted).ok());
  CHECK(c->work_bound().proxy_solves == 0);
  const std::vector<Obstacle> obs = sqam_wcet::scene(5);
  REQUIRE(c->set_obstacles(obs.data(), 5).ok());
  SafetySettings s = c->safety();
  StepWorkBound b = c->work_bound();
  CHECK(b.proxy_solves == 5 * kNumRobotSQs);
  CHECK(b.proxy_iterations == 5 * kNumRobotSQs * kCriticalProxyColdStarts * s.proxy_cold_iterations);
  CHECK(b.qp_iterations == 3 * s.qp_max_iterations);
  REQUIRE(c->set_obstacle_enabled(2, false) == Error::None);
  CHECK(c->work_bound().proxy_solves == 4 * kNumRobotSQs);
  s.proxy_cold_iterations = 10;
  s.qp_max_iterations = 7;
  REQUIRE(c->set_safety(s).ok());
  b = c->work_bound();
  CHECK(b.proxy_iterations == 4 * kNumRobotSQs * kCriticalProxyColdStarts * 10);
  CHECK(b.qp_iterations == 21);
  // With a budget: B cold solves, the other pairs warm (one iteration each).
  s.proxy_cold_budget = 2;
  REQUIRE(c->set_safety(s).ok());
  b = c->work_bound();
  CHECK(b.proxy_solves == 4 * kNumRobotSQs);
  CHECK(b.proxy_iterations == 2 * kCriticalProxyColdStarts * 10 + (4 * kNumRobotSQs - 2) * s.proxy_iterations);
  CHECK(SafetySettings{}.proxy_cold_budget == 1);  // the default (controller.hpp: why)
}

TEST_CASE("a cold-solve budget: at most B cold solves per step, the others wait on conservative rows") {
  for (const int budget : {1, 4, 16}) {
    auto c = std::make_unique<Controller>();
    SafetySettings s;
    s.proxy_cold_budget = budget;
    REQUIRE(c->init(AMSettings{}, s).ok());
    int steps = 0, waiting_steps = 0, first_waiting = -1, last_cold_start_waiting = -1, cold_start_steps = 0;
    int checked = 0, solved_with_waiting = 0, fd_checked = 0;
    double worst_viol = -1e300, worst_bound_over_distance = -1e300, worst_sep = 0.0, worst_fd = 0.0;
    const bool ok = sqam_wcet::run_sequences(*c, 400, [&](const sqam_wcet::StepEvent& ev) {
      const ControlInfo& i = ev.out->info;
      const StepWorkBound b = c->work_bound();
      ++steps;
      CHECK(i.proxy_cold_solves <= budget);
      CHECK(i.proxy_iterations <= b.proxy_iterations);
      CHECK(i.qp_iterations <= b.qp_iterations);
      waiting_steps += i.pairs_waiting > 0;
      const std::string seq = ev.sequence;
      if (seq == "cold_start") {
        if (ev.index == 0) first_waiting = i.pairs_waiting;
        // Amortized: the waiting pairs are served B per step (the live set is ~constant here).
        if (ev.index >= 1 && i.pairs_waiting > 0) last_cold_start_waiting = ev.index;
        ++cold_start_steps;
      }
      if (i.status != Status::Solved && i.status != Status::SolvedRelaxed) return;
      Vec9 x;
      x << ev.out->q_dot_d, ev.out->theta_ddot_d;
      // Every waiting pair's row: its h is the boxes' separation at the step's measured state
      // (box_separation on robot_sq_poses, independent of the controller's frame Jacobians) and at
      // most the true distance of the two SQs (closest_points); its h_dot and h_ddot_bias are the
      // derivatives of that bound's function (the vertex against the plane, axis fixed) along the
      // motion at the measured rates (central differences); a Solved step satisfies the row.
      std::array<Pose3, kNumRobotSQs> poses;
      robot_sq_poses(c->model(), ev.in->q, ev.in->theta, poses);
      auto plane_h = [&](int ii, int j, const PairTerms& p, double dt) {
        std::array<Pose3, kNumRobotSQs> pz;
        robot_sq_poses(c->model(), ev.in->q + dt * ev.in->q_dot, ev.in->theta + dt * ev.in->theta_dot, pz);
        const Pose3& o = c->obstacle(j).pose;
        const Vec3 dx = o.R.transpose() * (pz[ii].R * p.point_local + pz[ii].t - o.t);
        return p.grad_h.dot(dx) - box_support(c->obstacle(j).shape.a(), p.grad_h);
      };
      for (int ii = 0; ii < kNumRobotSQs; ++ii)
        for (int j = 0; j < c->num_obstacles(); ++j) {
          const PairTerms p = c->pair(ii, j);
          if (!p.conservative) continue;
          REQUIRE(p.in_qp);
          CHECK(!p.evaluated);
          const BoxSeparation sep =
              box_separation(c->model().robot_sq(ii).a(), poses[ii], c->obstacle(j).shape.a(), c->obstacle(j).pose);
          worst_sep = std::max(worst_sep, std::fabs(sep.distance - p.h));
          if (checked < 3000) {  // the distances: a sample (closest_points is a cold solve each)
            const ClosestPoints3 cp = closest_points(c->model().robot_sq(ii), poses[ii], c->obstacle(j).shape,
                                                     c->obstacle(j).pose);
            if (cp.status == Status::Solved) {
              worst_bound_over_distance = std::max(worst_bound_over_distance, p.h - cp.distance);
              ++checked;
            }
          }
          if (fd_checked < 2000) {
            const double e = 1e-4, hp = plane_h(ii, j, p, e), h0 = plane_h(ii, j, p, 0.0), hm = plane_h(ii, j, p, -e);
            worst_fd = std::max(worst_fd, std::fabs(h0 - p.h) / (1.0 + std::fabs(p.h)));
            worst_fd = std::max(worst_fd, std::fabs((hp - hm) / (2 * e) - p.h_dot) / (1.0 + std::fabs(p.h_dot)));
            worst_fd = std::max(worst_fd, std::fabs((hp - 2 * h0 + hm) / (e * e) - p.h_ddot_bias) /
                                              (1.0 + std::fabs(p.h_ddot_bias)));
            ++fd_checked;
          }
          if (i.status == Status::Solved) {
            worst_viol = std::max(worst_viol, (p.A_co.dot(x) + p.sigma - p.b_co) / p.A_co.norm());
            ++solved_with_waiting;
          }
        }
    }, [](auto&& f) { f(); });
    REQUIRE(ok);
    MESSAGE("budget " << budget << ": " << steps << " steps, " << waiting_steps << " with waiting pairs; "
                      << first_waiting << " waiting after the first cold step, the last waiting at cold_start step "
                      << last_cold_start_waiting << "; box h - distance max " << worst_bound_over_distance << " over "
                      << checked << " checks; |h - box_separation| max " << worst_sep << "; derivatives vs central "
                      << "differences (relative) " << worst_fd << " over " << fd_checked << "; worst Solved row violation "
                      << worst_viol << " over " << solved_with_waiting);
    CHECK(first_waiting > 0);
    // 240 pairs at most, B per step: all served within ceil(240 / B) + 1 steps.
    CHECK(last_cold_start_waiting <= (kMaxPairs + budget - 1) / budget + 1);
    CHECK(checked > 0);
    CHECK(worst_bound_over_distance <= 1e-9);  // never optimistic
    CHECK(worst_sep <= 1e-9);
    CHECK(fd_checked > 100);
    CHECK(worst_fd <= 1e-5);
    if (solved_with_waiting > 0) CHECK(worst_viol <= 1e-7);
  }
}

TEST_CASE("proxy_cold_budget is validated") {
  auto c = std::make_unique<Controller>();
  SafetySettings s;
  for (const int bad : {0, -1, kMaxPairs + 1}) {
    s.proxy_cold_budget = bad;
    const ValidationError v = c->init(AMSettings{}, s);
    CHECK(!v.ok());
    CHECK(std::string(v.field) == "safety.proxy_cold_budget");
  }
}
