#pragma once
// Adversarial step sequences for the controller's worst case (controller.hpp "Work bound"):
// used by benchmarks/bench_wcet.cpp (thread CPU time and counters) and by
// cpp/tests/test_controller_wcet.cpp (counters only: the work bound holds on every step).
//
// Sequences (each starts from init + set_obstacles of a seeded 30-obstacle scene):
//   cold_start   every pair cold after set_obstacles(), then steady flight (sway + arm swing)
//   reset        reset() mid-flight: every pair cold again
//   appear       obstacles switched on mid-flight by set_obstacle_enabled, 10 at once
//   qp_cap       a violent approach with qp_max_iterations = 3 (set_safety): the QP stops at
//                its cap and the thrust-only fallback runs
//   gimbal       pitch swept into the gimbal-lock neighbourhood (|cos pitch| down to 2e-3,
//                then into the lock itself: invalid input)
//   skip_churn   fast yaw and arm motion: pairs leave and re-enter the skip set
#include <sqam/controller.hpp>

#include <cmath>
#include <random>
#include <vector>

namespace sqam_wcet {

using namespace sqam;

/// n obstacle SQs around the hover point (0, 0, 1): a few within 0.6-1 m, the rest up to 3 m;
/// boxes, ellipsoids and cylinders-like shapes, seeded.
inline std::vector<Obstacle> scene(int n, unsigned seed = 14u) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::vector<Obstacle> obs(static_cast<std::size_t>(n));
  for (int j = 0; j < n; ++j) {
    const Vec3 a(0.1 + 0.25 * U(g), 0.1 + 0.25 * U(g), 0.15 + 0.45 * U(g));
    const double e1 = j % 3 == 0 ? 0.1 : 0.3 + 0.9 * U(g), e2 = j % 2 == 0 ? 0.1 : 0.3 + 0.9 * U(g);
    obs[j].shape.init(a, e1, e2);
    const double ang = 2.0 * kPi * U(g), r = j < 6 ? 0.75 + 0.3 * U(g) : 1.1 + 1.9 * U(g);
    obs[j].pose.R = rotation_zyx(Vec3(0.0, 0.0, 2.0 * kPi * U(g)));
    obs[j].pose.t = Vec3(r * std::cos(ang), r * std::sin(ang), 0.6 + 0.8 * U(g));
  }
  return obs;
}

/// One step of a sequence: what was done to the controller and the step's output.
struct StepEvent {
  const char* sequence;
  int index;           ///< step within the sequence
  bool first_cold;     ///< the first step after set_obstacles() / reset() / enabling
  const ControlOutput* out;
};

/// Steady hover-and-sway input at step k (the bench_controller motion).
inline ControlInput sway(int k, double amplitude = 0.3) {
  ControlInput in;
  const double s = std::sin(1e-3 * k), co = std::cos(1e-3 * k);
  in.q << amplitude * s, 0.0, 1.0, 0.0, 0.0, 0.2 * s;
  in.q_dot << amplitude * co, 0.0, 0.0, 0.0, 0.0, 0.2 * co;
  in.theta << 0.6 * std::sin(2e-3 * k), 0.0, 0.0;
  in.theta_dot << 1.2 * std::cos(2e-3 * k), 0.0, 0.0;
  in.q_t << 0.0, amplitude, 1.0, 0.0, 0.0, 0.0;
  return in;
}

/// Runs every sequence on `c` (initialized by the caller with the settings under test) and calls
/// `visit(const StepEvent&)` after each step; `timed(step)` wraps each step call (timing hook).
template <class Visit, class Timed>
bool run_sequences(Controller& c, int steady_steps, Visit&& visit, Timed&& timed) {
  const std::vector<Obstacle> obs = scene(kMaxObstacles);
  const SafetySettings base = c.safety();
  ControlOutput out;
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  auto run = [&](const char* name, int n, bool cold_first, auto&& input) {
    for (int k = 0; k < n; ++k) {
      const ControlInput in = input(k);
      timed([&] { c.step(in, out); });
      visit(StepEvent{name, k, cold_first && k == 0, &out});
    }
  };
  if (!c.set_obstacles(obs.data(), int(obs.size())).ok()) return false;
  if (c.reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) != Error::None) return false;
  run("cold_start", steady_steps, true, [](int k) { return sway(k); });

  if (c.reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) != Error::None) return false;
  run("reset", steady_steps / 4, true, [](int k) { return sway(k); });

  for (int j = 0; j < kMaxObstacles; j += 3) c.set_obstacle_enabled(j, false);
  run("appear_hidden", steady_steps / 8, false, [](int k) { return sway(k); });
  for (int j = 0; j < kMaxObstacles; j += 3) c.set_obstacle_enabled(j, true);
  run("appear", steady_steps / 4, true, [](int k) { return sway(k); });

  SafetySettings capped = base;
  capped.qp_max_iterations = 3;
  if (!c.set_safety(capped).ok()) return false;
  run("qp_cap", steady_steps / 4, false, [](int k) {
    ControlInput in = sway(k);
    in.q_dot[1] = 3.0 + 0.002 * k;  // violent approach towards +y: many barrier rows relaxed
    in.theta_dot[0] = 4.0;
    in.q_t[1] = 2.0;
    return in;
  });
  if (!c.set_safety(base).ok()) return false;

  run("gimbal", steady_steps / 4, false, [&](int k) {
    ControlInput in = sway(k);
    const double cos_min = c.model().settings().vehicle.gimbal_cos_min;
    const int n = steady_steps / 4;
    // |cos pitch| from 0.05 down to 2 cos_min, the last eighth inside the lock.
    const double cp = k < 7 * n / 8 ? 0.05 - (0.05 - 2.0 * cos_min) * k / (7.0 * n / 8.0) : 0.5 * cos_min;
    in.q[4] = std::acos(cp);
    in.q_dot[4] = 0.5;
    in.q_dot[3] = 1.0;
    return in;
  });

  if (c.reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) != Error::None) return false;
  run("skip_churn", steady_steps / 2, true, [](int k) {
    ControlInput in = sway(k, 0.6);
    const double t = 1e-3 * k;
    in.q[5] = 3.0 * std::sin(4.0 * t);
    in.q_dot[5] = 12.0 * std::cos(4.0 * t);
    in.q_dot[0] = 2.0 * std::cos(6.0 * t);
    in.theta[0] = 1.2 * std::sin(5.0 * t);
    in.theta_dot[0] = 6.0 * std::cos(5.0 * t);
    return in;
  });
  return true;
}

}  // namespace sqam_wcet
