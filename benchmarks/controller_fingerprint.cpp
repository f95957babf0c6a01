// Bit-level fingerprint of the closed loop Plant + Controller (not a test: a tool to show that a
// change of the controller's storage leaves every bit of its commands unchanged, or to measure
// by how much a change of rounding moves them).
//
// Build it against two source trees and compare the outputs:
//
//   cmake -S <tree> -B <build> -G Ninja -DCMAKE_BUILD_TYPE=Release -DSQAM_BUILD_BENCHMARKS=ON
//   cmake --build <build> --target controller_fingerprint
//   <build>/benchmarks/controller_fingerprint [steps=3000] [seeds=5] [budget=240] [gust=1.5] > fp_<tree>.txt
//   diff fp_before.txt fp_after.txt && echo identical
//   python3 benchmarks/compare_fingerprint.py fp_before.txt fp_after.txt   (max relative thrust change)
//
// Per seed: 30 seeded obstacles around the hover point (wcet_sequences.hpp's scene), the target
// ramping 0.6 m sideways, the arm swinging 1.5 rad and a fan gust (1.5 N) from t = 1 s; budget < 240
// exercises the waiting (conservative) rows, a strong gust (e.g. 6 N) relaxed rows. One line per
// step: seed, step, status, QP iterations, a 64-bit FNV-1a hash of the thrusts, the QP solution,
// d^, the references, the info counters and the terms of every evaluated pair
// (Controller::pair(i, j)), then the six thrusts in %a (exact).
#include "wcet_sequences.hpp"

#include "fnv_hash.hpp"
#include <sqam/sim/plant.hpp>

#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <memory>

namespace {

using namespace sqam;
using namespace sqam::sim;

using Hash = sqam_bench::FnvHash;

int run(unsigned seed, int steps, int budget, double gust) {
  SafetySettings s;
  s.proxy_cold_budget = budget;
  auto ctrl = std::make_unique<Controller>();
  if (!ctrl->init(AMSettings{}, s).ok()) return 1;
  const std::vector<Obstacle> obs = sqam_wcet::scene(kMaxObstacles, seed);
  if (!ctrl->set_obstacles(obs.data(), int(obs.size())).ok()) return 1;
  PlantConditions sc;
  sc.gust_peak = gust;
  sc.gust_direction = Vec3(0, 1, 0);
  sc.gust_start = 1.0;
  sc.gust_duration = 1.0;
  sc.seed = seed;
  Plant plant;
  if (!plant.init(ctrl->model(), PlantSettings{}, sc).ok()) return 1;
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  const Vec6 hold = ctrl->model().allocation(Vec3::Zero()) * plant.reset_at_rest(q0);
  if (ctrl->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero(), &hold) != Error::None) return 1;
  const int sub = plant.settings().substeps;
  ControlInput in;
  ControlOutput out;
  for (int k = 0; k < steps; ++k) {
    plant.measure(in.q, in.q_dot);
    in.theta = plant.state().theta;
    in.theta_dot = plant.state().theta_dot;
    in.q_t << 0.0, std::min(0.6, 0.6e-3 * k), 1.0, 0.0, 0.0, 0.0;
    in.theta_t << -1.5 * std::min(1.0, 5e-4 * k), 0.0, 0.0;
    ctrl->step(in, out);
    Hash h;
    h.m(out.thrust);
    h.m(out.q_dot_d);
    h.m(out.theta_ddot_d);
    h.m(out.d_hat);
    h.m(out.tau);
    h.m(out.q_d);
    h.m(out.theta_d);
    h.m(out.theta_dot_d);
    const ControlInfo& f = out.info;
    h.i(int(f.status));
    h.i(int(f.qp_status));
    h.i(int(f.error));
    h.i(int(f.source));
    h.d(f.h_min);
    for (long long v : {f.h_min_robot, f.h_min_obstacle, f.pairs_evaluated, f.barrier_rows, f.active_rows,
                        f.relaxed_rows, f.qp_iterations, f.proxy_iterations, f.proxy_cold_solves,
                        f.proxy_warm_solves, f.pairs_waiting, f.thrust_limits_active})
      h.i(v);
    h.d(f.slack);
    h.m(f.error_bound);
    for (int i = 0; i < kNumRobotSQs; ++i)
      for (int j = 0; j < ctrl->num_obstacles(); ++j) {
        const PairTerms pt = ctrl->pair(i, j);
        h.i(pt.evaluated);
        h.i(pt.in_qp);
        h.i(pt.conservative);
        if (!pt.evaluated && !pt.conservative) continue;
        for (double v : {pt.h, pt.h_dot, pt.h_ddot_bias, pt.b_co, pt.sigma}) h.d(v);
        h.m(pt.point_local);
        h.m(pt.delta_x);
        h.m(pt.grad_h);
        h.m(pt.A_dx);
        h.m(pt.A_co);
      }
    std::printf("%u %d %d %d %016" PRIx64, seed, k, int(f.status), f.qp_iterations, h.h);
    for (int r = 0; r < 6; ++r) std::printf(" %a", out.thrust[r]);
    std::printf("\n");
    plant.step(out.thrust, out.theta_d, ctrl->dt(), sub);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const int steps = argc > 1 ? std::atoi(argv[1]) : 3000;
  const int seeds = argc > 2 ? std::atoi(argv[2]) : 5;
  const int budget = argc > 3 ? std::atoi(argv[3]) : kMaxPairs;
  const double gust = argc > 4 ? std::atof(argv[4]) : 1.5;
  for (int s = 1; s <= seeds; ++s)
    if (run(unsigned(s), steps, budget, gust) != 0) {
      std::fprintf(stderr, "controller_fingerprint: set-up failed for seed %d\n", s);
      return 1;
    }
  return 0;
}
