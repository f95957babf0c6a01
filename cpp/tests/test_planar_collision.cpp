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

TEST_CASE("init validates the obstacle count and poses") {
  const AerialManipulator am = make_am();
  Scene sc;
  PlanarCollisionChecker chk;
  CHECK(chk.init(am, sc.sq, sc.pose, kCollisionMaxObstacles + 1).code == Error::InvalidDimension);
  CHECK(chk.init(am, nullptr, nullptr, 2).code == Error::InvalidDimension);
  Pose2 bad = sc.pose[0];
  bad.t[0] = std::nan("");
  Pose2 poses[1] = {bad};
  CHECK_FALSE(chk.init(am, sc.sq, poses, 1).ok());
}
