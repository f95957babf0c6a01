// Safety-critical controller: outer-loop QP (eq. 22) with thrust rows (eq. 18) and HOCBF rows
// (eq. 21), then the DOB inner loop (eq. 15). See controller.hpp for the design.
#include <sqam/controller.hpp>
#include <sqam/detail/noinline.hpp>

#include <algorithm>
#ifndef SQAM_PHASE_TIMERS  // CMake option of the same name (docs/firmware.md); hosted default on
#define SQAM_PHASE_TIMERS 1
#endif
#if SQAM_PHASE_TIMERS
#include <chrono>
#endif
#include <cmath>
#include <limits>

namespace sqam {
namespace {

enum : std::uint8_t { kPairDead = 0, kPairSolve, kPairWait };  // PairState::todo

// Per-phase times of one step (ControlInfo::t_*_ns): the marks are set as the phases end; a step
// that returns early reports the phases it finished. The clock: the injected one
// (Controller::set_phase_clock) or steady_clock; with SQAM_PHASE_TIMERS=0 none (all 0).
// ta: cost and thrust rows done, t1: proxies and barrier rows, t2: warm start, t3: QP.
struct StepTimer {
  explicit StepTimer(PhaseClock c) noexcept : clock(c), t0(now()) {}
  long long now() const noexcept {
#if SQAM_PHASE_TIMERS
    if (clock) return clock();
    return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
#else
    return 0;
#endif
  }
  void report(ControlInfo& info, int phases_done) const noexcept {
    const long long end = now();
    info.t_proxy_ns = t1 - ta;
    info.t_assembly_ns = (ta - t0) + (t2 - t1);
    info.t_total_ns = end - t0;
    if (phases_done >= 3) info.t_qp_ns = t3 - t2;
    if (phases_done >= 4) info.t_inner_ns = end - t3;
  }
  PhaseClock clock;
  long long t0, ta = 0, t1 = 0, t2 = 0, t3 = 0;
};

inline bool finite_d(double v) noexcept { return std::isfinite(v); }

// |axis . SQ axis k| at or below this: the box vertices on both sides of k are tied (box_terms);
// they differ in h by at most 2 a_k kBoxTie (< 2e-9 m).
constexpr double kBoxTie = 1e-9;

#ifdef EIGEN_RUNTIME_NO_MALLOC
struct StepNoMallocGuard {
  StepNoMallocGuard() noexcept { Eigen::internal::set_is_malloc_allowed(false); }
  ~StepNoMallocGuard() { Eigen::internal::set_is_malloc_allowed(true); }
};
#define SQAM_STEP_NO_MALLOC_GUARD StepNoMallocGuard sqam_step_no_malloc_guard_
#else
#define SQAM_STEP_NO_MALLOC_GUARD
#endif

}  // namespace

ValidationError validate(const SafetySettings& s) noexcept {
  using VE = ValidationError;
  if (!finite_d(s.slack_l1) || !(s.slack_l1 > 0.0)) return VE{Error::InvalidParameter, "safety.slack_l1", -1, s.slack_l1};
  if (!finite_d(s.slack_l2) || s.slack_l2 < 0.0) return VE{Error::InvalidParameter, "safety.slack_l2", -1, s.slack_l2};
  if (s.proxy_iterations < 1 || s.proxy_iterations > 100)
    return VE{Error::InvalidParameter, "safety.proxy_iterations", -1, double(s.proxy_iterations)};
  if (s.proxy_cold_iterations < 1 || s.proxy_cold_iterations > 200)
    return VE{Error::InvalidParameter, "safety.proxy_cold_iterations", -1, double(s.proxy_cold_iterations)};
  if (s.proxy_cold_budget < 1 || s.proxy_cold_budget > kMaxPairs)
    return VE{Error::InvalidParameter, "safety.proxy_cold_budget", -1, double(s.proxy_cold_budget)};
  if (s.proxy_refresh_period < 1 || s.proxy_refresh_period > 1000)
    return VE{Error::InvalidParameter, "safety.proxy_refresh_period", -1, double(s.proxy_refresh_period)};
  if (s.qp_max_iterations < 1 || s.qp_max_iterations > 10000)
    return VE{Error::InvalidParameter, "safety.qp_max_iterations", -1, double(s.qp_max_iterations)};
  if (!finite_d(s.skip_horizon_factor) || s.skip_horizon_factor < 0.0)
    return VE{Error::InvalidParameter, "safety.skip_horizon_factor", -1, s.skip_horizon_factor};
  if (!finite_d(s.skip_accel_max) || s.skip_accel_max < 0.0)
    return VE{Error::InvalidParameter, "safety.skip_accel_max", -1, s.skip_accel_max};
  if (!finite_d(s.disturbance_bound) || s.disturbance_bound < 0.0)
    return VE{Error::InvalidParameter, "safety.disturbance_bound", -1, s.disturbance_bound};
  if (!finite_d(s.skip_h_keep) || s.skip_h_keep < 0.0 || s.skip_h_keep > 50.0)
    return VE{Error::InvalidParameter, "safety.skip_h_keep", -1, s.skip_h_keep};
  // Bounds of the reference: positive, +inf allowed (no bound); NaN fails the comparison.
  if (!(s.ref_speed_max > 0.0)) return VE{Error::InvalidParameter, "safety.ref_speed_max", -1, s.ref_speed_max};
  if (!(s.ref_rate_max > 0.0)) return VE{Error::InvalidParameter, "safety.ref_rate_max", -1, s.ref_rate_max};
  if (!finite_d(s.tilt_max) || !(s.tilt_max > 0.0) || s.tilt_max > 1.5)
    return VE{Error::InvalidParameter, "safety.tilt_max", -1, s.tilt_max};
  if (!(s.attitude_rate_band >= 0.0))  // NaN fails too; +inf = off
    return VE{Error::InvalidParameter, "safety.attitude_rate_band", -1, s.attitude_rate_band};
  if (!(s.altitude_rate_band >= 0.0))
    return VE{Error::InvalidParameter, "safety.altitude_rate_band", -1, s.altitude_rate_band};
  // Disturbance envelope of the observer-error bound (rates and initial errors finite >= 0,
  // ranges >= 0 with +inf allowed).
  const double finite_nonneg[] = {s.disturbance_rate_trans, s.disturbance_rate_rot, s.dob_initial_error_trans,
                                  s.dob_initial_error_rot};
  const char* finite_names[] = {"safety.disturbance_rate_trans", "safety.disturbance_rate_rot",
                                "safety.dob_initial_error_trans", "safety.dob_initial_error_rot"};
  for (int k = 0; k < 4; ++k)
    if (!finite_d(finite_nonneg[k]) || finite_nonneg[k] < 0.0) return VE{Error::InvalidParameter, finite_names[k], -1, finite_nonneg[k]};
  if (!(s.disturbance_range_trans >= 0.0))
    return VE{Error::InvalidParameter, "safety.disturbance_range_trans", -1, s.disturbance_range_trans};
  if (!(s.disturbance_range_rot >= 0.0))
    return VE{Error::InvalidParameter, "safety.disturbance_range_rot", -1, s.disturbance_range_rot};
  // Supervisor thresholds: positive (+inf disables a trigger); the hold gains finite >= 0.
  if (!(s.loc_saturation_time > 0.0)) return VE{Error::InvalidParameter, "safety.loc_saturation_time", -1, s.loc_saturation_time};
  if (!(s.loc_tracking_error > 0.0)) return VE{Error::InvalidParameter, "safety.loc_tracking_error", -1, s.loc_tracking_error};
  if (!(s.loc_target_error > 0.0)) return VE{Error::InvalidParameter, "safety.loc_target_error", -1, s.loc_target_error};
  if (!(s.loc_tilt > 0.0)) return VE{Error::InvalidParameter, "safety.loc_tilt", -1, s.loc_tilt};
  if (!finite_d(s.hold_weight_level) || !(s.hold_weight_level > 0.0))
    return VE{Error::InvalidParameter, "safety.hold_weight_level", -1, s.hold_weight_level};
  if (!finite_d(s.hold_lean_gain) || s.hold_lean_gain < 0.0 || s.hold_lean_gain > 2.0)
    return VE{Error::InvalidParameter, "safety.hold_lean_gain", -1, s.hold_lean_gain};
  return {};
}

namespace {

// The observer-error bound of the HOCBF margin (dob_bound.hpp) from the safety settings' envelope,
// per axis of q.
ValidationError init_error_bound(const ControllerSettings& c, const SafetySettings& s, DobErrorBound& out) noexcept {
  DisturbanceEnvelope env;
  env.rate_max << Vec3::Constant(s.disturbance_rate_trans), Vec3::Constant(s.disturbance_rate_rot);
  env.range << Vec3::Constant(s.disturbance_range_trans), Vec3::Constant(s.disturbance_range_rot);
  env.initial_error << Vec3::Constant(s.dob_initial_error_trans), Vec3::Constant(s.dob_initial_error_rot);
  return out.init(c, env);
}

}  // namespace

ValidationError Controller::set_safety(const SafetySettings& safety) noexcept {
  if (!ready_) return {Error::InvalidParameter, "controller (init() first)", -1, 0.0};
  ValidationError v = validate(safety);
  if (!v.ok()) return v;
  DobErrorBound bound;
  v = init_error_bound(am_.settings().controller, safety, bound);
  if (!v.ok()) return v;
  safety_ = safety;
  bound_ = bound;
  qp_.settings().max_iterations = safety.qp_max_iterations;
  for (int j = 0; j < n_obs_; ++j) set_skip_distance(j);
  if (scene_mode()) set_scene_bounds();  // d_h follows skip_h_keep
  pairs_.fill(PairState{});
  pair_point_.fill(Vec3::Zero());  // cold starts (pairs_); the last step's terms were those of the old settings
  qp_warm_ = false;
  return {};
}

void Controller::set_skip_distance(int j) noexcept {
  obs_rho_[j] = obs_[j].shape.a().norm();
  obs_dh_[j] = std::expm1(0.5 * safety_.skip_h_keep * obs_[j].shape.eps1()) * obs_rho_[j];
}

ValidationError Controller::init(const AMSettings& model, const SafetySettings& safety) noexcept {
  ready_ = false;
  ValidationError v = validate(safety);
  if (!v.ok()) return v;
  v = am_.init(model);
  if (!v.ok()) return v;
  v = dob_.init(am_);
  if (!v.ok()) return v;
  DenseQPSettings qs;
  qs.max_iterations = safety.qp_max_iterations;
  v = qp_.setup(kControlVars, kThrustRows + kNumRobotSQs * kMaxObstacles, qs);
  if (!v.ok()) return v;
  safety_ = safety;
  const auto& c = model.controller;
  dt_ = 1.0 / c.rate_hz;
  v = init_error_bound(c, safety, bound_);
  if (!v.ok()) return v;
  // Robot SQ frames: where each SQ sits in the frame point_kinematics knows (header comment).
  const auto& arm = model.arm;
  reach_ = 0.0;
  for (int i = 0; i < kNumRobotSQs; ++i) {
    robot_rho_[i] = am_.robot_sq(i).a().norm();
    if (i < kNumRotors) {
      sq_frame_[i] = RobotFrame::Body;
      reach_ = std::max(reach_, sq_in_frame(i).t.norm() + robot_rho_[i]);
    } else {
      const int k = i - kNumRotors;
      link_sq_in_frame_[k].R.setIdentity();
      link_sq_in_frame_[k].t = Vec3(0.5 * arm.link_lengths[k], 0.0, 0.0);
      sq_frame_[i] = k == 0 ? RobotFrame::Link1 : RobotFrame::Link2;
    }
  }
  reach_ = std::max(reach_, arm.mount.norm() + arm.link_lengths.sum() + std::max(robot_rho_[6], robot_rho_[7]));
  n_obs_ = 0;
  scene_ = ObstacleScene{};  // no obstacles, no scene
  pairs_.fill(PairState{});
  pair_point_.fill(Vec3::Zero());
  qp_warm_ = false;
  ready_ = true;
  if (reset(Vec6::Zero(), Vec6::Zero(), Vec3::Zero(), Vec3::Zero()) != Error::None) {
    ready_ = false;
    return {Error::InvalidParameter, "reset", -1, 0.0};
  }
  return {};
}

namespace {

ValidationError validate_obstacle(const Superquadric3& s, const Pose3& pose, int j) noexcept {
  const ValidationError v = validate_pose(pose);
  if (!v.ok()) return {v.code, "obstacle.pose", j, v.value};
  const ValidationError vs = validate_superquadric(s.a(), s.eps1(), s.eps2());
  if (!vs.ok()) return {vs.code, "obstacle.shape", j, vs.value};
  return {};
}

}  // namespace

ValidationError Controller::set_obstacles(const Obstacle* obstacles, int count, const int* ids) noexcept {
  if (count < 0 || count > kMaxObstacles) return {Error::InvalidDimension, "obstacles", -1, double(count)};
  if (count > 0 && obstacles == nullptr) return {Error::InvalidDimension, "obstacles", -1, double(count)};
  for (int j = 0; j < count; ++j) {
    const ValidationError v = validate_obstacle(obstacles[j].shape, obstacles[j].pose, j);
    if (!v.ok()) return v;
    // ids: strictly increasing (the slots' order is the ids' order, file comment "Scenes")
    if (ids && (ids[j] < 0 || ids[j] >= kMaxSceneObstacles || (j > 0 && ids[j] <= ids[j - 1])))
      return {Error::InvalidParameter, "obstacle ids (strictly increasing, 0..65534)", j, double(ids[j])};
  }
  scene_ = ObstacleScene{};
  for (int j = 0; j < count; ++j) {
    obs_[j] = obstacles[j];
    obs_id_[j] = static_cast<std::uint16_t>(ids ? ids[j] : j);
    set_skip_distance(j);
  }
  n_obs_ = count;
  obs_enabled_.fill(true);
  pairs_.fill(PairState{});
  pair_point_.fill(Vec3::Zero());
  qp_warm_ = false;
  return {};
}

ValidationError Controller::set_scene(const ObstacleScene& scene) noexcept {
  const int n = scene.count;
  if (n < 0 || n > kMaxSceneObstacles) return {Error::InvalidDimension, "scene.count", -1, double(n)};
  if (scene.bounds == nullptr || (n > 0 && (scene.shapes == nullptr || scene.poses == nullptr)))
    return {Error::InvalidDimension, "scene (shapes, poses and bounds arrays)", -1, double(n)};
  for (int j = 0; j < n; ++j) {
    const ValidationError v = validate_obstacle(scene.shapes[j], scene.poses[j], j);
    if (!v.ok()) return v;
  }
  scene_ = scene;
  set_scene_bounds();
  n_obs_ = 0;  // the next step selects
  obs_enabled_.fill(true);
  pairs_.fill(PairState{});
  pair_point_.fill(Vec3::Zero());
  qp_warm_ = false;
  return {};
}

void Controller::set_scene_bounds() noexcept {
  // rho_j + d_h_j by the expressions of set_skip_distance (the pair test's obs_rho_ + obs_dh_).
  for (int j = 0; j < scene_.count; ++j) {
    const Superquadric3& s = scene_.shapes[j];
    const double rho = s.a().norm();
    scene_.bounds[j].centre = scene_.poses[j].t;
    scene_.bounds[j].radius = rho + std::expm1(0.5 * safety_.skip_h_keep * s.eps1()) * rho;
  }
}

int Controller::slot_of(int id) const noexcept {
  for (int j = 0; j < n_obs_; ++j)
    if (obs_id_[j] == id) return j;
  return -1;
}

Error Controller::set_obstacle_enabled(int j, bool enabled) noexcept {
  if (j < 0 || j >= n_obs_ || scene_mode()) return Error::InvalidDimension;
  if (enabled && !obs_enabled_[j])
    for (int i = 0; i < kNumRobotSQs; ++i) pairs_[i * kMaxObstacles + j].warm = false;  // cold start
  obs_enabled_[j] = enabled;
  return Error::None;
}

Error Controller::reset(const Vec6& q, const Vec6& q_dot, const Vec3& theta, const Vec3& theta_dot,
                        const Vec6* tau_hold) noexcept {
  if (!ready_) return Error::InvalidParameter;
  if (!all_finite(q) || !all_finite(q_dot) || !all_finite(theta) || !all_finite(theta_dot)) return Error::NonFiniteInput;
  Error e = Error::None;
  if (tau_hold) {  // the DOB converged on tau_hold; with the arm's weight fed forward, on the rest of it
    KinematicsState ks;
    e = kinematics_state(am_, q, theta, q_dot, theta_dot, ks);
    const Vec6 w0 = (e == Error::None && safety_.arm_weight_feedforward) ? arm_weight_wrench(am_, ks) : Vec6::Zero();
    if (e == Error::None) e = dob_.reset(am_, q, q_dot, *tau_hold, w0);
  } else {
    e = dob_.reset(am_, q, q_dot);
  }
  if (e != Error::None) return e;
  q_d_ = q;
  theta_d_ = theta;
  theta_dot_d_.setZero();
  for (PairState& ps : pairs_) ps.warm = false;
  qp_warm_ = false;
  bound_.reset();
  mode_ = FlightMode::Track;
  hold_reason_ = HoldReason::None;
  hold_requested_ = resume_requested_ = false;
  saturated_s_ = 0.0;
  lean_force_.setZero();
  return Error::None;
}

Error Controller::set_references(const Vec6& q_d, const Vec3& theta_d, const Vec3& theta_dot_d) noexcept {
  if (!all_finite(q_d) || !all_finite(theta_d) || !all_finite(theta_dot_d)) return Error::NonFiniteInput;
  q_d_ = q_d;
  theta_d_ = theta_d;
  theta_dot_d_ = theta_dot_d;
  return Error::None;
}

StepWorkBound Controller::work_bound() const noexcept {
  StepWorkBound b;
  int enabled = 0;
  for (int j = 0; j < n_obs_; ++j) enabled += obs_enabled_[j] ? 1 : 0;
  if (scene_mode()) enabled = std::min(scene_.count, kMaxObstacles);  // any SQ may be selected
  b.scene_tests = scene_mode() ? scene_.count : 0;
  const int pairs = kNumRobotSQs * enabled;
  const int cold = std::min(pairs, safety_.proxy_cold_budget);
  b.proxy_solves = pairs;
  b.proxy_iterations = cold * kCriticalProxyColdStarts * safety_.proxy_cold_iterations + (pairs - cold) * safety_.proxy_iterations;
  b.qp_iterations = 3 * safety_.qp_max_iterations;  // with bands, without them, thrust rows only
  return b;
}

Vec6 Controller::safe_thrust(const Vec3& phi) const noexcept {
  const auto& v = am_.settings().vehicle;
  Vec6 T;
  bool ok = all_finite(phi) && std::fabs(std::cos(phi[1])) >= v.gimbal_cos_min;
  if (ok) ok = am_.thrusts(phi, am_.gravity(), T) == Error::None && all_finite(T);
  if (!ok) T.setConstant(v.mass * v.gravity / (6.0 * std::cos(v.tilt)));
  for (int i = 0; i < 6; ++i) T[i] = std::min(v.thrust_max, std::max(v.thrust_min, T[i]));
  return T;
}

void Controller::fail(const ControlInput& in, ControlOutput& out, Status st, Error e) noexcept {
  out.thrust = safe_thrust(in.q.tail<3>());
  out.info.source = CommandSource::SafeThrust;
  out.theta_d = theta_d_;
  out.theta_dot_d.setZero();
  out.theta_ddot_d.setZero();
  out.q_d = q_d_;
  out.q_dot_d.setZero();
  out.tau.setZero();
  out.d_hat.setZero();
  out.info.status = st;
  out.info.error = e;
  out.info.mode = mode_;
  out.info.hold_reason = hold_reason_;
  out.info.error_bound = bound_.bound();
}

// The attached-frame Jacobians of one step (controller.hpp "Proxy point -> link frame"):
// x(r) = p + R(phi) (t_F(theta) + R_F(theta) r) is affine in the attached point r, hence so are
// J(r) and J_dot(r) xi_dot: J(r) = J(0) + sum_k r_k (J(e_k) - J(0)). The four point_kinematics
// evaluations of a frame are done when the frame is first needed (once per step: pairs run in
// frame order, controller.hpp).
void Controller::FrameJacobians::compute(RobotFrame f) noexcept {
  point_kinematics(*ks, f, Vec3::Zero(), base);
  v0.noalias() = base.J * *xi;
  for (int kk = 0; kk < 3; ++kk) {
    PointKinematics pe;
    point_kinematics(*ks, f, Vec3::Unit(kk), pe);
    const Mat39 d = pe.J - base.J;  // first three columns exactly 0 (both the identity)
    dJ[kk] = d.rightCols<6>();
    dv[kk].noalias() = d * *xi;
    dx[kk] = pe.position - base.position;
    db[kk] = pe.Jdot_xidot - base.Jdot_xidot;
  }
  frame = static_cast<int>(f);
}

void Controller::FrameJacobians::at(RobotFrame f, const Vec3& r_frame, Mat39& J, Vec3& jb) noexcept {
  if (frame != static_cast<int>(f)) compute(f);
  J = base.J;  // the identity block stays exact: J(0)'s plus r_k times exact zeros
  jb = base.Jdot_xidot;
  for (int kk = 0; kk < 3; ++kk) {
    J.rightCols<6>().noalias() += r_frame[kk] * dJ[kk];
    jb.noalias() += r_frame[kk] * db[kk];
  }
}

void Controller::FrameJacobians::velocity_at(RobotFrame f, const Vec3& r_frame, Mat36& J6, Vec3& v, Vec3& jb) noexcept {
  if (frame != static_cast<int>(f)) compute(f);
  J6 = base.J.rightCols<6>();
  v = v0;
  jb = base.Jdot_xidot;
  for (int kk = 0; kk < 3; ++kk) {
    J6.noalias() += r_frame[kk] * dJ[kk];
    v.noalias() += r_frame[kk] * dv[kk];
    jb.noalias() += r_frame[kk] * db[kk];
  }
}

Vec3 Controller::FrameJacobians::position(const Vec3& r_frame) const noexcept {
  Vec3 x = base.position;
  for (int kk = 0; kk < 3; ++kk) x.noalias() += r_frame[kk] * dx[kk];
  return x;
}

// step() keeps its own frame small: the phases with large locals are SQAM_NOINLINE functions,
// so only the proxies' chain (barrier_rows) is stacked on it (docs/firmware.md "Stack").
Status Controller::step(const ControlInput& in, ControlOutput& out) noexcept {
  SQAM_STEP_NO_MALLOC_GUARD;
  StepTimer timer(phase_clock_);
  out.info = ControlInfo{};
  out.info.h_min = std::numeric_limits<double>::infinity();
  if (!accept_input(in, dyn_, out)) return out.info.status;
  // All the trigonometry of the kinematics once per step (kept for pair()).
  kinematics_state(am_, dyn_, in.q, in.theta, in.theta_dot, last_ks_);
  Vec6 d_hat, u_q, w_arm, a_ff;
  prepare(in, d_hat, u_q, w_arm, a_ff, out.info);  // d^, targets, cost (eq. 22), thrust rows (eq. 18)
  timer.ta = timer.now();
  const int m = barrier_rows(in, u_q, out.info);  // eq. 13-14, 21
  out.info.barrier_rows = m - kThrustRows;
  timer.t1 = timer.now();
  warm_start();
  timer.t2 = timer.now();

  if (!solve_with_fallback(in, m, out)) {  // eq. 22
    if (out.info.status != Status::InvalidInput) hover_with_estimate(dyn_, d_hat, w_arm, out);
    timer.report(out.info, 2);
    return out.info.status;
  }
  timer.t3 = timer.now();
  if (!inner_loop(in, d_hat, w_arm, a_ff, out)) {
    timer.report(out.info, 3);
    return out.info.status;
  }
  timer.report(out.info, 4);
  ++step_count_;
  return out.info.status;
}

SQAM_NOINLINE void Controller::prepare(const ControlInput& in, Vec6& d_hat, Vec6& u_q, Vec6& w_arm, Vec6& a_ff,
                                       ControlInfo& info) noexcept {
  const ControllerSettings& c = am_.settings().controller;
  d_hat = dob_.d_hat(in.q, dyn_);  // eq. 15, the value the inner loop applies
  ControlInput held;  // the targets of this step: the input's, or the held pose in Hold (supervisor)
  const ControlInput& tin = supervised_input(in, held);
  Vec6 v_ff;  // the timed target's rate and acceleration (feed-forward)
  feed_forward(tin, v_ff, a_ff);
  const Vec6 e = q_d_ - in.q;
  // q_ddot = K_d q_dot_d + u_q (eq. 15 with the target's acceleration)
  u_q = a_ff - c.Kd.cwiseProduct(in.q_dot) + c.Kp.cwiseProduct(e);
  const Vec6 d_applied = dob_.dob_enabled() ? d_hat : Vec6::Zero();
  // The arm's weight wrench, fed forward (SafetySettings::arm_weight_feedforward, dob.hpp w_model).
  w_arm = safety_.arm_weight_feedforward ? arm_weight_wrench(am_, last_ks_) : Vec6::Zero();
  const Vec6 c0 = dyn_.M * u_q + dyn_.CG + w_arm - d_applied;
  set_cost(tin, v_ff, info);  // eq. 22
  thrust_rows(dyn_, c0);      // eq. 18
}

SQAM_NOINLINE bool Controller::inner_loop(const ControlInput& in, const Vec6& d_hat, const Vec6& w_arm, const Vec6& a_ff,
                                          ControlOutput& out) noexcept {
  const Vec9 x = res_.x.head<9>();
  const DobOutput o = dob_.step(am_, dyn_, d_hat, in.q, in.q_dot, q_d_, x.head<6>(), dt_, a_ff, w_arm);  // eq. 15
  if (o.status != Status::Solved) {
    fail(in, out, Status::InvalidInput, o.error);
    return false;
  }
  integrate_references(x);
  fill_output(o, x, out);
  out.info.error_bound = bound_.bound();  // the b that sized this step's margins
  bound_.step();                          // ... advanced with the filters
  supervise(in, out.info, o.tau, o.d_hat);  // loss-of-control supervisor (controller_supervisor.cpp)
  out.info.mode = mode_;
  out.info.hold_reason = hold_reason_;
  return true;
}

SQAM_NOINLINE bool Controller::accept_input(const ControlInput& in, DynamicsTerms& dyn, ControlOutput& out) noexcept {
  if (!ready_) {
    fail(in, out, Status::NotInitialized, Error::None);
    return false;
  }
  if (!all_finite(in.q) || !all_finite(in.q_dot) || !all_finite(in.theta) || !all_finite(in.theta_dot) ||
      !all_finite(in.q_t) || !all_finite(in.theta_t) || !all_finite(in.q_dot_t) || !all_finite(in.q_ddot_t) ||
      !all_finite(in.theta_dot_t) || !all_finite(in.theta_ddot_t)) {
    fail(in, out, Status::InvalidInput, Error::NonFiniteInput);
    return false;
  }
  if (in.obstacle_poses != nullptr && scene_mode()) {  // a scene's poses are its arrays'
    fail(in, out, Status::InvalidInput, Error::InvalidDimension);
    return false;
  }
  if (in.obstacle_poses != nullptr) {
    for (int j = 0; j < n_obs_; ++j)
      if (!validate_pose(in.obstacle_poses[j]).ok()) {
        fail(in, out, Status::InvalidInput, Error::InvalidPose);
        return false;
      }
    for (int j = 0; j < n_obs_; ++j) obs_[j].pose = in.obstacle_poses[j];
  }
  if (am_.dynamics_terms(in.q, in.q_dot, dyn) != Error::None) {  // inputs finite: only gimbal lock
    // The obstacle poses may have moved: the last step's pair terms no longer recompute (pair()).
    if (in.obstacle_poses != nullptr)
      for (PairState& ps : pairs_) ps.evaluated = ps.in_qp = ps.conservative = ps.solved = false;
    fail(in, out, Status::InvalidInput, Error::GimbalLock);
    return false;
  }
  return true;
}

int Controller::barrier_rows(const ControlInput& in, const Vec6& u_q, ControlInfo& info) noexcept {
  const KinematicsState& ks = last_ks_;
  // Skip distance d_skip without the per-obstacle d_h (file comment "Pair skipping").
  const double v_bound = in.q_dot.head<3>().norm() + (ks.w.norm() + in.theta_dot.cwiseAbs().sum()) * reach_;
  const double T_h = safety_.skip_horizon_factor / am_.settings().controller.alpha_co + dt_;
  const double d_skip = v_bound * T_h + 0.5 * safety_.skip_accel_max * T_h * T_h;
  last_skip_ = d_skip;
  // Margin of eq. 21 (MATH.md 11) from the observer-error bound of this step (dob_bound.hpp).
  const Vec6 b_err = bound_.bound();
  // The context pair() recomputes the terms from ("Footprint").
  last_xi_dot_ << in.q_dot, in.theta_dot;
  last_u_q_ = u_q;
  last_b_err_ = b_err;
  frames_.reset(ks, last_xi_dot_);
  ControlQP::Problem& P = qp_.problem();
  P.rho_linear[0] = safety_.slack_l1;  // every HOCBF row's slack penalties (ControlQP: shared)
  P.rho_quadratic[0] = safety_.slack_l2;
  // A scene's slots first (file comment "Scenes"), then the live pairs, both at this step's d_skip
  // (read back from last_skip_, so that no register of this frame, which is on the proxies' chain,
  // must live across the calls: docs/firmware.md "Stack").
  if (scene_mode()) select_scene(in.q, info);
  mark_live_pairs(last_skip_);
  int m = kThrustRows;
  for (int i = 0; i < kNumRobotSQs; ++i) {
    robot_sq_pose(am_, ks, i, sq_pose_);
    for (int j = 0; j < n_obs_; ++j)
      if (pair_row(i, j, m, u_q, b_err, info)) ++m;
  }
  P.m = m;
  return m;
}

namespace {

// box_separation(a, pa, b, pb).distance to within +-tol (below), from C = R_a^T R_b and the
// centre offset in each frame (~80 flops; box_separation does 14 3x3 products): the same seven
// candidate gaps, A's axis k: |d_A,k| - a_k - b.|C row k|, B's axis k: |d_B,k| - b_k - a.|C col k|,
// the centre direction: |d| - (a.|d_A| + b.|d_B|) / |d|. box_separation evaluates them with
// R^T R e_k where this has e_k (rotations are orthonormal to 1e-9, validate_rotation; the
// robot's, products of computed rotations, to ~1e-15) and its dot products in another order and
// scale (rounding ~1e-15 relative): every term differs by at most 1e-9 (|a|_1 + |b|_1) +
// 1e-14 (|a|_1 + |b|_1 + |d|) [m], the max of the seven as well; the tolerance is 100x that. A test that
// decides only where |estimate - threshold| > tol decides as box_separation would, bit for bit.
// dn = |t_A - t_B| as box_separation computes it; tol = 1e-7 (|a|_1 + |b|_1) + 1e-12 (|a|_1 + |b|_1 + dn).
// Not inlined: its locals stay out of mark_live_pairs' frame (a sibling of box_separation there: the M7 stack).
SQAM_NOINLINE double box_gap_estimate(const Vec3& a, const Pose3& pa, const Vec3& b, const Pose3& pb, double dn) noexcept {
  const Vec3 d = pa.t - pb.t;
  Mat3 C;
  Vec3 dA, dB;
  for (int k = 0; k < 3; ++k) {
    dA[k] = pa.R(0, k) * d[0] + pa.R(1, k) * d[1] + pa.R(2, k) * d[2];
    dB[k] = pb.R(0, k) * d[0] + pb.R(1, k) * d[1] + pb.R(2, k) * d[2];
    for (int m = 0; m < 3; ++m)
      C(k, m) = pa.R(0, k) * pb.R(0, m) + pa.R(1, k) * pb.R(1, m) + pa.R(2, k) * pb.R(2, m);
  }
  double g = -std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    g = std::max(g, std::fabs(dA[k]) - a[k] - (b[0] * std::fabs(C(k, 0)) + b[1] * std::fabs(C(k, 1)) + b[2] * std::fabs(C(k, 2))));
    g = std::max(g, std::fabs(dB[k]) - b[k] - (a[0] * std::fabs(C(0, k)) + a[1] * std::fabs(C(1, k)) + a[2] * std::fabs(C(2, k))));
  }
  if (dn > 1e-12) g = std::max(g, dn - (a.dot(dA.cwiseAbs()) + b.dot(dB.cwiseAbs())) / dn);
  return g;
}

}  // namespace

SQAM_NOINLINE void Controller::mark_live_pairs(double d_skip) noexcept {
  // Live pairs (slot enabled, not skipped), and the cold ones among them: beyond
  // proxy_cold_budget the smallest box-separation gaps are solved, the others wait (SafetySettings).
  // The gaps and the order live in this frame, which is not on the proxies' call chain.
  std::array<double, kMaxPairs> gap;
  std::array<std::int16_t, kMaxPairs> cold;
  int n_cold = 0;
  for (int i = 0; i < kNumRobotSQs; ++i) {
    Pose3 sq_pose;
    robot_sq_pose(am_, last_ks_, i, sq_pose);
    for (int j = 0; j < n_obs_; ++j) {
      const int k = i * kMaxObstacles + j;
      PairState& ps = pairs_[k];
      ps.todo = kPairDead;
      if (!obs_enabled_[j]) continue;  // a disabled slot is not seen yet (set_obstacle_enabled)
      // The gap d_ij, a lower bound of the pair's distance: the bounding balls' (cheap), and when
      // that does not skip the pair, the boxes' separation (box_separation, >= the balls' gap).
      // The box gap is needed by the skip test and, for a cold pair, by the budget's order; the
      // test decides on box_gap_estimate where it is certain (box_gap_estimate), so its decisions
      // are box_separation's own.
      const double far = d_skip + obs_dh_[j];
      const double dn = (sq_pose.t - obs_[j].pose.t).norm();  // box_separation's |t_A - t_B| too
      gap[k] = dn - robot_rho_[i] - obs_rho_[j];
      bool exact = false;
      if (safety_.skip_far_pairs) {
        if (gap[k] > far) continue;
        // Every candidate gap is at most |d| - min_k a_k - min_k b_k (a box's support along a unit
        // axis is at least its smallest semi-axis; the axes are unit to 1e-9, so the computed gaps
        // exceed that by at most 1e-9 (|d| + |a|_1 + |b|_1), 100x below this tolerance): below far
        // by more, the pair is live without the estimate.
        const Vec3& a = am_.robot_sq(i).a();
        const Vec3& b = obs_[j].shape.a();
        const double sab = a.sum() + b.sum();
        bool live = dn - a.minCoeff() - b.minCoeff() < far - 1e-7 * (sab + dn);
        if (!live) {
          const double tol = 1e-7 * sab + 1e-12 * (sab + dn);  // box_gap_estimate's
          const double est = box_gap_estimate(a, sq_pose, b, obs_[j].pose, dn);
          if (est > far + tol) continue;
          live = est < far - tol;
        }
        if (!live) {  // within the tolerance of the threshold: box_separation decides
          gap[k] = box_separation(a, sq_pose, b, obs_[j].pose).distance;
          exact = true;
          if (gap[k] > far) continue;
        }
      }
      ps.todo = kPairSolve;
      if (ps.warm) continue;
      if (!exact) gap[k] = box_separation(am_.robot_sq(i).a(), sq_pose, obs_[j].shape.a(), obs_[j].pose).distance;
      cold[n_cold++] = static_cast<std::int16_t>(k);
    }
  }
  if (n_cold > safety_.proxy_cold_budget) {
    const int b = safety_.proxy_cold_budget;
    std::nth_element(cold.begin(), cold.begin() + b, cold.begin() + n_cold, [&gap](std::int16_t x, std::int16_t y) {
      return gap[x] < gap[y] || (!(gap[y] < gap[x]) && x < y);
    });
    for (int p = b; p < n_cold; ++p) pairs_[cold[p]].todo = kPairWait;
  }
}

// The scene selection (controller.hpp "Scenes", docs/controller.md "Scenes: selecting the nearby
// SQs"). Candidate: dist(p, box_j) <= reach + d_skip + kSceneSlack + d_h_j, box_j = the SQ's
// bounding box [-a_j, a_j] in its pose (an SQ with eps <= 2 lies in it). Tested in two stages: the
// bounding ball first, |p - c_j| <= reach + d_skip + kSceneSlack + rho_j + d_h_j squared (~10
// flops, 32 B; the box lies in the ball, so an SQ that fails it fails the box test too), then the
// box, d^2 = sum_k max(|R_j^T (p - c_j)|_k - a_jk, 0)^2 (~25 flops) for the SQs inside the ball:
// elongated SQs (a shelf board, a wall) are near by their box, not by their ball. The robot lies
// in the ball of radius reach about p, so an SQ that fails has, for every pair, a distance
// >= dist(p, box_j) - reach > d_skip + d_h_j: the condition under which the skip rule of
// mark_live_pairs (same d_skip, same step) skips a pair, whose argument (A1-A3) then covers it.
// kSceneSlack covers the rounding of the tests (~1e-13 m at 100 m), so the bound holds in floating point.
namespace {
constexpr double kSceneSlack = 1e-6;  // [m]
struct SceneCandidate {
  double margin;  // dist(p, box_j) - d_h_j: the rule's margin, smaller = nearer
  int id;
};
inline bool nearer(const SceneCandidate& x, const SceneCandidate& y) noexcept {
  return x.margin < y.margin || (!(y.margin < x.margin) && x.id < y.id);
}
// A max-heap under nearer() (the farthest kept candidate on top), by hand: iterative, with no
// comparator through a pointer, so the step's call graph stays closed (scripts/stack_usage.py).
inline void sift_down(SceneCandidate* h, int n, int i) noexcept {
  for (int c = 2 * i + 1; c < n; i = c, c = 2 * i + 1) {
    if (c + 1 < n && nearer(h[c], h[c + 1])) ++c;  // the farther child
    if (!nearer(h[i], h[c])) return;
    std::swap(h[i], h[c]);
  }
}
}  // namespace

SQAM_NOINLINE void Controller::select_scene(const Vec6& q, ControlInfo& info) noexcept {
  const double D = reach_ + last_skip_ + kSceneSlack;  // last_skip_: this step's d_skip
  const SceneBound* b = scene_.bounds;
  // The kept candidates: ascending id while they fit; on overflow a max-heap under nearer() (the
  // farthest on top) that keeps the kMaxObstacles nearest, sorted back to id order at the end.
  std::array<SceneCandidate, kMaxObstacles> keep;
  int n_keep = 0, n_cand = 0;
  for (int j = 0; j < scene_.count; ++j) {
    const double dx = q[0] - b[j].centre[0], dy = q[1] - b[j].centre[1], dz = q[2] - b[j].centre[2];
    const double R = D + b[j].radius, d2 = dx * dx + dy * dy + dz * dz;
    if (!(d2 <= R * R)) continue;
    // the box: the offset in the SQ's frame, its excess over the semi-axes
    const Mat3& Rj = scene_.poses[j].R;
    const Vec3& a = scene_.shapes[j].a();
    const double dh = b[j].radius - a.norm();  // d_h_j (SceneBound: rho_j + d_h_j)
    double e2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double e = std::fabs(Rj(0, k) * dx + Rj(1, k) * dy + Rj(2, k) * dz) - a[k];
      if (e > 0.0) e2 += e * e;
    }
    if (!(e2 <= (D + dh) * (D + dh))) continue;
    ++n_cand;
    const SceneCandidate c{std::sqrt(e2) - dh, j};
    if (n_keep < kMaxObstacles) {
      keep[n_keep++] = c;
      if (n_keep == kMaxObstacles)
        for (int i = kMaxObstacles / 2 - 1; i >= 0; --i) sift_down(keep.data(), kMaxObstacles, i);
    } else if (nearer(c, keep[0])) {  // replaces the farthest kept
      keep[0] = c;
      sift_down(keep.data(), kMaxObstacles, 0);
    }
  }
  if (n_keep == kMaxObstacles)  // back to id order (insertion sort of the 30)
    for (int i = 1; i < n_keep; ++i)
      for (int t = i; t > 0 && keep[t].id < keep[t - 1].id; --t) std::swap(keep[t], keep[t - 1]);
  info.scene_candidates = n_cand;
  info.scene_overflow = n_cand > kMaxObstacles;
  // Old slot s -> new slot to[s] (-1: dropped), by a merge of the two ascending id lists; the map
  // is increasing, so the kept slots move in place: leftward ones in increasing order, then
  // rightward ones in decreasing order (no move overwrites a slot not yet moved).
  std::array<std::int8_t, kMaxObstacles> to;
  bool same = n_keep == n_obs_;
  for (int s = 0, t = 0; s < n_obs_; ++s) {
    while (t < n_keep && keep[t].id < obs_id_[s]) ++t;
    to[s] = static_cast<std::int8_t>(t < n_keep && keep[t].id == obs_id_[s] ? t : -1);
    same = same && to[s] == s;
  }
  if (same) return;
  for (int s = 0; s < n_obs_; ++s)
    if (to[s] >= 0 && to[s] < s) move_slot(s, to[s]);
  for (int s = n_obs_ - 1; s >= 0; --s)
    if (to[s] > s) move_slot(s, to[s]);
  // The warm start's pair indices (kThrustRows + i kMaxObstacles + slot after a solve) follow.
  if (qp_warm_) {
    ControlQP::WarmStart& ws = res_.active_set;
    int n = 0;
    for (int e = 0; e < ws.size; ++e) {
      int r = ws.rows[e];
      if (r >= kThrustRows && r < kMaxRows) {
        const int k = r - kThrustRows, ns = to[k % kMaxObstacles];
        if (ns < 0) continue;  // its SQ left the selection: no row this step
        r = kThrustRows + (k / kMaxObstacles) * kMaxObstacles + ns;
      }
      ws.rows[n] = static_cast<std::int16_t>(r);
      ws.relaxed[n] = ws.relaxed[e];
      ++n;
    }
    ws.size = n;
  }
  // New SQs into the slots no kept one took.
  std::array<bool, kMaxObstacles> taken{};
  for (int s = 0; s < n_obs_; ++s)
    if (to[s] >= 0) taken[to[s]] = true;
  for (int t = 0; t < n_keep; ++t)
    if (!taken[t]) {
      fill_slot(t, keep[t].id);
      ++info.scene_entered;
    }
  n_obs_ = n_keep;
}

void Controller::move_slot(int from, int to) noexcept {
  obs_[to] = obs_[from];
  obs_rho_[to] = obs_rho_[from];
  obs_dh_[to] = obs_dh_[from];
  obs_enabled_[to] = obs_enabled_[from];
  obs_id_[to] = obs_id_[from];
  for (int i = 0; i < kNumRobotSQs; ++i) {
    pairs_[i * kMaxObstacles + to] = pairs_[i * kMaxObstacles + from];
    pair_point_[i * kMaxObstacles + to] = pair_point_[i * kMaxObstacles + from];
  }
}

void Controller::fill_slot(int slot, int id) noexcept {
  obs_[slot].shape = scene_.shapes[id];
  obs_[slot].pose = scene_.poses[id];
  obs_id_[slot] = static_cast<std::uint16_t>(id);
  obs_enabled_[slot] = true;
  set_skip_distance(slot);
  for (int i = 0; i < kNumRobotSQs; ++i) {  // cold: as a skipped pair (dead, warm = false) of set_obstacles
    pairs_[i * kMaxObstacles + slot] = PairState{};
    pair_point_[i * kMaxObstacles + slot].setZero();
  }
}

// One pair of barrier_rows: its proxy (the deep call chain: this frame and locate_proxy's are
// the only ones of the controller on it), then the row (write_row, its own frame).
bool Controller::pair_row(int i, int j, int m, const Vec6& u_q, const Vec6& b_err, ControlInfo& info) noexcept {
  PairState& ps = pairs_[i * kMaxObstacles + j];
  ps.evaluated = false;
  ps.in_qp = false;
  ps.conservative = false;
  ps.solved = false;
  if (ps.todo == kPairDead) {
    ps.warm = false;
    return false;
  }
  Vec3 delta_x;
  const bool located = ps.todo == kPairSolve && locate_proxy(i, j, delta_x, info);  // eq. 13-14
  return write_row(i, j, m, located, delta_x, u_q, b_err, info);
}

SQAM_NOINLINE bool Controller::write_row(int i, int j, int m, bool located, const Vec3& delta_x, const Vec6& u_q,
                                         const Vec6& b_err, ControlInfo& info) noexcept {
  const int k = i * kMaxObstacles + j;
  PairState& ps = pairs_[k];
  PairTerms pt;  // this step's terms of the pair, not kept (file comment "Footprint")
  Eigen::Matrix<double, 1, 9> g;  // grad h A_DX
  if (located) {
    ++info.pairs_evaluated;
    ps.warm = true;
    ps.evaluated = true;
    pt.point_local = pair_point_[k];
    pt.delta_x = delta_x;
    barrier_terms(i, j, frames_, pt, g, false);
    ps.near = pt.h <= safety_.skip_h_keep;
    if (pt.h < info.h_min) {
      info.h_min = pt.h;
      info.h_min_robot = i;
      info.h_min_obstacle = obs_id_[j];
    }
  } else {  // waiting for its cold solve, or the proxy failed: the conservative row
    ps.warm = false;
    ps.solved = false;
    ps.conservative = true;
    ++info.pairs_waiting;
    box_terms(i, j, sq_pose_, last_xi_dot_, frames_, pt);
    g.noalias() = pt.grad_h.transpose() * pt.A_dx;
  }
  row_terms(u_q, b_err, g, pt);
  if (!safety_.barrier_enabled) return false;
  ControlQP::Problem& P = qp_.problem();
  const double nrm = pt.A_co.norm();
  const double s = nrm > 1e-12 ? 1.0 / nrm : 1.0;
  for (int kk = 0; kk < 9; ++kk) P.G(m, kk) = s * pt.A_co[kk];
  P.h[m] = s * (pt.b_co - pt.sigma);
  P.soft[m] = !safety_.barrier_hard;  // soft: penalties of the shared pair (barrier_rows); hard: eq. 21 as printed
  row_pair_[m] = static_cast<std::int16_t>(k);
  ps.in_qp = true;
  return true;
}

PairTerms Controller::pair(int i, int j) const noexcept {
  PairTerms pt;
  if (i < 0 || i >= kNumRobotSQs || j < 0 || j >= kMaxObstacles) return pt;
  Pose3 pa;
  robot_sq_pose(am_, last_ks_, i, pa);
  FrameJacobians frames;
  frames.reset(last_ks_, last_xi_dot_);
  recompute_terms(i, j, pa, frames, pt);
  return pt;
}

void Controller::recompute_terms(int i, int j, const Pose3& pa, FrameJacobians& frames, PairTerms& pt,
                                 bool with_A_dx) const noexcept {
  const int k = i * kMaxObstacles + j;
  const PairState& ps = pairs_[k];
  pt.evaluated = ps.evaluated;
  pt.in_qp = ps.in_qp;
  pt.point_local = pair_point_[k];
  const Pose3& pb = obs_[j].pose;
  if (ps.solved) {  // the proxy solver's Delta X (critical_proxy_impl, proximity.cpp): M r + o
    const Mat3 M = pb.R.transpose() * pa.R;
    const Vec3 o = pb.R.transpose() * (pa.t - pb.t);
    pt.delta_x = M * pt.point_local + o;
  } else {  // the held point at the step's poses (locate_proxy)
    pt.delta_x.noalias() = pb.R.transpose() * (pa.R * pt.point_local + pa.t - pb.t);
  }
  if (!ps.evaluated && !ps.conservative) return;
  pt.conservative = ps.conservative;
  Eigen::Matrix<double, 1, 9> g;  // grad h A_DX, by write_row's expressions
  if (ps.conservative) {
    box_terms(i, j, pa, last_xi_dot_, frames, pt);
    g.noalias() = pt.grad_h.transpose() * pt.A_dx;
  } else {
    barrier_terms(i, j, frames, pt, g, with_A_dx);
  }
  row_terms(last_u_q_, last_b_err_, g, pt);
}

void Controller::box_terms(int i, int j, const Pose3& sq, const Vec9& xi_dot, FrameJacobians& frames,
                           PairTerms& pt) const noexcept {
  // The conservative row of a pair without a proxy (waiting for its cold solve, or the solve
  // failed): the HOCBF (eq. 21's form) of a lower bound of the pair's distance [m], the
  // separating-axis gap of the two SQs' oriented boxes (proximity.hpp box_separation) along this
  // step's best axis m (a fixed unit vector of obstacle j's frame, from the obstacle towards SQ i):
  //     h = m.Delta X_v - s_j(m),   Delta X_v = SQ i's box vertex v lowest along m, in j's frame,
  // s_j(m) = sum_k a_jk |m_k| the obstacle box's support. Obstacle j lies in {y : m.y <= s_j(m)}
  // and SQ i's box in {y : m.y >= m.Delta X_v}, so h <= the distance, for every state (the
  // bound, not an approximation of it); h >= 0 keeps the pair apart. Derivatives: v is a point
  // fixed in SQ i's body/link frame, m and s_j fixed (obstacles static between steps, A1 of
  // "Pair skipping"), so grad h = m, hess h = 0, h_dot = m.A_DX xi_dot and the row's bias m.b_DX
  // are the exact derivatives of h while v stays the lowest vertex: the same point-Jacobian
  // terms as a proxy row (barrier_terms), with the vertex in place of the proxy. sq: SQ i's world
  // pose. docs/firmware.md "The conservative row" gives the argument, including the vertex switch.
  // Ties: when the axis is (nearly) normal to SQ i's axis k (always so for two k when the axis is
  // one of SQ i's own face normals) the vertices on both sides of k are equally low, and which one
  // the sign of a rounding-level component picks would decide the row; of the tied vertices the
  // one approaching the plane fastest (least m.x_dot, Danskin: the min's derivative) is taken,
  // so the choice is the conservative one and does not flip on rounding.
  const Pose3& obs = obs_[j].pose;
  const BoxSeparation sep = box_separation(am_.robot_sq(i).a(), sq, obs_[j].shape.a(), obs);
  const Vec3 na = sq.R.transpose() * sep.axis;
  const Mat3& Rj = obs.R;
  const Vec3 m = Rj.transpose() * sep.axis;
  Vec3 v = sep.vertex_a;
  double best = std::numeric_limits<double>::infinity();
  Mat39 J;
  Vec3 jb;
  for (int flips = 0; flips < 8; ++flips) {
    Vec3 w = sep.vertex_a;
    bool tied = true;
    for (int kk = 0; kk < 3; ++kk) {
      if (!(flips & (1 << kk))) continue;
      tied = tied && std::fabs(na[kk]) <= kBoxTie;
      w[kk] = -w[kk];
    }
    if (!tied) continue;
    frames.at(sq_frame_[i], sq_in_frame(i).R * w + sq_in_frame(i).t, J, jb);
    const double rate = sep.axis.dot(J * xi_dot);
    if (rate < best - 1e-12) {
      best = rate;
      v = w;
    }
  }
  const Vec3 r_frame = sq_in_frame(i).R * v + sq_in_frame(i).t;
  frames.at(sq_frame_[i], r_frame, J, jb);
  pt.A_dx.noalias() = Rj.transpose() * J;
  const Vec3 b_dx = Rj.transpose() * jb;
  pt.point_local = v;  // the vertex, in SQ i's frame
  pt.delta_x.noalias() = Rj.transpose() * (frames.position(r_frame) - obs.t);
  pt.h = m.dot(pt.delta_x) - box_support(obs_[j].shape.a(), m);
  pt.grad_h = m;
  pt.h_dot = m.dot(pt.A_dx * xi_dot);
  pt.h_ddot_bias = m.dot(b_dx);
}

SQAM_NOINLINE bool Controller::locate_proxy(int i, int j, Vec3& delta_x, ControlInfo& info) noexcept {
  const int k = i * kMaxObstacles + j;
  const Pose3& sq_pose = sq_pose_;
  PairState& pt = pairs_[k];
  Vec3& point = pair_point_[k];
  const bool warm = pt.warm;
  // Proxy refresh: every step while h <= h_keep; otherwise every proxy_refresh_period-th step
  // (staggered by pair), the point p(gamma_i) being held in between (gamma frozen, the
  // paper's own assumption for eq. 21) and h, Delta X evaluated at the current poses.
  // The stagger is keyed by the obstacle's id, not its slot (file comment "Scenes"); with
  // set_obstacles' default ids, id = slot.
  const bool refresh = !warm || pt.near || safety_.proxy_refresh_period <= 1 ||
                       (step_count_ + (k - j + obs_id_[j])) % safety_.proxy_refresh_period == 0;
  if (!refresh) {
    delta_x.noalias() = obs_[j].pose.R.transpose() * (sq_pose.R * point + sq_pose.t - obs_[j].pose.t);
    return true;
  }
  ProximitySettings ps;
  ps.max_iterations = warm ? safety_.proxy_iterations : safety_.proxy_cold_iterations;
  ps.compute_gamma = false;  // the rows need the point, not eq. 4's gamma
  // No certified fallback (GJK on the scale of B, proximity.hpp) inside the step: its work and stack
  // bounds count Newton solves only. The multi-start Newton proxy is what the step has always used.
  const Vec3 seed = point;
  const CriticalProxy3 r =
      critical_proxy_newton(am_.robot_sq(i), sq_pose, obs_[j].shape, obs_[j].pose, warm ? &seed : nullptr, ps);
  if (r.status == Status::InvalidInput || !std::isfinite(r.h) || !all_finite(r.point_local)) return false;
  info.proxy_iterations += r.iterations;
  if (warm) ++info.proxy_warm_solves;
  else ++info.proxy_cold_solves;
  point = r.point_local;
  pt.solved = true;
  delta_x = r.point_in_b;
  return true;
}

void Controller::barrier_terms(int i, int j, FrameJacobians& frames, PairTerms& pt, Eigen::Matrix<double, 1, 9>& g,
                               bool with_A_dx) const noexcept {
  // The proxy fixed in robot SQ i's body/link frame, then its Jacobian (file comment). With
  // A_DX = R_j^T J_i, b_DX = R_j^T J_dot_i xi_dot and n = R_j grad h (the gradient in F_W):
  // Delta X_dot = R_j^T (J_i xi_dot), g = grad h A_DX = n^T J_i = [n^T, n^T J_i(:, 3:9)]; no 3x9
  // product (J_i xi_dot comes from the frame's velocities, FrameJacobians).
  const Pose3& in_frame = sq_in_frame(i);
  const Vec3 r_frame = in_frame.R * pt.point_local + in_frame.t;
  Mat36 J6;
  Vec3 v, jb;
  frames.velocity_at(sq_frame_[i], r_frame, J6, v, jb);
  const Mat3& Rj = obs_[j].pose.R;
  const Vec3 b_dx = Rj.transpose() * jb;   // b_DX = R_j^T J_dot_i xi_dot
  const Vec3 dx_dot = Rj.transpose() * v;  // Delta X_dot = A_DX xi_dot
  SQEval3 ev;
  obs_[j].shape.eval(pt.delta_x, ev, 2);
  pt.h = ev.h;  // eq. 14
  pt.grad_h = ev.grad_h;
  pt.h_dot = ev.grad_h.dot(dx_dot);
  pt.h_ddot_bias = ev.grad_h.dot(b_dx) + dx_dot.dot(ev.hess_h * dx_dot);
  const Vec3 n = Rj * ev.grad_h;
  g.head<3>() = n.transpose();
  g.tail<6>().noalias() = n.transpose() * J6;
  if (with_A_dx) {
    pt.A_dx.leftCols<3>() = Rj.transpose();
    pt.A_dx.rightCols<6>().noalias() = Rj.transpose() * J6;
  }
}

void Controller::feed_forward(const ControlInput& in, Vec6& v_ff, Vec6& a_ff) const noexcept {
  // A roll / pitch target limited to +-tilt_max (set_cost) is held there: no feed-forward.
  v_ff = in.q_dot_t;
  a_ff = in.q_ddot_t;
  for (int k = 3; k < 5; ++k)
    if (std::fabs(in.q_t[k]) > safety_.tilt_max) v_ff[k] = a_ff[k] = 0.0;
}

void Controller::hover_with_estimate(const DynamicsTerms& dyn, const Vec6& d_hat, const Vec6& w_arm,
                                     ControlOutput& out) const noexcept {
  // Internal failure with a valid state: the inner loop that cancels d^ did not run, so the
  // hover of the nominal model also rejects d^ (MATH.md 11), clamped to the thrust limits.
  if (!dob_.dob_enabled()) return;
  Vec6 T;
  am_.thrusts(dyn, dyn.CG + w_arm - d_hat, T);
  if (!all_finite(T)) return;
  const VehicleSettings& v = am_.settings().vehicle;
  for (int i = 0; i < 6; ++i) T[i] = std::min(v.thrust_max, std::max(v.thrust_min, T[i]));
  out.thrust = T;
  out.info.source = CommandSource::HoverWithEstimate;
}

void Controller::set_cost(const ControlInput& in, const Vec6& v_ff, ControlInfo& info) noexcept {
  const ControllerSettings& c = am_.settings().controller;
  ControlQP::Problem& P = qp_.problem();
  P.n = kControlVars;
  P.diagonal_P = true;
  Vec9 x_ref, w;
  // Bounded reference (docs/controller.md "Far targets"): the target's tilt is limited and
  // the correction Gamma_q (q_t - q_d) of eq. 22 is scaled to at most ref_speed_max
  // (translation) and ref_rate_max (rotation), direction kept; the target's own rate v_ff is
  // added after (feed-forward: the bounds limit the correction only). Without the bounds a far
  // target asks for accelerations the thrust rows cannot give, and the QP buys them with attitude.
  Vec6 q_t = in.q_t;
  bool limited = false;
  for (int k = 3; k < 5; ++k) {
    const double tk = std::min(safety_.tilt_max, std::max(-safety_.tilt_max, q_t[k]));
    limited |= std::fabs(q_t[k]) > safety_.tilt_max;  // the clamp moved it (q_t is finite here)
    q_t[k] = tk;
  }
  x_ref.head<6>() = c.Gamma_q.cwiseProduct(q_t - q_d_);
  const double vn = x_ref.head<3>().norm(), wn = x_ref.segment<3>(3).norm();
  if (vn > safety_.ref_speed_max) {
    x_ref.head<3>() *= safety_.ref_speed_max / vn;
    limited = true;
  }
  if (wn > safety_.ref_rate_max) {
    x_ref.segment<3>(3) *= safety_.ref_rate_max / wn;
    limited = true;
  }
  x_ref.head<6>() += v_ff;
  info.reference_limited = limited;
  info.outside_envelope = std::max(std::fabs(in.q[3]), std::fabs(in.q[4])) > safety_.tilt_max;
  // The arm's reference with feed-forward: theta_ddot_t - 2 Gamma_theta (theta_dot_d - theta_dot_t)
  // + Gamma_theta^2 (theta_t - theta_d) (eq. 22 as printed when the target's rates are zero).
  x_ref.tail<3>() = in.theta_ddot_t - 2.0 * c.Gamma_theta.cwiseProduct(theta_dot_d_ - in.theta_dot_t) +
                    c.Gamma_theta.cwiseProduct(c.Gamma_theta).cwiseProduct(in.theta_t - theta_d_);
  w << supervised_weights(), c.Q_theta_ddot;  // Q_q, re-weighted in Hold
  for (int k = 0; k < kControlVars; ++k) {
    P.P(k, k) = w[k];
    P.q[k] = -w[k] * x_ref[k];
  }
  // Attitude and altitude first: z, roll and pitch of q_dot_d within x_ref +- band (hard bounds
  // of the QP; SafetySettings::attitude_rate_band, altitude_rate_band).
  const double inf = std::numeric_limits<double>::infinity();
  P.has_bounds = std::isfinite(safety_.attitude_rate_band) || std::isfinite(safety_.altitude_rate_band);
  P.lb.setConstant(-inf);
  P.ub.setConstant(inf);
  for (int k = 2; k < 5 && P.has_bounds; ++k) {
    const double band = k == 2 ? safety_.altitude_rate_band : safety_.attitude_rate_band;
    if (!std::isfinite(band)) continue;
    P.lb[k] = x_ref[k] - band;
    P.ub[k] = x_ref[k] + band;
  }
}

void Controller::thrust_rows(const DynamicsTerms& dyn, const Vec6& c0) noexcept {
  // T = B^-1 M^ K_d q_dot_d + B^-1 c0, T_min <= T <= T_max (eq. 18): 12 hard rows.
  const AMSettings& S = am_.settings();
  Mat6 A_T;
  A_T.noalias() = dyn.Binv * dyn.M;
  A_T = A_T * S.controller.Kd.asDiagonal();
  const Vec6 T0 = dyn.Binv * c0;
  ControlQP::Problem& P = qp_.problem();
  const double Tmin = S.vehicle.thrust_min, Tmax = S.vehicle.thrust_max;
  for (int r = 0; r < 6; ++r) {
    for (int k = 0; k < 6; ++k) {
      P.G(r, k) = A_T(r, k);
      P.G(6 + r, k) = -A_T(r, k);
    }
    for (int k = 6; k < 9; ++k) P.G(r, k) = P.G(6 + r, k) = 0.0;
    P.h[r] = Tmax - T0[r];
    P.h[6 + r] = T0[r] - Tmin;
    P.soft[r] = P.soft[6 + r] = false;
  }
}

void Controller::row_terms(const Vec6& u_q, const Vec6& b_err, const Eigen::Matrix<double, 1, 9>& g,
                           PairTerms& pt) const noexcept {
  // g = grad h A_DX (barrier_terms; box_terms)
  const ControllerSettings& c = am_.settings().controller;
  const double a = c.alpha_co;
  // b_co = grad h A_DX [u_q; 0] + grad h b_DX + DX_dot' hess h DX_dot + 2 a h_dot + a^2 h (eq. 21)
  pt.b_co = g.head<6>().dot(u_q) + pt.h_ddot_bias + 2.0 * a * pt.h_dot + a * a * pt.h;
  pt.A_co.head<6>() = -g.head<6>().cwiseProduct(c.Kd.transpose());
  pt.A_co.tail<3>() = -g.tail<3>();
  // Margin (MATH.md 11): |grad h A_DX,q M^-1 (d - d^)| <= sum_i |g_i| b_i with b the observer-error
  // bound of this step (dob_bound.hpp), and <= |g_q| a_d for a fixed norm bound.
  pt.sigma = std::max(c.sigma_co, std::max(g.head<6>().norm() * safety_.disturbance_bound,
                                           g.head<6>().cwiseAbs().dot(b_err)));
}

int Controller::new_row(int k) const noexcept {
  // This step's rows are in pair order (barrier_rows): a binary search for pair k.
  const std::int16_t* first = row_pair_.data() + kThrustRows;
  const std::int16_t* last = row_pair_.data() + qp_.problem().m;
  const std::int16_t* it = std::lower_bound(first, last, static_cast<std::int16_t>(k));
  return (it != last && *it == k) ? static_cast<int>(it - row_pair_.data()) : -1;
}

void Controller::warm_start() noexcept {
  // The last working set, collision rows re-indexed by pair (rows shift as pairs come and go),
  // compacted in place (entry p moves to <= p). After a solve, solve_with_fallback stored the
  // collision rows as kThrustRows + pair index.
  ControlQP::WarmStart& ws = res_.active_set;
  if (!qp_warm_) {
    ws.size = 0;
    return;
  }
  int n = 0;
  for (int p = 0; p < ws.size; ++p) {
    const int r = ws.rows[p];
    const int m = qp_.problem().m;  // a bound of x (dense_qp.hpp: index m + j) keeps its j
    const int nr = r < kThrustRows ? r : r < kMaxRows ? new_row(r - kThrustRows) : m + (r - kMaxRows);
    if (nr < 0) continue;
    ws.rows[n] = static_cast<std::int16_t>(nr);
    ws.relaxed[n] = ws.relaxed[p];
    ++n;
  }
  ws.size = n;
}

SQAM_NOINLINE bool Controller::solve_with_fallback(const ControlInput& in, int m, ControlOutput& out) noexcept {
  ControlQP::Problem& P = qp_.problem();
  Status st = qp_.solve(res_, qp_warm_ ? &res_.active_set : nullptr);
  out.info.qp_iterations = res_.info.iterations;
  if (st == Status::Infeasible && P.has_bounds) {
    // Attitude and altitude first cannot hold together with the hard thrust rows (a state far
    // from its reference, e.g. a large vertical speed): this step is eq. 22 as printed.
    P.has_bounds = false;
    st = qp_.solve(res_, nullptr);
    out.info.qp_iterations += res_.info.iterations;
    out.info.bands_released = true;
  }
  out.info.qp_status = st;
  if (st == Status::InvalidInput) {
    // The QP refuses non-finite rows: a finite but absurd input (e.g. a rate of 1e300) overflowed
    // in eq. 18 / 21. The thrust rows are not trustworthy either: the safe command, and say why.
    qp_warm_ = false;
    fail(in, out, st, Error::NonFiniteInput);
    return false;
  }
  // The thrust rows (eq. 18) are hard rows of the QP: Solved / SolvedRelaxed means they hold to
  // primal_tol at res_.x, also next to enormous barrier slacks (dense_qp refines its working-set
  // point; python/tests/test_fuzz_controller.py::test_thrust_rows_hold_next_to_huge_slack).
  if (st != Status::Solved && st != Status::SolvedRelaxed) {
    // Keep the thrust limits: re-solve with the thrust rows only (the barrier is lost this step).
    P.m = kThrustRows;
    Status st2 = qp_.solve(res_, nullptr);
    out.info.qp_iterations += res_.info.iterations;
    if (st2 == Status::Infeasible && P.has_bounds) {
      // The first solve stopped at its cap before the release above could see that the bands
      // and the thrust rows exclude each other: release them here (the step's third solve at
      // most, as work_bound() counts: the release above did not run on this path).
      P.has_bounds = false;
      out.info.bands_released = true;
      st2 = qp_.solve(res_, nullptr);
      out.info.qp_iterations += res_.info.iterations;
    }
    P.m = m;
    qp_warm_ = false;
    if (st2 != Status::Solved) {
      fail(in, out, st, Error::None);
      return false;
    }
  } else {
    qp_warm_ = true;
    // The largest slack in its row's own units: s |A_co|, the norm recomputed for the relaxed rows
    // only (recompute_terms gives the row's terms bit for bit; rows are in robot SQ order).
    Pose3 pa;
    int pose_of = -1;
    for (int r = kThrustRows; r < m; ++r) {
      if (!(res_.slack[r] > 0.0)) continue;
      ++out.info.relaxed_rows;
      const int k = row_pair_[r], i = k / kMaxObstacles;
      if (i != pose_of) robot_sq_pose(am_, last_ks_, i, pa), pose_of = i;
      PairTerms pt;
      recompute_terms(i, k % kMaxObstacles, pa, frames_, pt, false);  // the norm only
      const double nrm = pt.A_co.norm();
      out.info.slack = std::max(out.info.slack, res_.slack[r] * (nrm > 1e-12 ? nrm : 1.0));
    }
  }
  out.info.active_rows = res_.info.active_set;
  for (int p = 0; p < res_.active_set.size; ++p) out.info.thrust_limits_active += res_.active_set.rows[p] < kThrustRows;
  if (qp_warm_) {  // the working set by pair for the next step's warm start (warm_start)
    ControlQP::WarmStart& ws = res_.active_set;
    for (int p = 0; p < ws.size; ++p) {
      const int r = ws.rows[p];
      // collision row -> kThrustRows + pair; bound j of x (row m + j) -> kMaxRows + j
      if (r >= kThrustRows) ws.rows[p] = static_cast<std::int16_t>(r < m ? kThrustRows + row_pair_[r] : kMaxRows + (r - m));
    }
  }
  return true;
}

void Controller::integrate_references(const Vec9& x) noexcept {
  // q_d += dt q_dot_d; theta_dot_d += dt theta_ddot_d; theta_d += dt theta_dot_d (MATH.md 6).
  const ArmSettings& arm = am_.settings().arm;
  q_d_ += dt_ * x.head<6>();
  theta_dot_d_ += dt_ * x.tail<3>();
  theta_d_ += dt_ * theta_dot_d_;
  // Joint limits: the servos clamp theta_d (sim/plant.hpp); holding theta_d inside keeps the
  // assumption theta_ddot ~ theta_ddot_d of eq. 21 honest.
  for (int k = 0; k < 3; ++k) {
    if (theta_d_[k] > arm.joint_max[k]) {
      theta_d_[k] = arm.joint_max[k];
      theta_dot_d_[k] = std::min(0.0, theta_dot_d_[k]);
    } else if (theta_d_[k] < arm.joint_min[k]) {
      theta_d_[k] = arm.joint_min[k];
      theta_dot_d_[k] = std::max(0.0, theta_dot_d_[k]);
    }
  }
}

void Controller::fill_output(const DobOutput& o, const Vec9& x, ControlOutput& out) const noexcept {
  out.thrust = o.thrust;
  out.tau = o.tau;
  out.d_hat = o.d_hat;
  out.q_dot_d = x.head<6>();
  out.theta_ddot_d = x.tail<3>();
  out.q_d = q_d_;
  out.theta_d = theta_d_;
  out.theta_dot_d = theta_dot_d_;
  out.info.status = out.info.qp_status;  // the outcome of the (first) solve
  out.info.error = Error::None;
  out.info.source = (out.info.qp_status == Status::Solved || out.info.qp_status == Status::SolvedRelaxed)
                        ? CommandSource::Qp
                        : CommandSource::ThrustOnlyQp;
}

}  // namespace sqam
