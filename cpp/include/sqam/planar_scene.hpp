#pragma once
/// \file planar_scene.hpp
/// Set-up shared by the planar planner and the planar collision checker: obstacle validation
/// and the bounding radii used to cull far robot-obstacle pairs.
#include <sqam/am_model.hpp>
#include <sqam/superquadric.hpp>

#include <algorithm>

namespace sqam {

/// Validate `count` obstacle poses (capacity `max_count`); names the first bad one.
inline ValidationError validate_planar_obstacles(const Superquadric2* obstacles, const Pose2* poses, int count,
                                                 int max_count) noexcept {
  if (count < 0 || count > max_count || (count > 0 && (!obstacles || !poses)))
    return ValidationError{Error::InvalidDimension, "obstacles", -1, static_cast<double>(count)};
  for (int j = 0; j < count; ++j) {
    const ValidationError e = validate_pose(poses[j]);
    if (!e.ok()) return ValidationError{e.code, "obstacle_poses", j, e.value};
  }
  return {};
}

/// Bounding-circle radii: every SQ lies in its [-a1, a1] x [-a2, a2] box, so |a| bounds it;
/// `reach` is the largest distance of a robot point from the body centre [m].
inline void planar_bounds(const AerialManipulator& am, const Superquadric2* obstacles, int count,
                          double* obstacle_radius, double* robot_radius, double& reach) noexcept {
  for (int j = 0; j < count; ++j) obstacle_radius[j] = obstacles[j].a().norm();
  const auto& arm = am.settings().arm;
  double r = 0.0;
  for (int i = 0; i < kNumRobotSQs; ++i) {
    robot_radius[i] = am.planar_sq(i).a().norm();
    if (i < kNumRotors) r = std::max(r, am.rotor_position(i).head<2>().norm() + robot_radius[i]);
  }
  reach = std::max(r, arm.mount.head<2>().norm() + arm.link_lengths.sum() + arm.link_half_widths.maxCoeff());
}

}  // namespace sqam
