// Scenes beyond kMaxObstacles (issue 21; controller.hpp "Scenes", docs/controller.md "Scenes:
// selecting the nearby SQs"): set_scene's validation, a scene of <= 30 SQs flown bit for bit as
// set_obstacles, a 1,000-SQ seeded field around a closed-loop flight giving the commands of a
// controller given only the SQs near the flight (found by brute force over the field, with a
// generous radius), a negative control (the same comparison notices one missing SQ), the slots'
// warm state when they shift, and the overflow flag with the nearest candidates kept.
#include <doctest/doctest.h>

#include <sqam/controller.hpp>
#include <sqam/kinematics.hpp>
#include <sqam/proximity.hpp>
#include <sqam/sim/closed_loop.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "test_support.hpp"

using namespace sqam;
using namespace sqam::sim;
using namespace sqam_test;

namespace {

Obstacle make_obstacle(const Vec3& a, double e1, double e2, const Vec3& c, const Vec3& euler = Vec3::Zero()) {
  Obstacle o;
  REQUIRE(o.shape.init(a, e1, e2).ok());
  o.pose.R = rotation_zyx(euler);
  o.pose.t = c;
  return o;
}

std::unique_ptr<Controller> make_controller(const SafetySettings& s = {}) {
  auto c = std::make_unique<Controller>();
  REQUIRE(c->init(AMSettings{}, s).ok());
  return c;
}

/// A scene in test-owned storage (the caller-owned arrays of ObstacleScene).
struct SceneArrays {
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
  Obstacle at(int j) const { return Obstacle{shapes[size_t(j)], poses[size_t(j)]}; }
};

/// Distance from x to the segment [a, b].
double segment_distance(const Vec3& x, const Vec3& a, const Vec3& b) {
  const Vec3 d = b - a;
  const double s = std::clamp((x - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
  return (x - (a + s * d)).norm();
}

/// One flight's inputs: the plant's conditions and the targets at step k: along x at up to
/// 0.28 m/s (x = 0.28 (t - 1 + e^-t)), swaying +-0.38 m in y with a 6 s period (the amplitude
/// growing as 1 - e^(-t/2)), the arm swinging; the target's rates and accelerations fed forward
/// (ControlInput), so the vehicle follows the sway.
struct Flight {
  PlantConditions conditions;
  int steps = 0;
  Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  static constexpr double w = 2.0 * kPi / 6.0, A = 0.38, V = 0.28;
  Vec6 q_t(int k) const {
    const double t = 1e-3 * k;
    Vec6 q = q0;
    q[0] = V * (t - 1.0 + std::exp(-t));
    q[1] = A * (1.0 - std::exp(-0.5 * t)) * std::sin(w * t);
    return q;
  }
  void feed_forward(int k, ControlInput& in) const {
    const double t = 1e-3 * k, e = std::exp(-0.5 * t);
    const double g = 1.0 - e, g1 = 0.5 * e, g2 = -0.25 * e, sn = std::sin(w * t), cs = std::cos(w * t);
    in.q_dot_t.setZero();
    in.q_ddot_t.setZero();
    in.q_dot_t[0] = V * (1.0 - std::exp(-t));
    in.q_ddot_t[0] = V * std::exp(-t);
    in.q_dot_t[1] = A * (g1 * sn + g * w * cs);
    in.q_ddot_t[1] = A * (g2 * sn + 2.0 * g1 * w * cs - g * w * w * sn);
  }
  Vec3 theta_t(int k) const { return Vec3(-0.9 * std::sin(2.0 * kPi * 1e-3 * k / 5.0), 0.0, 0.0); }
};

/// Two controllers, each on its own plant, flown in lockstep; the first step whose command or
/// info differs is reported. `check(k, a)` runs after each step (selection invariants).
struct Lockstep {
  int steps = 0, first_diff = -1;
  double max_rel = 0.0;  // largest |T_a - T_b| / max(1, |T_b|) over the run
  std::string what;
  template <class Check>
  void run(Controller& a, Controller& b, const Flight& f, Check check) {
    Plant pa, pb;
    REQUIRE(pa.init(a.model(), PlantSettings{}, f.conditions).ok());
    REQUIRE(pb.init(b.model(), PlantSettings{}, f.conditions).ok());
    const Vec6 hold = a.model().allocation(Vec3::Zero()) * pa.reset_at_rest(f.q0);
    pb.reset_at_rest(f.q0);
    REQUIRE(a.reset(f.q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero(), &hold) == Error::None);
    REQUIRE(b.reset(f.q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero(), &hold) == Error::None);
    const int sub = pa.settings().substeps;
    ControlInput ia, ib;
    ControlOutput oa, ob;
    for (int k = 0; k < f.steps; ++k) {
      pa.measure(ia.q, ia.q_dot);
      pb.measure(ib.q, ib.q_dot);
      ia.theta = pa.state().theta, ia.theta_dot = pa.state().theta_dot;
      ib.theta = pb.state().theta, ib.theta_dot = pb.state().theta_dot;
      ia.q_t = ib.q_t = f.q_t(k);
      ia.theta_t = ib.theta_t = f.theta_t(k);
      f.feed_forward(k, ia);
      f.feed_forward(k, ib);
      const Status sa = a.step(ia, oa), sb = b.step(ib, ob);
      check(k, a, oa);
      const double rel = (oa.thrust - ob.thrust).cwiseAbs().maxCoeff() / std::max(1.0, ob.thrust.cwiseAbs().maxCoeff());
      max_rel = std::max(max_rel, rel);
      const ControlInfo &x = oa.info, &y = ob.info;
      const bool same = sa == sb && std::memcmp(oa.thrust.data(), ob.thrust.data(), sizeof(double) * 6) == 0 &&
                        std::memcmp(oa.theta_d.data(), ob.theta_d.data(), sizeof(double) * 3) == 0 &&
                        std::memcmp(&x.h_min, &y.h_min, sizeof(double)) == 0 && x.h_min_robot == y.h_min_robot &&
                        x.h_min_obstacle == y.h_min_obstacle && x.pairs_evaluated == y.pairs_evaluated &&
                        x.barrier_rows == y.barrier_rows && x.active_rows == y.active_rows &&
                        x.qp_iterations == y.qp_iterations && x.proxy_iterations == y.proxy_iterations &&
                        x.proxy_cold_solves == y.proxy_cold_solves && x.proxy_warm_solves == y.proxy_warm_solves &&
                        x.pairs_waiting == y.pairs_waiting && x.relaxed_rows == y.relaxed_rows;
      if (!same && first_diff < 0) {
        first_diff = k;
        what = "step " + std::to_string(k) + ": T " + std::to_string(oa.thrust[0]) + " vs " + std::to_string(ob.thrust[0]) +
               ", rows " + std::to_string(x.barrier_rows) + " vs " + std::to_string(y.barrier_rows) + ", cold " +
               std::to_string(x.proxy_cold_solves) + " vs " + std::to_string(y.proxy_cold_solves) + ", h_min " +
               std::to_string(x.h_min) + " vs " + std::to_string(y.h_min);
      }
      pa.step(oa.thrust, oa.theta_d, a.dt(), sub);
      pb.step(ob.thrust, ob.theta_d, b.dt(), sub);
      ++steps;
    }
  }
};

/// The 1,000-SQ field of the flight (seeded): random SQs in a 70 x 70 x 8 m box, none whose ball
/// comes within 1.3 m of the path's line (the flight stays open), and four of the paper's cuboids
/// beside the path, 0.3 m from the hovering robot's side, where the swaying target (Flight) leans
/// towards them: the barrier holds the vehicle off.
SceneArrays flight_field(unsigned long long seed) {
  std::mt19937_64 g(seed);
  auto U = [&g](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(g); };
  SceneArrays s;
  const Vec3 a(-1.0, 0.0, 1.0), b(6.0, 0.0, 1.0);
  const Vec3 box(0.2, 0.155, 0.515);
  // at the sway's extremes, t = 4.5, 7.5, 10.5, 13.5 s (x ~ 0.28 (t - 1))
  const Vec3 beside[4] = {Vec3(0.98, -0.85, 1.0), Vec3(1.82, 0.85, 1.0), Vec3(2.66, -0.85, 1.0), Vec3(3.5, 0.85, 1.0)};
  int placed = 0;
  while (int(s.shapes.size()) < 1000) {
    // the cuboids at scene indices 100, 300, 500, 700 (interleaved with the random ones)
    if (placed < 4 && int(s.shapes.size()) == 100 + 200 * placed) {
      s.add(make_obstacle(box, 0.1, 0.1, beside[placed], Vec3(0.0, 0.0, placed % 2 ? 0.1 : -0.1)));
      ++placed;
      continue;
    }
    const Vec3 ax(U(0.08, 0.6), U(0.08, 0.6), U(0.08, 0.9));
    const Vec3 c(U(-33.0, 37.0), U(-35.0, 35.0), U(-3.0, 5.0));
    if (segment_distance(c, a, b) - ax.norm() < 1.3) continue;
    s.add(make_obstacle(ax, U(0.1, 1.0), U(0.1, 1.0), c, Vec3(U(-0.5, 0.5), U(-0.5, 0.5), U(-3.1, 3.1))));
  }
  return s;
}

}  // namespace

TEST_CASE("set_scene validates every entry; a scene refuses slot switches and per-step poses") {
  auto c = make_controller();
  SceneArrays s;
  for (int j = 0; j < 40; ++j) s.add(make_obstacle(Vec3(0.2, 0.2, 0.2), 1.0, 1.0, Vec3(2.0 + j, 0, 1)));
  ObstacleScene v = s.view();
  v.bounds = nullptr;
  CHECK(c->set_scene(v).code == Error::InvalidDimension);
  v = s.view();
  v.count = kMaxSceneObstacles + 1;
  CHECK(c->set_scene(v).code == Error::InvalidDimension);
  s.poses[17].R(0, 0) = 2.0;  // not a rotation
  ValidationError e = c->set_scene(s.view());
  CHECK(e.code == Error::InvalidPose);
  CHECK(e.index == 17);
  s.poses[17].R.setIdentity();
  REQUIRE(c->set_scene(s.view()).ok());
  CHECK(c->scene_mode());
  CHECK(c->num_obstacles() == 0);  // the first step selects
  const Vec6 q = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  REQUIRE(c->reset(q, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  ControlInput in;
  in.q = in.q_t = q;
  ControlOutput out;
  CHECK(c->step(in, out) == Status::Solved);
  CHECK(out.info.scene_candidates >= 1);  // the SQs at x = 2, 3 m (d_skip ~ 0.8 m, reach ~ 0.9 m, rho e ~ 0.94 m)
  CHECK(out.info.scene_candidates < 10);
  CHECK(!out.info.scene_overflow);
  CHECK(c->num_obstacles() == out.info.scene_candidates);
  CHECK(c->obstacle_id(0) == 0);
  CHECK(c->set_obstacle_enabled(0, false) == Error::InvalidDimension);
  const Pose3 poses[1];
  in.obstacle_poses = poses;
  CHECK(c->step(in, out) == Status::InvalidInput);
  CHECK(out.info.error == Error::InvalidDimension);
  // the closed loop refuses appear times with a scene (it would switch slots the selection owns)
  Plant plant;
  REQUIRE(plant.init(c->model(), PlantSettings{}, PlantConditions{}).ok());
  plant.reset_at_rest(q);
  const double qt[6] = {0, 0, 1, 0, 0, 0}, tht[3] = {0, 0, 0}, appear[1] = {0.0};
  CHECK(run_safety_loop(plant, *c, 1, qt, tht, LoopLog{}, appear) == Status::InvalidInput);
  CHECK(run_safety_loop(plant, *c, 1, qt, tht, LoopLog{}) == Status::Solved);
  // set_obstacles leaves scene mode; its ids must increase
  const Obstacle two[2] = {s.at(0), s.at(1)};
  const int bad_ids[2] = {5, 5}, ids[2] = {7, 900};
  CHECK(c->set_obstacles(two, 2, bad_ids).code == Error::InvalidParameter);
  REQUIRE(c->set_obstacles(two, 2, ids).ok());
  CHECK(!c->scene_mode());
  CHECK(c->obstacle_id(1) == 900);
  CHECK(c->slot_of(900) == 1);
  CHECK(c->slot_of(5) == -1);
  REQUIRE(c->set_scene(s.view()).ok());
  REQUIRE(c->init(AMSettings{}).ok());  // init() forgets the scene
  CHECK(!c->scene_mode());
  CHECK(c->num_obstacles() == 0);
}

TEST_CASE("a scene of <= 30 SQs flies as set_obstacles, bit for bit (commands and counters)") {
  // test_controller's closed loop (a box beside rotor 2, the arm through another, a 1.5 N gust)
  // with six more SQs around, flown once with set_obstacles and once as a scene, default settings
  // (cold budget 1: pairs wait on conservative rows), then with the budget off.
  for (const int budget : {1, kMaxPairs}) {
    SafetySettings st;
    st.proxy_cold_budget = budget;
    auto list = make_controller(st), scene = make_controller(st);
    std::vector<Obstacle> obs = {make_obstacle(Vec3(0.2, 0.155, 0.515), 0.1, 0.1, Vec3(0.0, 0.85, 1.0)),
                                 make_obstacle(Vec3(0.24, 0.195, 0.635), 0.1, 0.1, Vec3(0.55, -0.75, 1.0))};
    for (int j = 0; j < 6; ++j)
      obs.push_back(make_obstacle(Vec3(0.3, 0.2, 0.4), 0.5, 0.8, Vec3(2.0 + 0.6 * j, 1.5 - 0.5 * j, 1.0 + 0.1 * j)));
    REQUIRE(list->set_obstacles(obs.data(), int(obs.size())).ok());
    SceneArrays s;
    for (const Obstacle& o : obs) s.add(o);
    REQUIRE(scene->set_scene(s.view()).ok());
    Flight f;
    f.steps = 9000;
    f.conditions.gust_peak = 1.5;
    f.conditions.gust_direction = Vec3(0, 1, 0);
    f.conditions.gust_start = 3.0;
    f.conditions.gust_duration = 3.0;
    int max_sel = 0, entered = 0;
    Lockstep ls;
    ls.run(*scene, *list, f, [&](int, const Controller& c, const ControlOutput& o) {
      max_sel = std::max(max_sel, c.num_obstacles());
      entered += o.info.scene_entered;
    });
    MESSAGE("budget " << budget << ": " << ls.steps << " steps, first difference " << ls.first_diff << " " << ls.what
                      << ", max relative thrust difference " << ls.max_rel << ", most SQs selected at once " << max_sel
                      << ", SQs entering the selection " << entered);
    CHECK(ls.first_diff == -1);
    CHECK(ls.max_rel == 0.0);
    CHECK(max_sel < int(obs.size()));  // the selection held fewer than the list
    CHECK(entered >= max_sel);
  }
}

TEST_CASE("a 1000-SQ field around a closed-loop flight: the commands of the nearby SQs alone") {
  SceneArrays field = flight_field(21);
  REQUIRE(field.shapes.size() == 1000);
  // The SQs that could matter, by brute force over the field: those whose ball, inflated by
  // d_h (h_keep = 2: rho e^(eps1)), comes within 4 m of the flight path (the robot reaches
  // < 1 m from its centre, the skip distance is < 1.3 m below 2.5 m/s, the vehicle stays
  // within 0.6 m of the path: all checked below, on the flight).
  const Vec3 a(0.0, 0.0, 1.0), b(5.0, 0.0, 1.0);
  std::vector<int> near_ids;
  std::vector<Obstacle> near;
  for (int j = 0; j < 1000; ++j) {
    const double r = field.shapes[size_t(j)].a().norm() * std::exp(field.shapes[size_t(j)].eps1());
    if (segment_distance(field.poses[size_t(j)].t, a, b) - r < 4.0) {
      near_ids.push_back(j);
      near.push_back(field.at(j));
    }
  }
  MESSAGE("field: 1000 SQs, " << near.size() << " within 4 m of the path (the reference's obstacles)");
  REQUIRE(near.size() <= size_t(kMaxObstacles));
  REQUIRE(near.size() >= 10);
  Flight f;
  f.steps = 18000;
  f.conditions.gust_peak = 1.0;
  f.conditions.gust_direction = Vec3(0, 1, 0);
  f.conditions.gust_start = 5.0;
  f.conditions.gust_duration = 3.0;
  int min_h_id = -1;  // the SQ nearest the vehicle over the flight (the negative control drops it)
  for (const int refresh : {8, 1}) {  // the default held proxies (stagger keyed by id), and every pair re-solved
    SafetySettings st;
    st.proxy_refresh_period = refresh;
    auto scene = make_controller(st), ref = make_controller(st);
    REQUIRE(scene->set_scene(field.view()).ok());
    REQUIRE(ref->set_obstacles(near.data(), int(near.size()), near_ids.data()).ok());
    std::set<int> ever;
    int max_sel = 0, entered = 0, overflow = 0, outside = 0, relaxed = 0, held = 0;
    Vec6 last_qd = Vec6::Zero();
    double max_dev = 0.0, min_h = 1e300, max_skip = 0.0;
    Lockstep ls;
    ls.run(*scene, *ref, f, [&](int, const Controller& c, const ControlOutput& o) {
      max_sel = std::max(max_sel, c.num_obstacles());
      entered += o.info.scene_entered;
      overflow += o.info.scene_overflow;
      for (int s = 0; s < c.num_obstacles(); ++s) {
        ever.insert(c.obstacle_id(s));
        outside += !std::binary_search(near_ids.begin(), near_ids.end(), c.obstacle_id(s));
        if (s > 0) REQUIRE(c.obstacle_id(s) > c.obstacle_id(s - 1));  // slots sorted by id
      }
      max_dev = std::max(max_dev, segment_distance(o.q_d.head<3>(), a, b));
      if (o.info.h_min < min_h) min_h = o.info.h_min, min_h_id = o.info.h_min_obstacle;
      relaxed += o.info.relaxed_rows > 0;
      held += o.info.mode == FlightMode::Hold;
      last_qd = o.q_d;
      max_skip = std::max(max_skip, c.last_skip_distance());
    });
    MESSAGE("refresh " << refresh << ": " << ls.steps << " steps, first difference " << ls.first_diff << " " << ls.what
                       << ", max relative thrust difference " << ls.max_rel << "; selected at once <= " << max_sel
                       << ", distinct SQs selected " << ever.size() << ", entries " << entered << ", overflow steps "
                       << overflow << ", selected outside the reference " << outside << ", min h " << min_h
                       << " (SQ " << min_h_id << "), steps with relaxed rows " << relaxed << ", in Hold " << held
                       << ", final q_d " << last_qd.head<3>().transpose()
                       << ", q_d within " << max_dev << " m of the path, d_skip <= " << max_skip << " m");
    CHECK(ls.first_diff == -1);  // bit for bit: thrusts, theta_d, h_min and its pair, every counter
    CHECK(ls.max_rel <= 1e-9);
    CHECK(overflow == 0);
    CHECK(outside == 0);           // the reference held every SQ the selection ever took
    CHECK(max_dev < 0.6);          // ... and the assumptions of its radius held
    CHECK(max_skip < 1.3);
    CHECK(int(ever.size()) > max_sel);  // SQs entered and left: the selection did work
    CHECK(max_sel < int(near.size()));
    CHECK(min_h > 0.0);
    CHECK(held == 0);  // the flight completed (no supervisor stop) ...
    CHECK(last_qd[0] > 4.0);
  }
  // Negative control: the comparison sees one SQ missing. The reference without the SQ that came
  // nearest (a cuboid beside the path, its barrier holding the swaying vehicle off) commands
  // differently.
  REQUIRE(min_h_id >= 0);
  auto scene = make_controller(), ref = make_controller();
  REQUIRE(scene->set_scene(field.view()).ok());
  std::vector<Obstacle> fewer;
  std::vector<int> fewer_ids;
  for (size_t p = 0; p < near.size(); ++p)
    if (near_ids[p] != min_h_id) fewer.push_back(near[p]), fewer_ids.push_back(near_ids[p]);
  REQUIRE(fewer.size() + 1 == near.size());
  REQUIRE(ref->set_obstacles(fewer.data(), int(fewer.size()), fewer_ids.data()).ok());
  Lockstep ls;
  ls.run(*scene, *ref, f, [](int, const Controller&, const ControlOutput&) {});
  MESSAGE("without SQ " << min_h_id << ": first difference at " << ls.what << ", max relative thrust difference " << ls.max_rel);
  CHECK(ls.first_diff >= 0);
  CHECK(ls.max_rel > 1e-3);
}

TEST_CASE("slots that shift keep their warm proxies; an entering SQ starts cold") {
  // Hover beside SQ 5 (selected alone, slot 0), then SQ 2 is brought into range by moving the
  // vehicle 1 m: SQ 5 shifts to slot 1 and its live pairs stay warm (no cold solve), SQ 2's pairs
  // start cold. Box-like SQs (eps1 = 0.1): selection radius ~ reach 0.9 + d_skip 0.81 + 0.38 m.
  SafetySettings st;
  st.proxy_cold_budget = kMaxPairs;
  auto c = make_controller(st);
  SceneArrays s;
  for (int j = 0; j < 8; ++j) s.add(make_obstacle(Vec3(0.2, 0.2, 0.2), 0.1, 0.1, Vec3(-20.0 - j, 0, 1)));  // far
  s.poses[5].t = Vec3(0.5, 1.0, 1.0);
  s.poses[2].t = Vec3(2.3, 0.0, 1.0);
  REQUIRE(c->set_scene(s.view()).ok());
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  REQUIRE(c->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  ControlInput in;
  in.q = in.q_t = q0;
  ControlOutput out;
  REQUIRE(c->step(in, out) == Status::Solved);
  REQUIRE(c->num_obstacles() == 1);
  CHECK(c->obstacle_id(0) == 5);
  const int live5 = out.info.proxy_cold_solves;
  CHECK(live5 > 0);
  REQUIRE(c->step(in, out) == Status::Solved);
  CHECK(out.info.proxy_cold_solves == 0);
  bool was_live[kNumRobotSQs];
  for (int i = 0; i < kNumRobotSQs; ++i) was_live[i] = c->pair(i, 0).evaluated;
  in.q[0] = in.q_t[0] = 1.0;  // SQ 2 (at x = 2.3) within reach + d_skip + its radius now
  REQUIRE(c->step(in, out) == Status::Solved);
  REQUIRE(c->num_obstacles() == 2);
  CHECK(c->obstacle_id(0) == 2);
  CHECK(c->obstacle_id(1) == 5);
  CHECK(out.info.scene_entered == 1);
  int live2 = 0, new5 = 0, kept5 = 0;
  for (int i = 0; i < kNumRobotSQs; ++i) {
    live2 += c->pair(i, 0).evaluated;
    new5 += c->pair(i, 1).evaluated && !was_live[i];
    kept5 += c->pair(i, 1).evaluated && was_live[i];
  }
  MESSAGE("SQ 2: " << live2 << " live pairs; SQ 5: " << kept5 << " stayed live, " << new5 << " became live; cold solves "
                   << out.info.proxy_cold_solves);
  CHECK(live2 > 0);
  CHECK(kept5 > 0);
  CHECK(out.info.proxy_cold_solves == live2 + new5);  // SQ 5's pairs that stayed live (slot 1 now) were warm
}

TEST_CASE("more candidates than slots: the nearest by the rule's margin are kept, and the step says so") {
  auto c = make_controller();
  SceneArrays s;
  std::mt19937_64 g(7);
  auto U = [&g](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(g); };
  for (int j = 0; j < 300; ++j) {  // small SQs on shells 1.2-3.5 m around the hover point, some far
    const Vec3 d = Vec3(U(-1, 1), U(-1, 1), U(-1, 1)).normalized();
    const double r = j % 3 == 0 ? U(8.0, 20.0) : U(1.2, 3.5);
    s.add(make_obstacle(Vec3(U(0.05, 0.15), U(0.05, 0.15), U(0.05, 0.15)), U(0.1, 1.0), U(0.1, 1.0),
                        Vec3(0, 0, 1) + r * d));
  }
  REQUIRE(c->set_scene(s.view()).ok());
  const Vec6 q0 = (Vec6() << 0, 0, 1, 0, 0, 0).finished();
  REQUIRE(c->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) == Error::None);
  ControlInput in;
  in.q = in.q_t = q0;
  ControlOutput out;
  const Status st = c->step(in, out);
  CHECK((st == Status::Solved || st == Status::SolvedRelaxed));
  MESSAGE("candidates " << out.info.scene_candidates << ", selected " << c->num_obstacles());
  CHECK(out.info.scene_overflow);
  CHECK(out.info.scene_candidates > kMaxObstacles);
  REQUIRE(c->num_obstacles() == kMaxObstacles);
  // Brute force: the kMaxObstacles smallest dist(p, box_j) - rho_j expm1(h_keep eps1 / 2), the
  // box's distance as the clamped point (nearest point of the box, in its frame).
  std::vector<std::pair<double, int>> m;
  for (int j = 0; j < 300; ++j) {
    const Vec3 a = s.shapes[size_t(j)].a();
    const Vec3 local = s.poses[size_t(j)].R.transpose() * (q0.head<3>() - s.poses[size_t(j)].t);
    const Vec3 nearest = local.cwiseMax(-a).cwiseMin(a);
    m.emplace_back((local - nearest).norm() - a.norm() * std::expm1(s.shapes[size_t(j)].eps1()), j);
  }
  std::sort(m.begin(), m.end());
  std::vector<int> want;
  for (int p = 0; p < kMaxObstacles; ++p) want.push_back(m[size_t(p)].second);
  std::sort(want.begin(), want.end());
  for (int p = 0; p < kMaxObstacles; ++p) CHECK(c->obstacle_id(p) == want[size_t(p)]);
  // Stepping on with the same candidates keeps the slots (no entry, no cold solve beyond the budget's queue).
  REQUIRE(c->step(in, out) != Status::InvalidInput);
  CHECK(out.info.scene_entered == 0);
  CHECK(out.info.scene_overflow);
  // The work bound counts the scan.
  CHECK(c->work_bound().scene_tests == 300);
  CHECK(c->work_bound().proxy_solves == kMaxPairs);
}

TEST_CASE("elongated SQs are near by their box, not their ball; every SQ left out is beyond d_skip + d_h of the robot") {
  // Shelf boards and walls (a thin, 2-3 m long) around the hover point at random poses: their
  // balls (radius up to 1.6 m) reach the robot from far more SQs than their boxes do (300 SQs
  // within 9 m: the balls would overflow the 30 slots on many states, the boxes do not). At random
  // states, each step's selection is checked against closest points (certified, independent of the
  // selection's bounds): every scene SQ left out is farther than d_skip + d_h_j from every robot SQ.
  auto c = make_controller();
  SceneArrays s;
  std::mt19937_64 g(11);
  auto U = [&g](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(g); };
  const int n = 300;
  for (int j = 0; j < n; ++j) {
    const bool board = j % 2 == 0;
    const Vec3 a = board ? Vec3(U(1.0, 1.4), U(0.3, 0.5), U(0.02, 0.04)) : Vec3(U(1.0, 1.5), U(0.04, 0.08), U(0.6, 1.0));
    const double r = std::sqrt(U(1.2 * 1.2, 9.0 * 9.0)), w = U(-kPi, kPi);  // uniform in area
    s.add(make_obstacle(a, U(0.1, 0.3), U(0.1, 0.5), Vec3(r * std::cos(w), r * std::sin(w), U(0.0, 2.5)),
                        Vec3(U(-0.3, 0.3), U(-0.3, 0.3), U(-kPi, kPi))));
  }
  REQUIRE(c->set_scene(s.view()).ok());
  const double h_keep = c->safety().skip_h_keep;
  int checked = 0, ball_more = 0, ball_over = 0, box_over = 0;
  for (int t = 0; t < 40; ++t) {
    const Vec6 q = (Vec6() << U(-0.5, 0.5), U(-0.5, 0.5), U(0.8, 1.4), U(-0.2, 0.2), U(-0.2, 0.2), U(-kPi, kPi)).finished();
    const Vec3 th(U(-1.0, 1.0), U(-0.5, 0.5), U(-1.0, 1.0));
    REQUIRE(c->reset(q, Vec6::Zero(), th, Vec3::Zero()) == Error::None);
    ControlInput in;
    in.q = in.q_t = q;
    in.theta = in.theta_t = th;
    ControlOutput out;
    REQUIRE(c->step(in, out) != Status::InvalidInput);
    std::array<Pose3, kNumRobotSQs> rp;
    robot_sq_poses(c->model(), q, th, rp);
    std::set<int> sel;
    for (int p = 0; p < c->num_obstacles(); ++p) sel.insert(c->obstacle_id(p));
    int ball = 0;
    for (int j = 0; j < n; ++j) {
      const double rho = s.shapes[size_t(j)].a().norm(), dh = rho * std::expm1(0.5 * h_keep * s.shapes[size_t(j)].eps1());
      ball += (s.poses[size_t(j)].t - q.head<3>()).norm() <= c->reach() + c->last_skip_distance() + rho + dh;
      if (sel.count(j) || out.info.scene_overflow) continue;  // on overflow the bound is not claimed (the flag says so)
      double d = 1e300;
      for (int i = 0; i < kNumRobotSQs; ++i) {
        const ClosestPoints3 r = closest_points(c->model().robot_sq(i), rp[size_t(i)], s.shapes[size_t(j)], s.poses[size_t(j)]);
        REQUIRE((r.status == Status::Solved || r.status == Status::Intersecting));
        d = std::min(d, r.distance);
      }
      INFO("state ", t, " SQ ", j);
      CHECK(d > c->last_skip_distance() + dh);
      ++checked;
    }
    ball_more += ball > out.info.scene_candidates;
    ball_over += ball > kMaxObstacles;
    box_over += out.info.scene_overflow;
  }
  MESSAGE(checked << " left-out SQs checked; states where the balls would admit more: " << ball_more
                  << ", would overflow: " << ball_over << ", overflow by the boxes: " << box_over);
  CHECK(ball_more > 20);        // the boxes select fewer than the balls would on most states
  CHECK(ball_over >= 10);       // ... where the balls would have overflowed the slots
  CHECK(box_over <= 2);         // ... and the boxes did not
  CHECK(checked > 20 * (n - kMaxObstacles));
}
