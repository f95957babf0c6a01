#pragma once
/// \file flight_interface.hpp
/// The firmware-facing front end of Controller, in the conventions of flight stacks.
///
/// Controller::step takes ZYX Euler angles and Euler rates in the model's z-up frames and returns
/// thrusts in newtons. Autopilots speak otherwise: attitude as a unit quaternion and body rates,
/// either FRD body / NED world (PX4) or FLU body / ENU world (ROS REP 103, the model's own frames);
/// every input carries a timestamp; the mixer wants normalized motor commands. FlightInterface
/// converts, checks the timing, chooses a safe command when it cannot run the controller, and
/// latches repeated failures so that the host's failsafe takes over:
///
/// - Frames (FrameConvention): NED -> ENU swaps x and y and negates z (T = [e2, e1, -e3], its own
///   inverse); FRD -> FLU negates y and z (D = diag(1, -1, -1)). p = T p_ned, v = T v_ned,
///   R = T R_ned_frd D, omega = D omega_frd (body rates, and the setpoint's angular acceleration).
/// - Attitude: R -> phi = ZYX Euler angles, yaw unwrapped against the previous sample, phi_dot =
///   Q^-1 omega (euler_state, am_model.hpp: the plant's measurement uses the same function, so the two
///   interfaces agree to rounding). The setpoint's attitude likewise (its yaw on the branch nearest the
///   measured yaw), its rates phi_dot_t = Q^-1 omega_t and accelerations Q^-1 (omega_dot_t - Q_dot phi_dot_t).
/// - Timing: the state's timestamp must be within max_state_age_us of the step's `now_us` (not
///   newer than it), and the interval since the previous state within dt_tolerance of the
///   controller's period (the DOB, eq. 15, and the reference integration assume the fixed period:
///   a sample outside is rejected, never integrated with the wrong dt; an on-time sample whose
///   content is rejected still advances the cadence, the controller skipping that period). A setpoint older than
///   max_setpoint_age_us puts the controller in Hold (request_hold: the pose where it stopped, the
///   barrier kept) until a fresh one arrives; its content is not read while stale. Skipped periods
///   are not replayed into the DOB: its filters resume from the last accepted state (negligible for
///   a few periods; after a long gap call reset()). A clock that goes back restarts the interval.
/// - Output: per-rotor thrusts [N] (the model's rotor order, docs/model.md) and the normalized
///   commands u in [0, 1] through the thrust curve T = T_full ((1 - f) u + f u^2) (PX4's
///   THR_MDL_FAC = f), and the arm's servo setpoints.
/// - Status -> action (docs/firmware.md has the table): every step returns a FlightStatus,
///   the CommandSource that produced the thrusts and a FlightAction for the host; failed steps
///   (anything but Ok / Degraded with the full QP) are counted, and failure_latch_steps consecutive
///   ones latch Failsafe (safe thrusts only) until reset().
///
/// step() is noexcept, allocation-free and bounded like Controller::step; init / set_settings /
/// set_obstacles / set_scene are setup calls that validate.
#include <sqam/controller.hpp>

#include <cstdint>

namespace sqam {

/// The frame changes between the conventions (file comment), each its own inverse: NED <-> ENU on
/// world vectors (x <-> y, z negated), FRD <-> FLU on body vectors (y, z negated), and a rotation
/// body -> world R -> T R D. Hosts converting their own data use these too (examples/firmware_loop.cpp).
inline Vec3 ned_enu(const Vec3& v) noexcept { return Vec3(v[1], v[0], -v[2]); }
inline Vec3 frd_flu(const Vec3& v) noexcept { return Vec3(v[0], -v[1], -v[2]); }
inline Mat3 ned_frd_enu_flu(const Mat3& R) noexcept {
  Mat3 out;
  out << R(1, 0), -R(1, 1), -R(1, 2),
         R(0, 0), -R(0, 1), -R(0, 2),
        -R(2, 0), R(2, 1), R(2, 2);
  return out;
}

/// Body and world frames of the interface's inputs.
enum class FrameConvention : std::uint8_t {
  FluEnu = 0,  ///< body x forward, y left, z up; world x east, y north, z up (the model's frames)
  FrdNed,      ///< body x forward, y right, z down; world x north, y east, z down (PX4)
};

struct FlightInterfaceSettings {
  FrameConvention frame = FrameConvention::FluEnu;
  std::uint64_t max_state_age_us = 20000;      ///< older state at step time: stale [us]
  std::uint64_t max_setpoint_age_us = 500000;  ///< older setpoint: Hold until a fresh one [us]
  double dt_tolerance = 0.25;                  ///< accepted |dt_state - dt| / dt, in (0, 1) [-]
  double quaternion_tolerance = 1e-3;          ///< accepted | |q| - 1 | [-]
  int failure_latch_steps = 50;                ///< consecutive failed steps that latch Failsafe, >= 1
  double thrust_full = 0.0;                    ///< thrust at u = 1 [N]; 0: vehicle.thrust_max
  double thrust_model_factor = 0.0;            ///< f in [0, 1]: T / T_full = (1 - f) u + f u^2 [-]
};
/// Ranges above; thrust_full (when set) >= vehicle.thrust_max of `model`.
ValidationError validate(const FlightInterfaceSettings& s, const AMSettings& model) noexcept;

/// Outcome of one FlightInterface::step.
enum class FlightStatus : std::uint8_t {
  Ok = 0,            ///< the full QP solved: tracking with the barrier
  Degraded,          ///< a command from the controller, but: barrier rows relaxed, the thrust-only
                     ///< fallback, or Hold (see ActuatorCommand::controller_status / source)
  StaleState,        ///< the state is older than max_state_age_us (or newer than now): safe command
  TimingError,       ///< the interval since the previous state is outside dt_tolerance: safe command
  InvalidInput,      ///< NaN, a non-unit quaternion, gimbal lock, a bad setpoint: safe command
  ControllerFailure, ///< the controller ran but could not solve (hover with the estimate or safe thrust)
  Failsafe,          ///< latched after failure_latch_steps failed steps: safe command until reset()
  NotInitialized,    ///< init() has not succeeded, or no reset() from a measured state yet: motors off (zero)
};
/// What the host should do with the command.
enum class FlightAction : std::uint8_t {
  Continue = 0,  ///< send the command
  Warn,          ///< send the command, log the degradation
  Failsafe,      ///< send the command this period and hand over to the host's failsafe (land, hold)
};
constexpr const char* to_string(FrameConvention f) noexcept { return f == FrameConvention::FluEnu ? "flu_enu" : "frd_ned"; }
constexpr const char* to_string(FlightStatus s) noexcept {
  switch (s) {
    case FlightStatus::Ok: return "ok";
    case FlightStatus::Degraded: return "degraded";
    case FlightStatus::StaleState: return "stale_state";
    case FlightStatus::TimingError: return "timing_error";
    case FlightStatus::InvalidInput: return "invalid_input";
    case FlightStatus::ControllerFailure: return "controller_failure";
    case FlightStatus::Failsafe: return "failsafe";
    case FlightStatus::NotInitialized: return "not_initialized";
  }
  return "unknown";
}
constexpr const char* to_string(FlightAction a) noexcept {
  return a == FlightAction::Continue ? "continue" : a == FlightAction::Warn ? "warn" : "failsafe";
}

/// Measured state, in the interface's frame convention.
struct VehicleState {
  std::uint64_t timestamp_us = 0;           ///< when it was sampled [us]
  Vec3 position = Vec3::Zero();             ///< base position, world [m]
  Vec3 velocity = Vec3::Zero();             ///< base velocity, world [m/s]
  Eigen::Vector4d attitude{1, 0, 0, 0};     ///< unit quaternion (w, x, y, z), body -> world
  Vec3 body_rates = Vec3::Zero();           ///< angular velocity in the body frame [rad/s]
  Vec3 joint_angles = Vec3::Zero();         ///< arm joints (the model's conventions) [rad]
  Vec3 joint_rates = Vec3::Zero();          ///< [rad/s]
};

/// Target of the whole body (eq. 11's q_t, theta_t with their rates), in the interface's convention.
struct WholeBodySetpoint {
  std::uint64_t timestamp_us = 0;           ///< when it was produced [us]
  Vec3 position = Vec3::Zero();             ///< [m]
  Vec3 velocity = Vec3::Zero();             ///< feed-forward [m/s] (zero: eq. 22 as printed)
  Vec3 acceleration = Vec3::Zero();         ///< feed-forward [m/s^2]
  Eigen::Vector4d attitude{1, 0, 0, 0};     ///< unit quaternion, body -> world (a fully actuated base)
  Vec3 angular_velocity = Vec3::Zero();     ///< body frame [rad/s]
  Vec3 angular_acceleration = Vec3::Zero(); ///< body frame [rad/s^2]
  Vec3 joint_angles = Vec3::Zero();         ///< [rad]
  Vec3 joint_rates = Vec3::Zero();          ///< [rad/s]
  Vec3 joint_accelerations = Vec3::Zero();  ///< [rad/s^2]
};

/// Per-status step counts since init() / reset() (indexed by FlightStatus).
struct FlightCounters {
  std::uint32_t steps = 0;
  std::uint32_t by_status[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  std::uint32_t consecutive_failures = 0;
};

/// One step's command.
struct ActuatorCommand {
  std::uint64_t timestamp_us = 0;           ///< the step's now_us
  Vec6 thrust = Vec6::Zero();               ///< per rotor [N], within [thrust_min, thrust_max]
  Vec6 normalized = Vec6::Zero();           ///< motor commands u in [0, 1] (thrust curve)
  Vec3 joint_angles = Vec3::Zero();         ///< servo position setpoints [rad]
  Vec3 joint_rates = Vec3::Zero();          ///< servo rate feed-forward [rad/s]
  FlightStatus status = FlightStatus::NotInitialized;
  FlightAction action = FlightAction::Failsafe;
  CommandSource source = CommandSource::SafeThrust;
  Status controller_status = Status::NotInitialized;  ///< Controller::step's status when it ran
  Error error = Error::None;                ///< the input error (InvalidInput) when known
  FlightMode mode = FlightMode::Track;      ///< the controller's supervisor mode
};

class FlightInterface {
 public:
  /// Validate and build the controller (Controller::init) and the interface.
  ValidationError init(const AMSettings& model, const SafetySettings& safety = {},
                       const FlightInterfaceSettings& settings = {}) noexcept;
  /// Obstacles in the interface's world frame (converted once here).
  ValidationError set_obstacles(const Obstacle* obstacles, int count) noexcept;
  /// A scene beyond kMaxObstacles SQs (Controller::set_scene, docs/controller.md "Scenes"), its
  /// poses in the interface's world frame. FluEnu: the controller reads scene.poses itself.
  /// FrdNed: the poses are converted once, here, into `model_poses` (caller-owned, scene.count
  /// entries, outliving the scene's use like the scene's arrays), which the controller reads;
  /// without it under FrdNed: InvalidDimension "model_poses". Nothing is copied into the interface.
  ValidationError set_scene(const ObstacleScene& scene, Pose3* model_poses = nullptr) noexcept;
  /// Replace the interface settings (validated; nothing changes on error).
  ValidationError set_settings(const FlightInterfaceSettings& settings) noexcept;
  /// Replace the safety settings (Controller::set_safety).
  ValidationError set_safety(const SafetySettings& safety) noexcept { return ctrl_.set_safety(safety); }
  /// Arm: start (again) from a measured state: the controller's references and DOB at that state,
  /// the counters and the Failsafe latch cleared. Required before step() (which returns
  /// NotInitialized with the motors off until then); the first step's sample comes one period
  /// after this one. InvalidInput for a bad state (nothing changes then).
  FlightStatus reset(const VehicleState& state) noexcept;

  /// One control period at time now_us (the host's clock, same as the timestamps). noexcept,
  /// allocation-free, bounded.
  FlightStatus step(const VehicleState& state, const WholeBodySetpoint& setpoint, std::uint64_t now_us,
                    ActuatorCommand& out) noexcept;

  /// Normalized command of a thrust through the thrust curve, clamped to [0, 1].
  double normalized_command(double thrust) const noexcept;
  /// Inverse: the thrust of a normalized command.
  double thrust_of_command(double u) const noexcept;

  const FlightInterfaceSettings& settings() const noexcept { return set_; }
  const FlightCounters& counters() const noexcept { return counters_; }
  bool latched() const noexcept { return latched_; }
  /// The wrapped controller (read-only: its settings change through the validating setters).
  const Controller& controller() const noexcept { return ctrl_; }
  /// The last step's full controller output (when it ran).
  const ControlOutput& last_output() const noexcept { return ctl_out_; }
  /// The last ControlInput handed to the controller (model frames, Euler coordinates).
  const ControlInput& last_input() const noexcept { return ctl_in_; }

 private:
  bool to_model(const VehicleState& s, Vec6& q, Vec6& q_dot, Vec3& theta, Vec3& theta_dot, Error& e) const noexcept;
  bool setpoint_to_model(const WholeBodySetpoint& sp, double yaw_near, ControlInput& in, Error& e) const noexcept;
  void world_vec(const Vec3& in, Vec3& out) const noexcept;
  void body_vec(const Vec3& in, Vec3& out) const noexcept;
  bool attitude(const Eigen::Vector4d& quat, Mat3& R, Error& e) const noexcept;
  void safe_command(std::uint64_t now_us, ActuatorCommand& out) const noexcept;
  FlightStatus finish(FlightStatus st, ActuatorCommand& out) noexcept;
  void normalize(ActuatorCommand& out) const noexcept;

  Controller ctrl_;
  FlightInterfaceSettings set_{};
  double thrust_full_ = 0.0;
  bool ready_ = false;
  bool latched_ = false;
  bool armed_ = false;            // reset() succeeded from a measured state
  bool have_state_ = false;       // a previous on-time sample (its timestamp)
  bool have_yaw_ = false;         // a previous valid attitude (the yaw unwrap's reference)
  std::uint64_t last_state_us_ = 0;
  double last_yaw_ = 0.0;
  Vec3 last_phi_ = Vec3::Zero();  // attitude of the last valid state (the safe command's)
  bool hold_by_setpoint_ = false; // Hold requested because the setpoint went stale
  FlightCounters counters_{};
  ControlInput ctl_in_{};
  ControlOutput ctl_out_{};
};

}  // namespace sqam
