// sqam's closest points against coal (the maintained successor of hpp-fcl) in one process, on the
// same poses (issue 16): ellipsoid pairs warm and cold (coal.Ellipsoid, exact for coal's GJK), and
// the robot's shapes (link box vs cuboid, disc vs cylinder), for which coal gets the convex hulls of
// dense surface samples. Prints the bench_geometry.cpp line format (compare_bench.py parses it) and
// the largest |d_sqam - d_coal| per workload. Nothing here is a test. Built with
// -DSQAM_BUILD_BENCHMARKS=ON when CMake finds coal (e.g. pip's `coal`:
// -DCMAKE_PREFIX_PATH=$(python -c "import cmeel; print(cmeel.__path__[0])")/../cmeel.prefix).
//
// Workloads: B moving at 1 m/s and yawing at 0.3 rad/s past a fixed A, sampled at 1 kHz (the
// trajectory of bench_geometry.cpp), 5000 updates. "warm": each update starts from the previous
// one's answer (sqam: ProximityWarmStart; coal: GJKInitialGuess::CachedGuess fed from the previous
// result, its documented warm start); "cold": no warm start (every 5th pose). coal runs at its
// default GJK tolerance (1e-6, relative to the distance) and at 1e-9 (closer to sqam's certified
// 1e-9 L, sqam's only setting).
#include <sqam/proximity.hpp>

#include "geometry_timing.hpp"

#include <coal/collision_data.h>
#include <coal/distance.h>
#include <coal/shape/geometric_shapes.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <vector>

namespace {

using sqam::bench::Clock;

void report(const char* name, const std::vector<double>& v, const char* unit) { sqam::bench::report(name, v, unit, 52); }

coal::Transform3s tf(const sqam::Pose3& p) { return coal::Transform3s(p.R, p.t); }

/// coal's geometry for a sqam SQ: an Ellipsoid when eps = (1, 1), else the convex hull of a
/// 40 x 80 latitude-longitude grid of surface points (eq. 3; the hull is inscribed).
std::shared_ptr<coal::CollisionGeometry> coal_shape(const sqam::Superquadric3& sq, bool ellipsoid) {
  if (ellipsoid) return std::make_shared<coal::Ellipsoid>(sq.a()[0], sq.a()[1], sq.a()[2]);
  auto pts = std::make_shared<std::vector<coal::Vec3s>>();
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 80; ++j) {
      const double eta = -M_PI / 2 + M_PI * i / 39.0, om = -M_PI + 2 * M_PI * j / 80.0;
      pts->push_back(sq.surface(sqam::Vec2(eta, om)));
    }
  return std::shared_ptr<coal::CollisionGeometry>(
      coal::ConvexBase::convexHull(pts, static_cast<unsigned>(pts->size()), false, nullptr));
}

struct Timed {
  std::vector<double> ns;
  std::vector<double> d;
};

Timed sqam_run(const sqam::Superquadric3& a, const sqam::Superquadric3& b, const std::vector<sqam::Pose3>& traj,
               bool warm, int stride, int* not_certified) {
  Timed out;
  const sqam::Pose3 origin;
  sqam::ClosestPoints3 r = sqam::closest_points(a, origin, b, traj.front());
  for (size_t i = 1; i < traj.size(); i += stride) {
    const sqam::ProximityWarmStart<3> w = r.warm;
    const auto t0 = Clock::now();
    r = sqam::closest_points(a, origin, b, traj[i], warm ? &w : nullptr);
    const auto t1 = Clock::now();
    out.ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
    out.d.push_back(r.distance);
    if (r.status != sqam::Status::Solved) ++*not_certified;
  }
  return out;
}

Timed coal_run(const coal::CollisionGeometry& a, const coal::CollisionGeometry& b, const std::vector<sqam::Pose3>& traj,
               bool warm, int stride, double tol) {
  Timed out;
  coal::DistanceRequest req;
  req.gjk_tolerance = tol;
  req.gjk_initial_guess = warm ? coal::GJKInitialGuess::CachedGuess : coal::GJKInitialGuess::DefaultGuess;
  coal::DistanceResult res;
  const coal::Transform3s ta = tf(sqam::Pose3());
  coal::distance(&a, ta, &b, tf(traj.front()), req, res);
  for (size_t i = 1; i < traj.size(); i += stride) {
    if (warm) req.updateGuess(res);
    const coal::Transform3s tb = tf(traj[i]);
    const auto t0 = Clock::now();
    res.clear();
    const double d = coal::distance(&a, ta, &b, tb, req, res);
    const auto t1 = Clock::now();
    out.ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
    out.d.push_back(d);
  }
  return out;
}

double max_abs_diff(const std::vector<double>& x, const std::vector<double>& y) {
  double m = 0.0;
  for (size_t i = 0; i < x.size(); ++i) m = std::max(m, std::fabs(x[i] - y[i]));
  return m;
}

}  // namespace

int main() {
  using sqam::Superquadric3;
  struct Pair {
    const char* name;
    sqam::Vec3 a1;
    double e11, e12;
    sqam::Vec3 a2;
    double e21, e22;
    bool ellipsoids;  // eps = (1, 1) both: coal gets its exact Ellipsoid
  } pairs[] = {
      {"ellipsoid vs ellipsoid", {0.3, 0.2, 0.1}, 1.0, 1.0, {0.25, 0.15, 0.35}, 1.0, 1.0, true},
      {"link box vs cuboid", {0.175, 0.02, 0.02}, 0.2, 0.2, {0.2, 0.155, 0.515}, 0.1, 0.1, false},
      {"disc vs cylinder", {0.1143, 0.1143, 0.01}, 0.1, 1.0, {0.29, 0.29, 0.36}, 0.1, 1.0, false},
  };
  const auto traj = sqam::bench::tracking_trajectory(5000);
  double sink = 0.0;
  for (const Pair& p : pairs) {
    Superquadric3 a, b;
    if (!a.init(p.a1, p.e11, p.e12).ok() || !b.init(p.a2, p.e21, p.e22).ok()) return 1;
    const auto ga = coal_shape(a, p.ellipsoids), gb = coal_shape(b, p.ellipsoids);
    char label[128];
    for (const bool warm : {true, false}) {
      const int stride = warm ? 1 : 5;
      const char* mode = warm ? "warm" : "cold";
      int uncertified = 0;
      const Timed s = sqam_run(a, b, traj, warm, stride, &uncertified);
      const Timed c6 = coal_run(*ga, *gb, traj, warm, stride, 1e-6);
      const Timed c9 = coal_run(*ga, *gb, traj, warm, stride, 1e-9);
      std::snprintf(label, sizeof label, "sqam closest points %s [%s]", mode, p.name);
      report(label, s.ns, "ns");
      std::snprintf(label, sizeof label, "coal distance tol 1e-6 %s [%s]", mode, p.name);
      report(label, c6.ns, "ns");
      std::snprintf(label, sizeof label, "coal distance tol 1e-9 %s [%s]", mode, p.name);
      report(label, c9.ns, "ns");
      std::printf("  %s %s: %zu updates, sqam not solved %d; max |d_sqam - d_coal| tol 1e-6 %.2e m, tol 1e-9 %.2e m%s\n",
                  p.name, mode, s.d.size(), uncertified, max_abs_diff(s.d, c6.d), max_abs_diff(s.d, c9.d),
                  p.ellipsoids ? "" : " (coal: inscribed hulls, sampling error)");
      for (double v : s.d) sink += v;
      for (double v : c9.d) sink += v;
    }
  }
  std::printf("(checksum %g)\n", sink);
  return 0;
}
