// The 3D local planner on the equilibrium manifold (eq. 7-10). See whole_body_planner.hpp for the
// model; python/sqam_tools/planner/whole_body.py is the reference it is tested against.
#include <sqam/whole_body_planner.hpp>

#include <sqam/detail/levenberg.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>
#include <vector>

namespace sqam {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// numpy's remainder(a + pi, 2 pi) - pi: the heading error in [-pi, pi) as the reference wraps it
/// (fmod, shifted into the divisor's sign).
inline double wrap_heading(double a) noexcept {
  const double b = 2.0 * kPi;
  double mod = std::fmod(a + kPi, b);
  if (mod != 0.0) {
    if (mod < 0.0) mod += b;
  } else {
    mod = 0.0;
  }
  return mod - kPi;
}

/// Robot SQ i's frame: 0 body (propellers), 1 link 1, 2 link 2.
inline int frame_of(int i) noexcept { return i < kNumRotors ? 0 : i - kNumRotors + 1; }

/// The chain at z: body centre p, joint-1/2 centre m, joint 3 j2, end-effector e, the pitch axis
/// a2 = Rz(psi + theta1) e_y and joint 3's axis a3 = R1 e_z (world).
struct Chain {
  Vec3 p, m, j2, e, a2, a3;
};

Chain chain_at(const ArmSettings& arm, const Vec7& z) noexcept {
  const double c0 = std::cos(z[3]), s0 = std::sin(z[3]);
  const double c1 = std::cos(z[3] + z[4]), s1 = std::sin(z[3] + z[4]);
  const double c2 = std::cos(z[5]), s2 = std::sin(z[5]);
  const double c3 = std::cos(z[6]), s3 = std::sin(z[6]);
  Mat3 Rz1, Ry2, Rz3;
  Rz1 << c1, -s1, 0.0, s1, c1, 0.0, 0.0, 0.0, 1.0;
  Ry2 << c2, 0.0, s2, 0.0, 1.0, 0.0, -s2, 0.0, c2;
  Rz3 << c3, -s3, 0.0, s3, c3, 0.0, 0.0, 0.0, 1.0;
  const Mat3 R1 = Rz1 * Ry2;
  const Mat3 R2 = R1 * Rz3;
  const Vec3& r = arm.mount;
  Chain c;
  c.p = z.head<3>();
  c.m = c.p + Vec3(c0 * r[0] - s0 * r[1], s0 * r[0] + c0 * r[1], r[2]);
  c.j2 = c.m + arm.link_lengths[0] * R1.col(0);
  c.e = c.j2 + arm.link_lengths[1] * R2.col(0);
  c.a2 = Rz1.col(1);
  c.a3 = R1.col(2);
  return c;
}

/// The 3x7 Jacobian of a world point x attached to `frame` (header: J_i).
void point_jacobian(const Chain& c, int frame, const Vec3& x, Mat37& J) noexcept {
  J.setZero();
  J(0, 0) = J(1, 1) = J(2, 2) = 1.0;
  J(0, 3) = c.p[1] - x[1];  // psi: e_z x (x - p)
  J(1, 3) = x[0] - c.p[0];
  if (frame >= 1) {
    const Vec3 rm = x - c.m;
    J(0, 4) = -rm[1];  // theta1: e_z x (x - m)
    J(1, 4) = rm[0];
    J.col(5) = c.a2.cross(rm);  // theta2: a2 x (x - m)
  }
  if (frame == 2) J.col(6) = c.a3.cross(x - c.j2);  // theta3: a3 x (x - j2)
}

void eef_of(const Chain& c, const Vec7& z, Vec4& eef, Mat47* J) noexcept {
  eef << c.e[0], c.e[1], c.e[2], z[3] + z[4] + z[6];
  if (!J) return;
  Mat37 Jp;
  point_jacobian(c, 2, c.e, Jp);
  J->topRows<3>() = Jp;
  J->row(3) << 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0;
}

/// Radius of the disc about the centre's (x, y) that holds the top view of the box R [-a, a]:
/// the largest horizontal distance of its corners (the box is their hull).
double top_view_radius(const Vec3& a, const Mat3& R) noexcept {
  double r = 0.0;
  for (int k = 0; k < 8; ++k) {
    const Vec3 corner((k & 1 ? 1.0 : -1.0) * a[0], (k & 2 ? 1.0 : -1.0) * a[1], (k & 4 ? 1.0 : -1.0) * a[2]);
    r = std::max(r, (R * corner).head<2>().norm());
  }
  return r;
}

}  // namespace

ValidationError validate(const WholeBodySettings& s) noexcept {
  if (!(s.k_pitch >= 0.0) || !std::isfinite(s.k_pitch))
    return ValidationError{Error::InvalidParameter, "whole_body.k_pitch", -1, s.k_pitch};
  if (s.max_steps < 1)
    return ValidationError{Error::InvalidParameter, "whole_body.max_steps", -1, static_cast<double>(s.max_steps)};
  return {};
}

void whole_body_eef(const AerialManipulator& am, const Vec7& z, Vec4& eef, Mat47* J) noexcept {
  eef_of(chain_at(am.settings().arm, z), z, eef, J);
}

ValidationError WholeBodyPlanner::init(const AerialManipulator& am, const LocalPlannerSettings& st,
                                       const WholeBodySettings& wb, const Superquadric3* obstacles,
                                       const Pose3* poses, int count) noexcept {
  const int max_count = std::numeric_limits<int>::max() / kNumRobotSQs;  // slots fit an int: no capacity
  if (count < 0 || count > max_count || (count > 0 && (!obstacles || !poses)))
    return ValidationError{Error::InvalidDimension, "obstacles", -1, static_cast<double>(count)};
  const ValidationError es = validate(st);
  if (!es.ok()) return es;
  const ValidationError ew = validate(wb);
  if (!ew.ok()) return ew;
  for (int j = 0; j < count; ++j) {
    const ValidationError e = validate_pose(poses[j]);
    if (!e.ok()) return ValidationError{e.code, "obstacle_poses", j, e.value};
  }
  initialized_ = false;
  am_ = am;
  s_ = st;
  wb_ = wb;
  m_ = 0;
  try {  // set-up allocates: the obstacles, the warm starts and pairs of 8 x count, the grid
    obs_.assign(obstacles, obstacles + count);
    obs_pose_.assign(poses, poses + count);
    obs_a_.resize(static_cast<size_t>(count));
    warm_.assign(static_cast<size_t>(kNumRobotSQs) * static_cast<size_t>(count), ProximityWarmStart<3>{});
    pairs_.assign(warm_.size(), WholeBodyProxy{});
    cand_.assign(static_cast<size_t>(count), 0);
    std::vector<double> x(static_cast<size_t>(count)), y(x.size()), r(x.size());
    for (int j = 0; j < count; ++j) {
      obs_a_[j] = obstacles[j].a();
      x[j] = poses[j].t.x();
      y[j] = poses[j].t.y();
      r[j] = top_view_radius(obstacles[j].a(), poses[j].R) + st.margin + st.cull_distance + 1e-6;  // + 1 um: the rule decides
    }
    grid_.build(x.data(), y.data(), r.data(), count);
  } catch (const std::bad_alloc&) {
    return ValidationError{Error::InvalidDimension, "obstacles", -1, static_cast<double>(count)};
  }
  m_ = count;
  for (int i = 0; i < kNumRobotSQs; ++i) robot_radius_[i] = am.robot_sq(i).a().norm();
  const auto& arm = am.settings().arm;
  K_ << st.K_tgt[0], st.K_tgt[1], st.K_tgt[0], st.K_tgt[2];
  reach_ = std::hypot(std::hypot(arm.mount[0], arm.mount[1]) + arm.link_lengths.sum(), arm.mount[2]);
  reset();
  initialized_ = true;
  return {};
}

void WholeBodyPlanner::reset() noexcept {
  std::fill(warm_.begin(), warm_.end(), ProximityWarmStart<3>{});
  n_pairs_ = 0;
}

void WholeBodyPlanner::update_proxies(const Vec7& z) noexcept {
  ++updates_;
  n_pairs_ = 0;
  n_cand_ = 0;
  if (m_ == 0) return;
  Vec6 q;
  q << z[0], z[1], z[2], 0.0, 0.0, z[3];
  std::array<Pose3, kNumRobotSQs> P;
  robot_sq_poses(am_, q, z.segment<3>(4), P);
  // the obstacles that can hold a non-culled pair (ascending, the top view of the robot SQs' spheres);
  // the others are culled with every robot SQ
  n_cand_ = grid_.query_around(P, robot_radius_.data(), kNumRobotSQs, cand_.data());
  for (int c = 0; c < n_cand_; ++c) {
    const int j = cand_[c];
    const Pose3& T = obs_pose_[j];
    for (int i = 0; i < kNumRobotSQs; ++i) {
      // lower bound: the robot SQ's bounding sphere against the obstacle's box
      const Vec3 loc = T.R.transpose() * (P[i].t - T.t);
      const double lb = (loc.cwiseAbs() - obs_a_[j]).cwiseMax(0.0).norm() - robot_radius_[i];
      if (!(lb - s_.margin <= s_.cull_distance)) continue;
      ProximityWarmStart<3>& w = warm_[static_cast<size_t>(j) * kNumRobotSQs + i];
      const ClosestPoints3 r = closest_points(am_.robot_sq(i), P[i], obs_[j], T, w.valid ? &w : nullptr);
      w = r.warm;
      WholeBodyProxy& pp = pairs_[n_pairs_++];
      pp.robot = i;
      pp.obstacle = j;
      pp.distance = r.distance;
      pp.point = r.point_a;
      Vec3 n = r.normal;
      if (!(n.squaredNorm() > 0.5)) {  // degenerate: towards the obstacle centre
        const Vec3 cj = T.t - r.point_a;
        n = cj / std::max(cj.norm(), 1e-300);
      }
      pp.normal = n;
    }
  }
}

void WholeBodyPlanner::add_pairs(const Vec7& z, int order, WholeBodyEval& out) const noexcept {
  const Chain c = chain_at(am_.settings().arm, z);
  Mat37 J;
  for (int k = 0; k < n_pairs_; ++k) {
    const WholeBodyProxy& pp = pairs_[k];
    ++out.active_pairs;
    out.min_distance = std::min(out.min_distance, pp.distance);
    const double e = pp.distance - s_.margin;  // eq. 7
    double kk, dk, ddk;
    proxy_stiffness(s_, e, kk, dk, ddk);
    out.W_px += 0.5 * kk * e * e;
    if (order < 1) continue;
    point_jacobian(c, frame_of(pp.robot), pp.point, J);
    const Eigen::Matrix<double, 1, 7> nJ = pp.normal.transpose() * J;  // d d / dz = -n^T J
    out.grad.noalias() -= (0.5 * dk * e * e + kk * e) * nJ.transpose();
    if (order < 2) continue;
    out.hess.noalias() += (0.5 * ddk * e * e + 2.0 * dk * e) * (nJ.transpose() * nJ);
    out.hess.noalias() += kk * (J.transpose() * J);
  }
}

void WholeBodyPlanner::evaluate_frozen(const Vec7& z, const Vec4& u, int order, WholeBodyEval& out) const noexcept {
  out = WholeBodyEval{};
  out.min_distance = kInf;
  add_pairs(z, order, out);  // W_px (eq. 7)
  // W_tgt (eq. 8) on the end-effector [p_EEF; psi + theta1 + theta3]
  Vec4 ze;
  Mat47 Je;
  whole_body_eef(am_, z, ze, order >= 1 ? &Je : nullptr);
  Vec4 r = u - ze;
  r[3] = wrap_heading(r[3]);
  const Vec4 Kr = K_.cwiseProduct(r);
  out.W_tgt = 0.5 * r.dot(Kr);
  // W_post: the posture springs on theta1, theta3 (k_post) and theta2 (k_pitch)
  const Vec3 kp(s_.k_post, wb_.k_pitch, s_.k_post);
  const Vec3 th = z.tail<3>();
  out.W_post = 0.5 * kp.dot(th.cwiseProduct(th));
  out.W = out.W_px + out.W_tgt + out.W_post;
  if (order < 1) return;
  out.grad.noalias() -= Je.transpose() * Kr;
  out.grad.tail<3>() += kp.cwiseProduct(th);
  if (order < 2) return;
  out.hess.noalias() += Je.transpose() * K_.asDiagonal() * Je;
  out.hess.diagonal().tail<3>() += kp;
  out.hess_zu.noalias() = -(Je.transpose() * K_.asDiagonal());
}

void WholeBodyPlanner::evaluate(const Vec7& z, const Vec4& u, int order, WholeBodyEval& out) noexcept {
  update_proxies(z);
  evaluate_frozen(z, u, order, out);
}

double WholeBodyPlanner::motion_bound(const Vec7& dz) const noexcept {
  const auto& l = am_.settings().arm.link_lengths;
  const Vec7 a = dz.cwiseAbs();
  return dz.head<3>().norm() + reach_ * a[3] + (l[0] + l[1]) * (a[4] + a[5]) + l[1] * a[6];
}

bool WholeBodyPlanner::solve(const Mat7& H, const Vec7& rhs, Vec7& v, bool& shifted) const noexcept {
  return detail::levenberg_direction(H, rhs, s_.mu_min, v, shifted);  // H + mu I, mu = mu_min - lambda_min
}

/// The caller's output rows.
struct WholeBodyPlanner::Buffers {
  int capacity = 0;
  double* s = nullptr;
  double* z = nullptr;
  double* u = nullptr;
  int rows = 0;
  bool store(double sv, const Vec7& zv, const Vec4& uv) noexcept {
    if (rows >= capacity) return false;
    s[rows] = sv;
    for (int c = 0; c < 7; ++c) z[7 * rows + c] = zv[c];
    for (int c = 0; c < 4; ++c) u[4 * rows + c] = uv[c];
    ++rows;
    return true;
  }
};

ValidationError WholeBodyPlanner::check_run_input(const Vec7& z0, const double* u_via, const double* s_via, int n_via,
                                                  int capacity, const double* s_out, const double* z_out,
                                                  const double* u_out) const noexcept {
  auto bad = [](const char* field, double v, int idx = -1, Error code = Error::InvalidDimension) {
    return ValidationError{code, field, idx, v};
  };
  if (n_via < 2 || n_via > kPlannerMaxVia || !u_via || !s_via) return bad("u_via", n_via);
  if (capacity < 2 || capacity > kPlannerMaxSamples || !s_out || !z_out || !u_out) return bad("capacity", capacity);
  for (int c = 0; c < 7; ++c)
    if (!std::isfinite(z0[c])) return bad("z0", z0[c], c, Error::NonFiniteInput);
  for (int k = 0; k < n_via; ++k) {
    for (int c = 0; c < 4; ++c)
      if (!std::isfinite(u_via[4 * k + c])) return bad("u_via", u_via[4 * k + c], 4 * k + c, Error::NonFiniteInput);
    if (!std::isfinite(s_via[k])) return bad("s_via", s_via[k], k, Error::NonFiniteInput);
    if (k > 0 && s_via[k] < s_via[k - 1]) return bad("s_via", s_via[k], k, Error::InvalidParameter);  // decreasing
  }
  return {};
}

bool WholeBodyPlanner::path_phase(Vec7& z, const double* u_via, const double* s_via, int n_via, Buffers& b,
                                  WholeBodyPlanInfo& info) noexcept {
  auto via = [&](int k) { return Vec4(u_via[4 * k], u_via[4 * k + 1], u_via[4 * k + 2], u_via[4 * k + 3]); };
  const double h_max = 1.0 / s_.eta;  // eta h <= 1: the correction never overshoots
  WholeBodyEval ev;
  for (int k = 0; k + 1 < n_via; ++k) {
    const double ds = s_via[k + 1] - s_via[k];
    if (!(ds > 0.0)) continue;
    const Vec4 u0 = via(k);
    Vec4 du = (via(k + 1) - u0) / ds;  // eq. 10a: du/ds along the segment
    du[3] = wrap_heading(u_via[4 * (k + 1) + 3] - u_via[4 * k + 3]) / ds;
    double s = 0.0, h = h_max;
    while (s < ds * (1.0 - 1e-12)) {
      h = std::min(h, ds - s);
      const Vec4 u = u0 + s * du;
      evaluate_frozen(z, u, 2, ev);  // the proxies are at z (updated by the step check)
      info.min_distance = std::min(info.min_distance, ev.min_distance);
      Vec7 v;  // eq. 10b
      bool shifted = false;
      if (!solve(ev.hess, -(ev.hess_zu * du + s_.eta * ev.grad), v, shifted)) {
        info.status = Status::IterationLimit;  // a non-finite direction: keep the last iterate
        return true;
      }
      info.levenberg += shifted ? 1 : 0;
      // step control: bound every robot point's motion, then halve while a pair penetrates
      double hk = h;
      const double bound = motion_bound(v) * hk;
      if (bound > s_.max_point_step) hk *= s_.max_point_step / bound;
      Vec7 zn = z + hk * v;
      for (int halv = 0; halv < s_.max_halvings; ++halv) {
        update_proxies(zn);
        double dmin = kInf;
        for (int p = 0; p < n_pairs_; ++p) dmin = std::min(dmin, pairs_[p].distance);
        if (dmin >= 0.0) break;
        hk *= 0.5;
        zn = z + hk * v;
        ++info.halvings;
      }
      z = zn;
      s += hk;
      ++info.steps;
      h = std::min(h_max, 2.0 * hk);
      if (!b.store(s_via[k] + s, z, u0 + s * du)) return false;
      if (info.steps >= wb_.max_steps) {
        info.status = Status::IterationLimit;
        return true;
      }
    }
  }
  return true;
}

void WholeBodyPlanner::settle_phase(Vec7& z, const Vec4& uf, Buffers& b, WholeBodyPlanInfo& info) noexcept {
  WholeBodyEval ev, en;
  evaluate_frozen(z, uf, 2, ev);
  info.min_distance = std::min(info.min_distance, ev.min_distance);
  for (int it = 0; it < s_.settle_max_steps; ++it) {
    if (ev.grad.norm() <= s_.settle_tolerance) break;
    Vec7 v;
    bool shifted = false;
    if (!solve(ev.hess, -ev.grad, v, shifted)) break;
    double t = 1.0;  // Newton (eta h = 1, du = 0) with the path phase's point bound
    const double bound = motion_bound(v);
    if (bound > s_.max_point_step) t = s_.max_point_step / bound;
    Vec7 zn = z;
    bool accepted = false;
    for (int halv = 0; halv <= s_.max_halvings; ++halv) {
      zn = z + t * v;
      evaluate(zn, uf, 2, en);
      if (en.min_distance >= 0.0 && en.W <= ev.W + 1e-12 * (1.0 + std::fabs(ev.W))) {
        accepted = true;
        break;
      }
      t *= 0.5;
      ++info.halvings;
    }
    if (!accepted) {
      update_proxies(z);  // restore the proxies of z
      break;
    }
    z = zn;
    ev = en;
    info.min_distance = std::min(info.min_distance, ev.min_distance);
    ++info.settle_steps;
    if (!b.store(1.0, z, uf)) {
      info.status = Status::IterationLimit;
      break;
    }
  }
  info.final_gradient = ev.grad.norm();
}

WholeBodyPlanInfo WholeBodyPlanner::run(const Vec7& z0, const double* u_via, const double* s_via, int n_via,
                                        int capacity, double* s_out, double* z_out, double* u_out) noexcept {
  WholeBodyPlanInfo info;
  if (!initialized_) return info;  // NotInitialized
  info.input = check_run_input(z0, u_via, s_via, n_via, capacity, s_out, z_out, u_out);
  if (!info.input.ok()) {
    info.status = Status::InvalidInput;
    return info;
  }
  Buffers b;
  b.capacity = capacity;
  b.s = s_out;
  b.z = z_out;
  b.u = u_out;
  Vec7 z = z0;
  info.status = Status::Solved;
  info.min_distance = kInf;
  b.store(s_via[0], z, Vec4(u_via[0], u_via[1], u_via[2], u_via[3]));
  reset();
  updates_ = 0;
  update_proxies(z);
  const bool room = path_phase(z, u_via, s_via, n_via, b, info);
  info.path_samples = b.rows;
  const double* uf = u_via + 4 * (n_via - 1);
  if (room) {
    settle_phase(z, Vec4(uf[0], uf[1], uf[2], uf[3]), b, info);
  } else {
    WholeBodyEval ev;
    evaluate_frozen(z, Vec4(uf[0], uf[1], uf[2], uf[3]), 1, ev);
    info.final_gradient = ev.grad.norm();
    info.status = Status::IterationLimit;
  }
  if (info.status == Status::Solved && info.final_gradient > s_.settle_tolerance) info.status = Status::IterationLimit;
  info.samples = b.rows;
  info.evaluations = updates_;
  return info;
}

}  // namespace sqam
