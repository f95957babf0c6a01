#pragma once
// Timing loops for the geometry benchmarks, shared by the C++ benchmark binary and the
// Python benchmark (through the optional module sqam_tools._bench, bench_module.cpp). Timing never decides a test.
#include <sqam/proximity.hpp>
#include <sqam/superquadric.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

namespace sqam::bench {

using Clock = std::chrono::steady_clock;

/// One `NAME median X p90 Y p99 Z max W UNIT` line (the format benchmarks/compare_bench.py parses).
inline void report(const char* name, std::vector<double> v, const char* unit, int width = 44) {
  std::sort(v.begin(), v.end());
  auto pct = [&](double p) { return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1)))]; };
  std::printf("%-*s median %9.1f  p90 %9.1f  p99 %9.1f  max %10.1f %s\n", width, name, pct(0.5), pct(0.9), pct(0.99),
              v.back(), unit);
}

/// The tracking workload: B's poses at 1 kHz, moving at 1 m/s and yawing at 0.3 rad/s past A at the origin.
inline std::vector<Pose3> tracking_trajectory(int n) {
  std::vector<Pose3> out(n);
  for (int k = 0; k < n; ++k) {
    const double t = 1e-3 * k;
    out[k].R = Eigen::AngleAxisd(0.3 * t, Vec3::UnitZ()).toRotationMatrix();
    out[k].t = Vec3(0.8, -0.5 + t, 0.05);
  }
  return out;
}

/// Per-evaluation time of F + grad F + hess F (order-2 kernel plus the F-level products),
/// measured over blocks of `block` points; returns one sample [ns/eval] per block.
template <class SQ>
std::vector<double> time_eval(const SQ& sq, const std::vector<typename SQ::Vec>& pts, int block, double* sink) {
  std::vector<double> out;
  typename SQ::Eval ev;
  double acc = 0.0;
  for (size_t s = 0; s + block <= pts.size(); s += block) {
    const auto t0 = Clock::now();
    for (int i = 0; i < block; ++i) {
      sq.eval(pts[s + i], ev, 2);
      const typename SQ::Mat H = ev.hess_F();
      acc += ev.F + ev.grad_F()[0] + H(0, 0);
    }
    const auto t1 = Clock::now();
    out.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / block);
  }
  *sink += acc;
  return out;
}

/// Warm-started critical-proxy tracking of A (fixed) against B moving along `poses_b`:
/// one sample [ns] per update, the first (cold) solve excluded; gamma is not computed;
/// max_iterations = 40 converges fully, 1 is the controller's per-period update.
template <class SQ>
std::vector<double> time_proxy_tracking(const SQ& a, const typename SQ::Pose& pa, const SQ& b,
                                        const std::vector<typename SQ::Pose>& poses_b, std::vector<int>* iters,
                                        double* sink, int max_iterations = 40) {
  std::vector<double> out;
  CriticalProxyResult<SQ::Dim> r = critical_proxy(a, pa, b, poses_b.front());
  ProximitySettings st;
  st.compute_gamma = false;  // the controller's use: it needs the point, not eq. 4's gamma
  st.max_iterations = max_iterations;  // the controller caps warm updates (1 per control period)
  for (size_t i = 1; i < poses_b.size(); ++i) {
    const typename SQ::Vec warm = r.point_local;
    const auto t0 = Clock::now();
    r = critical_proxy(a, pa, b, poses_b[i], &warm, st);
    const auto t1 = Clock::now();
    out.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
    if (iters) iters->push_back(r.iterations);
    *sink += r.h;
  }
  return out;
}

/// Warm-started closest-point tracking, as above.
template <class SQ>
std::vector<double> time_closest_tracking(const SQ& a, const typename SQ::Pose& pa, const SQ& b,
                                          const std::vector<typename SQ::Pose>& poses_b, std::vector<int>* iters,
                                          double* sink) {
  std::vector<double> out;
  ClosestPointsResult<SQ::Dim> r = closest_points(a, pa, b, poses_b.front());
  for (size_t i = 1; i < poses_b.size(); ++i) {
    const ProximityWarmStart<SQ::Dim> warm = r.warm;
    const auto t0 = Clock::now();
    r = closest_points(a, pa, b, poses_b[i], &warm);
    const auto t1 = Clock::now();
    out.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
    if (iters) iters->push_back(r.iterations);
    *sink += r.distance;
  }
  return out;
}

}  // namespace sqam::bench
