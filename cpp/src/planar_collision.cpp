// Whole-body 2D collision check for the benchmark baselines. See planar_collision.hpp.
#include <sqam/planar_collision.hpp>
#include <sqam/planar_scene.hpp>

#include <algorithm>
#include <cmath>

namespace sqam {

ValidationError PlanarCollisionChecker::init(const AerialManipulator& am, const Superquadric2* obstacles,
                                             const Pose2* poses, int count) noexcept {
  const ValidationError ev = validate_planar_obstacles(obstacles, poses, count, kCollisionMaxObstacles);
  if (!ev.ok()) return ev;
  am_ = am;
  m_ = count;
  for (int j = 0; j < count; ++j) {
    obs_[j] = obstacles[j];
    obs_pose_[j] = poses[j];
  }
  planar_bounds(am, obstacles, count, obs_radius_.data(), robot_radius_.data(), reach_);
  return {};
}

double PlanarCollisionChecker::min_distance(const Vec5& z, double cutoff) const noexcept {
  std::array<Pose2, kNumRobotSQs> P;
  planar_poses(am_, z, P);
  double best = 1e300;
  for (int i = 0; i < kNumRobotSQs; ++i) {
    for (int j = 0; j < m_; ++j) {
      // lower bound: the robot SQ's bounding circle against the obstacle's [-a1, a1] x [-a2, a2]
      // box (every SQ lies in its box; tighter than two circles for elongated obstacles)
      const Vec2 c = obs_pose_[j].R.transpose() * (P[i].t - obs_pose_[j].t);
      const double lb = (c.cwiseAbs() - obs_[j].a()).cwiseMax(0.0).norm() - robot_radius_[i];
      if (lb > cutoff) {
        best = std::min(best, lb);
        continue;
      }
      const ClosestPoints2 r = closest_points(am_.planar_sq(i), P[i], obs_[j], obs_pose_[j]);
      best = std::min(best, r.distance);
    }
  }
  return best;
}

double PlanarCollisionChecker::point_motion_bound(const Vec5& dz) const noexcept {
  const auto& arm = am_.settings().arm;
  return dz.head<2>().norm() + reach_ * std::fabs(dz[2]) + arm.link_lengths.sum() * std::fabs(dz[3]) +
         arm.link_lengths[1] * std::fabs(dz[4]);
}

bool PlanarCollisionChecker::segment_free(const Vec5& za, const Vec5& zb, double clearance,
                                          double max_point_step) const noexcept {
  Vec5 dz = zb - za;
  dz[2] = std::remainder(dz[2], 2.0 * kPi);  // shorter arc
  if (!dz.allFinite() || !(max_point_step > 0.0)) return false;
  const int n = static_cast<int>(std::ceil(point_motion_bound(dz) / max_point_step));
  if (n > 4096) return false;
  for (int k = 0; k <= std::max(n, 1); ++k) {
    const double t = n > 0 ? static_cast<double>(k) / n : 0.0;
    if (!is_free(za + t * dz, clearance)) return false;
  }
  return true;
}

}  // namespace sqam
