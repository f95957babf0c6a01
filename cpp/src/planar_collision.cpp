// Whole-body 2D collision check for the benchmark baselines. See planar_collision.hpp.
#include <sqam/planar_collision.hpp>
#include <sqam/planar_scene.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>

namespace sqam {

ValidationError PlanarCollisionChecker::init(const AerialManipulator& am, const Superquadric2* obstacles,
                                             const Pose2* poses, int count) noexcept {
  const ValidationError ev = validate_planar_obstacles(obstacles, poses, count, std::numeric_limits<int>::max());
  if (!ev.ok()) return ev;
  am_ = am;
  m_ = 0;
  try {  // set-up allocates the obstacles' storage
    obs_.assign(obstacles, obstacles + count);
    obs_pose_.assign(poses, poses + count);
    obs_radius_.assign(static_cast<size_t>(count), 0.0);
  } catch (const std::bad_alloc&) {
    return ValidationError{Error::InvalidDimension, "obstacles", -1, static_cast<double>(count)};
  }
  m_ = count;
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

MotionCheck PlanarCollisionChecker::check_motion(const Vec5& za, const Vec5& zb, double clearance,
                                                 const MotionResolution& res) const noexcept {
  MotionCheck out;
  for (int i = 0; i < 5; ++i) {
    if (!std::isfinite(za[i])) { out.error = {Error::NonFiniteInput, "z_a", i, za[i]}; return out; }
    if (!std::isfinite(zb[i])) { out.error = {Error::NonFiniteInput, "z_b", i, zb[i]}; return out; }
  }
  if (!std::isfinite(clearance)) { out.error = {Error::NonFiniteInput, "clearance", -1, clearance}; return out; }
  const double steps[3] = {res.xy, res.yaw, res.joints};
  const char* names[3] = {"resolution.xy", "resolution.yaw", "resolution.joints"};
  for (int i = 0; i < 3; ++i) {
    if (!(steps[i] > 0.0) || !std::isfinite(steps[i])) {
      out.error = {Error::InvalidParameter, names[i], -1, steps[i]};
      return out;
    }
  }
  Vec5 dz = zb - za;
  dz[2] = std::remainder(dz[2], 2.0 * kPi);  // shorter arc, as OMPL's SO(2) distance and interpolation
  // OMPL's compound space: the largest segment count of its components
  const double nd = std::max({std::ceil(dz.head<2>().norm() / res.xy), std::ceil(std::fabs(dz[2]) / res.yaw),
                              std::ceil(dz.tail<2>().norm() / res.joints)});
  if (!(nd <= kMotionMaxSegments)) {
    out.error = {Error::InvalidDimension, "segments", -1, nd};
    return out;
  }
  const int n = static_cast<int>(nd);
  out.segments = n;
  ++out.checks;
  if (!is_free(zb, clearance)) return out;
  // interior states k / n, k = 1..n-1: stride = the largest power of two below n, then halving;
  // at each stride the odd multiples (each k once: its largest power-of-two divisor is its stride)
  int stride = 1;
  while (2 * stride < n) stride *= 2;
  for (; stride >= 1; stride /= 2) {
    for (int k = stride; k < n; k += 2 * stride) {
      ++out.checks;
      if (!is_free(za + (static_cast<double>(k) / n) * dz, clearance)) return out;
    }
  }
  out.free = true;
  return out;
}

}  // namespace sqam
