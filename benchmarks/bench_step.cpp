// Benchmark of Controller::step and its phases at bench_controller.py's scenes without Python
// (issue 20): scene(n) = three cuboids ringing the robot at 0.9-1.1 m, the others 3-10 m away;
// bench_scene's synthetic sway near hover. Each step timed by its thread CPU time
// (CLOCK_THREAD_CPUTIME_ID); the phases are the step's own ControlInfo::t_*_ns. Prints step p50 /
// p99 and the phases' p50 [us]. Timing never decides a test.
//
//   build/dev/benchmarks/bench_step [steps=20000] [obstacles=3] [skip_far_pairs=1]
#include <sqam/controller.hpp>
#include <cmath>
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>
#include <ctime>
static long long tns(){timespec ts; clock_gettime(CLOCK_THREAD_CPUTIME_ID,&ts); return ts.tv_sec*1000000000LL+ts.tv_nsec;}
static double pc(std::vector<long long> v,double p){std::sort(v.begin(),v.end()); return v[size_t(p*(v.size()-1)+0.5)]/1e3;}
using namespace sqam;
static Obstacle cuboid(const Vec3& c, double yaw) {
  Obstacle o; o.shape.init(Vec3(0.2, 0.155, 0.515), 0.1, 0.1);
  o.pose.R = rotation_zyx(Vec3(0.0, 0.0, yaw)); o.pose.t = c; return o;
}
int main(int argc, char** argv) {
  const int steps = argc > 1 ? std::atoi(argv[1]) : 100000;
  const int nobs = argc > 2 ? std::atoi(argv[2]) : 3;
  const bool skip = argc > 3 ? std::atoi(argv[3]) : 1;
  std::vector<Obstacle> obs;
  for (int j = 0; j < nobs; ++j) {
    const double ang = j < 3 ? 2.0 * kPi * j / 3 + 0.3 : 2.0 * kPi * j / std::max(1, nobs - 3), r = j < 3 ? 0.9 + 0.1 * j : 3.0 + 0.35 * (j - 3);
    obs.push_back(cuboid(Vec3(r * std::cos(ang), r * std::sin(ang), 1.0), ang));
  }
  auto c = std::make_unique<Controller>();
  SafetySettings s; s.skip_far_pairs = skip;
  if (!c->init(AMSettings{}, s).ok()) return 1;
  if (!c->set_obstacles(obs.data(), nobs).ok()) return 2;
  Vec6 q0; q0 << 0, 0, 1, 0, 0, 0;
  c->reset(q0, Vec6::Zero(), Vec3::Zero(), Vec3::Zero());
  ControlInput in; ControlOutput out; double acc = 0; std::vector<long long> T, P, A, Q, I;
  for (int k = 0; k < steps; ++k) {
    const double sn = std::sin(1e-3 * k), co = std::cos(1e-3 * k);
    in = ControlInput{}; in.q = q0;
    in.q[0] = 0.3 * sn; in.q_dot[0] = 0.3 * co; in.q[5] = 0.2 * sn; in.q_dot[5] = 0.2 * co;
    in.theta[0] = 0.6 * std::sin(2e-3 * k); in.theta_dot[0] = 1.2 * std::cos(2e-3 * k);
    in.q_t = in.q; in.q_t[1] += 0.3;
    long long t0 = tns(); c->step(in, out); long long t1 = tns(); acc += out.thrust[0];
    if (k >= 200) { T.push_back(t1-t0); P.push_back(out.info.t_proxy_ns); A.push_back(out.info.t_assembly_ns); Q.push_back(out.info.t_qp_ns); I.push_back(out.info.t_inner_ns);}
  }
  std::printf("obs %d skip %d: step p50 %.2f p99 %.2f | proxies %.2f assembly %.2f qp %.2f inner %.2f (p50 us)  [%g]\n", nobs, int(skip), pc(T,.5), pc(T,.99), pc(P,.5), pc(A,.5), pc(Q,.5), pc(I,.5), acc);
}
