// A fixed-rate control module in the style of an autopilot (a PX4 work-queue item, a ROS 2
// control loop): it uses only the firmware interface (flight_interface.hpp) — quaternion and body
// rates in, timestamps, normalized motor commands and a status/action out — against the simulator's
// plant standing in for the vehicle's estimator and mixer.
//
// The flight: hover at 1 m, the target moves 0.6 m sideways towards a box that one rotor's disc
// would enter 0.3 m deep, the arm swings 1.5 rad through a second box, and a 1.5 N fan gust pushes
// towards the first box (the closed-loop case of cpp/tests/test_controller.cpp). It is flown twice in
// lockstep on two identical plants: once through this module, in the frame convention given on the
// command line (flu_enu or frd_ned, default both), once through Controller::step with the plant's
// Euler-angle measurement. The program fails (exit 1) unless both fly the same (thrust commands equal
// to 1e-6 N, positions to 1e-9 m), every step of the module reports Ok or Degraded with the full QP,
// and the barrier holds (min h > 0).
//
// Run: build with -DSQAM_BUILD_TESTS=ON (CTest runs it), then `examples/firmware_loop [flu_enu|frd_ned]`.
#include <sqam/controller.hpp>
#include <sqam/flight_interface.hpp>
#include <sqam/sim/plant.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>

using namespace sqam;
using namespace sqam::sim;

namespace {

// ---- what the autopilot's estimator publishes, in the module's convention ----------------------
// NED/FRD from the model's ENU/FLU with the interface's own frame maps (each is its own inverse).

VehicleState estimator_output(const PlantState& x, std::uint64_t t_us, FrameConvention frame) {
  VehicleState s;
  s.timestamp_us = t_us;
  s.joint_angles = x.theta;
  s.joint_rates = x.theta_dot;
  if (frame == FrameConvention::FluEnu) {
    s.position = x.p;
    s.velocity = x.v;
    s.attitude = x.quat;
    s.body_rates = x.omega;
    return s;
  }
  s.position = ned_enu(x.p);
  s.velocity = ned_enu(x.v);
  s.body_rates = frd_flu(x.omega);
  const Eigen::Quaterniond qn(Mat3(ned_frd_enu_flu(rotation_from_quaternion(x.quat))));
  s.attitude << qn.w(), qn.x(), qn.y(), qn.z();
  return s;
}

Obstacle box(const Vec3& half, const Vec3& centre, FrameConvention frame) {
  Obstacle o;
  o.shape.init(half, 0.1, 0.1);
  o.pose.R.setIdentity();
  o.pose.t = centre;
  if (frame == FrameConvention::FrdNed) {  // the map is published in NED: the same box
    o.pose.t = ned_enu(centre);
    o.pose.R << 0, 1, 0, 1, 0, 0, 0, 0, -1;  // its axes as seen from NED (T, a proper rotation)
  }
  return o;
}

// ---- the module ----------------------------------------------------------------------------------
class WholeBodyControlModule {
 public:
  bool init(FrameConvention frame) {
    good_steps_ = 0;
    FlightInterfaceSettings fs;
    fs.frame = frame;
    fs.thrust_model_factor = 0.3;  // a quadratic-ish ESC/propeller curve (PX4 THR_MDL_FAC)
    fs.thrust_full = 16.0;         // [N] at full command, above the controller's 15 N limit
    if (!iface_.init(AMSettings{}, SafetySettings{}, fs).ok()) return false;
    const Obstacle obs[2] = {box(Vec3(0.2, 0.155, 0.515), Vec3(0.0, 0.85, 1.0), frame),
                             box(Vec3(0.24, 0.195, 0.635), Vec3(0.55, -0.75, 1.0), frame)};
    return iface_.set_obstacles(obs, 2).ok();
  }
  bool arm(const VehicleState& s) { return iface_.reset(s) == FlightStatus::Ok; }
  // One period: poll the estimator and the trajectory topics, step, publish to the mixer.
  void run(const VehicleState& state, const WholeBodySetpoint& sp, std::uint64_t now_us) {
    iface_.step(state, sp, now_us, cmd_);
    if (cmd_.status == FlightStatus::Ok || (cmd_.status == FlightStatus::Degraded && cmd_.source == CommandSource::Qp))
      ++good_steps_;
  }
  const ActuatorCommand& actuator_outputs() const { return cmd_; }
  const FlightInterface& iface() const { return iface_; }
  long good_steps() const { return good_steps_; }

 private:
  FlightInterface iface_;
  ActuatorCommand cmd_;
  long good_steps_ = 0;
};

// The target of step k: y ramps to 0.6 m at 0.25 m/s, the arm's first joint to -1.5 rad in 10 s.
void target(int k, FrameConvention frame, WholeBodySetpoint& sp, Vec6& q_t, Vec3& theta_t, std::uint64_t t_us) {
  const double y = std::min(0.6, 0.25e-3 * k), th1 = -1.5 * std::min(1.0, 1e-4 * k);
  q_t << 0, y, 1, 0, 0, 0;
  theta_t << th1, 0, 0;
  sp = WholeBodySetpoint{};
  sp.timestamp_us = t_us;
  sp.position = frame == FrameConvention::FluEnu ? Vec3(0, y, 1) : ned_enu(Vec3(0, y, 1));
  // level, yaw 0 in ENU (facing east); in NED that is yaw 90 deg: R_ned = T I D
  if (frame == FrameConvention::FrdNed) {
    Mat3 Rn;
    Rn << 0, -1, 0, 1, 0, 0, 0, 0, 1;
    const Eigen::Quaterniond qn(Rn);
    sp.attitude << qn.w(), qn.x(), qn.y(), qn.z();
  }
  sp.joint_angles = theta_t;
}

int fly(FrameConvention frame) {
  PlantConditions sc;
  sc.gust_peak = 1.5;
  sc.gust_direction = Vec3(0, 1, 0);
  sc.gust_start = 3.0;
  sc.gust_duration = 3.0;
  static WholeBodyControlModule module;  // ~236 kB (the controller's QP workspace): static, as on a flight computer
  if (!module.init(frame)) return std::printf("module init failed\n"), 1;
  // The reference: Controller::step with the plant's Euler-angle measurement (model frames).
  static Controller euler;  // large (the QP workspace): static, as on a flight computer
  if (!euler.init(AMSettings{}).ok()) return 1;
  const Obstacle obs[2] = {box(Vec3(0.2, 0.155, 0.515), Vec3(0.0, 0.85, 1.0), FrameConvention::FluEnu),
                           box(Vec3(0.24, 0.195, 0.635), Vec3(0.55, -0.75, 1.0), FrameConvention::FluEnu)};
  if (!euler.set_obstacles(obs, 2).ok()) return 1;
  Plant pa, pb;
  const PlantSettings ps;  // the simulated robot's motor and servo dynamics (am.yaml's plant: defaults)
  if (!pa.init(euler.model(), ps, sc).ok() || !pb.init(euler.model(), ps, sc).ok()) return 1;
  PlantState x0;
  x0.p = Vec3(0, 0, 1);
  x0.thrust = pa.hover_thrust(Vec3::Zero());
  pa.reset(x0);
  pb.reset(x0);
  const int substeps = pa.settings().substeps;
  const double dt = euler.dt();
  const std::uint64_t dt_us = static_cast<std::uint64_t>(std::llround(1e6 * dt));
  if (!module.arm(estimator_output(pa.state(), 0, frame))) return std::printf("arm failed\n"), 1;
  {
    Vec6 q, qd;
    pb.measure(q, qd);
    if (euler.reset(q, qd, pb.state().theta, pb.state().theta_dot) != Error::None) return 1;
  }
  const int n = 10000;
  double dT = 0, dp = 0, h_min = 1e300, u_min = 1, u_max = 0;
  for (int k = 1; k <= n; ++k) {
    const std::uint64_t t_us = static_cast<std::uint64_t>(k) * dt_us;
    WholeBodySetpoint sp;
    Vec6 q_t;
    Vec3 theta_t;
    target(k, frame, sp, q_t, theta_t, t_us);
    module.run(estimator_output(pa.state(), t_us, frame), sp, t_us);
    const ActuatorCommand& c = module.actuator_outputs();
    ControlInput in;
    ControlOutput out;
    pb.measure(in.q, in.q_dot);
    in.theta = pb.state().theta;
    in.theta_dot = pb.state().theta_dot;
    in.q_t = q_t;
    in.theta_t = theta_t;
    euler.step(in, out);
    dT = std::max(dT, (c.thrust - out.thrust).cwiseAbs().maxCoeff());
    h_min = std::min(h_min, module.iface().last_output().info.h_min);
    u_min = std::min(u_min, c.normalized.minCoeff());
    u_max = std::max(u_max, c.normalized.maxCoeff());
    // the mixer: normalized commands back to thrust through the same curve (what the ESCs produce)
    Vec6 T;
    for (int i = 0; i < 6; ++i) T[i] = module.iface().thrust_of_command(c.normalized[i]);
    pa.step(T, c.joint_angles, dt, substeps);
    pb.step(out.thrust, out.theta_d, dt, substeps);
    dp = std::max(dp, (pa.state().p - pb.state().p).norm());
  }
  const FlightCounters& cnt = module.iface().counters();
  const bool ok = dT <= 1e-6 && dp <= 1e-9 && module.good_steps() == n && h_min > 0.0;
  std::printf("%s: %d steps at %.0f Hz; max |T_module - T_euler| %.3g N, max |p_a - p_b| %.3g m; min h %.4f; "
              "u in [%.3f, %.3f]; statuses ok %u degraded %u other %u; %s\n",
              to_string(frame), n, 1.0 / dt, dT, dp, h_min, u_min, u_max, cnt.by_status[0], cnt.by_status[1],
              cnt.steps - cnt.by_status[0] - cnt.by_status[1], ok ? "PASS" : "FAIL");
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  int rc = 0;
  const bool all = argc < 2;
  if (all || std::strcmp(argv[1], "flu_enu") == 0) rc |= fly(FrameConvention::FluEnu);
  if (all || std::strcmp(argv[1], "frd_ned") == 0) rc |= fly(FrameConvention::FrdNed);
  return rc;
}
