// Local planner on the equilibrium manifold (eq. 9-10). See planar_planner.hpp for the model.
#include <sqam/planar_planner.hpp>
#include <sqam/planar_scene.hpp>

#include <sqam/detail/levenberg.hpp>

#include <algorithm>
#include <cmath>

namespace sqam {
namespace {

inline Mat2 rot2(double a) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  Mat2 R;
  R << c, -s, s, c;
  return R;
}

inline double wrap_pi(double a) noexcept {
  a = std::remainder(a, 2.0 * kPi);  // [-pi, pi]
  return a <= -kPi ? a + 2.0 * kPi : a;
}

inline RobotFrame frame_of_sq(int i) noexcept {
  return i < kNumRotors ? RobotFrame::Body : (i == 6 ? RobotFrame::Link1 : RobotFrame::Link2);
}

/// Joint positions j(2) = base (psi), j(3) = o1 (theta1), j(4) = o2 (theta3) in F_W.
struct Joints {
  Vec2 j[3];
  Mat2 R[3];  // frame rotations: body, link 1, link 2
};

Joints joints(const AerialManipulator& am, const Vec5& z) noexcept {
  const auto& a = am.settings().arm;
  Joints J;
  J.R[0] = rot2(z[2]);
  J.R[1] = rot2(z[2] + z[3]);
  J.R[2] = rot2(z[2] + z[3] + z[4]);
  J.j[0] = z.head<2>();
  J.j[1] = J.j[0] + J.R[0] * a.mount.head<2>();
  J.j[2] = J.j[1] + a.link_lengths[0] * J.R[1].col(0);
  return J;
}

/// H(a, b) += w^T d2p / dz_a dz_b for a point p attached to `frame`: for revolute DOFs a, b
/// (psi = 2, theta1 = 3, theta3 = 4) of the planar chain, d2p = -(p - j_max(a, b)); x, y enter
/// linearly.
void add_point_curvature(const Joints& J, RobotFrame frame, const Vec2& p, const Vec2& w, Mat5& H) noexcept {
  const int last = 2 + static_cast<int>(frame);  // highest revolute DOF moving the point
  for (int a = 2; a <= last; ++a)
    for (int b = 2; b <= last; ++b) H(a, b) -= w.dot(p - J.j[std::max(a, b) - 2]);
}

}  // namespace

void proxy_stiffness(const LocalPlannerSettings& s, double e, double& k, double& dk, double& ddk) noexcept {
  const double t = std::tanh(e / s.d0);
  const double sech2 = 1.0 - t * t;
  k = s.k_min + 0.5 * (1.0 - t) * s.k_max;
  dk = -0.5 * s.k_max * sech2 / s.d0;
  ddk = s.k_max * sech2 * t / (s.d0 * s.d0);
}

ValidationError validate(const LocalPlannerSettings& st) noexcept {
  auto bad = [](const char* field, double v, int idx = -1) {
    return ValidationError{Error::InvalidParameter, field, idx, v};
  };
  if (!(st.d0 > 0.0) || !std::isfinite(st.d0)) return bad("planner.d0", st.d0);
  if (!(st.k_min >= 0.0) || !std::isfinite(st.k_min)) return bad("planner.k_min", st.k_min);
  if (!(st.k_max >= 0.0) || !std::isfinite(st.k_max)) return bad("planner.k_max", st.k_max);
  for (int i = 0; i < 3; ++i)
    if (!(st.K_tgt[i] > 0.0) || !std::isfinite(st.K_tgt[i])) return bad("planner.K_tgt", st.K_tgt[i], i);
  if (!(st.margin >= 0.0) || !std::isfinite(st.margin)) return bad("local_planner.margin", st.margin);
  if (!(st.k_post >= 0.0) || !std::isfinite(st.k_post)) return bad("local_planner.k_post", st.k_post);
  if (!(st.eta > 0.0) || !std::isfinite(st.eta)) return bad("local_planner.eta", st.eta);
  if (!(st.mu_min > 0.0) || !std::isfinite(st.mu_min)) return bad("local_planner.mu_min", st.mu_min);
  if (!(st.cull_distance > 0.0)) return bad("local_planner.cull_distance", st.cull_distance);
  if (!(st.max_point_step > 0.0) || !std::isfinite(st.max_point_step)) return bad("local_planner.max_point_step", st.max_point_step);
  if (st.settle_max_steps < 0) return bad("local_planner.settle_max_steps", st.settle_max_steps);
  if (!(st.settle_tolerance > 0.0)) return bad("local_planner.settle_tolerance", st.settle_tolerance);
  if (st.max_halvings < 0 || st.max_halvings > 60) return bad("local_planner.max_halvings", st.max_halvings);
  return {};
}

ValidationError PlanarPlanner::init(const AerialManipulator& am, const LocalPlannerSettings& st,
                                    const Superquadric2* obstacles, const Pose2* poses, int count) noexcept {
  auto bad = [](const char* field, double v, int idx = -1, Error code = Error::InvalidParameter) {
    return ValidationError{code, field, idx, v};
  };
  if (count < 0 || count > kPlannerMaxObstacles) return bad("obstacles", count, -1, Error::InvalidDimension);
  if (count > 0 && (!obstacles || !poses)) return bad("obstacles", count, -1, Error::InvalidDimension);
  const ValidationError es = validate(st);
  if (!es.ok()) return es;
  const ValidationError ev = validate_planar_obstacles(obstacles, poses, count, kPlannerMaxObstacles);
  if (!ev.ok()) return ev;
  am_ = am;
  s_ = st;
  m_ = count;
  for (int j = 0; j < count; ++j) {
    obs_[j] = obstacles[j];
    obs_pose_[j] = poses[j];
  }
  planar_bounds(am, obstacles, count, obs_radius_.data(), robot_radius_.data(), reach_);
  reset();
  return {};
}

void PlanarPlanner::reset() noexcept {
  for (auto& row : pairs_)
    for (auto& p : row) p = ProxyPair{};
  levenberg_count_ = 0;
}

void PlanarPlanner::update_proxies(const Vec5& z) noexcept {
  std::array<Pose2, kNumRobotSQs> P;
  planar_poses(am_, z, P);
  const Joints J = joints(am_, z);
  for (int i = 0; i < kNumRobotSQs; ++i) {
    const Superquadric2& sq = am_.planar_sq(i);
    const int f = static_cast<int>(frame_of_sq(i));
    for (int j = 0; j < m_; ++j) {
      ProxyPair& pp = pairs_[i][j];
      const double lb = (P[i].t - obs_pose_[j].t).norm() - robot_radius_[i] - obs_radius_[j];
      if (lb - s_.margin > s_.cull_distance) {
        pp.active = false;
        continue;
      }
      const ClosestPoints2 r = closest_points(sq, P[i], obs_[j], obs_pose_[j], pp.warm.valid ? &pp.warm : nullptr);
      pp.active = true;
      pp.warm = r.warm;
      pp.distance = r.distance;
      pp.p_robot = r.point_a;
      Vec2 n = r.normal;
      if (!(n.squaredNorm() > 0.5)) {  // degenerate (touching at a kink): towards the obstacle centre
        const Vec2 c = obs_pose_[j].t - r.point_a;
        n = c.squaredNorm() > 0 ? Vec2(c.normalized()) : Vec2::UnitX();
      }
      pp.normal = n;
      pp.p_obstacle = pp.p_robot + pp.distance * n;
      pp.r_local = J.R[f].transpose() * (pp.p_robot - J.j[f]);
    }
  }
}

void PlanarPlanner::accumulate(const Vec5& z, const Vec3& u, int order, PotentialEval& out) const noexcept {
  out = PotentialEval{};
  out.min_distance = 1e300;
  const Joints Jt = joints(am_, z);
  Vec2 p;
  Mat25 J;
  // -- proxy potential W_px (frozen proxies)
  for (int i = 0; i < kNumRobotSQs; ++i) {
    const RobotFrame frame = frame_of_sq(i);
    for (int j = 0; j < m_; ++j) {
      const ProxyPair& pp = pairs_[i][j];
      if (!pp.active) continue;
      ++out.active_pairs;
      planar_point(am_, frame, pp.r_local, z, p, J);
      const Vec2& n = pp.normal;
      const double d = n.dot(pp.p_obstacle - p);
      out.min_distance = std::min(out.min_distance, d);
      const double e = d - s_.margin;
      const Vec2 delta = p - (pp.p_obstacle - s_.margin * n);  // p_i - q_j
      const double b = 0.5 * delta.squaredNorm();
      double k, dk, ddk;
      proxy_stiffness(s_, e, k, dk, ddk);
      out.W_px += k * b;
      if (order < 1) continue;
      const Eigen::Matrix<double, 1, 5> nJ = n.transpose() * J;   // -d e / dz
      const Eigen::Matrix<double, 1, 5> dJ = delta.transpose() * J;  // d b / dz
      out.grad.noalias() += (-dk * b) * nJ.transpose() + k * dJ.transpose();
      if (order < 2) continue;
      out.hess.noalias() += (ddk * b) * nJ.transpose() * nJ;
      out.hess.noalias() -= dk * (nJ.transpose() * dJ + dJ.transpose() * nJ);
      out.hess.noalias() += k * J.transpose() * J;
      add_point_curvature(Jt, frame, p, k * delta - dk * b * n, out.hess);
    }
  }
  // -- target potential W_tgt (eq. 8)
  const auto& arm = am_.settings().arm;
  planar_point(am_, RobotFrame::Link2, Vec2(arm.link_lengths[1], 0.0), z, p, J);
  Vec3 r(u[0] - p.x(), u[1] - p.y(), wrap_pi(u[2] - (z[2] + z[3] + z[4])));
  const Vec3 Kr = s_.K_tgt.cwiseProduct(r);
  out.W_tgt = 0.5 * r.dot(Kr);
  // -- posture regularization
  out.W_post = 0.5 * s_.k_post * (z[3] * z[3] + z[4] * z[4]);
  out.W = out.W_px + out.W_tgt + out.W_post;
  if (order < 1) return;
  Mat35 Je;
  Je.topRows<2>() = J;
  Je.row(2) << 0.0, 0.0, 1.0, 1.0, 1.0;
  out.grad.noalias() -= Je.transpose() * Kr;
  out.grad[3] += s_.k_post * z[3];
  out.grad[4] += s_.k_post * z[4];
  if (order < 2) return;
  out.hess.noalias() += Je.transpose() * s_.K_tgt.asDiagonal() * Je;
  add_point_curvature(Jt, RobotFrame::Link2, p, -Kr.head<2>(), out.hess);
  out.hess(3, 3) += s_.k_post;
  out.hess(4, 4) += s_.k_post;
  out.hess_zu.noalias() = -(Je.transpose() * s_.K_tgt.asDiagonal());
}

void PlanarPlanner::evaluate(const Vec5& z, const Vec3& u, int order, PotentialEval& out) noexcept {
  update_proxies(z);
  accumulate(z, u, order, out);
}

void PlanarPlanner::evaluate_frozen(const Vec5& z, const Vec3& u, int order, PotentialEval& out) const noexcept {
  accumulate(z, u, order, out);
}

bool PlanarPlanner::solve(const Mat5& H, const Vec5& rhs, Vec5& v) noexcept {
  bool shifted = false;  // Levenberg shift: H + mu I with mu = mu_min - lambda_min
  const bool ok = detail::levenberg_direction(H, rhs, s_.mu_min, v, shifted);
  if (shifted) ++levenberg_count_;
  return ok;
}

double PlanarPlanner::point_motion_bound(const Vec5& dz) const noexcept {
  const auto& arm = am_.settings().arm;
  return dz.head<2>().norm() + reach_ * std::fabs(dz[2]) + arm.link_lengths.sum() * std::fabs(dz[3]) +
         arm.link_lengths[1] * std::fabs(dz[4]);
}

LocalPlanInfo PlanarPlanner::run(const Vec5& z0, const double* u_via, const double* s_via, int n_via, int capacity,
                                 double* s_out, double* z_out, double* u_out) noexcept {
  LocalPlanInfo info;
  levenberg_count_ = 0;
  if (n_via < 2 || n_via > kPlannerMaxVia || capacity < 2 || capacity > kPlannerMaxSamples || !u_via || !s_via ||
      !s_out || !z_out || !u_out || !z0.allFinite()) {
    info.status = Status::InvalidInput;
    return info;
  }
  for (int k = 0; k < n_via; ++k) {
    if (!std::isfinite(s_via[k]) || !std::isfinite(u_via[3 * k]) || !std::isfinite(u_via[3 * k + 1]) ||
        !std::isfinite(u_via[3 * k + 2]) || (k > 0 && s_via[k] < s_via[k - 1])) {
      info.status = Status::InvalidInput;
      return info;
    }
  }
  auto via = [&](int k) { return Vec3(u_via[3 * k], u_via[3 * k + 1], u_via[3 * k + 2]); };
  auto store = [&](double s, const Vec5& z, const Vec3& u) {
    if (info.samples >= capacity) return false;
    s_out[info.samples] = s;
    for (int c = 0; c < 5; ++c) z_out[5 * info.samples + c] = z[c];
    for (int c = 0; c < 3; ++c) u_out[3 * info.samples + c] = u[c];
    ++info.samples;
    return true;
  };

  Vec5 z = z0;
  PotentialEval ev;
  info.min_distance = 1e300;
  store(s_via[0], z, via(0));
  const double h_max = 1.0 / s_.eta;  // eta h <= 1: the correction never overshoots (Newton at eta h = 1)
  bool full = false;
  update_proxies(z);
  // -- path phase: eq. 10a-b along each via-point segment
  for (int k = 0; k + 1 < n_via && !full; ++k) {
    const double ds = s_via[k + 1] - s_via[k];
    if (!(ds > 0.0)) continue;
    const Vec3 u0 = via(k), du = (via(k + 1) - u0) / ds;  // eq. 10a
    double s = 0.0, h = h_max;
    while (s < ds * (1.0 - 1e-12) && !full) {
      h = std::min(h, ds - s);
      const Vec3 u = u0 + s * du;
      accumulate(z, u, 2, ev);  // the proxies are at z (updated by the step check)
      // eq. 10b
      Vec5 v;
      if (!solve(ev.hess, -(ev.hess_zu * du + s_.eta * ev.grad), v)) {
        info.status = Status::InvalidInput;
        return info;
      }
      // Step control: bound the motion of every robot point, then reject steps that make a
      // proxy pair penetrate (d < 0) by halving.
      double hk = h;
      const double bound = point_motion_bound(v) * hk;
      if (bound > s_.max_point_step) hk *= s_.max_point_step / bound;
      Vec5 zn = z + hk * v;
      int halv = 0;
      for (; halv < s_.max_halvings; ++halv) {
        update_proxies(zn);
        PotentialEval e0;
        accumulate(zn, u + hk * du, 0, e0);
        ++info.evaluations;
        if (e0.min_distance >= 0.0) break;
        hk *= 0.5;
        zn = z + hk * v;
        ++info.halvings;
      }
      z = zn;
      s += hk;
      ++info.steps;
      info.min_distance = std::min(info.min_distance, ev.min_distance);
      h = std::min(h_max, 2.0 * hk);
      full = !store(s_via[k] + s, z, u0 + s * du);
    }
  }
  // -- settling phase at the final u: Newton steps (eta h = 1, du = 0) with the same step control
  const Vec3 uf = via(n_via - 1);
  evaluate(z, uf, 2, ev);
  ++info.evaluations;
  for (int it = 0; it < s_.settle_max_steps && ev.grad.norm() > s_.settle_tolerance; ++it) {
    Vec5 v;
    if (!solve(ev.hess, -ev.grad, v)) break;
    double t = 1.0;
    const double bound = point_motion_bound(v);
    if (bound > s_.max_point_step) t = s_.max_point_step / bound;
    PotentialEval en;
    Vec5 zn = z + t * v;
    bool accepted = false;
    for (int halv = 0; halv <= s_.max_halvings; ++halv) {
      evaluate(zn, uf, 2, en);
      ++info.evaluations;
      if (en.min_distance >= 0.0 && en.W <= ev.W + 1e-12 * (1.0 + std::fabs(ev.W))) {
        accepted = true;
        break;
      }
      t *= 0.5;
      zn = z + t * v;
      ++info.halvings;
    }
    if (!accepted) {
      evaluate(z, uf, 2, ev);  // restore the proxies of z
      break;
    }
    z = zn;
    ev = en;
    ++info.settle_steps;
    info.min_distance = std::min(info.min_distance, ev.min_distance);
    if (!store(1.0, z, uf)) {
      full = true;
      break;
    }
  }
  info.final_gradient = ev.grad.norm();
  info.levenberg = levenberg_count_;
  info.status = full ? Status::IterationLimit
                     : (info.final_gradient <= s_.settle_tolerance ? Status::Solved : Status::IterationLimit);
  return info;
}

}  // namespace sqam
