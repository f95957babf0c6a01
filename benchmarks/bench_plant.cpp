// C++ benchmark of the simulator plant (issue 3; sqam::sim): one plant right-hand side, one 1 kHz plant
// period (plant.substeps RK4 steps) and the closed loop (measure + DOB inner loop + plant, logs
// included), with the real-time factor for a 1 kHz controller. Medians and percentiles; nothing
// here is a test. Build with -DSQAM_BUILD_BENCHMARKS=ON and run build/benchmarks/bench_plant.
// It uses only the simulator's public API (sim/plant.hpp, sim/closed_loop.hpp); for a before/after
// comparison build the older tree's own copy of this file (docs/model.md, compare_bench.py).
#include <sqam/dob.hpp>
#include <sqam/sim/closed_loop.hpp>
#include <sqam/sim/plant.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <string>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;

void report(const char* name, std::vector<double> v, const char* unit) {
  std::sort(v.begin(), v.end());
  auto pct = [&](double p) { return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1)))]; };
  std::printf("%-44s median %9.1f  p90 %9.1f  p99 %9.1f  max %10.1f %s\n", name, pct(0.5), pct(0.9), pct(0.99),
              v.back(), unit);
}

// The closed loop of bench_model.py: 5 % mass and 10 % inertia mismatch, a 4 N fan gust from
// 1 s to 4 s (plus ramps), the arm swinging through its workspace, hover at 1 m.
sqam::sim::PlantConditions bench_scenario() {
  sqam::sim::PlantConditions sc;
  sc.mass_error = 0.05;
  sc.inertia_error = sqam::Vec3::Constant(0.1);
  sc.gust_peak = 4.0;
  sc.gust_start = 1.0;
  sc.gust_duration = 3.0;
  sc.gust_direction = sqam::Vec3(1.0, 0.5, 0.0);
  return sc;
}
sqam::Vec3 theta_d_of(double t) {
  return {1.2 * std::sin(0.8 * t), 0.5 * std::sin(1.3 * t), 1.0 * std::sin(1.1 * t)};
}

}  // namespace

int main(int argc, char** argv) {
  using namespace sqam;
  using namespace sqam::sim;
  // `bench_plant closed` runs only the closed loop (for profiling).
  const bool only_closed = argc > 1 && std::string(argv[1]) == "closed";
  AerialManipulator am;
  if (!am.init(AMSettings{}).ok()) return 1;
  const PlantConditions sc = bench_scenario();
  const int sub = PlantSettings{}.substeps;
  const double dt = 1.0 / am.settings().controller.rate_hz;
  double sink = 0.0;

  Plant plant;
  if (!plant.init(am, PlantSettings{}, sc).ok()) return 1;
  PlantState s0;
  s0.p = Vec3(0, 0, 1);
  s0.thrust = plant.hover_thrust(Vec3::Zero());
  plant.reset(s0);
  const Vec6 T_h = s0.thrust;

  // One right-hand side (the public derivative(), disturbance included), blocks of 256 calls
  // over states along a moving-arm trajectory.
  if (!only_closed) {
    std::vector<PlantVector> xs;
    for (int k = 0; k < 2000; ++k) {
      plant.step(T_h, theta_d_of(k * dt), dt, sub);
      xs.push_back(pack(plant.state()));
    }
    std::vector<double> out;
    for (int rep = 0; rep < 40; ++rep)
      for (size_t b = 0; b + 256 <= xs.size(); b += 256) {
        const auto t0 = Clock::now();
        for (size_t i = b; i < b + 256; ++i) sink += plant.derivative(xs[i], T_h, theta_d_of(0.0), 2.0)[4];
        out.push_back(std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / 256);
      }
    report("plant derivative (one RHS, gust on)", out, "ns");
  }
  // One control period of the plant alone (substeps RK4 steps), blocks of 100 periods.
  if (!only_closed) {
    plant.reset(s0);
    std::vector<double> out;
    for (int b = 0; b < 400; ++b) {
      const Vec3 th = theta_d_of(b * 100 * dt);
      const auto t0 = Clock::now();
      for (int i = 0; i < 100; ++i) plant.step(T_h, th, dt, sub);
      out.push_back(std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / 100);
      sink += plant.state().p[2];
    }
    char label[96];
    std::snprintf(label, sizeof label, "plant step (%d RK4 substeps, 1 kHz period)", sub);
    report(label, out, "ns");
  }
  // The closed loop as Python's simulate() runs it: 20 s at 1 kHz, every log on.
  {
    const double duration = 20.0;
    const int n = static_cast<int>(std::lround(duration / dt));
    std::vector<double> Q(6 * n), Qd(6 * n, 0.0), Th(3 * n);
    for (int k = 0; k < n; ++k) {
      const double q[6] = {0, 0, 1, 0, 0, 0};
      std::copy(q, q + 6, Q.begin() + 6 * k);
      const Vec3 th = theta_d_of(k * dt);
      for (int j = 0; j < 3; ++j) Th[3 * k + j] = th[j];
    }
    std::vector<double> t(n), q(6 * n), qd(6 * n), qm(6 * n), th(3 * n), thd(3 * n), Tc(6 * n), T(6 * n),
        tau(6 * n), dh(6 * n), de(3 * n);
    std::vector<std::int32_t> status(n), error(n);
    LoopLog log;  // the columns of Python's simulate()
    log.t = t.data();
    log.q = q.data();
    log.q_dot = qd.data();
    log.q_meas = qm.data();
    log.theta = th.data();
    log.theta_d = thd.data();
    log.T_cmd = Tc.data();
    log.T = T.data();
    log.tau = tau.data();
    log.d_hat = dh.data();
    log.d_ext = de.data();
    log.status = status.data();
    log.error = error.data();
    std::vector<double> per_period, rtf, rtf_cpu;
    for (int rep = 0; rep < 9; ++rep) {
      Plant p;
      if (!p.init(am, PlantSettings{}, sc).ok()) return 1;
      p.reset(s0);
      DobController c;
      if (!c.init(am).ok()) return 1;
      c.reset(Eigen::Map<const Vec6>(Q.data()), Vec6::Zero());
      const std::clock_t c0 = std::clock();
      const auto t0 = Clock::now();
      run_dob_loop(p, c, n, Q.data(), Qd.data(), Th.data(), log);
      const double sec = std::chrono::duration<double>(Clock::now() - t0).count();
      rtf_cpu.push_back(duration / (double(std::clock() - c0) / CLOCKS_PER_SEC));
      per_period.push_back(1e9 * sec / n);
      rtf.push_back(duration / sec);
      sink += q[6 * (n - 1) + 2];
    }
    report("closed loop per 1 kHz period (20 s, logs)", per_period, "ns");
    report("closed loop real-time factor (20 s, logs)", rtf, "x");
    // Process CPU time (this benchmark is single-threaded): less sensitive to other processes.
    report("closed loop real-time factor, CPU time", rtf_cpu, "x");
  }
  std::printf("(checksum %g)\n", sink);
  return 0;
}
