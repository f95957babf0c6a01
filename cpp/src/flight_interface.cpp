// The firmware-facing front end of Controller (flight_interface.hpp).
#include <sqam/flight_interface.hpp>

#include <algorithm>
#include <cmath>

namespace sqam {

ValidationError validate(const FlightInterfaceSettings& s, const AMSettings& model) noexcept {
  if (s.frame != FrameConvention::FluEnu && s.frame != FrameConvention::FrdNed)
    return {Error::InvalidParameter, "flight.frame", -1, double(static_cast<int>(s.frame))};
  if (s.max_state_age_us == 0) return {Error::InvalidParameter, "flight.max_state_age_us", -1, 0.0};
  if (s.max_setpoint_age_us == 0) return {Error::InvalidParameter, "flight.max_setpoint_age_us", -1, 0.0};
  if (!(s.dt_tolerance > 0.0 && s.dt_tolerance < 1.0))
    return {Error::InvalidParameter, "flight.dt_tolerance", -1, s.dt_tolerance};
  if (!(s.quaternion_tolerance > 0.0 && s.quaternion_tolerance < 0.5))
    return {Error::InvalidParameter, "flight.quaternion_tolerance", -1, s.quaternion_tolerance};
  if (s.failure_latch_steps < 1)
    return {Error::InvalidParameter, "flight.failure_latch_steps", -1, double(s.failure_latch_steps)};
  // 0 (the default: vehicle.thrust_max) or a finite thrust at full command of at least thrust_max
  const bool unset = s.thrust_full >= 0.0 && s.thrust_full <= 0.0;
  if (!(unset || (std::isfinite(s.thrust_full) && s.thrust_full >= model.vehicle.thrust_max)))
    return {Error::InvalidParameter, "flight.thrust_full", -1, s.thrust_full};
  if (!(s.thrust_model_factor >= 0.0 && s.thrust_model_factor <= 1.0))
    return {Error::InvalidParameter, "flight.thrust_model_factor", -1, s.thrust_model_factor};
  return {};
}

ValidationError FlightInterface::init(const AMSettings& model, const SafetySettings& safety,
                                      const FlightInterfaceSettings& settings) noexcept {
  ready_ = false;
  ValidationError v = ctrl_.init(model, safety);
  if (!v.ok()) return v;
  v = validate(settings, model);
  if (!v.ok()) return v;
  set_ = settings;
  thrust_full_ = settings.thrust_full > 0.0 ? settings.thrust_full : model.vehicle.thrust_max;
  latched_ = armed_ = have_state_ = have_yaw_ = hold_by_setpoint_ = false;
  counters_ = FlightCounters{};
  last_phi_.setZero();
  ready_ = true;
  return {};
}

ValidationError FlightInterface::set_settings(const FlightInterfaceSettings& settings) noexcept {
  if (!ready_) return {Error::InvalidParameter, "flight interface (init() first)", -1, 0.0};
  const ValidationError v = validate(settings, ctrl_.model().settings());
  if (!v.ok()) return v;
  set_ = settings;
  thrust_full_ = settings.thrust_full > 0.0 ? settings.thrust_full : ctrl_.model().settings().vehicle.thrust_max;
  return {};
}

namespace {
// An obstacle's world pose from NED to ENU; the obstacle's own frame is kept: R = T R_ned.
Pose3 ned_enu_pose(const Pose3& ned) noexcept {
  Pose3 p = ned;
  p.t = ned_enu(ned.t);
  for (int c = 0; c < 3; ++c) p.R.col(c) = ned_enu(ned.R.col(c));
  return p;
}
}  // namespace

ValidationError FlightInterface::set_obstacles(const Obstacle* obstacles, int count) noexcept {
  if (!ready_) return {Error::InvalidParameter, "flight interface (init() first)", -1, 0.0};
  if (count < 0 || count > kMaxObstacles) return {Error::InvalidDimension, "obstacles", -1, double(count)};
  if (count > 0 && obstacles == nullptr) return {Error::InvalidDimension, "obstacles", -1, double(count)};
  Obstacle conv[kMaxObstacles];
  for (int j = 0; j < count; ++j) {
    conv[j] = obstacles[j];
    if (set_.frame == FrameConvention::FrdNed) conv[j].pose = ned_enu_pose(obstacles[j].pose);
  }
  return ctrl_.set_obstacles(conv, count);
}

ValidationError FlightInterface::set_scene(const ObstacleScene& scene, Pose3* model_poses) noexcept {
  if (!ready_) return {Error::InvalidParameter, "flight interface (init() first)", -1, 0.0};
  if (set_.frame != FrameConvention::FrdNed) return ctrl_.set_scene(scene);
  if (scene.count < 0 || scene.count > kMaxSceneObstacles) return {Error::InvalidDimension, "scene.count", -1, double(scene.count)};
  if (scene.count > 0 && (model_poses == nullptr || scene.poses == nullptr))
    return {Error::InvalidDimension, scene.poses == nullptr ? "scene.poses" : "model_poses", -1, double(scene.count)};
  for (int j = 0; j < scene.count; ++j) model_poses[j] = ned_enu_pose(scene.poses[j]);
  ObstacleScene conv = scene;
  conv.poses = model_poses;
  return ctrl_.set_scene(conv);
}

void FlightInterface::world_vec(const Vec3& in, Vec3& out) const noexcept {
  out = set_.frame == FrameConvention::FrdNed ? ned_enu(in) : in;
}
void FlightInterface::body_vec(const Vec3& in, Vec3& out) const noexcept {
  out = set_.frame == FrameConvention::FrdNed ? frd_flu(in) : in;
}

// The model's rotation of an input quaternion: a unit quaternion (within quaternion_tolerance), in the
// model's frames, away from the ZYX gimbal lock (|cos pitch| = |(R(2,1), R(2,2))|); else the error.
bool FlightInterface::attitude(const Eigen::Vector4d& quat, Mat3& R, Error& e) const noexcept {
  if (!all_finite(quat) || std::fabs(quat.norm() - 1.0) > set_.quaternion_tolerance) {
    e = all_finite(quat) ? Error::InvalidParameter : Error::NonFiniteInput;
    return false;
  }
  const Mat3 Rin = rotation_from_quaternion(quat);
  R = set_.frame == FrameConvention::FrdNed ? ned_frd_enu_flu(Rin) : Rin;
  if (std::sqrt(R(2, 1) * R(2, 1) + R(2, 2) * R(2, 2)) < ctrl_.model().settings().vehicle.gimbal_cos_min) {
    e = Error::GimbalLock;
    return false;
  }
  return true;
}

bool FlightInterface::to_model(const VehicleState& s, Vec6& q, Vec6& q_dot, Vec3& theta, Vec3& theta_dot,
                               Error& e) const noexcept {
  if (!all_finite(s.position) || !all_finite(s.velocity) || !all_finite(s.body_rates) || !all_finite(s.joint_angles) ||
      !all_finite(s.joint_rates)) {
    e = Error::NonFiniteInput;
    return false;
  }
  Mat3 R;
  if (!attitude(s.attitude, R, e)) return false;
  Vec3 p, v, w, phi, phi_dot;
  world_vec(s.position, p);
  world_vec(s.velocity, v);
  body_vec(s.body_rates, w);
  euler_state(R, w, have_yaw_ ? &last_yaw_ : nullptr, phi, phi_dot);
  q << p, phi;
  q_dot << v, phi_dot;
  theta = s.joint_angles;
  theta_dot = s.joint_rates;
  return true;
}

bool FlightInterface::setpoint_to_model(const WholeBodySetpoint& sp, double yaw_near, ControlInput& in,
                                        Error& e) const noexcept {
  if (!all_finite(sp.position) || !all_finite(sp.velocity) || !all_finite(sp.acceleration) || !all_finite(sp.angular_velocity) ||
      !all_finite(sp.angular_acceleration) || !all_finite(sp.joint_angles) || !all_finite(sp.joint_rates) ||
      !all_finite(sp.joint_accelerations)) {
    e = Error::NonFiniteInput;
    return false;
  }
  Mat3 R;
  if (!attitude(sp.attitude, R, e)) return false;
  const double cos_min = ctrl_.model().settings().vehicle.gimbal_cos_min;
  Vec3 p, v, a, w, w_dot, phi, phi_dot;
  world_vec(sp.position, p);
  world_vec(sp.velocity, v);
  world_vec(sp.acceleration, a);
  body_vec(sp.angular_velocity, w);
  body_vec(sp.angular_acceleration, w_dot);
  euler_state(R, w, &yaw_near, phi, phi_dot);
  // omega = Q phi_dot  =>  phi_ddot = Q^-1 (omega_dot - Q_dot phi_dot)
  Mat3 Q_inv;
  if (euler_rate_matrix_inverse(phi, cos_min, Q_inv) != Error::None) {
    e = Error::GimbalLock;
    return false;
  }
  const Vec3 phi_ddot = Q_inv * (w_dot - euler_rate_matrix_dot(phi, phi_dot) * phi_dot);
  in.q_t << p, phi;
  in.q_dot_t << v, phi_dot;
  in.q_ddot_t << a, phi_ddot;
  in.theta_t = sp.joint_angles;
  in.theta_dot_t = sp.joint_rates;
  in.theta_ddot_t = sp.joint_accelerations;
  return true;
}

double FlightInterface::normalized_command(double thrust) const noexcept {
  if (!(thrust_full_ > 0.0)) return 0.0;  // not initialized: no curve, motors off
  const double f = set_.thrust_model_factor;
  const double r = std::min(1.0, std::max(0.0, thrust / thrust_full_));  // T / T_full
  if (!(f > 0.0) || !(r > 0.0)) return r;  // linear, or zero thrust (the root formula is 0/0 at f = 1)
  // f u^2 + (1 - f) u - r = 0, the root in [0, 1] (written to avoid cancellation at small r)
  const double b = 1.0 - f;
  return 2.0 * r / (b + std::sqrt(b * b + 4.0 * f * r));
}

double FlightInterface::thrust_of_command(double u) const noexcept {
  const double f = set_.thrust_model_factor, uc = std::min(1.0, std::max(0.0, u));
  return thrust_full_ * ((1.0 - f) * uc + f * uc * uc);
}

void FlightInterface::normalize(ActuatorCommand& out) const noexcept {
  for (int i = 0; i < 6; ++i) out.normalized[i] = normalized_command(out.thrust[i]);
}

void FlightInterface::safe_command(std::uint64_t now_us, ActuatorCommand& out) const noexcept {
  // The hover thrust of the nominal model at the last valid attitude (Controller::safe_thrust),
  // the arm held where it was last commanded.
  out.timestamp_us = now_us;
  out.thrust = ctrl_.safe_thrust(last_phi_);
  out.joint_angles = ctl_out_.theta_d;
  out.joint_rates.setZero();
  out.source = CommandSource::SafeThrust;
  out.mode = ctrl_.mode();
  normalize(out);
}

FlightStatus FlightInterface::finish(FlightStatus st, ActuatorCommand& out) noexcept {
  ++counters_.steps;
  const bool failed = !(st == FlightStatus::Ok ||
                        (st == FlightStatus::Degraded && out.source == CommandSource::Qp));
  counters_.consecutive_failures = failed ? counters_.consecutive_failures + 1 : 0;
  if (failed && static_cast<int>(counters_.consecutive_failures) >= set_.failure_latch_steps) latched_ = true;
  if (latched_ && st != FlightStatus::NotInitialized) st = FlightStatus::Failsafe;
  ++counters_.by_status[static_cast<int>(st)];
  out.status = st;
  out.action = st == FlightStatus::Ok ? FlightAction::Continue
               : (st == FlightStatus::Failsafe || st == FlightStatus::NotInitialized) ? FlightAction::Failsafe
                                                                                      : FlightAction::Warn;
  return st;
}

FlightStatus FlightInterface::reset(const VehicleState& state) noexcept {
  if (!ready_) return FlightStatus::NotInitialized;
  Vec6 q, q_dot;
  Vec3 theta, theta_dot;
  Error e = Error::None;
  // Converted without a yaw history (a fresh start); nothing changes unless the reset succeeds.
  const bool had_yaw = have_yaw_;
  have_yaw_ = false;
  const bool ok = to_model(state, q, q_dot, theta, theta_dot, e) && ctrl_.reset(q, q_dot, theta, theta_dot) == Error::None;
  have_yaw_ = had_yaw;
  if (!ok) return FlightStatus::InvalidInput;
  armed_ = true;
  have_state_ = have_yaw_ = true;
  last_state_us_ = state.timestamp_us;
  last_yaw_ = q[5];
  last_phi_ = q.tail<3>();
  latched_ = hold_by_setpoint_ = false;
  counters_ = FlightCounters{};
  ctl_out_ = ControlOutput{};
  ctl_out_.theta_d = theta;
  return FlightStatus::Ok;
}

FlightStatus FlightInterface::step(const VehicleState& state, const WholeBodySetpoint& setpoint,
                                   std::uint64_t now_us, ActuatorCommand& out) noexcept {
  out = ActuatorCommand{};
  out.timestamp_us = now_us;
  if (!ready_ || !armed_) {  // no model, or no reset() from a measured state yet: motors off
    out.thrust.setZero();
    out.normalized.setZero();
    out.status = FlightStatus::NotInitialized;
    out.action = FlightAction::Failsafe;
    return out.status;
  }
  if (latched_) {
    safe_command(now_us, out);
    return finish(FlightStatus::Failsafe, out);
  }
  // Timing: the state's age, then its interval from the previous accepted state.
  if (state.timestamp_us > now_us || now_us - state.timestamp_us > set_.max_state_age_us) {
    safe_command(now_us, out);
    return finish(FlightStatus::StaleState, out);
  }
  // A previous sample later than now: the host's clock went back (restarted); its interval restarts.
  if (have_state_ && last_state_us_ > now_us) have_state_ = false;
  if (have_state_) {
    const double dt = ctrl_.dt();
    const double dt_state = state.timestamp_us > last_state_us_ ? 1e-6 * double(state.timestamp_us - last_state_us_) : 0.0;
    if (std::fabs(dt_state - dt) > set_.dt_tolerance * dt) {
      safe_command(now_us, out);
      // A sample far past the previous one restarts the interval (the next one is judged from it);
      // a repeated or early one is dropped.
      if (state.timestamp_us > last_state_us_) last_state_us_ = state.timestamp_us;
      return finish(FlightStatus::TimingError, out);
    }
  }
  // The sample is on time: the cadence advances even if its content is rejected below (the
  // controller then skips a period, as for a dropped sample).
  have_state_ = true;
  last_state_us_ = state.timestamp_us;
  ControlInput& in = ctl_in_;
  Error e = Error::None;
  // A stale setpoint is not read (its content may be unset): Hold overrides the targets with the
  // pose where the vehicle stopped; they are set to the state only to be finite.
  const bool sp_stale = setpoint.timestamp_us > now_us || now_us - setpoint.timestamp_us > set_.max_setpoint_age_us;
  bool ok = to_model(state, in.q, in.q_dot, in.theta, in.theta_dot, e);
  if (ok && !sp_stale) {
    ok = setpoint_to_model(setpoint, in.q[5], in, e);
  } else if (ok) {
    in.q_t = in.q;
    in.theta_t = in.theta;
    in.q_dot_t.setZero();
    in.q_ddot_t.setZero();
    in.theta_dot_t.setZero();
    in.theta_ddot_t.setZero();
  }
  if (!ok) {
    safe_command(now_us, out);
    out.error = e;
    return finish(FlightStatus::InvalidInput, out);
  }
  have_yaw_ = true;
  last_yaw_ = in.q[5];
  last_phi_ = in.q.tail<3>();
  if (sp_stale && ctrl_.mode() == FlightMode::Track) {
    ctrl_.request_hold();
    hold_by_setpoint_ = true;
  } else if (!sp_stale && hold_by_setpoint_ && ctrl_.hold_reason() == HoldReason::Requested) {
    ctrl_.resume();
    hold_by_setpoint_ = false;
  }
  in.obstacle_poses = nullptr;
  const Status st = ctrl_.step(in, ctl_out_);
  out.thrust = ctl_out_.thrust;
  out.joint_angles = ctl_out_.theta_d;
  out.joint_rates = ctl_out_.theta_dot_d;
  out.source = ctl_out_.info.source;
  out.controller_status = st;
  out.error = ctl_out_.info.error;
  out.mode = ctrl_.mode();
  normalize(out);
  FlightStatus fs;
  if (st == Status::InvalidInput || st == Status::NotInitialized) fs = FlightStatus::InvalidInput;
  else if (out.source == CommandSource::HoverWithEstimate || out.source == CommandSource::SafeThrust)
    fs = FlightStatus::ControllerFailure;
  else if (st == Status::Solved && out.source == CommandSource::Qp && out.mode == FlightMode::Track)
    fs = FlightStatus::Ok;
  else fs = FlightStatus::Degraded;
  return finish(fs, out);
}

}  // namespace sqam
