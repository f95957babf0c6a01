#pragma once
/// \file am_model.hpp
/// The aerial manipulator's settings and its rigid-body model (paper eq. 1-2, MATH.md 1 and 3):
/// R(phi), Q(phi), Q_dot, M(phi), C(phi, phi_dot), G, the allocation Xi and B(phi), and the
/// structured solve T = B^-1(phi) tau = Xi^-1 blkdiag(R^T, Q^-T) tau.
///
/// Conventions: world z up, gravity along -z; q = [p; phi] with phi = (roll, pitch, yaw) ZYX
/// Euler angles, R = Rz(yaw) Ry(pitch) Rx(roll); omega_body = Q(phi) phi_dot.
/// Gimbal lock: |cos(pitch)| < VehicleSettings::gimbal_cos_min is reported as
/// Error::GimbalLock by every function that needs Q^-1; nothing divides by ~0.
///
/// Settings are plain structs with defaults (the values of config/am.yaml). Every field list is
/// spelled once in an SQAM_*_FIELDS X-macro; the bindings and the Python loader's coverage test
/// are driven by it. Angles are radians here (the YAML's *_deg keys are converted by the loader).
///
/// After init(), every member function is noexcept and allocation-free.

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products

#include <sqam/status.hpp>
#include <sqam/superquadric.hpp>

#include <array>

namespace sqam {

using Vec5 = Eigen::Matrix<double, 5, 1>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

constexpr int kNumRotors = 6;
constexpr int kNumJoints = 3;
constexpr int kNumRobotSQs = 8;  ///< six propeller discs (0..5), link 1 (6), link 2 (7)
constexpr double kPi = 3.14159265358979323846;

/// The multirotor (MATH.md 3).
struct VehicleSettings {
  double mass = 3.5;                          ///< m, total mass used by the model [kg]
  Vec3 inertia{0.06, 0.06, 0.11};             ///< diag(J) about body axes, arm excluded [kg m^2]
  double gravity = 9.81;                      ///< g [m/s^2]
  double arm_length = 0.278;                  ///< L, rotor distance from the centre [m]
  double tilt = 15.0 * kPi / 180.0;           ///< alpha_p, rotor tilt [rad]
  double drag_coefficient = 0.016;            ///< k_f, drag torque per thrust [m]
  Vec6 rotor_azimuth = (Vec6() << 330, 30, 90, 150, 210, 270).finished() * (kPi / 180.0);  ///< psi_i [rad]
  Vec6 rotor_spin = (Vec6() << -1, 1, -1, 1, -1, 1).finished();  ///< sigma_i in {-1, +1} [-]
  double thrust_min = 1.0;                    ///< T_min per rotor [N]
  double thrust_max = 15.0;                   ///< T_max per rotor [N]
  double gimbal_cos_min = 1e-3;               ///< |cos pitch| below this is gimbal lock [-]
};
#define SQAM_VEHICLE_FIELDS(X)                                                                      \
  X(mass) X(inertia) X(gravity) X(arm_length) X(tilt) X(drag_coefficient) X(rotor_azimuth) X(rotor_spin) \
  X(thrust_min) X(thrust_max) X(gimbal_cos_min)

/// Six propeller discs as flat 3D SQs, centred at L[cos psi_i, sin psi_i, 0] + [0, 0, height]
/// with the disc's z axis along the rotor's tilted thrust axis n_i.
struct PropellerSettings {
  Vec3 semi_axes{0.1143, 0.1143, 0.01};  ///< SQ semi-axes [m]
  Vec2 eps{0.1, 1.0};                    ///< (eps1, eps2) [-]
  double height = 0.03;                  ///< disc centre above the body x-y plane [m]
};
#define SQAM_PROPELLER_FIELDS(X) X(semi_axes) X(eps) X(height)

/// The 3-DOF arm. Joint 1 about body z at the mount, joint 2 about the rotated y axis at the
/// same point, link 1 along the rotated x axis, joint 3 about link 1's z axis at its end,
/// link 2 along its x axis, end-effector at link 2's tip; theta = 0 is the arm along body x.
struct ArmSettings {
  Vec3 mount{0.0, 0.0, -0.12};          ///< r_m, joint-1/2 centre in the body frame [m]
  Vec2 link_lengths{0.35, 0.30};        ///< l1, l2 [m]
  Vec2 link_half_widths{0.02, 0.015};   ///< SQ semi-axes a2 = a3 of link 1, 2 [m]
  Vec2 link_eps{0.2, 0.2};              ///< (eps1, eps2) of both link SQs [-]
  Vec2 link_masses{0.10, 0.06};         ///< point masses at the link midpoints [kg]
  double eef_mass = 0.05;               ///< point mass at the end-effector [kg]
  Vec3 joint_min{-150.0 * kPi / 180.0, -90.0 * kPi / 180.0, -150.0 * kPi / 180.0};  ///< [rad]
  Vec3 joint_max{150.0 * kPi / 180.0, 90.0 * kPi / 180.0, 150.0 * kPi / 180.0};     ///< [rad]
  Vec3 joint_speed_max{4.0, 4.0, 4.0};  ///< servo rate limit [rad/s]
};
#define SQAM_ARM_FIELDS(X)                                                                 \
  X(mount) X(link_lengths) X(link_half_widths) X(link_eps) X(link_masses) X(eef_mass) X(joint_min) \
  X(joint_max) X(joint_speed_max)

/// Inner-loop gains (eq. 15) and the outer-loop QP gains (eq. 22), Table 2.
struct ControllerSettings {
  double rate_hz = 1000.0;                                        ///< fixed control rate [Hz]
  Vec6 Kp = (Vec6() << 6, 6, 8, 80, 80, 35).finished();           ///< diag K_p [1/s^2]
  Vec6 Kd = (Vec6() << 5, 5, 6, 35, 35, 20).finished();           ///< diag K_d [1/s]
  Vec6 dob_a0 = Vec6::Constant(1.0);                              ///< Q-filter a_0 [-]
  Vec6 dob_a1 = Vec6::Constant(2.0);                              ///< Q-filter a_1 [-]
  Vec6 dob_eps = Vec6::Constant(0.95);                            ///< Q-filter eps_dob [s]
  double alpha_co = 5.0;                                          ///< HOCBF gain [1/s]
  double sigma_co = 1.0;                                          ///< HOCBF margin [-]
  Vec6 Q_q = (Vec6() << 1, 1, 1, 3, 3, 3).finished();             ///< diag Q_q [-]
  Vec3 Q_theta_ddot = Vec3::Constant(4.0);                        ///< diag Q_theta_ddot [-]
  Vec6 Gamma_q = Vec6::Constant(4.0);                             ///< diag Gamma_q [1/s]
  Vec3 Gamma_theta = Vec3::Constant(5.0);                         ///< diag Gamma_theta [1/s]
  /// Enforce the paper's a0/a1^2 > 1/2 (eq. 15 text) as an error. Off by default because the
  /// paper's own Table 2 (a0 = 1, a1 = 2) gives 1/4; a0, a1 > 0 and 0 < eps < 1 are always enforced.
  bool dob_strict_conditions = false;
};
#define SQAM_CONTROLLER_FIELDS(X)                                                                 \
  X(rate_hz) X(Kp) X(Kd) X(dob_a0) X(dob_a1) X(dob_eps) X(alpha_co) X(sigma_co) X(Q_q) X(Q_theta_ddot) \
  X(Gamma_q) X(Gamma_theta) X(dob_strict_conditions)

/// Planner parameters (MATH.md 7-8, Table 2).
struct PlannerSettings {
  double alpha = 20.0;               ///< proxy flow gain [-]
  double T_d = 30.0;                 ///< motion duration [s]
  double d0 = 1e-3;                  ///< stiffness transition scale [m]
  double k_min = 1e-7;               ///< [N/m]
  double k_max = 1e3;                ///< [N/m]
  Vec3 K_tgt{1600.0, 1600.0, 800.0}; ///< diag K_tgt [N/m, N/m, N m/rad]
  double hover_height = 1.0;         ///< h_t of eq. 11 [m]
};
#define SQAM_PLANNER_FIELDS(X) X(alpha) X(T_d) X(d0) X(k_min) X(k_max) X(K_tgt) X(hover_height)

/// What the flight model needs of config/am.yaml (its `plant:` section, the simulated robot's
/// motor and servo dynamics, is sim::PlantSettings: the flight code never reads it).
struct AMSettings {
  VehicleSettings vehicle;
  PropellerSettings propellers;
  ArmSettings arm;
  ControllerSettings controller;
  PlannerSettings planner;
};

/// Check every field's documented range; the first failure names "section.field" and index.
ValidationError validate(const AMSettings& s) noexcept;

// ------------------------------------------------------------------ rotations (MATH.md 1)
/// R = Rz(yaw) Ry(pitch) Rx(roll).
Mat3 rotation_zyx(const Vec3& phi) noexcept;
/// Q(phi): omega_body = Q phi_dot.
Mat3 euler_rate_matrix(const Vec3& phi) noexcept;
/// dQ/dt for the Euler rates phi_dot.
Mat3 euler_rate_matrix_dot(const Vec3& phi, const Vec3& phi_dot) noexcept;
/// Analytic Q^-1; Error::GimbalLock when |cos pitch| < cos_min (out untouched).
Error euler_rate_matrix_inverse(const Vec3& phi, double cos_min, Mat3& out) noexcept;
/// The sines and cosines of phi = (roll, pitch, yaw), for callers that need several of the
/// matrices above at one attitude (each phi overload re-evaluates them; results are identical).
struct EulerTrig {
  double cr, sr, cp, sp, cy, sy;
  explicit EulerTrig(const Vec3& phi) noexcept;
};
Mat3 rotation_zyx(const EulerTrig& t) noexcept;
Mat3 euler_rate_matrix(const EulerTrig& t) noexcept;
Mat3 euler_rate_matrix_dot(const EulerTrig& t, const Vec3& phi_dot) noexcept;
/// Error::NonFiniteInput when the trig is not finite, Error::GimbalLock as above.
Error euler_rate_matrix_inverse(const EulerTrig& t, double cos_min, Mat3& out) noexcept;
/// ZYX Euler angles of a rotation matrix (pitch in [-pi/2, pi/2]).
Vec3 euler_zyx(const Mat3& R) noexcept;
/// Rotation of a unit quaternion (w, x, y, z), normalized first.
Mat3 rotation_from_quaternion(const Eigen::Vector4d& q) noexcept;
/// The model's attitude coordinates of a rotation R (body -> world) and a body rate omega (F_b):
/// phi = euler_zyx(R), its yaw unwrapped to the branch nearest *prev_yaw (when not nullptr), and the
/// Euler rates phi_dot = Q^-1 omega (Q^-1 from R's last row, no trigonometry; zero within 1e-9 of
/// gimbal lock, where they are undefined: callers that need them check the pitch first). The plant's
/// measurement and the firmware interface (flight_interface.hpp) both use it.
void euler_state(const Mat3& R, const Vec3& omega, const double* prev_yaw, Vec3& phi, Vec3& phi_dot) noexcept;
/// [v]x, the cross-product matrix.
inline Mat3 skew(const Vec3& v) noexcept {
  Mat3 S;
  S << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return S;
}

/// Everything the model gives at one state (q, q_dot), computed once per control step by
/// AerialManipulator::dynamics_terms and consumed by the controller's thrust rows (eq. 18), the
/// DOB (eq. 15) and the kinematics (kinematics_state): nobody re-derives M, C + G or B^-1.
struct DynamicsTerms {
  Mat3 R = Mat3::Identity();     ///< R(phi), F_b -> F_W
  Mat3 Q = Mat3::Identity();     ///< Q(phi): omega_body = Q phi_dot
  Mat3 Qinv = Mat3::Identity();  ///< Q^-1(phi)
  Vec3 w = Vec3::Zero();         ///< body rate Q phi_dot [rad/s]
  Vec3 wd = Vec3::Zero();        ///< Q_dot(phi, phi_dot) phi_dot [rad/s^2]
  Mat6 M = Mat6::Identity();     ///< M^(phi) = blkdiag(m I3, Q^T J Q) (eq. 2)
  Vec6 CG = Vec6::Zero();        ///< C^(phi, phi_dot) + G^ (eq. 2) [N; N m]
  Mat6 Binv = Mat6::Identity();  ///< B^-1(phi) = Xi^-1 blkdiag(R^T, Q^-T) (eq. 1): T = B^-1 tau
};

/// The model of eq. 1-2 plus the robot's geometry (rotor frames, robot SQs).
class AerialManipulator {
 public:
  /// Validate the settings and precompute Xi, Xi^-1, rotor frames and the robot SQs.
  ValidationError init(const AMSettings& settings) noexcept;

  const AMSettings& settings() const noexcept { return s_; }
  double mass() const noexcept { return s_.vehicle.mass; }
  const Mat3& inertia() const noexcept { return J_; }
  const Mat3& inertia_inverse() const noexcept { return J_inv_; }
  const Mat6& Xi() const noexcept { return Xi_; }
  const Mat6& Xi_inv() const noexcept { return Xi_inv_; }
  /// Rotor i's centre in the body frame, L [cos psi_i, sin psi_i, 0] [m].
  const Vec3& rotor_position(int i) const noexcept { return rotor_r_[i]; }
  /// Rotor i's unit thrust axis n_i in the body frame.
  const Vec3& rotor_axis(int i) const noexcept { return rotor_n_[i]; }
  /// Pose of propeller disc i in the body frame (z axis = n_i, x axis along the rotor arm).
  const Pose3& propeller_pose_body(int i) const noexcept { return prop_body_[i]; }
  /// Robot SQ i (0..5 propellers, 6 link 1, 7 link 2) in its own frame.
  const Superquadric3& robot_sq(int i) const noexcept { return sq3_[i]; }
  /// Top-view 2D SQ of robot SQ i (MATH.md 7).
  const Superquadric2& planar_sq(int i) const noexcept { return sq2_[i]; }

  /// M(phi) = blkdiag(m I3, Q^T J Q) (eq. 2).
  Mat6 mass_matrix(const Vec3& phi) const noexcept;
  /// C(phi, phi_dot) = [0; Q^T (J Q_dot phi_dot + (Q phi_dot) x J Q phi_dot)] (eq. 2).
  Vec6 coriolis(const Vec3& phi, const Vec3& phi_dot) const noexcept;
  /// G = [m g e3; 0] (left-hand side of eq. 1).
  Vec6 gravity() const noexcept;
  /// B(phi) = blkdiag(R, Q^T) Xi (eq. 1).
  Mat6 allocation(const Vec3& phi) const noexcept;
  /// T = B^-1 tau = Xi^-1 [R^T tau_p; Q^-T tau_phi]. GimbalLock / NonFiniteInput leave T untouched.
  Error thrusts(const Vec3& phi, const Vec6& tau, Vec6& T) const noexcept;
  /// out = M^-1(phi) tau = [tau_p / m; Q^-1 J^-1 Q^-T tau_phi].
  Error solve_mass(const Vec3& phi, const Vec6& tau, Vec6& out) const noexcept;

  /// The per-step terms at (q, q_dot): one evaluation of the attitude trigonometry. The same
  /// products as mass_matrix, coriolis + gravity and allocation (bit for bit).
  /// NonFiniteInput / GimbalLock leave `out` partly written.
  Error dynamics_terms(const Vec6& q, const Vec6& q_dot, DynamicsTerms& out) const noexcept;
  /// thrusts() and solve_mass() at precomputed terms (the same operations, same result bit for
  /// bit): T = Xi^-1 [R^T tau_p; Q^-T tau_phi], out = [tau_p / m; Q^-1 J^-1 Q^-T tau_phi].
  void thrusts(const DynamicsTerms& t, const Vec6& tau, Vec6& T) const noexcept;
  void solve_mass(const DynamicsTerms& t, const Vec6& tau, Vec6& out) const noexcept;

 private:
  AMSettings s_;
  Mat3 J_ = Mat3::Identity(), J_inv_ = Mat3::Identity();
  Mat6 Xi_ = Mat6::Identity(), Xi_inv_ = Mat6::Identity();
  std::array<Vec3, kNumRotors> rotor_r_{}, rotor_n_{};
  std::array<Pose3, kNumRotors> prop_body_{};
  std::array<Superquadric3, kNumRobotSQs> sq3_{};
  std::array<Superquadric2, kNumRobotSQs> sq2_{};
};

}  // namespace sqam
