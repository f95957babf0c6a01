// Whole-body planar collision check of the benchmark baselines (planar_collision.hpp):
// agreement with brute-force closest points, the cutoff's lower bound, segment checks, no heap
// use in the queries, validation.
#include <doctest/doctest.h>

#include <sqam/planar_collision.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <string>

#include "test_support.hpp"

namespace {
std::atomic<long> g_allocations{0};
}

void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

using namespace sqam;

namespace {

struct Scene {
  Superquadric2 sq[3];
  Pose2 pose[3];
  Scene() {
    sq[0].init({0.2, 0.155}, 0.1);
    sq[1].init({0.24, 0.195}, 0.1);
    sq[2].init({0.4, 0.035}, 0.2);
    for (int k = 0; k < 2; ++k) pose[k].R << 0.0, -1.0, 1.0, 0.0;
    pose[0].t = {0.0, 0.5};
    pose[1].t = {0.0, -0.54};
    const double a = 0.35;
    pose[2].R << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
    pose[2].t = {0.9, 0.9};
  }
};

AerialManipulator make_am() {
  AerialManipulator am;
  REQUIRE(am.init(AMSettings{}).ok());
  return am;
}

Vec5 random_z() {
  return Vec5(sqam_test::uniform(-1.5, 1.5), sqam_test::uniform(-1.5, 1.5), sqam_test::uniform(-3.1, 3.1),
              sqam_test::uniform(-2.0, 2.0), sqam_test::uniform(-2.0, 2.0));
}

}  // namespace

TEST_CASE("min_distance is the smallest brute-force closest-points distance; the cutoff gives a lower bound") {
  const AerialManipulator am = make_am();
  Scene sc;
  PlanarCollisionChecker chk;
  REQUIRE(chk.init(am, sc.sq, sc.pose, 3).ok());
  const int cases = std::max(50, sqam_test::g_cases / 10);
  for (int c = 0; c < cases; ++c) {
    const Vec5 z = random_z();
    std::array<Pose2, kNumRobotSQs> P;
    planar_poses(am, z, P);
    double ref = 1e300;
    for (int i = 0; i < kNumRobotSQs; ++i)
      for (int j = 0; j < 3; ++j) ref = std::min(ref, closest_points(am.planar_sq(i), P[i], sc.sq[j], sc.pose[j]).distance);
    const double d = chk.min_distance(z, 1e300);
    CHECK(d == doctest::Approx(ref).epsilon(1e-12));
    const double cut = chk.min_distance(z, 0.05);
    if (ref <= 0.05) CHECK(cut == doctest::Approx(ref).epsilon(1e-12));
    else CHECK((cut > 0.05 && cut <= ref + 1e-12));
    CHECK(chk.is_free(z, 0.0) == (ref > 0.0));
  }
}

TEST_CASE("segment_free: blocked through an obstacle, free in open space; queries do not allocate") {
  const AerialManipulator am = make_am();
  Scene sc;
  PlanarCollisionChecker chk;
  REQUIRE(chk.init(am, sc.sq, sc.pose, 3).ok());
  const Vec5 a(-1.2, 0.5, 0.0, 0.0, 0.0), b(1.2, 0.5, 0.0, 0.0, 0.0);   // through cuboid 0
  REQUIRE(chk.is_free(a, 0.0));
  REQUIRE(chk.is_free(b, 0.0));
  const long before = g_allocations.load();
  const bool through = chk.segment_free(a, b, 0.0, 0.01);
  const bool open = chk.segment_free(Vec5(-1.5, -1.5, 0.0, 0.0, 0.0), Vec5(-1.5, 1.5, 0.0, 0.0, 0.0), 0.0, 0.01);
  const double d = chk.min_distance(a, 0.05);
  CHECK(g_allocations.load() == before);
  CHECK_FALSE(through);
  CHECK(open);
  CHECK(d > 0.0);
  CHECK_FALSE(chk.segment_free(a, b, 0.0, 0.0));   // invalid step
}

TEST_CASE("check_motion checks the end state and every interior state k / n (n: OMPL's compound segment count), without allocating") {
  const AerialManipulator am = make_am();
  Scene sc;
  PlanarCollisionChecker chk;
  REQUIRE(chk.init(am, sc.sq, sc.pose, 3).ok());
  const MotionResolution res{0.02, 0.03, 0.025};
  const int cases = std::max(100, sqam_test::g_cases / 10);
  int free_count = 0, blocked_count = 0;
  for (int c = 0; c < cases; ++c) {
    const Vec5 a = random_z();
    Vec5 b = a + 0.4 * (random_z() - a);   // a segment from a towards another random state
    if (c % 3 == 0) b[2] = a[2] + sqam_test::uniform(2.5, 3.5);   // across the psi = +-pi seam
    // brute force: the states k / n of the straight segment, psi along the shorter arc
    Vec5 dz = b - a;
    dz[2] = std::remainder(dz[2], 2.0 * kPi);
    const int n = static_cast<int>(std::max({std::ceil(std::hypot(dz[0], dz[1]) / res.xy),
                                             std::ceil(std::fabs(dz[2]) / res.yaw),
                                             std::ceil(std::hypot(dz[3], dz[4]) / res.joints)}));
    bool ref = chk.is_free(b, 0.0);
    for (int k = 1; k < n && ref; ++k) ref = chk.is_free(a + (static_cast<double>(k) / n) * dz, 0.0);
    const long before = g_allocations.load();
    const MotionCheck r = chk.check_motion(a, b, 0.0, res);
    CHECK(g_allocations.load() == before);
    REQUIRE(r.error.ok());
    CHECK(r.segments == n);
    CHECK(r.free == ref);
    if (r.free) CHECK(r.checks == std::max(n, 1));   // every state once (n = 0: the end state only)
    else CHECK((r.checks >= 1 && r.checks <= std::max(n, 1)));
    (r.free ? free_count : blocked_count)++;
  }
  CHECK(free_count > 5);      // both outcomes occur
  CHECK(blocked_count > 5);
  // the start state is not checked (OMPL assumes it valid); the end state is checked first
  const Vec5 inside(0.0, 0.5, 0.0, 0.0, 0.0), outside(-1.5, -1.5, 0.0, 0.0, 0.0);
  REQUIRE_FALSE(chk.is_free(inside, 0.0));
  REQUIRE(chk.is_free(outside, 0.0));
  const MotionCheck back = chk.check_motion(outside, inside, 0.0, res);
  CHECK_FALSE(back.free);
  CHECK(back.checks == 1);   // the end state first
  const MotionResolution coarse{100.0, 100.0, 100.0};   // n = 1: the end state only
  const MotionCheck out = chk.check_motion(inside, outside, 0.0, coarse);
  CHECK(out.segments == 1);
  CHECK(out.free);
  CHECK(out.checks == 1);
  CHECK_FALSE(chk.check_motion(inside, outside, 0.0, res).free);   // the interior states near the start are not free
}

TEST_CASE("check_motion rejects bad input with the field named") {
  const AerialManipulator am = make_am();
  Scene sc;
  PlanarCollisionChecker chk;
  REQUIRE(chk.init(am, sc.sq, sc.pose, 3).ok());
  const Vec5 a(-1.5, -1.5, 0.0, 0.0, 0.0), b(-1.5, 1.5, 0.0, 0.0, 0.0);
  const MotionResolution res{0.01, 0.01, 0.01};
  Vec5 bad = b;
  bad[3] = std::nan("");
  const MotionCheck r1 = chk.check_motion(a, bad, 0.0, res);
  CHECK(r1.error.code == Error::NonFiniteInput);
  CHECK(std::string(r1.error.field) == "z_b");
  CHECK(r1.error.index == 3);
  CHECK_FALSE(r1.free);
  CHECK(std::string(chk.check_motion(a, b, 0.0, {0.0, 0.01, 0.01}).error.field) == "resolution.xy");
  CHECK(std::string(chk.check_motion(a, b, 0.0, {0.01, -1.0, 0.01}).error.field) == "resolution.yaw");
  CHECK(std::string(chk.check_motion(a, b, 0.0, {0.01, 0.01, std::nan("")}).error.field) == "resolution.joints");
  CHECK(std::string(chk.check_motion(a, b, std::nan(""), res).error.field) == "clearance");
  const MotionCheck r2 = chk.check_motion(a, b, 0.0, {1e-9, 0.01, 0.01});   // 3e9 segments: over the cap
  CHECK(r2.error.code == Error::InvalidDimension);
  CHECK_FALSE(r2.free);
  CHECK(r2.checks == 0);
  CHECK(chk.check_motion(a, b, 0.0, res).free);
}

TEST_CASE("init validates the obstacle count and poses") {
  const AerialManipulator am = make_am();
  Scene sc;
  PlanarCollisionChecker chk;
  CHECK(chk.init(am, sc.sq, sc.pose, -1).code == Error::InvalidDimension);
  CHECK(chk.init(am, nullptr, nullptr, 2).code == Error::InvalidDimension);
  Pose2 bad = sc.pose[0];
  bad.t[0] = std::nan("");
  Pose2 poses[1] = {bad};
  CHECK_FALSE(chk.init(am, sc.sq, poses, 1).ok());
}
