// Loss-of-control supervisor of Controller (controller.hpp, SafetySettings "Loss-of-control
// supervisor"; docs/controller.md "Loss of control"): a latched Hold mode with its reason.
#include <sqam/controller.hpp>

#include <algorithm>
#include <cmath>

namespace sqam {

void Controller::resume() noexcept { resume_requested_ = true; }

const ControlInput& Controller::supervised_input(const ControlInput& in, ControlInput& held) noexcept {
  if (resume_requested_) {  // back to tracking from the state, as after reset()
    resume_requested_ = false;
    hold_requested_ = false;
    if (mode_ == FlightMode::Hold) {
      mode_ = FlightMode::Track;
      hold_reason_ = HoldReason::None;
      q_d_ = in.q;
      theta_d_ = in.theta;
      theta_dot_d_.setZero();
      saturated_s_ = 0.0;
    }
  }
  if (hold_requested_ && mode_ == FlightMode::Track) {
    hold_requested_ = false;
    mode_ = FlightMode::Hold;
    hold_reason_ = HoldReason::Requested;
    hold_q_ << in.q.head<3>(), 0.0, 0.0, in.q[5];
    hold_theta_ = theta_d_;
  }
  if (mode_ != FlightMode::Hold) return in;
  held = in;
  held.q_t = hold_q_;
  held.theta_t = hold_theta_;
  held.q_dot_t.setZero();
  held.q_ddot_t.setZero();
  held.theta_dot_t.setZero();
  held.theta_ddot_t.setZero();
  // Lean into the horizontal force the hold pose demands: the level vehicle produces it with
  // its rotors' tilt only (envelope.py), which saturates first; tilting the thrust vector by
  // (roll, pitch) gives m g (R e3)_xy of it. With f = lambda * (the demanded world force
  // m (K_p (p_hold - p) - K_d p_dot)_xy - d^_xy, low-passed, lean_force_; supervise()) in the yaw frame and small
  // angles: pitch = f_x / (m g), roll = -f_y / (m g). d^ enters here because the saturated level
  // inner loop cannot cancel it; the barrier rows never see it (MATH.md 11). The allocation B(phi)
  // still produces tau exactly: leaning changes how the rotors share it, not the force.
  const auto& v = am_.settings().vehicle;
  const double mg = v.mass * v.gravity, lam = safety_.hold_lean_gain;
  const double cy = std::cos(in.q[5]), sy = std::sin(in.q[5]);
  const double fx = lam * lean_force_[0], fy = lam * lean_force_[1];
  const double fbx = cy * fx + sy * fy, fby = -sy * fx + cy * fy;
  const double lim = safety_.tilt_max;
  held.q_t[4] = std::min(lim, std::max(-lim, fbx / mg));
  held.q_t[3] = std::min(lim, std::max(-lim, -fby / mg));
  return held;
}

Vec6 Controller::supervised_weights() const noexcept {
  Vec6 w = am_.settings().controller.Q_q;
  if (mode_ == FlightMode::Hold) {
    w[2] *= safety_.hold_weight_level;  // altitude
    w[3] *= safety_.hold_weight_level;  // roll
    w[4] *= safety_.hold_weight_level;  // pitch
  }
  return w;
}

void Controller::supervise(const ControlInput& in, const ControlInfo& info, const Vec6& tau, const Vec6& d_hat) noexcept {
  // The horizontal force to lean into, low-passed (time constant kLeanTau): in Track the
  // commanded tau_xy; in Hold the force the hold pose demands, m (K_p (p_hold - p) - K_d p_dot)_xy
  // - d^_xy (the inner loop's law on the hold error). Not tau_xy there: the QP limits tau to what
  // the rotors give at the current attitude, so a lean sized by it grows only as fast as the lean
  // itself adds authority (under a 7 N step, ~0.08 rad per filter time constant) and the vehicle
  // was pushed 6.4 m first.
  constexpr double kLeanTau = 0.2;  // [s] (chosen: well below the DOB's eps, above the attitude loop's)
  Vec2 f = tau.head<2>();
  if (mode_ == FlightMode::Hold) {
    const auto& c = am_.settings().controller;
    for (int k = 0; k < 2; ++k)
      f[k] = dyn_.M(k, k) * (c.Kp[k] * (hold_q_[k] - in.q[k]) - c.Kd[k] * in.q_dot[k]) - d_hat[k];
  }
  lean_force_ += (dt_ / (kLeanTau + dt_)) * (f - lean_force_);
  if (!safety_.supervisor_enabled || mode_ == FlightMode::Hold) return;
  saturated_s_ = info.thrust_limits_active > 0 ? saturated_s_ + dt_ : 0.0;
  HoldReason why = HoldReason::None;
  if (std::max(std::fabs(in.q[3]), std::fabs(in.q[4])) > safety_.loc_tilt) why = HoldReason::Tilt;
  else if ((q_d_.head<3>() - in.q.head<3>()).norm() > safety_.loc_tracking_error) why = HoldReason::TrackingError;
  else if (saturated_s_ >= safety_.loc_saturation_time) why = HoldReason::ThrustSaturation;
  else if ((in.q_t.head<3>() - in.q.head<3>()).norm() > safety_.loc_target_error) why = HoldReason::Blocked;
  if (why == HoldReason::None) return;
  mode_ = FlightMode::Hold;
  hold_reason_ = why;
  // Stop where it is: hold the measured position and heading, level; the internal reference
  // restarts at the state (a q_d that ran ahead would keep pulling the vehicle along the path).
  hold_q_ << in.q.head<3>(), 0.0, 0.0, in.q[5];
  hold_theta_ = theta_d_;
  q_d_ = in.q;
}

}  // namespace sqam
