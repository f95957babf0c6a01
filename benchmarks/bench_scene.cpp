// Benchmark of the scene selection (issue 21; docs/controller.md "Scenes: selecting the nearby
// SQs"): Controller::step with the 3 cuboids of bench_controller.py (set_obstacles, the peer) and
// with the same 3 cuboids inside scenes of 1,000 and 4,096 SQs (set_scene: the other SQs stand
// 3-40 m away, so the pairs and the QP are the same and the difference is the selection), in one
// run, alternating blocks of steps so that the machine's load falls on all alike. Each step is
// timed by its thread CPU time (CLOCK_THREAD_CPUTIME_ID). Motion: bench_controller's synthetic
// sway near hover (x and yaw sinusoids, arm joint 1 swinging +-0.6 rad, the target offset in y).
// A last series flies the 1,000-SQ field of cpp/tests/test_controller_scene.cpp (its own motion:
// the vehicle crosses the field, SQs enter and leave the selection) for the selection's churn.
// Prints p50 / p99 / max [us] and the ratio of each p99 to the 3-obstacle p99 (goal: <= 2 at
// 1,000 SQs). Timing never decides a test.
//
//   cmake -S . -B build/bench -G Ninja -DCMAKE_BUILD_TYPE=Release -DSQAM_BUILD_BENCHMARKS=ON
//   cmake --build build/bench --target bench_scene && build/bench/benchmarks/bench_scene [steps_per_block=2000] [blocks=5]
#include <sqam/controller.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <memory>
#include <random>
#include <string>
#include <vector>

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

Obstacle cuboid(const Vec3& c, double yaw) {
  Obstacle o;
  o.shape.init(Vec3(0.2, 0.155, 0.515), 0.1, 0.1);
  o.pose.R = rotation_zyx(Vec3(0.0, 0.0, yaw));
  o.pose.t = c;
  return o;
}

/// bench_controller.py's scene(3): three cuboids ringing the robot at 0.9-1.1 m.
std::vector<Obstacle> three() {
  std::vector<Obstacle> out;
  for (int j = 0; j < 3; ++j) {
    const double ang = 2.0 * kPi * j / 3.0 + 0.3, r = 0.9 + 0.1 * j;
    out.push_back(cuboid(Vec3(r * std::cos(ang), r * std::sin(ang), 1.0), ang));
  }
  return out;
}

struct Scene {
  std::vector<Superquadric3> shapes;
  std::vector<Pose3> poses;
  std::vector<SceneBound> bounds;
  void add(const Obstacle& o) {
    shapes.push_back(o.shape);
    poses.push_back(o.pose);
  }
  ObstacleScene view() {
    bounds.assign(shapes.size(), SceneBound{});
    return ObstacleScene{shapes.data(), poses.data(), bounds.data(), int(shapes.size())};
  }
};

/// The three cuboids among n - 3 random SQs 3-40 m from the hover point (seeded), the cuboids
/// at scene indices spread over the scene.
Scene far_field(int n, unsigned long long seed) {
  std::mt19937_64 g(seed);
  auto U = [&g](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(g); };
  const std::vector<Obstacle> near = three();
  Scene s;
  int placed = 0;
  while (int(s.shapes.size()) < n) {
    if (placed < 3 && int(s.shapes.size()) == (placed + 1) * n / 4) {
      s.add(near[placed++]);
      continue;
    }
    const Vec3 c(U(-40, 40), U(-40, 40), U(-3, 5));
    if ((c - Vec3(0, 0, 1)).norm() < 3.0) continue;
    Obstacle o;
    o.shape.init(Vec3(U(0.08, 0.6), U(0.08, 0.6), U(0.08, 0.9)), U(0.1, 1.0), U(0.1, 1.0));
    o.pose.R = rotation_zyx(Vec3(U(-0.5, 0.5), U(-0.5, 0.5), U(-3.1, 3.1)));
    o.pose.t = c;
    s.add(o);
  }
  return s;
}

/// test_controller_scene.cpp's field: 1,000 SQs in 70 x 70 x 8 m, none within 1.3 m of the
/// line y = 0, z = 1, four cuboids beside it.
Scene crossing_field(unsigned long long seed) {
  std::mt19937_64 g(seed);
  auto U = [&g](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(g); };
  Scene s;
  const Vec3 beside[4] = {Vec3(0.98, -0.85, 1.0), Vec3(1.82, 0.85, 1.0), Vec3(2.66, -0.85, 1.0), Vec3(3.5, 0.85, 1.0)};
  int placed = 0;
  while (int(s.shapes.size()) < 1000) {
    if (placed < 4 && int(s.shapes.size()) == 100 + 200 * placed) {
      s.add(cuboid(beside[placed], placed % 2 ? 0.1 : -0.1));
      ++placed;
      continue;
    }
    const Vec3 ax(U(0.08, 0.6), U(0.08, 0.6), U(0.08, 0.9));
    const Vec3 c(U(-33.0, 37.0), U(-35.0, 35.0), U(-3.0, 5.0));
    const double sx = std::clamp(c[0], -1.0, 6.0);
    if ((c - Vec3(sx, 0.0, 1.0)).norm() - ax.norm() < 1.3) continue;
    Obstacle o;
    o.shape.init(ax, U(0.1, 1.0), U(0.1, 1.0));
    o.pose.R = rotation_zyx(Vec3(U(-0.5, 0.5), U(-0.5, 0.5), U(-3.1, 3.1)));
    o.pose.t = c;
    s.add(o);
  }
  return s;
}

struct Series {
  std::string name;
  std::unique_ptr<Controller> c;
  Scene scene;  // set_scene's storage (empty for the list)
  bool crossing = false;
  int k = 0;  // this series' own step counter (its motion continues across blocks)
  std::vector<long long> t, t_proxy;
  int max_candidates = 0, entered = 0, overflow = 0, max_selected = 0;
};

void input_at(const Series& s, ControlInput& in) {
  const int k = s.k;
  const double sn = std::sin(1e-3 * k), co = std::cos(1e-3 * k);
  Vec6 q0;
  q0 << 0, 0, 1, 0, 0, 0;
  in = ControlInput{};
  in.q = q0;
  if (s.crossing) {  // across the field at 0.25 m/s, 20 s a pass, back and forth
    const double t = 1e-3 * (k % 40000), x = t < 20.0 ? 0.25 * t : 10.0 - 0.25 * t;
    in.q[0] = x;
    in.q_dot[0] = t < 20.0 ? 0.25 : -0.25;
    in.q[1] = 0.2 * sn;
    in.q_dot[1] = 0.2 * co;
  } else {
    in.q[0] = 0.3 * sn;
    in.q_dot[0] = 0.3 * co;
  }
  in.q[5] = 0.2 * sn;
  in.q_dot[5] = 0.2 * co;
  in.theta[0] = 0.6 * std::sin(2e-3 * k);
  in.theta_dot[0] = 1.2 * std::cos(2e-3 * k);
  in.q_t = in.q;
  in.q_t[1] += 0.3;
}

}  // namespace

int main(int argc, char** argv) {
  const int block = argc > 1 ? std::atoi(argv[1]) : 2000;
  const int blocks = argc > 2 ? std::atoi(argv[2]) : 5;
  std::vector<Series> all(4);
  all[0].name = "3 obstacles (set_obstacles)";
  all[1].name = "1,000-SQ scene, same 3 near";
  all[2].name = "4,096-SQ scene, same 3 near";
  all[3].name = "1,000-SQ field, crossing it";
  const std::vector<Obstacle> obs = three();
  for (int s = 0; s < 4; ++s) {
    all[s].c = std::make_unique<Controller>();
    if (!all[s].c->init(AMSettings{}).ok()) return 1;
  }
  if (!all[0].c->set_obstacles(obs.data(), 3).ok()) return 2;
  all[1].scene = far_field(1000, 1);
  all[2].scene = far_field(4096, 2);
  all[3].scene = crossing_field(21);
  all[3].crossing = true;
  for (int s = 1; s < 4; ++s)
    if (!all[s].c->set_scene(all[s].scene.view()).ok()) return 3;
  for (Series& s : all) {
    Vec6 q0;
    q0 << 0, 0, 1, 0, 0, 0;
    s.c->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero());
  }
  ControlInput in;
  ControlOutput out;
  const int warmup = 200;  // the first steps (cold proxies, the budget's queue) are not steady
  for (int b = 0; b < blocks; ++b)
    for (Series& s : all)
      for (int i = 0; i < block; ++i, ++s.k) {
        input_at(s, in);
        const long long t0 = thread_ns();
        s.c->step(in, out);
        const long long t1 = thread_ns();
        if (s.k < warmup) continue;
        s.t.push_back(t1 - t0);
        s.t_proxy.push_back(out.info.t_proxy_ns);
        s.max_candidates = std::max(s.max_candidates, out.info.scene_candidates);
        s.entered += out.info.scene_entered;
        s.overflow += out.info.scene_overflow;
        s.max_selected = std::max(s.max_selected, s.c->num_obstacles());
      }
  const double ref_p99 = pct(all[0].t, 0.99), ref_p50 = pct(all[0].t, 0.5);
  std::printf("Controller::step, thread CPU time, %d blocks x %d steps per series (first %d steps not counted)\n", blocks,
              block, warmup);
  std::printf("%-30s | %8s %8s %9s | %11s | %11s | %10s %8s %8s %8s\n", "series", "p50 [us]", "p99 [us]", "max [us]",
              "p99 / 3-obs", "proxies p50", "candidates", "selected", "entries", "overflow");
  for (const Series& s : all) {
    const double p50 = pct(s.t, 0.5), p99 = pct(s.t, 0.99), mx = pct(s.t, 1.0);
    std::printf("%-30s | %8.1f %8.1f %9.1f | %11.2f | %11.1f | %10d %8d %8d %8d\n", s.name.c_str(), p50 / 1e3, p99 / 1e3,
                mx / 1e3, p99 / ref_p99, pct(s.t_proxy, 0.5) / 1e3, s.max_candidates, s.max_selected, s.entered, s.overflow);
  }
  std::printf("selection cost (p50 difference to the 3-obstacle series): 1,000 SQs %.2f us (%.1f ns/SQ), 4,096 SQs %.2f us (%.1f ns/SQ)\n",
              (pct(all[1].t, 0.5) - ref_p50) / 1e3, (pct(all[1].t, 0.5) - ref_p50) / 1000.0,
              (pct(all[2].t, 0.5) - ref_p50) / 1e3, (pct(all[2].t, 0.5) - ref_p50) / 4096.0);
  return 0;
}
