// Local planner on the equilibrium manifold (eq. 9-10). See planar_planner.hpp for the model.
#include <sqam/planar_planner.hpp>
#include <sqam/planar_scene.hpp>

#include <sqam/detail/levenberg.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>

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

void paper_pair(const LocalPlannerSettings& s_, const Superquadric2& obs, const Pose2& obs_pose, const Joints& Jt,
                RobotFrame frame, const ProxyPair& pp, const Vec2& p, const Mat25& J, int order,
                PotentialEval& out) noexcept {
  // The paper's pair potential (sec. 3.4 (1)): W_ij = k(e) b, e = F_j(p_i) - d', b = |p_i - p_j|^2 / 2,
  // p_i at its frozen place in its robot frame, p_j fixed. With g = J^T grad F, dJ = J^T delta:
  //   d_z W  = k' b g + k dJ
  //   d2_zz W = k'' b g g^T + k' (g dJ^T + dJ g^T) + k' b J^T hess F J + k J^T J + sum_c w_c d2p_c/dz2,
  //   w = k delta + k' b grad F
  SQEval2 ev;
  obs.eval_world(obs_pose, p, ev, std::min(order, 2));
  const Vec2 delta = p - pp.p_obstacle;
  const double r = delta.norm();
  const double d = s_.proxy_flow ? (ev.F < 0.0 ? -r : r) : pp.normal.dot(pp.p_obstacle - p);
  out.min_distance = std::min(out.min_distance, d);
  const double b = 0.5 * r * r;
  double k, dk, ddk;
  proxy_stiffness(s_, ev.F - s_.margin, k, dk, ddk);
  out.W_px += k * b;
  if (order < 1) return;
  const Vec2 gF = ev.grad_F();
  const Vec5 g = J.transpose() * gF;
  const Vec5 dJ = J.transpose() * delta;
  out.grad.noalias() += (dk * b) * g + k * dJ;
  if (order < 2) return;
  out.hess.noalias() += (ddk * b) * g * g.transpose();
  out.hess.noalias() += dk * (g * dJ.transpose() + dJ * g.transpose());
  out.hess.noalias() += (dk * b) * J.transpose() * ev.hess_F() * J;
  out.hess.noalias() += k * J.transpose() * J;
  add_point_curvature(Jt, frame, p, k * delta + (dk * b) * gF, out.hess);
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
  if (!(st.alpha > 0.0) || !std::isfinite(st.alpha)) return bad("planner.alpha", st.alpha);
  if (!(st.proxy_point_step > 0.0) || !std::isfinite(st.proxy_point_step))
    return bad("local_planner.proxy_point_step", st.proxy_point_step);
  if (st.proxy_substeps < 1 || st.proxy_substeps > 100000) return bad("local_planner.proxy_substeps", st.proxy_substeps);
  if (st.proxy_flow && !st.paper_potential)
    return bad("local_planner.proxy_flow (eq. 10c needs local_planner.paper_potential = true)", 1.0);
  return {};
}

ValidationError PlanarPlanner::init(const AerialManipulator& am, const LocalPlannerSettings& st,
                                    const Superquadric2* obstacles, const Pose2* poses, int count) noexcept {
  const int max_count = std::numeric_limits<int>::max() / kNumRobotSQs;  // slots fit an int: no capacity
  if (count < 0 || count > max_count || (count > 0 && (!obstacles || !poses)))
    return ValidationError{Error::InvalidDimension, "obstacles", -1, static_cast<double>(count)};
  const ValidationError es = validate(st);
  if (!es.ok()) return es;
  const ValidationError ev = validate_planar_obstacles(obstacles, poses, count, max_count);
  if (!ev.ok()) return ev;
  am_ = am;
  s_ = st;
  m_ = 0;
  try {  // set-up allocates: the storage of the count obstacles, their pairs and the grid
    obs_.assign(obstacles, obstacles + count);
    obs_pose_.assign(poses, poses + count);
    obs_radius_.assign(static_cast<size_t>(count), 0.0);
    pairs_.assign(static_cast<size_t>(kNumRobotSQs) * static_cast<size_t>(count), ProxyPair{});
    active_.assign(pairs_.size(), 0);
    cand_.assign(static_cast<size_t>(count), 0);
    planar_bounds(am, obstacles, count, obs_radius_.data(), robot_radius_.data(), reach_);
    std::vector<double> x(static_cast<size_t>(count)), y(x.size()), r(x.size());
    for (int j = 0; j < count; ++j) {
      x[j] = poses[j].t.x();
      y[j] = poses[j].t.y();
      r[j] = obs_radius_[j] + cull_reach(j) + 1e-6;  // + 1 um: the rule decides at the boundary
    }
    grid_.build(x.data(), y.data(), r.data(), count);
  } catch (const std::bad_alloc&) {
    return ValidationError{Error::InvalidDimension, "obstacles", -1, static_cast<double>(count)};
  }
  m_ = count;
  reset();
  return {};
}

void PlanarPlanner::reset() noexcept {
  std::fill(pairs_.begin(), pairs_.end(), ProxyPair{});
  n_active_ = 0;
  levenberg_count_ = 0;
}

double PlanarPlanner::cull_reach(int j) const noexcept {
  const double L = s_.margin + s_.cull_distance;  // metric: culled iff lb > d' + cull_distance
  if (!s_.paper_potential) return L;
  // F_lb = (1 + lb / rho_j)^(2 / eps_j) - 1 <= L  <=>  lb <= rho_j ((1 + L)^(eps_j / 2) - 1)
  return obs_radius_[j] * std::expm1(0.5 * obs_[j].eps() * std::log1p(L));
}

bool PlanarPlanner::culled(double lb, int j) const noexcept {
  if (!s_.paper_potential) return lb - s_.margin > s_.cull_distance;
  // F_j >= (1 + lb / rho_j)^(2 / eps_j) - 1 at every point of the robot SQ (header comment)
  if (!(lb > 0.0)) return false;
  const double F_lb = std::expm1((2.0 / obs_[j].eps()) * std::log1p(lb / obs_radius_[j]));
  return F_lb - s_.margin > s_.cull_distance;
}

namespace {
/// d p / d gamma of eq. 4 (2D) with |cos|, |sin| floored at 1e-12: the signed power's derivative
/// is unbounded at cos = 0 or sin = 0 for eps < 1; the floor keeps the flow's sub-steps finite
/// (the positions come from the exact surface()).
Vec2 flow_tangent(const Superquadric2& sq, double g) noexcept {
  const double c = std::cos(g), sn = std::sin(g), e = sq.eps();
  const double ac = std::max(std::fabs(c), 1e-12), as = std::max(std::fabs(sn), 1e-12);
  return Vec2(-sq.a()[0] * e * std::pow(ac, e - 1.0) * sn, sq.a()[1] * e * std::pow(as, e - 1.0) * c);
}
}  // namespace

void PlanarPlanner::place_flow_proxy(ProxyPair& pp, int i, int j, const Pose2& P_i, const Vec2& joint,
                                     const Mat2& R_f) const noexcept {
  pp.p_robot = P_i.R * am_.planar_sq(i).surface(pp.gamma_robot) + P_i.t;
  pp.p_obstacle = obs_pose_[j].R * obs_[j].surface(pp.gamma_obstacle) + obs_pose_[j].t;
  const Vec2 dlt = pp.p_obstacle - pp.p_robot;
  SQEval2 ev;
  obs_[j].eval_world(obs_pose_[j], pp.p_robot, ev, 0);
  const double r = dlt.norm();
  pp.distance = ev.F < 0.0 ? -r : r;  // sign(F_j(p_i)) |p_i - p_j| (header comment)
  pp.normal = r > 0.0 ? Vec2(dlt / r) : Vec2::UnitX();
  if (ev.F < 0.0) pp.normal = -pp.normal;
  pp.r_local = R_f.transpose() * (pp.p_robot - joint);
}

void PlanarPlanner::init_proxies(const Vec5& z) noexcept {
  std::array<Pose2, kNumRobotSQs> P;
  planar_poses(am_, z, P);
  for (int i = 0; i < kNumRobotSQs; ++i)
    for (int j = 0; j < m_; ++j) {
      ProxyPair& pp = pairs_[slot(i, j)];
      const ClosestPoints2 r = closest_points(am_.planar_sq(i), P[i], obs_[j], obs_pose_[j], nullptr);
      pp.gamma_robot = am_.planar_sq(i).gamma_of(P[i].R.transpose() * (r.point_a - P[i].t));
      pp.gamma_obstacle = obs_[j].gamma_of(obs_pose_[j].R.transpose() * (r.point_b - obs_pose_[j].t));
      pp.gamma_valid = true;
    }
  update_proxies(z);
}

void PlanarPlanner::update_proxies(const Vec5& z) noexcept {
  std::array<Pose2, kNumRobotSQs> P;
  planar_poses(am_, z, P);
  const Joints J = joints(am_, z);
  for (int k = 0; k < n_active_; ++k) pairs_[active_[k]].active = false;
  n_active_ = 0;
  // the obstacles that can hold a non-culled pair (ascending); the others are culled with every robot SQ
  const int nc = n_cand_ = grid_.query_around(P, robot_radius_.data(), kNumRobotSQs, cand_.data());
  for (int i = 0; i < kNumRobotSQs; ++i) {
    const Superquadric2& sq = am_.planar_sq(i);
    const int f = static_cast<int>(frame_of_sq(i));
    for (int c = 0; c < nc; ++c) {
      const int j = cand_[c];
      ProxyPair& pp = pairs_[slot(i, j)];
      const double lb = (P[i].t - obs_pose_[j].t).norm() - robot_radius_[i] - obs_radius_[j];
      if (culled(lb, j)) continue;
      active_[n_active_++] = slot(i, j);
      pp.active = true;
      if (s_.proxy_flow) {  // eq. 10c: the proxies are state; place them at z
        if (!pp.gamma_valid) {  // first evaluation of this pair (outside run(), which initializes all)
          const ClosestPoints2 r = closest_points(sq, P[i], obs_[j], obs_pose_[j], nullptr);
          pp.gamma_robot = sq.gamma_of(P[i].R.transpose() * (r.point_a - P[i].t));
          pp.gamma_obstacle = obs_[j].gamma_of(obs_pose_[j].R.transpose() * (r.point_b - obs_pose_[j].t));
          pp.gamma_valid = true;
        }
        place_flow_proxy(pp, i, j, P[i], J.j[f], J.R[f]);
        continue;
      }
      const ClosestPoints2 r = closest_points(sq, P[i], obs_[j], obs_pose_[j], pp.warm.valid ? &pp.warm : nullptr);
      pp.warm = r.warm;
      pp.distance = r.distance;
      pp.p_robot = r.point_a;
      Vec2 n = r.normal;
      if (!(n.squaredNorm() > 0.5)) {  // degenerate (touching at a kink): towards the obstacle centre
        const Vec2 cj = obs_pose_[j].t - r.point_a;
        n = cj.squaredNorm() > 0 ? Vec2(cj.normalized()) : Vec2::UnitX();
      }
      pp.normal = n;
      pp.p_obstacle = pp.p_robot + pp.distance * n;
      pp.r_local = J.R[f].transpose() * (pp.p_robot - J.j[f]);
    }
  }
}

double PlanarPlanner::flow_energy(int i, int j, const Pose2& P_i, double gi, double gj) const noexcept {
  const Vec2 pi = P_i.R * am_.planar_sq(i).surface(gi) + P_i.t;
  const Vec2 pj = obs_pose_[j].R * obs_[j].surface(gj) + obs_pose_[j].t;
  SQEval2 ev;
  obs_[j].eval_world(obs_pose_[j], pi, ev, 0);
  double k, dk, ddk;
  proxy_stiffness(s_, ev.F - s_.margin, k, dk, ddk);
  return 0.5 * k * (pi - pj).squaredNorm();
}

int PlanarPlanner::flow_proxies(const Vec5& z, double ds, int& capped) noexcept {
  // eq. 10c, dGamma/ds = -alpha d_gamma W with W_px = 1/2 k(F_j(p_i) - d') |p_i - p_j|^2 (z held):
  //   dW/dgamma_i = (k' b grad F_j(p_i) + k delta) . dp_i/dgamma_i,  dW/dgamma_j = -k delta . dp_j/dgamma_j
  // (delta = p_i - p_j, b = |delta|^2 / 2); W_tgt and W_post do not depend on Gamma.
  int taken = 0;
  if (!s_.proxy_flow || !(ds > 0.0)) return taken;
  std::array<Pose2, kNumRobotSQs> P;
  planar_poses(am_, z, P);
  for (int a = 0; a < n_active_; ++a) {  // culled pairs: k = k_min, their flow is negligible
    const int i = active_[a] / m_, j = active_[a] % m_;
    const Superquadric2& sq = am_.planar_sq(i);
    ProxyPair& pp = pairs_[active_[a]];
    if (!pp.gamma_valid) continue;
    double rem = ds;
    int n = 0;
    for (; rem > 0.0 && n < s_.proxy_substeps; ++n) {
      const Vec2 pi = P[i].R * sq.surface(pp.gamma_robot) + P[i].t;
      const Vec2 ti = P[i].R * flow_tangent(sq, pp.gamma_robot);
      const Vec2 pj = obs_pose_[j].R * obs_[j].surface(pp.gamma_obstacle) + obs_pose_[j].t;
      const Vec2 tj = obs_pose_[j].R * flow_tangent(obs_[j], pp.gamma_obstacle);
      SQEval2 ev;
      obs_[j].eval_world(obs_pose_[j], pi, ev, 1);
      double k, dk, ddk;
      proxy_stiffness(s_, ev.F - s_.margin, k, dk, ddk);
      const Vec2 delta = pi - pj;
      const double b = 0.5 * delta.squaredNorm();
      const Vec2 gF = ev.grad_F();
      const double ri = -s_.alpha * (dk * b * gF + k * delta).dot(ti);
      const double rj = s_.alpha * k * delta.dot(tj);
      const double motion = std::max(std::fabs(ri) * ti.norm(), std::fabs(rj) * tj.norm());  // [m per unit s]
      double h = rem;
      if (motion * h > s_.proxy_point_step) h = s_.proxy_point_step / motion;
      if (!std::isfinite(h) || !std::isfinite(ri) || !std::isfinite(rj)) break;
      // Descent safeguard of the explicit step (a gradient flow never raises W): halve h until
      // the pair's W does not increase; a pair stationary to round-off stops for this step.
      const double W0 = k * b;
      bool ok = false;
      for (int half = 0; half <= 8 && !ok; ++half, h *= 0.5)
        ok = flow_energy(i, j, P[i], wrap_pi(pp.gamma_robot + h * ri), wrap_pi(pp.gamma_obstacle + h * rj)) <=
             W0 + 1e-14 * std::fabs(W0);
      if (!ok) break;
      h *= 2.0;  // undo the loop's last halving
      pp.gamma_robot = wrap_pi(pp.gamma_robot + h * ri);
      pp.gamma_obstacle = wrap_pi(pp.gamma_obstacle + h * rj);
      rem -= h;
    }
    taken += n;
    if (rem > 0.0) ++capped;
  }
  update_proxies(z);
  return taken;
}

void PlanarPlanner::accumulate(const Vec5& z, const Vec3& u, int order, PotentialEval& out) const noexcept {
  out = PotentialEval{};
  out.min_distance = 1e300;
  const Joints Jt = joints(am_, z);
  Vec2 p;
  Mat25 J;
  // -- proxy potential W_px (frozen proxies): the active pairs, i-major, j ascending
  for (int a = 0; a < n_active_; ++a) {
    const int i = active_[a] / m_, j = active_[a] % m_;
    const RobotFrame frame = frame_of_sq(i);
    const ProxyPair& pp = pairs_[active_[a]];
    ++out.active_pairs;
    planar_point(am_, frame, pp.r_local, z, p, J);
    if (s_.paper_potential) {
      paper_pair(s_, obs_[j], obs_pose_[j], Jt, frame, pp, p, J, order, out);
      continue;
    }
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

bool PlanarPlanner::settle_step(Vec5& z, const Vec3& uf, PotentialEval& ev, LocalPlanInfo& info) noexcept {
  // One Newton step (eta h = 1, du = 0) with the path phase's step bound, accepted only if W does
  // not increase and nothing penetrates (halving up to max_halvings times).
  Vec5 v;
  if (!solve(ev.hess, -ev.grad, v)) return false;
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
    return false;
  }
  z = zn;
  ev = en;
  if (s_.proxy_flow) {  // a settling step is eta h = t of eq. 10b: the proxies flow over h = t / eta (eq. 10c)
    info.proxy_substeps += flow_proxies(z, t / s_.eta, info.proxy_capped);
    evaluate(z, uf, 2, ev);
    ++info.evaluations;
  }
  ++info.settle_steps;
  info.min_distance = std::min(info.min_distance, ev.min_distance);
  return true;
}

bool PlanarPlanner::Samples::store(double s_row, const Vec5& z_row, const Vec3& u_row) noexcept {
  if (count >= capacity) return false;
  s[count] = s_row;
  for (int c = 0; c < 5; ++c) z[5 * count + c] = z_row[c];
  for (int c = 0; c < 3; ++c) u[3 * count + c] = u_row[c];
  ++count;
  return true;
}

Status PlanarPlanner::integrate_segment(Vec5& z, const Vec3& u0, const Vec3& u1, double s0, double ds, Samples& out,
                                        LocalPlanInfo& info) noexcept {
  const Vec3 du = (u1 - u0) / ds;  // eq. 10a
  const double h_max = 1.0 / s_.eta;  // eta h <= 1: the correction never overshoots (Newton at eta h = 1)
  PotentialEval ev;
  double s = 0.0, h = h_max;
  while (s < ds * (1.0 - 1e-12)) {
    h = std::min(h, ds - s);
    const Vec3 u = u0 + s * du;
    accumulate(z, u, 2, ev);  // the proxies are at z (updated by the step check)
    // eq. 10b
    Vec5 v;
    if (!solve(ev.hess, -(ev.hess_zu * du + s_.eta * ev.grad), v)) return Status::InvalidInput;
    // Step control: bound the motion of every robot point, then reject steps that make a
    // proxy pair penetrate (d < 0) by halving.
    double hk = h;
    const double bound = point_motion_bound(v) * hk;
    if (bound > s_.max_point_step) hk *= s_.max_point_step / bound;
    Vec5 zn = z + hk * v;
    for (int halv = 0; halv < s_.max_halvings; ++halv) {
      update_proxies(zn);
      PotentialEval e0;
      accumulate(zn, u + hk * du, 0, e0);
      ++info.evaluations;
      if (e0.min_distance >= 0.0) break;
      hk *= 0.5;
      zn = z + hk * v;
      ++info.halvings;
    }
    // A state that penetrates whatever the step (every halving rejected) shrinks h by 2^11 per
    // step: once s no longer advances the path phase stops (stalled; no settling).
    if (!(s0 + (s + hk) > s0 + s)) {
      info.stalled = true;
      return Status::IterationLimit;
    }
    z = zn;
    // eq. 10c over the same step, z held (the proxies then sit at z for the next step)
    if (s_.proxy_flow) info.proxy_substeps += flow_proxies(z, hk, info.proxy_capped);
    s += hk;
    ++info.steps;
    info.min_distance = std::min(info.min_distance, ev.min_distance);
    h = std::min(h_max, 2.0 * hk);
    if (!out.store(s0 + s, z, u0 + s * du)) return Status::IterationLimit;
  }
  return Status::Solved;
}

bool PlanarPlanner::settle(Vec5& z, const Vec3& uf, PotentialEval& ev, Samples& out, LocalPlanInfo& info) noexcept {
  for (int it = 0; it < s_.settle_max_steps && ev.grad.norm() > s_.settle_tolerance; ++it) {
    if (!settle_step(z, uf, ev, info)) break;
    if (!out.store(1.0, z, uf)) return false;
  }
  return true;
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
  Samples out{s_out, z_out, u_out, capacity};
  Vec5 z = z0;
  info.min_distance = 1e300;
  out.store(s_via[0], z, via(0));
  if (s_.proxy_flow) init_proxies(z);  // Gamma(0): the closest points of every pair at z0
  else update_proxies(z);
  // -- path phase: eq. 10a-b along each via-point segment
  Status path = Status::Solved;
  for (int k = 0; k + 1 < n_via && path == Status::Solved; ++k) {
    const double ds = s_via[k + 1] - s_via[k];
    if (ds > 0.0) path = integrate_segment(z, via(k), via(k + 1), s_via[k], ds, out, info);
  }
  info.samples = out.count;
  if (path == Status::InvalidInput) {  // no Newton direction (non-finite W)
    info.status = Status::InvalidInput;
    return info;
  }
  bool full = path != Status::Solved;  // the samples are full, or the path stalled
  // -- settling phase at the final u (none after a stall: its state penetrates)
  const Vec3 uf = via(n_via - 1);
  PotentialEval ev;
  evaluate(z, uf, 2, ev);
  ++info.evaluations;
  if (!full) full = !settle(z, uf, ev, out, info);
  info.samples = out.count;
  info.final_gradient = ev.grad.norm();
  info.levenberg = levenberg_count_;
  info.status = (full || info.stalled || info.final_gradient > s_.settle_tolerance) ? Status::IterationLimit
                                                                                    : Status::Solved;
  return info;
}

}  // namespace sqam
