#pragma once
/// \file kinematics.hpp
/// Whole-body kinematics of the aerial manipulator (MATH.md 1, 5, 7).
///
/// 3D: from q = [p; phi] and theta, the world poses of the eight robot SQs (propellers 0..5,
/// link 1, link 2), the end-effector, and for any point fixed to the body or to a link its
/// world position, 3x9 Jacobian w.r.t. xi = [p; phi; theta] (Euler-angle columns: d/dphi of
/// R(phi) s, not the angular-velocity Jacobian) and the acceleration bias J_dot xi_dot, so that
/// x_ddot = J xi_ddot + J_dot xi_dot (needed by the HOCBF rows, MATH.md 5).
///
/// Frames attached to the robot:
/// - Body: origin at the multirotor centre.
/// - Link1: origin at the mount r_m, R_1 = Rz(theta1) Ry(theta2) in the body frame; x along the link.
/// - Link2: origin at link 1's end r_m + R_1 [l1, 0, 0], R_2 = R_1 Rz(theta3); x along the link.
/// Link SQs are centred at [l_k/2, 0, 0] in their link frame; the end-effector is [l2, 0, 0] in Link2.
///
/// Planar (MATH.md 7): z_sys = [x, y, psi, theta1, theta3], theta2 = 0; SE(2) poses of the
/// eight 2D SQs and the end-effector [x, y, heading]; 2x5 Jacobian of an attached point.
///
/// All functions are noexcept and allocation-free.

#include <sqam/am_model.hpp>
#include <sqam/proximity.hpp>

namespace sqam {

using Mat39 = Eigen::Matrix<double, 3, 9>;
using Mat25 = Eigen::Matrix<double, 2, 5>;

enum class RobotFrame : std::uint8_t { Body = 0, Link1 = 1, Link2 = 2 };

/// World position of an attached point, its Jacobian and bias.
struct PointKinematics {
  Vec3 position = Vec3::Zero();  ///< x in F_W [m]
  Mat39 J = Mat39::Zero();       ///< dx/d[p; phi; theta]
  Vec3 Jdot_xidot = Vec3::Zero();  ///< J_dot [q_dot; theta_dot] [m/s^2]
};

/// Arm link frames in the body frame, with their angular velocities (body-frame components).
struct ArmFrames {
  Pose3 link[2];           ///< Link1, Link2 poses in F_b
  Vec3 axis[3];            ///< joint axes in F_b: z, Rz(theta1) y, R_1 z
};
ArmFrames arm_frames(const AerialManipulator& am, const Vec3& theta) noexcept;

/// World poses of the eight robot SQs (propellers 0..5, link 1, link 2).
void robot_sq_poses(const AerialManipulator& am, const Vec6& q, const Vec3& theta,
                    std::array<Pose3, kNumRobotSQs>& out) noexcept;
/// The robot's clearance at (q, theta): set_clearance (proximity.hpp) between the eight robot SQs and
/// the n obstacles (RobotClearance::a is the robot SQ, ::b the obstacle), exact where <= exact_below.
using RobotClearance = SetClearance;
RobotClearance robot_clearance(const AerialManipulator& am, const Vec6& q, const Vec3& theta,
                               const Superquadric3* obstacles, const Pose3* obstacle_poses, int n,
                               double exact_below) noexcept;
/// End-effector pose (Link2 orientation, at link 2's tip) in F_W.
Pose3 eef_pose(const AerialManipulator& am, const Vec6& q, const Vec3& theta) noexcept;

/// Position of an attached point in the body frame, its 3x3 Jacobian w.r.t. theta and the
/// bias ds_ddot at theta_ddot = 0. Used by point_kinematics and the plant's arm reaction model.
void arm_point(const AerialManipulator& am, RobotFrame frame, const Vec3& r_local, const Vec3& theta,
               const Vec3& theta_dot, Vec3& s, Mat3& Js, Vec3& bias) noexcept;

/// arm_point on precomputed arm frames (the same operations, so the same result bit for bit).
void arm_point(const ArmFrames& f, RobotFrame frame, const Vec3& r_local, const Vec3& theta_dot, Vec3& s, Mat3& Js,
               Vec3& bias) noexcept;

/// World position, 3x9 Jacobian and J_dot xi_dot of a point r_local fixed in `frame`.
/// Returns Error::NonFiniteInput (out untouched) for NaN/Inf input.
Error point_kinematics(const AerialManipulator& am, RobotFrame frame, const Vec3& r_local, const Vec6& q,
                       const Vec3& theta, const Vec6& q_dot, const Vec3& theta_dot, PointKinematics& out) noexcept;

/// The state-dependent part of point_kinematics (rotation, Euler-rate matrices, body rates and
/// the arm frames: all the trigonometry), evaluated once per state so that any number of
/// attached points cost only small matrix products (the controller attaches 12 per step).
struct KinematicsState {
  Vec3 p = Vec3::Zero();       ///< base position [m]
  Mat3 R = Mat3::Identity();   ///< R(phi)
  Mat3 Q = Mat3::Identity();   ///< omega = Q(phi) phi_dot
  Vec3 w = Vec3::Zero();       ///< body rate Q phi_dot [rad/s]
  Vec3 wd = Vec3::Zero();      ///< Q_dot(phi, phi_dot) phi_dot [rad/s^2]
  Vec3 theta_dot = Vec3::Zero();
  ArmFrames arm;
};
/// Fill `out` for (q, theta, q_dot, theta_dot). NonFiniteInput (out untouched) for NaN/Inf.
Error kinematics_state(const AerialManipulator& am, const Vec6& q, const Vec3& theta, const Vec6& q_dot,
                       const Vec3& theta_dot, KinematicsState& out) noexcept;
/// The same state from the step's DynamicsTerms (R, Q, omega, Q_dot phi_dot taken from it, not
/// re-derived; same result bit for bit). Inputs must be finite (the controller validated them).
void kinematics_state(const AerialManipulator& am, const DynamicsTerms& dyn, const Vec6& q, const Vec3& theta,
                      const Vec3& theta_dot, KinematicsState& out) noexcept;
/// point_kinematics of r_local in `frame` at a precomputed state (same result bit for bit).
void point_kinematics(const KinematicsState& ks, RobotFrame frame, const Vec3& r_local, PointKinematics& out) noexcept;
/// robot_sq_poses at a precomputed state (same result bit for bit).
void robot_sq_poses(const AerialManipulator& am, const KinematicsState& ks, std::array<Pose3, kNumRobotSQs>& out) noexcept;
/// Robot SQ i's pose alone (0 <= i < kNumRobotSQs), the same bits as robot_sq_poses' entry i.
void robot_sq_pose(const AerialManipulator& am, const KinematicsState& ks, int i, Pose3& out) noexcept;

/// The generalized force [N; N m, Euler-angle coordinates] that holds the arm's weight: its
/// point masses m_k (link midpoints, end-effector; ArmSettings) at body positions s_k give
/// w = [0; Q^T sum_k s_k x R^T (m_k g e3)]. The force rows are zero because M^ and G^ carry the
/// total mass. It is the gradient of the arm's potential energy sum_k m_k g z_k w.r.t. the Euler
/// angles (tested against finite differences) and the static part of the arm's reaction that the
/// plant simulates and that the inner loop otherwise leaves to the DOB.
Vec6 arm_weight_wrench(const AerialManipulator& am, const KinematicsState& ks) noexcept;

/// [p; phi; theta]: a whole-body state or one of its path derivatives.
using Vec9 = Eigen::Matrix<double, 9, 1>;

/// The rows of the path timing (MATH.md 10): along a path xi(s) with derivatives d1 = xi',
/// d2 = xi'', the generalized base force tau = M q_ddot + C(q, q_dot) q_dot + G + w_arm is affine
/// in (u, x) = (s_ddot, s_dot^2): tau = A u + B x + c, since xi_dot = d1 s_dot and
/// xi_ddot = d1 u + d2 x. w_arm is the arm's reaction on the base, from its point masses m_k
/// (link midpoints, end-effector) at world positions x_k with x_k_ddot = J_k xi_ddot +
/// J_k_dot xi_dot: the force rows get sum m_k (x_k_ddot - p_ddot) on top of M's total mass, the
/// angle rows Q^T sum_k s_k x R^T m_k (x_k_ddot + g e3) (s_k: body-frame position; the plant's
/// arm model). The bias terms J_dot xi_dot and C q_dot are quadratic in xi_dot, so evaluated at
/// d1 they are x's coefficients. The Python reference is sqam_tools.reference.timing.
Error path_force_rows(const AerialManipulator& am, const Vec9& xi, const Vec9& d1, const Vec9& d2, Vec6& A, Vec6& B,
                      Vec6& c) noexcept;

/// The rotor thrusts along the path, T = a u + b x + c: path_force_rows through B(phi)^-1.
Error path_thrust_rows(const AerialManipulator& am, const Vec9& xi, const Vec9& d1, const Vec9& d2, Vec6& a, Vec6& b,
                       Vec6& c) noexcept;

/// SE(2) poses of the eight 2D robot SQs from z_sys = [x, y, psi, theta1, theta3].
void planar_poses(const AerialManipulator& am, const Vec5& z, std::array<Pose2, kNumRobotSQs>& out) noexcept;
/// End-effector [x, y, heading] in the plane.
Vec3 planar_eef(const AerialManipulator& am, const Vec5& z) noexcept;
/// Planar world position of an attached point (r_local = its x-y coordinates in `frame`) and its
/// 2x5 Jacobian w.r.t. z_sys.
void planar_point(const AerialManipulator& am, RobotFrame frame, const Vec2& r_local, const Vec5& z, Vec2& position,
                  Mat25& J) noexcept;

}  // namespace sqam
