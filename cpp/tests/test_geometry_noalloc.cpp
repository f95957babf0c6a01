// The proximity routines run inside the control step: prove they never touch the heap.
#include <doctest/doctest.h>

#include <sqam/proximity.hpp>

#include <atomic>
#include <cstdlib>
#include <new>

#include "test_support.hpp"

#include "alloc_counter.hpp"

using sqam_test::g_allocations;

using namespace sqam;

TEST_CASE("kernels, critical proxy and closest points allocate nothing") {
  Superquadric3 a, b;
  REQUIRE(a.init({0.2, 0.05, 0.02}, 0.2, 0.2).ok());
  REQUIRE(b.init({0.3, 0.3, 0.5}, 0.1, 1.0).ok());
  Superquadric2 a2, b2;
  REQUIRE(a2.init({0.2, 0.05}, 0.2).ok());
  REQUIRE(b2.init({0.3, 0.3}, 1.0).ok());
  Pose3 pa, pb;
  Pose2 qa, qb;
  double acc = 0.0;
  const long before = g_allocations.load();
#ifdef EIGEN_RUNTIME_NO_MALLOC
  Eigen::internal::set_is_malloc_allowed(false);
#endif
  for (int i = 0; i < 200; ++i) {
    pb.t = Vec3(0.6 + 0.3 * std::sin(0.1 * i), 0.2 * std::cos(0.07 * i), 0.05 * i / 200.0);
    qb.t = pb.t.head<2>();
    SQEval3 ev;
    a.eval_world(pa, pb.t, ev, 2);
    acc += ev.h;
    const CriticalProxy3 c = critical_proxy(a, pa, b, pb);
    const CriticalProxy3 w = critical_proxy(a, pa, b, pb, &c.point_local);
    const ClosestPoints3 d = closest_points(a, pa, b, pb);
    const ClosestPoints3 dw = closest_points(a, pa, b, pb, &d.warm);
    const CriticalProxy2 c2 = critical_proxy(a2, qa, b2, qb);
    const ClosestPoints2 d2 = closest_points(a2, qa, b2, qb);
    acc += c.h + w.h + d.distance + dw.distance + c2.h + d2.distance;
  }
#ifdef EIGEN_RUNTIME_NO_MALLOC
  Eigen::internal::set_is_malloc_allowed(true);
#endif
  const long after = g_allocations.load();
  CHECK(std::isfinite(acc));
  CHECK(after - before == 0);
  // the counter works: an allocation outside the guarded region is seen
  int* p = new int(3);
  CHECK(g_allocations.load() == after + 1);
  delete p;
}
