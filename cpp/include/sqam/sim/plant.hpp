#pragma once
/// \file plant.hpp
/// The simulation library (sqam::sim, target sqam_sim): a plant more faithful than the
/// controller's model. The closed loops around it are in sim/closed_loop.hpp. Flight code
/// (the sqam target) never includes this folder.
///
/// Plant (`plant.substeps` classical RK4 steps per control period for the rigid body, the arm
/// and the servos; the linear rotor lag, with the command held, integrated exactly; accuracy
/// against a 16-substep reference in docs/model.md):
/// - 6-DOF rigid body of the multirotor base: position p, world velocity v, attitude as a unit
///   quaternion (renormalized after each RK4 step), body rate omega; base mass
///   m_true - m_arm and inertia J_true, m_true = m (1 + mass_error), J_true = J (1 + inertia_error).
/// - The arm as three point masses (link midpoints and end-effector) moved by the servos. Their
///   motion acts on the base exactly (massless links): the base and the point masses obey
///     [m_tot I, -S; S, J_b - sum m_k [s_k]x^2] [a; alpha] = [F_b + R^T f_ext - sum m_k w_k - m_b g_b;
///                                                          tau_b - omega x J_b omega - sum m_k s_k x w_k]
///   with S = sum m_k [s_k]x, w_k = omega x (omega x s_k) + 2 omega x s_dot_k + s_ddot_k + g_b,
///   a = R^T p_ddot, alpha = omega_dot, g_b = R^T g e3. This is the shifted centre of mass and the
///   reaction wrench of the moving links.
/// - Servos: theta_dot_cmd = clamp(servo_gain (clamp(theta_d, limits) - theta), +-joint_speed_max),
///   theta_ddot = (theta_dot_cmd - theta_dot) / servo_time_constant (rate limit and lag).
/// - Rotors: T_dot = (clamp(T_cmd, T_min, T_max) - T) / motor_time_constant (saturation + lag);
///   body wrench [F_b; tau_b] = Xi T.
/// - Disturbances (world frame, applied at the base centre): a constant wind force, and a fan
///   gust: f = gust_peak * w(t) * (1 + gust_turbulence * (sin(2 pi 0.7 t') + sin(2 pi 1.9 t' + 1)
///   + sin(2 pi 4.3 t' + 2)) / 3) * gust_direction, t' = t - gust_start, with w(t) a smooth
///   (cosine) ramp of length gust_rise up at gust_start and down at gust_start + gust_duration.
/// - Measurement: q = [p; Euler(R)] with yaw unwrapped against the previous sample,
///   q_dot = [v; Q^-1 omega], plus optional Gaussian noise (seeded, allocation-free).
/// - Faults (PlantConditions, all off by default), for fault-injection tests and sweeps:
///   * measurement delay: measure() is called once per control period dt = 1 / controller.rate_hz
///     (the closed loop of sim/closed_loop.hpp does) and returns the sample taken d = round(measurement_delay / dt) calls
///     earlier (a fixed ring buffer of kMaxMeasurementDelaySteps + 1 samples; before d samples
///     exist, the first one). Noise is drawn when the sample is taken.
///   * dropout (a lost link): while dropout_start <= t < dropout_start + dropout_duration the
///     delivered measurement stays frozen at the last sample delivered before the window.
///   * rotor fault: from the first RK4 substep starting at t >= rotor_fault_time, rotor
///     rotor_fault_index produces rotor_fault_efficiency times its healthy thrust: its thrust
///     state is scaled once at that instant and then lags towards efficiency * clamp(T_cmd).
///   * stuck servo: from the first substep starting at t >= servo_stuck_time, joint
///     servo_stuck_index stops dead (its rate is zeroed, the angle held whatever theta_d is).
///   Faults act at substep resolution (dt / substeps); reset() re-arms them.
///
/// All per-step functions are noexcept and allocation-free.

#include <sqam/am_model.hpp>
#include <sqam/dob.hpp>

#include <cstdint>
#include <random>

namespace sqam::sim {

/// Properties of the simulated robot that the controller's model does not have: the robot
/// file's `plant:` section (config/am.yaml; sqam_tools.config.plant_settings).
struct PlantSettings {
  int substeps = 2;                   ///< RK4 steps per control period [-]
  double motor_time_constant = 0.03;  ///< first-order rotor thrust lag [s]
  double servo_gain = 20.0;           ///< servo position loop gain [1/s]
  double servo_time_constant = 0.02;  ///< servo velocity lag [s]
};
#define SQAM_PLANT_FIELDS(X) X(substeps) X(motor_time_constant) X(servo_gain) X(servo_time_constant)

/// Check every field's range; the failure names "plant.field".
ValidationError validate(const PlantSettings& s) noexcept;

/// The conditions the plant flies in: model mismatch, disturbances, noise and faults (the
/// Python scene, sqam_tools.scenario.Scenario, is something else: obstacles, start, target).
struct PlantConditions {
  double mass_error = 0.0;          ///< relative: m_true = m (1 + mass_error) [-]
  Vec3 inertia_error = Vec3::Zero();  ///< relative, per axis: J_true = J (1 + e) [-]
  Vec3 wind_force = Vec3::Zero();   ///< constant force in F_W [N]
  Vec3 gust_direction = Vec3::UnitX();  ///< fan axis in F_W (normalized at init) [-]
  double gust_peak = 0.0;           ///< mean force of the fan's jet [N]
  double gust_start = 0.0;          ///< [s]
  double gust_duration = 0.0;       ///< time between the start of the ramp up and of the ramp down [s]
  double gust_rise = 0.5;           ///< ramp time [s]
  double gust_turbulence = 0.3;     ///< relative fluctuation amplitude [-]
  double noise_position = 0.0;      ///< std of position noise [m]
  double noise_attitude = 0.0;      ///< std of Euler-angle noise [rad]
  double noise_velocity = 0.0;      ///< std of velocity noise [m/s]
  double noise_rate = 0.0;          ///< std of Euler-rate noise [rad/s]
  std::uint64_t seed = 1;           ///< noise seed
  bool arm_dynamics = true;         ///< false: arm masses lumped at the base centre, no reaction
  bool gravity = true;              ///< false: no gravity (conservation tests)
  bool motors = true;               ///< false: zero rotor wrench (conservation tests)
  // Faults (file comment). Times in s from reset(); indices -1 = no fault.
  double measurement_delay = 0.0;   ///< measurement latency, rounded to whole control periods [s]
  double dropout_start = 0.0;       ///< start of the measurement dropout [s]
  double dropout_duration = 0.0;    ///< length of the dropout (0 = none) [s]
  int rotor_fault_index = -1;       ///< rotor losing thrust: -1 none, 0..5
  double rotor_fault_time = 0.0;    ///< when the rotor fault occurs [s]
  double rotor_fault_efficiency = 0.0;  ///< thrust scale of the faulty rotor from then on, in [0, 1] [-]
  int servo_stuck_index = -1;       ///< joint whose servo sticks: -1 none, 0..2
  double servo_stuck_time = 0.0;    ///< when the servo sticks [s]
};
/// Capacity of the measurement delay line [control periods] (255 ms at the 1 kHz default rate).
constexpr int kMaxMeasurementDelaySteps = 255;
#define SQAM_PLANT_CONDITIONS_FIELDS(X)                                                                     \
  X(mass_error) X(inertia_error) X(wind_force) X(gust_direction) X(gust_peak) X(gust_start) X(gust_duration) \
  X(gust_rise) X(gust_turbulence) X(noise_position) X(noise_attitude) X(noise_velocity) X(noise_rate) X(seed) \
  X(arm_dynamics) X(gravity) X(motors) X(measurement_delay) X(dropout_start) X(dropout_duration)      \
  X(rotor_fault_index) X(rotor_fault_time) X(rotor_fault_efficiency) X(servo_stuck_index) X(servo_stuck_time)

/// Full plant state.
struct PlantState {
  Vec3 p = Vec3::Zero();          ///< base position in F_W [m]
  Vec3 v = Vec3::Zero();          ///< base velocity in F_W [m/s]
  Eigen::Vector4d quat{1, 0, 0, 0};  ///< attitude (w, x, y, z), body -> world
  Vec3 omega = Vec3::Zero();      ///< body rate in F_b [rad/s]
  Vec3 theta = Vec3::Zero();      ///< joint angles [rad]
  Vec3 theta_dot = Vec3::Zero();  ///< joint rates [rad/s]
  Vec6 thrust = Vec6::Zero();     ///< actual rotor thrusts [N]
};
/// Offsets of PlantState's fields in the state vector PlantVector (pack / unpack).
struct PlantIndex {
  static constexpr int p = 0;           ///< 3: position
  static constexpr int v = 3;           ///< 3: velocity
  static constexpr int quat = 6;        ///< 4: quaternion (w, x, y, z)
  static constexpr int omega = 10;      ///< 3: body rate
  static constexpr int theta = 13;      ///< 3: joint angles
  static constexpr int theta_dot = 16;  ///< 3: joint rates
  static constexpr int thrust = 19;     ///< 6: rotor thrusts
  static constexpr int size = 25;
};
using PlantVector = Eigen::Matrix<double, PlantIndex::size, 1>;
PlantVector pack(const PlantState& s) noexcept;
PlantState unpack(const PlantVector& x) noexcept;

class Plant {
 public:
  ValidationError init(const AerialManipulator& model, const PlantSettings& settings,
                       const PlantConditions& conditions) noexcept;
  const PlantSettings& settings() const noexcept { return ps_; }
  /// Set the state (quaternion renormalized) and the time to 0.
  void reset(const PlantState& state) noexcept;
  /// reset() at rest at q0 = [p; ZYX Euler phi] with the arm at theta0 and the rotors at
  /// hover_thrust(phi) clamped to [thrust_min, thrust_max]; returns the unclamped hover thrusts
  /// (model.plant_at_rest is the Python side's set-up of the same start).
  Vec6 reset_at_rest(const Vec6& q0, const Vec3& theta0 = Vec3::Zero()) noexcept;
  const PlantState& state() const noexcept { return x_; }
  double time() const noexcept { return t_; }
  /// Right-hand side dx/dt for commands held over the step (T_cmd, theta_d) at time t.
  PlantVector derivative(const PlantVector& x, const Vec6& T_cmd, const Vec3& theta_d, double t) const noexcept;
  /// Advance by dt with `substeps` steps (commands held): classical RK4 of the rigid body, arm
  /// and servos, the linear rotor lag integrated exactly (file comment).
  void step(const Vec6& T_cmd, const Vec3& theta_d, double dt, int substeps) noexcept;
  /// The same with classical RK4 of all 25 states on derivative() (the scheme before issue 3's
  /// speed work; the reference of the accuracy tests).
  void step_rk4(const Vec6& T_cmd, const Vec3& theta_d, double dt, int substeps) noexcept;
  /// Measured q and q_dot (noise per the conditions; yaw unwrapped), delayed and held per the
  /// conditions' delay and dropout (call once per control period).
  void measure(Vec6& q, Vec6& q_dot) noexcept;
  /// Delay of the measurement in control periods (round(measurement_delay * rate_hz)).
  int measurement_delay_steps() const noexcept { return delay_steps_; }
  /// Whether the rotor fault / the stuck servo have occurred (since reset()).
  bool rotor_fault_active() const noexcept { return rotor_fault_on_; }
  bool servo_stuck_active() const noexcept { return servo_stuck_on_; }
  /// The noise-free, undelayed q and q_dot of the current state at the last measure() call
  /// (same yaw branch as the sample taken then): what the closed loops log as the true state.
  const Vec6& last_true_q() const noexcept { return q_true_; }
  const Vec6& last_true_q_dot() const noexcept { return q_dot_true_; }
  /// External force on the base at time t (wind + gust) [N].
  Vec3 disturbance(double t) const noexcept;
  /// Energy (kinetic + gravity potential if enabled) [J], linear [N s] and angular momentum
  /// about the world origin [N m s], all bodies included.
  double energy(const PlantState& s) const noexcept;
  Vec3 linear_momentum(const PlantState& s) const noexcept;
  Vec3 angular_momentum(const PlantState& s) const noexcept;
  /// Thrusts that hold the true plant at rest at attitude phi with the arm at the current
  /// state's theta (true mass, arm weight torque; not clipped to the thrust limits).
  Vec6 hover_thrust(const Vec3& phi) const noexcept;
  double base_mass() const noexcept { return m_b_; }
  const Mat3& base_inertia() const noexcept { return J_b_; }

 private:
  /// sin and cos of the three joint angles.
  struct JointTrig {
    double s[3], c[3];
  };
  PlantVector derivative_with_force(const PlantVector& x, const Vec6& T_cmd, const Vec3& theta_d,
                                    const Vec3& f_ext, bool rotor_fault, bool servo_stuck) const noexcept;
  /// Thrust commands clamped to the thrust limits (rotor fault applied) and theta_d clamped to
  /// the joint limits: constant over a step.
  void limited_commands(const Vec6& T_cmd, const Vec3& theta_d, bool rotor_fault, Vec6& Tc, Vec3& target) const noexcept;
  static void joint_trig(const Vec3& theta, JointTrig& tr) noexcept;
  /// The trig of theta from that of theta0 (angle addition, Taylor series of the increments
  /// when all are at most 1/128 rad, else evaluated directly).
  static void joint_trig_shifted(const JointTrig& base, const Vec3& theta0, const Vec3& theta, JointTrig& tr) noexcept;
  /// The right-hand side of all but the rotor states (their rows are zero) for the body wrench
  /// [F_b; tau_b] of the rotors, theta_d already clamped to the joint limits (target) and the
  /// joint trig of x's theta (derivative_with_force and step() share it).
  PlantVector rhs(const PlantVector& x, const Vec6& wrench, const Vec3& target, const Vec3& f_ext, bool servo_stuck,
                  const JointTrig& trig) const noexcept;
  /// The gust's ramp envelope w(t) in [0, 1] (file comment).
  double gust_envelope(double t) const noexcept;
  /// Switch the rotor / servo faults on at the start of a substep at time t (once).
  void apply_faults(PlantVector& x, double t, double tol) noexcept;
  void arm_masses(const Vec3& theta, const Vec3& theta_dot, const Vec3& theta_ddot, Vec3 s[3], Vec3 sd[3],
                  Vec3 sdd[3]) const noexcept;
  AerialManipulator model_;
  PlantConditions sc_;
  double m_b_ = 1.0, m_k_[3] = {0, 0, 0};
  double m_arm_ = 0.0, m_tot_ = 1.0;      // arm and whole-plant mass [kg]
  double mu_m_ = 0.0, nu_m_ = 0.0;        // sum mu_k m_k, sum nu_k m_k of Plant::rhs [kg]
  PlantSettings ps_;
  double inv_servo_tc_ = 0.0, inv_motor_tc_ = 0.0;  // reciprocal lag time constants [1/s]
  double lag_h_ = -1.0, lag_half_ = 1.0, lag_full_ = 1.0;  // substep h, e^(-h / 2 tau), e^(-h / tau) of the rotor lag
  double gust_rot_s_[3] = {0, 0, 0}, gust_rot_c_[3] = {1, 1, 1};  // sin, cos of 2 pi f_i h / 2 (gust turbulence)
  Mat3 J_b_ = Mat3::Identity();
  PlantState x_;
  double t_ = 0.0;
  double last_yaw_ = 0.0;
  Vec6 q_true_ = Vec6::Zero(), q_dot_true_ = Vec6::Zero();
  bool have_yaw_ = false;
  // Faults: delay line of measured samples [q; q_dot], the last delivered one, switches.
  int delay_steps_ = 0;
  int ring_head_ = -1, ring_count_ = 0;
  Eigen::Matrix<double, 12, kMaxMeasurementDelaySteps + 1> ring_;
  Eigen::Matrix<double, 12, 1> delivered_ = Eigen::Matrix<double, 12, 1>::Zero();
  bool have_delivered_ = false;
  bool rotor_fault_on_ = false, servo_stuck_on_ = false;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
};

}  // namespace sqam::sim
