// Whole-body forward kinematics, point Jacobians and J_dot xi_dot (MATH.md 5, 7).
#include <sqam/kinematics.hpp>

#include <cmath>

#include "inline_math.hpp"

namespace sqam {
namespace {

using detail::sin_cos;
inline Mat3 rot_z(double a) noexcept {
  double s, c;
  sin_cos(a, s, c);
  Mat3 R;
  R << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
  return R;
}
inline Mat3 rot_y(double a) noexcept {
  double s, c;
  sin_cos(a, s, c);
  Mat3 R;
  R << c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c;
  return R;
}
inline Mat2 rot2(double a) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  Mat2 R;
  R << c, -s, s, c;
  return R;
}

}  // namespace

ArmFrames arm_frames(const AerialManipulator& am, const Vec3& theta) noexcept {
  const auto& a = am.settings().arm;
  ArmFrames f;
  const Mat3 Rz1 = rot_z(theta[0]);
  f.link[0].R = Rz1 * rot_y(theta[1]);
  f.link[0].t = a.mount;
  f.link[1].R = f.link[0].R * rot_z(theta[2]);
  f.link[1].t = a.mount + a.link_lengths[0] * f.link[0].R.col(0);
  f.axis[0] = Vec3::UnitZ();
  f.axis[1] = Rz1.col(1);
  f.axis[2] = f.link[0].R.col(2);
  return f;
}

void robot_sq_poses(const AerialManipulator& am, const Vec6& q, const Vec3& theta,
                    std::array<Pose3, kNumRobotSQs>& out) noexcept {
  KinematicsState ks;
  ks.p = q.head<3>();
  ks.R = rotation_zyx(q.tail<3>());
  ks.arm = arm_frames(am, theta);
  robot_sq_poses(am, ks, out);
}

void robot_sq_poses(const AerialManipulator& am, const KinematicsState& ks, std::array<Pose3, kNumRobotSQs>& out) noexcept {
  for (int i = 0; i < kNumRobotSQs; ++i) robot_sq_pose(am, ks, i, out[i]);
}

void robot_sq_pose(const AerialManipulator& am, const KinematicsState& ks, int i, Pose3& out) noexcept {
  const Mat3& R = ks.R;
  const Vec3& p = ks.p;
  if (i < kNumRotors) {
    const Pose3& b = am.propeller_pose_body(i);
    out.R.noalias() = R * b.R;
    out.t.noalias() = p + R * b.t;
    return;
  }
  const int k = i - kNumRotors;
  const ArmFrames& f = ks.arm;
  const auto& l = am.settings().arm.link_lengths;
  out.R.noalias() = R * f.link[k].R;
  out.t.noalias() = p + R * (f.link[k].t + 0.5 * l[k] * f.link[k].R.col(0));
}

Pose3 eef_pose(const AerialManipulator& am, const Vec6& q, const Vec3& theta) noexcept {
  const Mat3 R = rotation_zyx(q.tail<3>());
  const ArmFrames f = arm_frames(am, theta);
  Pose3 out;
  out.R.noalias() = R * f.link[1].R;
  out.t.noalias() = q.head<3>() + R * (f.link[1].t + am.settings().arm.link_lengths[1] * f.link[1].R.col(0));
  return out;
}

void arm_point(const AerialManipulator& am, RobotFrame frame, const Vec3& r_local, const Vec3& theta,
               const Vec3& theta_dot, Vec3& s, Mat3& Js, Vec3& bias) noexcept {
  if (frame == RobotFrame::Body) {
    Js.setZero();
    bias.setZero();
    s = r_local;
    return;
  }
  arm_point(arm_frames(am, theta), frame, r_local, theta_dot, s, Js, bias);
}

void arm_point(const ArmFrames& f, RobotFrame frame, const Vec3& r_local, const Vec3& theta_dot, Vec3& s, Mat3& Js,
               Vec3& bias) noexcept {
  Js.setZero();
  bias.setZero();
  if (frame == RobotFrame::Body) {
    s = r_local;
    return;
  }
  const int k = frame == RobotFrame::Link1 ? 0 : 1;
  s.noalias() = f.link[k].t + f.link[k].R * r_local;
  const Vec3 o1 = f.link[0].t, o2 = f.link[1].t;
  // Joint twists about the body-fixed mount (joints 1, 2) and link 1's end (joint 3).
  Js.col(0) = f.axis[0].cross(s - o1);
  Js.col(1) = f.axis[1].cross(s - o1);
  if (k == 1) Js.col(2) = f.axis[2].cross(s - o2);
  // Accelerations at theta_ddot = 0: axis 2 turns with joint 1, axis 3 with link 1.
  const Vec3 w1 = theta_dot[0] * f.axis[0] + theta_dot[1] * f.axis[1];   // link-1 angular velocity
  const Vec3 a1 = theta_dot[1] * theta_dot[0] * f.axis[0].cross(f.axis[1]);  // link-1 angular accel.
  if (k == 0) {
    const Vec3 d = s - o1;
    bias = a1.cross(d) + w1.cross(w1.cross(d));
  } else {
    const Vec3 d1 = o2 - o1, d2 = s - o2;
    const Vec3 w2 = w1 + theta_dot[2] * f.axis[2];
    const Vec3 a2 = a1 + theta_dot[2] * w1.cross(f.axis[2]);
    bias = a1.cross(d1) + w1.cross(w1.cross(d1)) + a2.cross(d2) + w2.cross(w2.cross(d2));
  }
}

Vec6 arm_weight_wrench(const AerialManipulator& am, const KinematicsState& ks) noexcept {
  const auto& a = am.settings().arm;
  const Vec3 down_body = ks.R.transpose().col(2) * am.settings().vehicle.gravity;  // R^T g e3
  // Body positions of the three point masses from the arm frames (position only: the Jacobian
  // and bias of arm_point are not needed here).
  const Pose3& l1 = ks.arm.link[0];
  const Pose3& l2 = ks.arm.link[1];
  const Vec3 tau_body = (a.link_masses[0] * (l1.t + (0.5 * a.link_lengths[0]) * l1.R.col(0)) +
                         a.link_masses[1] * (l2.t + (0.5 * a.link_lengths[1]) * l2.R.col(0)) +
                         a.eef_mass * (l2.t + a.link_lengths[1] * l2.R.col(0)))
                            .cross(down_body);
  Vec6 w = Vec6::Zero();
  w.tail<3>().noalias() = ks.Q.transpose() * tau_body;
  return w;
}

Error kinematics_state(const AerialManipulator& am, const Vec6& q, const Vec3& theta, const Vec6& q_dot,
                       const Vec3& theta_dot, KinematicsState& out) noexcept {
  if (!all_finite(q) || !all_finite(theta) || !all_finite(q_dot) || !all_finite(theta_dot)) return Error::NonFiniteInput;
  const Vec3 phi = q.tail<3>(), phi_dot = q_dot.tail<3>();
  out.p = q.head<3>();
  out.R = rotation_zyx(phi);
  out.Q = euler_rate_matrix(phi);
  out.w = out.Q * phi_dot;
  out.wd = euler_rate_matrix_dot(phi, phi_dot) * phi_dot;
  out.theta_dot = theta_dot;
  out.arm = arm_frames(am, theta);
  return Error::None;
}

void kinematics_state(const AerialManipulator& am, const DynamicsTerms& dyn, const Vec6& q, const Vec3& theta,
                      const Vec3& theta_dot, KinematicsState& out) noexcept {
  out.p = q.head<3>();
  out.R = dyn.R;
  out.Q = dyn.Q;
  out.w = dyn.w;
  out.wd = dyn.wd;
  out.theta_dot = theta_dot;
  out.arm = arm_frames(am, theta);
}

void point_kinematics(const KinematicsState& ks, RobotFrame frame, const Vec3& r_local, PointKinematics& out) noexcept {
  const Mat3& R = ks.R;
  Vec3 s, bias;
  Mat3 Js;
  arm_point(ks.arm, frame, r_local, ks.theta_dot, s, Js, bias);
  out.position.noalias() = ks.p + R * s;
  out.J.leftCols<3>().setIdentity();
  // d(R s)/dphi_k = R [Q e_k]x s  (because dR = R [Q dphi]x), i.e. -R [s]x Q.
  out.J.middleCols<3>(3).noalias() = -R * skew(s) * ks.Q;
  out.J.rightCols<3>().noalias() = R * Js;
  // J_dot xi_dot = x_ddot at xi_ddot = 0 = R (w_dot x s + w x (w x s) + 2 w x s_dot + s_ddot),
  // with w = Q phi_dot, w_dot = Q_dot phi_dot, s_dot = Js theta_dot, s_ddot = bias.
  const Vec3& w = ks.w;
  const Vec3 sd = Js * ks.theta_dot;
  out.Jdot_xidot.noalias() = R * (ks.wd.cross(s) + w.cross(w.cross(s)) + 2.0 * w.cross(sd) + bias);
}

Error point_kinematics(const AerialManipulator& am, RobotFrame frame, const Vec3& r_local, const Vec6& q,
                       const Vec3& theta, const Vec6& q_dot, const Vec3& theta_dot, PointKinematics& out) noexcept {
  if (!all_finite(r_local)) return Error::NonFiniteInput;
  KinematicsState ks;
  const Error e = kinematics_state(am, q, theta, q_dot, theta_dot, ks);
  if (e != Error::None) return e;
  point_kinematics(ks, frame, r_local, out);
  return Error::None;
}

Error path_force_rows(const AerialManipulator& am, const Vec9& xi, const Vec9& d1, const Vec9& d2, Vec6& A, Vec6& B,
                      Vec6& c) noexcept {
  if (!all_finite(d2)) return Error::NonFiniteInput;
  const Vec6 q = xi.head<6>(), q1 = d1.head<6>(), q2 = d2.head<6>();
  const Vec3 theta = xi.tail<3>(), theta1 = d1.tail<3>();
  KinematicsState ks;  // the state with xi_dot = d1 (the biases' x coefficients)
  const Error e = kinematics_state(am, q, theta, q1, theta1, ks);
  if (e != Error::None) return e;
  const Vec3 phi = q.tail<3>();
  const Mat6 M = am.mass_matrix(phi);
  A.noalias() = M * q1;
  B.noalias() = M * q2;
  B += am.coriolis(phi, q1.tail<3>());
  c = am.gravity();
  const auto& arm = am.settings().arm;
  const Mat3 Rt = ks.R.transpose(), Qt = ks.Q.transpose();
  const Vec3 ge3(0.0, 0.0, am.settings().vehicle.gravity);
  struct PointMass { RobotFrame frame; double x; double m; };
  const PointMass pts[3] = {{RobotFrame::Link1, 0.5 * arm.link_lengths[0], arm.link_masses[0]},
                            {RobotFrame::Link2, 0.5 * arm.link_lengths[1], arm.link_masses[1]},
                            {RobotFrame::Link2, arm.link_lengths[1], arm.eef_mass}};
  for (const PointMass& pm : pts) {
    if (!(pm.m > 0.0)) continue;
    PointKinematics pk;
    point_kinematics(ks, pm.frame, Vec3(pm.x, 0.0, 0.0), pk);
    const Vec3 s_b = Rt * (pk.position - ks.p);  // body-frame position of the mass
    const Vec3 acc_a = pk.J * d1;                 // x_k_ddot per unit u
    const Vec3 acc_b = pk.J * d2 + pk.Jdot_xidot;  // ... per unit x
    A.head<3>() += pm.m * (acc_a - d1.head<3>());
    B.head<3>() += pm.m * (acc_b - d2.head<3>());
    A.tail<3>() += pm.m * (Qt * s_b.cross(Rt * acc_a));
    B.tail<3>() += pm.m * (Qt * s_b.cross(Rt * acc_b));
    c.tail<3>() += pm.m * (Qt * s_b.cross(Rt * ge3));
  }
  return Error::None;
}

Error path_thrust_rows(const AerialManipulator& am, const Vec9& xi, const Vec9& d1, const Vec9& d2, Vec6& a, Vec6& b,
                       Vec6& c) noexcept {
  Vec6 A, B, C;
  Error e = path_force_rows(am, xi, d1, d2, A, B, C);
  const Vec3 phi = xi.segment<3>(3);
  if (e == Error::None) e = am.thrusts(phi, A, a);
  if (e == Error::None) e = am.thrusts(phi, B, b);
  if (e == Error::None) e = am.thrusts(phi, C, c);
  return e;
}

void planar_poses(const AerialManipulator& am, const Vec5& z, std::array<Pose2, kNumRobotSQs>& out) noexcept {
  const Mat2 R = rot2(z[2]);
  const Vec2 p = z.head<2>();
  for (int i = 0; i < kNumRotors; ++i) {
    out[i].R = R;  // discs are round in the top view; keep the body heading
    out[i].t.noalias() = p + R * am.rotor_position(i).head<2>();
  }
  const auto& a = am.settings().arm;
  const Vec2 m = a.mount.head<2>();
  const Mat2 R1 = rot2(z[2] + z[3]), R2 = rot2(z[2] + z[3] + z[4]);
  const Vec2 o1 = p + R * m;
  const Vec2 o2 = o1 + a.link_lengths[0] * R1.col(0);
  out[6].R = R1;
  out[6].t = o1 + 0.5 * a.link_lengths[0] * R1.col(0);
  out[7].R = R2;
  out[7].t = o2 + 0.5 * a.link_lengths[1] * R2.col(0);
}

Vec3 planar_eef(const AerialManipulator& am, const Vec5& z) noexcept {
  const auto& a = am.settings().arm;
  const double h1 = z[2] + z[3], h2 = h1 + z[4];
  const Vec2 o1 = z.head<2>() + rot2(z[2]) * a.mount.head<2>();
  const Vec2 e = o1 + a.link_lengths[0] * Vec2(std::cos(h1), std::sin(h1)) + a.link_lengths[1] * Vec2(std::cos(h2), std::sin(h2));
  return {e.x(), e.y(), h2};
}

void planar_point(const AerialManipulator& am, RobotFrame frame, const Vec2& r_local, const Vec5& z, Vec2& position,
                  Mat25& J) noexcept {
  // x = p + Rot(psi) m + Rot(psi + t1) (l1 e1 [if link 2]) + Rot(heading of frame) r.
  const auto& a = am.settings().arm;
  const auto perp = [](const Vec2& v) { return Vec2(-v.y(), v.x()); };  // d Rot(a) v / da
  J.setZero();
  J.leftCols<2>().setIdentity();
  if (frame == RobotFrame::Body) {
    const Vec2 v = rot2(z[2]) * r_local;
    position = z.head<2>() + v;
    J.col(2) = perp(v);
    return;
  }
  const Vec2 vm = rot2(z[2]) * a.mount.head<2>();
  const Mat2 R1 = rot2(z[2] + z[3]);
  if (frame == RobotFrame::Link1) {
    const Vec2 v1 = R1 * r_local;
    position = z.head<2>() + vm + v1;
    J.col(2) = perp(vm + v1);
    J.col(3) = perp(v1);
    return;
  }
  const Vec2 v1 = a.link_lengths[0] * R1.col(0);
  const Vec2 v2 = rot2(z[2] + z[3] + z[4]) * r_local;
  position = z.head<2>() + vm + v1 + v2;
  J.col(2) = perp(vm + v1 + v2);
  J.col(3) = perp(v1 + v2);
  J.col(4) = perp(v2);
}

RobotClearance robot_clearance(const AerialManipulator& am, const Vec6& q, const Vec3& theta,
                               const Superquadric3* obstacles, const Pose3* obstacle_poses, int n,
                               double exact_below) noexcept {
  std::array<Pose3, kNumRobotSQs> P;
  robot_sq_poses(am, q, theta, P);
  std::array<Superquadric3, kNumRobotSQs> S;
  for (int i = 0; i < kNumRobotSQs; ++i) S[i] = am.robot_sq(i);
  return set_clearance(S.data(), P.data(), kNumRobotSQs, obstacles, obstacle_poses, n, exact_below);
}

}  // namespace sqam
