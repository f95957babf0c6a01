// C++ geometry benchmark for flight-software users: kernel evaluation and warm-started
// proximity tracking, medians and percentiles. Build with -DSQAM_BUILD_BENCHMARKS=ON and run
// build/benchmarks/bench_geometry. The Python twin (bench_geometry.py) adds the numpy ratio.
#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>

#include "geometry_timing.hpp"

namespace {
using sqam::bench::report;
}  // namespace

int main() {
  using namespace sqam;
  double sink = 0.0;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> U(-2.0, 2.0);
  const struct {
    const char* name;
    Vec3 a;
    double e1, e2;
  } shapes[] = {{"box eps=(0.1,0.1)", {0.2, 0.155, 0.515}, 0.1, 0.1},
                {"cylinder eps=(0.1,1)", {0.29, 0.29, 0.36}, 0.1, 1.0},
                {"ellipsoid eps=(1,1)", {0.3, 0.2, 0.1}, 1.0, 1.0},
                // non-integer 2/eps, eps1 != eps2: the log path (8 transcendentals)
                {"generic eps=(0.7,1.3)", {0.3, 0.2, 0.1}, 0.7, 1.3}};
  for (const auto& s : shapes) {
    Superquadric3 sq;
    if (!sq.init(s.a, s.e1, s.e2).ok()) return 1;
    std::vector<Vec3> pts(200000);
    for (Vec3& p : pts) p = Vec3(U(rng), U(rng), U(rng)).cwiseProduct(s.a);
    char label[96];
    std::snprintf(label, sizeof label, "F+dF+d2F [%s]", s.name);
    report(label, bench::time_eval(sq, pts, 256, &sink), "ns/eval");
  }
  Superquadric3 link, cuboid, disc, cyl;
  link.init({0.175, 0.02, 0.02}, 0.2, 0.2);
  cuboid.init({0.2, 0.155, 0.515}, 0.1, 0.1);
  disc.init({0.1143, 0.1143, 0.01}, 0.1, 1.0);
  cyl.init({0.29, 0.29, 0.36}, 0.1, 1.0);
  const auto traj = bench::tracking_trajectory(5000);
  const Pose3 origin;
  report("proxy 1-iteration update [link box vs cuboid]", bench::time_proxy_tracking(link, origin, cuboid, traj, nullptr, &sink, 1), "ns");
  report("proxy 1-iteration update [disc vs cylinder]", bench::time_proxy_tracking(disc, origin, cyl, traj, nullptr, &sink, 1), "ns");
  report("critical proxy warm [link box vs cuboid]", bench::time_proxy_tracking(link, origin, cuboid, traj, nullptr, &sink), "ns");
  report("critical proxy warm [disc vs cylinder]", bench::time_proxy_tracking(disc, origin, cyl, traj, nullptr, &sink), "ns");
  // Cold solves (no seed: the controller's first step on a pair), every 10th pose of the trajectory.
  auto time_cold = [&](const Superquadric3& a, const Superquadric3& b) {
    std::vector<double> out;
    ProximitySettings st;
    st.compute_gamma = false;
    for (size_t i = 0; i < traj.size(); i += 10) {
      const auto t0 = std::chrono::steady_clock::now();
      const CriticalProxy3 r = critical_proxy(a, origin, b, traj[i], nullptr, st);
      const auto t1 = std::chrono::steady_clock::now();
      out.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
      sink += r.h;
    }
    return out;
  };
  report("critical proxy cold [link box vs cuboid]", time_cold(link, cuboid), "ns");
  report("critical proxy cold [disc vs cylinder]", time_cold(disc, cyl), "ns");
  report("closest points warm [link box vs cuboid]", bench::time_closest_tracking(link, origin, cuboid, traj, nullptr, &sink), "ns");
  report("closest points warm [disc vs cylinder]", bench::time_closest_tracking(disc, origin, cyl, traj, nullptr, &sink), "ns");
  std::printf("(checksum %g)\n", sink);
  return 0;
}
