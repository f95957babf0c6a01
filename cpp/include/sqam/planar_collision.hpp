#pragma once
/// \file planar_collision.hpp
/// Whole-body 2D collision check of the aerial manipulator against obstacle SQs, for the
/// sampling- and rollout-based baselines of the paper's benchmark (sec. 4, Table 1): RRT*'s
/// state validity and MPPI's collision cost call it once per state, so it lives in C++.
///
/// min_distance(z, cutoff): the smallest signed distance over all (robot SQ, obstacle) pairs at
/// z_sys = [x, y, psi, theta1, theta3] (closest_points, cold-started: the samples of RRT* and
/// MPPI are unrelated, so warm starts would not help). Pairs whose lower bound (the robot SQ's
/// bounding circle against the obstacle's a1 x a2 box) exceeds `cutoff` are not solved; their lower bound stands in, so the result is exact
/// whenever it is <= cutoff and a lower bound above it. Negative = penetration (radial depth).
///
/// check_motion(za, zb, ...): the sampling planner's local planner (RRT*'s "is the straight
/// motion between two states collision-free"), with the semantics of OMPL's discrete motion
/// validator on the compound space SE(2) x R^2 that RRT* plans in: OMPL's compound space splits
/// a motion into n = max over its components of ceil(component distance / component step)
/// segments (|dxy| for R^2, the shorter arc |dpsi| for SO(2), |dtheta| for the joints' R^2;
/// each step = the component's maximum extent x the validity-checking fraction), checks the end
/// state and the n - 1 interior states k / n (the start is assumed valid, as OMPL assumes), psi
/// interpolated along the shorter arc. One call per motion, so a Python planner crosses into
/// C++ once per motion instead of once per state.
///
/// init() validates and allocates the obstacles' storage (no capacity: the planner's checks of a
/// large scene use it too, issue 21); the queries are noexcept, allocation-free and bounded.

#include <sqam/am_model.hpp>
#include <sqam/kinematics.hpp>
#include <sqam/proximity.hpp>

#include <array>
#include <vector>

namespace sqam {

constexpr int kMotionMaxSegments = 1 << 20;  ///< segments per check_motion call [-] (5 km at 5 mm)

/// Step lengths of check_motion per z_sys component (OMPL: each subspace's longest valid segment).
struct MotionResolution {
  double xy = 0.005;      ///< step of |(dx, dy)| [m]
  double yaw = 0.005;     ///< step of |dpsi| along the shorter arc [rad]
  double joints = 0.005;  ///< step of |(dtheta1, dtheta3)| [rad]
};

/// Result of check_motion.
struct MotionCheck {
  bool free = false;        ///< every checked state farther than `clearance` from every obstacle
  int checks = 0;           ///< states checked [-] (early exit at the first state in collision)
  int segments = 0;         ///< n, the number of segments [-]
  ValidationError error{};  ///< not ok: bad input, nothing checked, free = false
};

class PlanarCollisionChecker {
 public:
  /// Robot geometry from `am` (copied), obstacles as 2D SQs with planar poses.
  ValidationError init(const AerialManipulator& am, const Superquadric2* obstacles, const Pose2* poses,
                       int count) noexcept;

  int obstacle_count() const noexcept { return m_; }
  /// Smallest signed robot-obstacle distance at z [m] (exact when <= cutoff, see file comment).
  double min_distance(const Vec5& z, double cutoff) const noexcept;
  /// Every pair farther apart than `clearance` [m] at z.
  bool is_free(const Vec5& z, double clearance) const noexcept { return min_distance(z, clearance) > clearance; }
  /// Straight segment za -> zb free at checks no more than `max_point_step` [m] of robot-point
  /// motion apart (bound: |dx, dy| + reach |dpsi| + (l1 + l2) |dtheta1| + l2 |dtheta3|; psi is
  /// interpolated along the shorter arc). At most 4096 checks; longer segments return false.
  bool segment_free(const Vec5& za, const Vec5& zb, double clearance, double max_point_step) const noexcept;
  /// OMPL-style discrete motion check of the straight za -> zb (see file comment): the end
  /// state first, then the interior states k / n coarse to fine (stride halving), so a
  /// blocked motion usually exits early. The set of states checked on a free motion is exactly
  /// OMPL's DiscreteMotionValidator's. Steps finite and > 0.
  MotionCheck check_motion(const Vec5& za, const Vec5& zb, double clearance, const MotionResolution& res) const noexcept;
  /// Bound on the motion of any robot point for a z_sys increment dz [m].
  double point_motion_bound(const Vec5& dz) const noexcept;

 private:
  AerialManipulator am_;
  int m_ = 0;
  std::vector<Superquadric2> obs_;
  std::vector<Pose2> obs_pose_;
  std::vector<double> obs_radius_;
  std::array<double, kNumRobotSQs> robot_radius_{};
  double reach_ = 1.0;
};

}  // namespace sqam
