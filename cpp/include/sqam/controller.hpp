#pragma once
/// \file controller.hpp
/// The safety-critical controller of paper sec. 5: the outer-loop QP (eq. 22, MATH.md 6) with
/// hard thrust-limit rows (eq. 16 -> 18) and soft collision HOCBF rows (eq. 13-14, 19-21,
/// MATH.md 5), followed by the DOB inner loop (eq. 15, dob.hpp).
///
/// One step, from the measured q, q_dot, theta, theta_dot, the planner targets q_t, theta_t
/// (eq. 11) and the obstacle poses, is a short script over named phases (controller.cpp):
///  1. accept_input: finite inputs and valid obstacle poses, then the step's DynamicsTerms
///     (am_model.hpp): M^, C^ + G^, R, Q^-1, B^-1 from one evaluation of the attitude
///     trigonometry (gimbal lock is rejected here). The kinematics, the thrust rows and the DOB
///     all consume these terms; none re-derives them.
///  2. update_pairs (eq. 13-14): for every (robot SQ i, obstacle j) pair that is not skipped (see
///     below), locate_proxy finds the critical proxy of SQ i w.r.t. obstacle j (proximity.hpp),
///     warm-started from the previous step's point in SQ i's frame with `proxy_iterations` Newton
///     iterations (cold start, full iterations, when the pair is new). Pairs with h > skip_h_keep
///     (far from contact) refresh their proxy every `proxy_refresh_period` steps only, holding
///     p(gamma_i) in between (the paper's "gamma slowly changes"); h and Delta X are always
///     re-evaluated at the current poses. barrier_terms: h = ln G_j(Delta X) (eq. 14), its
///     derivatives, A_DX and the bias of h_ddot.
///  3. d^ = dob().d_hat(q, terms) (eq. 15), from the DOB's filter states: the value the inner loop
///     applies in phase 6.
///  4. Assembly, x = [q_dot_d; theta_ddot_d] in R^9:
///     set_cost: 1/2 x'Px + q'x with P = diag(Q_q, Q_theta_ddot), q = -P x_ref (the paper's
///     ||x - x_ref||^2_Q up to a factor 2 and a constant), x_ref = [Gamma_q (q_t - q_d);
///     -2 Gamma_theta theta_dot_d + Gamma_theta^2 (theta_t - theta_d)] (eq. 22), with the
///     first part bounded (ref_speed_max, ref_rate_max, target tilt within tilt_max; docs
///     "Far targets": without it a far target makes the QP buy acceleration with attitude).
///     thrust_rows (eq. 18): T = B^-1 M^ K_d q_dot_d + B^-1 c0, c0 = M^(-K_d q_dot + K_p e) +
///     C^ + G^ - d^, e = q_d - q; T_min <= T <= T_max: 12 hard rows.
///     barrier_rows, HOCBF (eq. 21): A_co x + sigma <= b_co, sigma = max(sigma_co, |grad h A_DX,q| a_d)
///     (the paper's sigma_co bounds |d_co| = |grad h A_DX [M^-1 (d^ - d); 0]|; with a bound a_d
///     on the estimation error the margin follows the row's own sensitivity), normalized to |A_co| = 1 and soft with
///     the penalty slack_l1 s + 1/2 slack_l2 s^2 (s in the normalized units, i.e. in units of x).
///     warm_start: the previous working set, barrier rows re-indexed by pair.
///  5. solve_with_fallback, the QP (eq. 22; dense_qp.hpp). If it fails (iteration limit), it is
///     re-solved with the thrust rows only; if that fails too, the safe command.
///     Success means the thrust rows hold to the QP's primal_tol (1e-10 as a distance), also
///     next to barrier slacks ~1e6 (dense_qp refines its working-set point for that case).
///  6. Inner loop dob().step (eq. 15) with (q_d, q_dot_d) on the same terms, then
///     integrate_references: q_d += dt q_dot_d; theta_dot_d += dt theta_ddot_d;
///     theta_d += dt theta_dot_d (MATH.md 6), theta_d held within the joint limits; fill_output.
///     The inner loop uses the e = q_d - q of the rows, so the thrust rows are exactly the
///     thrusts commanded.
///
/// Proxy point -> link frame: critical_proxy returns p(gamma_i) in SQ i's own frame. Propeller
/// discs are posed in the body frame (r_b = R_pb p + t_pb); link SQs are centred at [l_k/2, 0, 0]
/// of their link frame with the same axes (r_k = p + [l_k/2, 0, 0]). point_kinematics of that
/// fixed point gives J_i (3x9) and J_dot_i xi_dot; A_DX = R_j^T J_i, b_DX = R_j^T J_dot_i xi_dot.
///
/// Pair skipping (optional, `skip_far_pairs`). With bounding spheres (every supported SQ lies in
/// its box [-a, a], so in the ball of radius |a|) the gap d_ij = |c_i - c_j| - rho_i - rho_j is a
/// lower bound of the surface distance. A pair is skipped when
///     d_ij > d_skip = v T_h + 1/2 a_max T_h^2 + d_h,
/// with v an upper bound of the speed of any robot point (|p_dot| + (|omega| + sum|theta_dot_k|)
/// R_reach, R_reach the robot's radius about its centre), a_max the acceleration bound
/// (`skip_accel_max`), T_h = `skip_horizon_factor` / alpha_co + dt, and d_h the distance below
/// which a small h is possible: h <= h_keep at a point implies, by homogeneity of the gauge
/// N = G^(eps1/2), that the point is within (exp(h_keep eps1 / 2) - 1) rho_j of obstacle j, so
/// d_h = (exp(h_keep eps1_j / 2) - 1) rho_j and no pair with h <= h_keep is ever skipped.
/// Why T_h ~ 1/alpha_co: the HOCBF (eq. 20) acts like a critically damped second-order filter
/// on h with time constant 1/alpha_co; a pair is re-tested every step, so it joins the QP at
/// least T_h before contact is kinematically possible, while its barrier is still inactive.
/// The argument (a skipped pair has h > h_keep at this and the next test; the row of a pair that
/// re-enters is slack up to the approach speeds and accelerations tabulated there) is written out
/// in docs/controller.md "Pair skipping"; the tests check that the skipped rows were never needed
/// (same commands with and without skipping, closed loop and a fast prescribed approach).
///
/// Safe command (invalid input, not initialized, internal failure; also a finite input so large
/// that the QP rows overflow, reported as InvalidInput / NonFiniteInput): hover thrusts of the nominal
/// model at the measured attitude, T = B^-1(phi) G^ clamped to [T_min, T_max], if phi is finite
/// and not in gimbal lock; else equal thrusts m g / (6 cos alpha_p) clamped. theta_d is held,
/// theta_dot_d = 0, q_d and the DOB are not advanced. Never NaN.
///
/// Obstacles that appear mid-flight: set_obstacles() validates and copies every obstacle and
/// cold-starts every pair (allocation-free but an O(kMaxPairs) reset and a step-time spike of
/// cold proxies), so it belongs to set-up. Obstacles that become known later are set up in
/// advance and switched with set_obstacle_enabled(j, on): noexcept, O(1), no allocation; a
/// disabled slot is ignored by step() (no proxy, no row, as if absent), and enabling it
/// cold-starts that obstacle's pairs only (the next step computes them from scratch).
///
/// Real time: init()/set_obstacles() validate and may fail; step() is noexcept, does no I/O and
/// does not allocate (counted by test_controller_noalloc; with SQAM_CHECK_RUNTIME_MALLOC Eigen
/// asserts on any heap use inside step()). Capacity: kMaxObstacles obstacle SQs, i.e. at most
/// 12 + 8 kMaxObstacles = 252 rows, within the QP's 256.

#include <sqam/am_model.hpp>
#include <sqam/dense_qp.hpp>
#include <sqam/dob.hpp>
#include <sqam/kinematics.hpp>
#include <sqam/proximity.hpp>

#include <array>
#include <cstdint>

namespace sqam {

constexpr int kMaxObstacles = 30;                          ///< obstacle SQs per controller
constexpr int kMaxPairs = kNumRobotSQs * kMaxObstacles;    ///< (robot SQ, obstacle) pairs
constexpr int kControlVars = 9;                            ///< x = [q_dot_d; theta_ddot_d]
constexpr int kThrustRows = 12;
using ControlQP = DenseQP<16, 256>;
using Vec9 = Eigen::Matrix<double, 9, 1>;

/// Outer-loop settings beyond Table 2 (ControllerSettings holds the paper's gains).
struct SafetySettings {
  bool barrier_enabled = true;     ///< false: no HOCBF rows (proxies still evaluated for info)
  bool skip_far_pairs = true;      ///< skip pairs beyond d_skip (see file comment)
  double slack_l1 = 1e4;           ///< l1 penalty of a normalized HOCBF slack [cost / (x units)]
  double slack_l2 = 1e5;           ///< l2 penalty of a normalized HOCBF slack [cost / (x units)^2]
  int proxy_iterations = 1;        ///< Newton iterations of a warm-started proxy (tracks the moving minimizer) [-]
  int proxy_cold_iterations = 40;  ///< Newton iterations of a cold-started proxy [-]
  int proxy_refresh_period = 8;    ///< pairs with h > skip_h_keep re-solve their proxy every N steps [-]
  int qp_max_iterations = 100;     ///< QP working-set changes per step [-]
  double skip_horizon_factor = 1.0;  ///< T_h = factor / alpha_co + dt [-]
  double skip_accel_max = 40.0;    ///< bound on any robot point's acceleration [m/s^2]
  double skip_h_keep = 2.0;        ///< pairs with h <= h_keep are never skipped [-]
  /// Bound a_d on |M^-1 (d^ - d)| (the DOB's estimation error), used to size the margin of
  /// eq. 21 per row: sigma = max(sigma_co, |grad h A_DX,q| a_d) >= |d_co|. 0 = the paper's
  /// constant sigma_co. Default 0.5 (chosen: covers a ~1.5 N gust on
  /// the 3.5 kg vehicle while the DOB converges) [m/s^2 and rad/s^2, one bound for the 6-vector].
  double disturbance_bound = 0.5;
  /// Bounded reference (docs/controller.md "Far targets"): the translational part of
  /// x_ref = Gamma_q (q_t - q_d) is scaled to norm <= ref_speed_max and the rotational part to
  /// norm <= ref_rate_max (direction kept; +inf = no bound). Chosen: 0.3 m/s (the speed the
  /// HOCBF can still brake with the level vehicle's lateral authority, docs), 1 rad/s
  /// [m/s], [rad/s].
  double ref_speed_max = 0.3;
  double ref_rate_max = 1.0;
  /// Roll/pitch of the target used in x_ref are limited to +-tilt_max; a measured |roll| or
  /// |pitch| beyond it sets ControlInfo::outside_envelope [rad] (chosen: 0.35 rad = 20 deg).
  double tilt_max = 0.35;
};
#define SQAM_SAFETY_FIELDS(X)                                                                  \
  X(barrier_enabled) X(skip_far_pairs) X(slack_l1) X(slack_l2) X(proxy_iterations)             \
  X(proxy_cold_iterations) X(proxy_refresh_period) X(qp_max_iterations) X(skip_horizon_factor) X(skip_accel_max) X(skip_h_keep) X(disturbance_bound) \
  X(ref_speed_max) X(ref_rate_max) X(tilt_max)

ValidationError validate(const SafetySettings& s) noexcept;

/// One obstacle SQ with its world pose.
struct Obstacle {
  Superquadric3 shape;
  Pose3 pose;   ///< obstacle frame -> F_W
};

/// Inputs of one step. All vectors in SI units, frames as in MATH.md 1.
struct ControlInput {
  Vec6 q = Vec6::Zero();            ///< measured [p; phi] [m; rad]
  Vec6 q_dot = Vec6::Zero();        ///< measured [p_dot; phi_dot] [m/s; rad/s]
  Vec3 theta = Vec3::Zero();        ///< measured joint angles [rad]
  Vec3 theta_dot = Vec3::Zero();    ///< measured joint rates [rad/s]
  Vec6 q_t = Vec6::Zero();          ///< target pose from the planner (eq. 11) [m; rad]
  Vec3 theta_t = Vec3::Zero();      ///< target joint angles (eq. 11) [rad]
  /// num_obstacles() world poses for this step, or nullptr to keep the previous ones.
  const Pose3* obstacle_poses = nullptr;
};

/// Diagnostics of one step.
struct ControlInfo {
  Status status = Status::NotInitialized;  ///< Solved, SolvedRelaxed, IterationLimit, InvalidInput, ...
  Error error = Error::None;       ///< why the input was rejected
  Status qp_status = Status::NotInitialized;  ///< status of the (first) QP solve
  double h_min = 0.0;              ///< min h over the evaluated pairs (+inf if none) [-]
  int h_min_robot = -1;            ///< robot SQ of the pair achieving h_min (0..7)
  int h_min_obstacle = -1;         ///< obstacle of that pair
  int pairs_evaluated = 0;         ///< pairs whose proxy was computed [-]
  int barrier_rows = 0;            ///< HOCBF rows in the QP [-]
  int active_rows = 0;             ///< QP working-set size at the solution [-]
  int relaxed_rows = 0;            ///< HOCBF rows with slack > 0 [-]
  double slack = 0.0;              ///< largest HOCBF slack, in the row's own units [1/s^2]
  int qp_iterations = 0;           ///< [-]
  int proxy_iterations = 0;        ///< Newton iterations summed over pairs [-]
  /// Degraded tracking (Status stays the QP outcome; these say how far the command is from the
  /// tracking law, docs/controller.md "Far targets"):
  bool reference_limited = false;  ///< x_ref was scaled by ref_speed_max / ref_rate_max or the target tilt limited
  int thrust_limits_active = 0;    ///< thrust rows in the QP's working set at the solution (0..6) [-]
  bool outside_envelope = false;   ///< measured |roll| or |pitch| > tilt_max
  long long t_proxy_ns = 0;        ///< proxies + kinematics [ns]
  long long t_assembly_ns = 0;     ///< QP rows [ns]
  long long t_qp_ns = 0;           ///< QP solve(s) [ns]
  long long t_inner_ns = 0;        ///< DOB inner loop + integration [ns]
  long long t_total_ns = 0;        ///< whole step [ns]
};

/// Command and internal references after one step.
struct ControlOutput {
  Vec6 thrust = Vec6::Zero();        ///< T [N], within [T_min, T_max] when status is Solved*
  Vec3 theta_d = Vec3::Zero();       ///< arm command [rad] (after integration)
  Vec3 theta_dot_d = Vec3::Zero();   ///< [rad/s]
  Vec3 theta_ddot_d = Vec3::Zero();  ///< QP solution [rad/s^2]
  Vec6 q_d = Vec6::Zero();           ///< internal desired pose after integration [m; rad]
  Vec6 q_dot_d = Vec6::Zero();       ///< QP solution [m/s; rad/s]
  Vec6 tau = Vec6::Zero();           ///< generalized force of eq. 15 [N; N m]
  Vec6 d_hat = Vec6::Zero();         ///< DOB estimate used [N; N m]
  ControlInfo info;
};

/// Per-pair terms of the last step (tests, diagnostics). Valid for `evaluated` pairs.
struct PairTerms {
  bool evaluated = false;   ///< proxy computed this step
  bool in_qp = false;       ///< row added to the QP
  double h = 0.0;           ///< eq. 14 at the proxy [-]
  double h_dot = 0.0;       ///< grad h Delta X_dot [1/s]
  double h_ddot_bias = 0.0; ///< grad h b_DX + Delta X_dot' hess h Delta X_dot [1/s^2]
  double b_co = 0.0;        ///< right-hand side of eq. 21 (before sigma, unnormalized) [1/s^2]
  double sigma = 0.0;       ///< margin used for this row [1/s^2]
  Vec3 point_local = Vec3::Zero();  ///< p(gamma_i) in SQ i's frame [m]
  Vec3 delta_x = Vec3::Zero();      ///< Delta X (eq. 13) in obstacle j's frame [m]
  Vec3 grad_h = Vec3::Zero();       ///< [1/m]
  Mat39 A_dx = Mat39::Zero();       ///< R_j^T J_i
  Eigen::Matrix<double, 1, 9> A_co = Eigen::Matrix<double, 1, 9>::Zero();  ///< unnormalized
};

class Controller {
 public:
  /// Validate the model and safety settings, build the DOB and the QP workspace. Obstacles: none.
  ValidationError init(const AMSettings& model, const SafetySettings& safety = {}) noexcept;
  /// Set the obstacle SQs (shapes and initial poses), at most kMaxObstacles. Resets warm starts.
  ValidationError set_obstacles(const Obstacle* obstacles, int count) noexcept;
  /// Enable or disable obstacle slot j (0 <= j < num_obstacles()); real-time safe (file comment).
  /// set_obstacles() enables every slot. Returns Error::InvalidDimension for a bad j.
  Error set_obstacle_enabled(int j, bool enabled) noexcept;
  bool obstacle_enabled(int j) const noexcept { return j >= 0 && j < n_obs_ && obs_enabled_[j]; }
  /// Reset the references to the state (q_d = q, theta_d = theta, theta_dot_d = 0) and the DOB
  /// (at rest, or converged on the hold force tau_hold when given, dob.hpp).
  Error reset(const Vec6& q, const Vec6& q_dot, const Vec3& theta, const Vec3& theta_dot,
              const Vec6* tau_hold = nullptr) noexcept;
  /// Set the internal references explicitly (tests, hand-over from another controller).
  Error set_references(const Vec6& q_d, const Vec3& theta_d, const Vec3& theta_dot_d) noexcept;

  /// One control step (see the file comment). noexcept, allocation-free, bounded.
  Status step(const ControlInput& in, ControlOutput& out) noexcept;

  bool initialized() const noexcept { return ready_; }
  double dt() const noexcept { return dt_; }
  int num_obstacles() const noexcept { return n_obs_; }
  const AerialManipulator& model() const noexcept { return am_; }
  const SafetySettings& safety() const noexcept { return safety_; }
  SafetySettings& safety() noexcept { return safety_; }
  /// The DOB inner loop (eq. 15); it works on this controller's model and per-step terms.
  const DobInnerLoop& dob() const noexcept { return dob_; }
  DobInnerLoop& dob() noexcept { return dob_; }
  const Obstacle& obstacle(int j) const noexcept { return obs_[j]; }
  /// Terms of pair (robot SQ i, obstacle j) from the last step.
  const PairTerms& pair(int i, int j) const noexcept { return pairs_[i * kMaxObstacles + j]; }
  /// The QP of the last step (rows 0..11 thrust, then HOCBF rows in pair order).
  const ControlQP::Problem& qp_problem() const noexcept { return qp_.problem(); }
  /// Pair index (i * kMaxObstacles + j) of QP row r >= 12.
  int row_pair(int r) const noexcept { return row_pair_[r]; }
  /// Current skip distance d_skip without the per-obstacle d_h term [m].
  double last_skip_distance() const noexcept { return last_skip_; }
  /// Safe command for a measured attitude (see the file comment).
  Vec6 safe_thrust(const Vec3& phi) const noexcept;

 private:
  struct FrameJacobians;  // attached-frame Jacobians of one step (controller.cpp)

  // The phases of step(), in order (file comment). accept_input and solve_with_fallback return
  // false after fail() has written the safe command.
  bool accept_input(const ControlInput& in, DynamicsTerms& dyn, ControlOutput& out) noexcept;
  void update_pairs(const ControlInput& in, const KinematicsState& ks, ControlInfo& info) noexcept;
  bool locate_proxy(int i, int j, const Pose3& sq_pose, ControlInfo& info) noexcept;
  void barrier_terms(int i, int j, const Vec9& xi_dot, FrameJacobians& frames, PairTerms& pt) noexcept;
  void set_cost(const ControlInput& in, ControlInfo& info) noexcept;
  void thrust_rows(const DynamicsTerms& dyn, const Vec6& c0) noexcept;
  int barrier_rows(const Vec6& u_q, std::array<std::int16_t, kMaxPairs>& new_row) noexcept;
  void warm_start(const std::array<std::int16_t, kMaxPairs>& new_row, ControlQP::WarmStart& ws) const noexcept;
  bool solve_with_fallback(const ControlInput& in, int m, const ControlQP::WarmStart& ws, ControlOutput& out) noexcept;
  void integrate_references(const Vec9& x) noexcept;
  void fill_output(const DobOutput& o, const Vec9& x, ControlOutput& out) const noexcept;
  void fail(const ControlInput& in, ControlOutput& out, Status st, Error e) noexcept;

  AerialManipulator am_;  // the one model: the DOB and the rows consume its DynamicsTerms
  SafetySettings safety_;
  DobInnerLoop dob_;
  ControlQP qp_;
  ControlQP::Result res_;
  double dt_ = 0.0;
  bool ready_ = false;
  bool qp_warm_ = false;

  int n_obs_ = 0;
  std::array<Obstacle, kMaxObstacles> obs_{};
  std::array<double, kMaxObstacles> obs_rho_{};     // bounding radius |a_j|
  std::array<double, kMaxObstacles> obs_dh_{};      // d_h of the file comment
  std::array<bool, kMaxObstacles> obs_enabled_{};   // slot seen by step()
  std::array<double, kNumRobotSQs> robot_rho_{};
  std::array<Pose3, kNumRobotSQs> sq_in_frame_{};   // robot SQ pose in its body/link frame
  std::array<RobotFrame, kNumRobotSQs> sq_frame_{};
  double reach_ = 0.0;

  std::array<PairTerms, kMaxPairs> pairs_{};
  std::array<bool, kMaxPairs> warm_valid_{};
  std::array<std::int16_t, 256> row_pair_{};       // QP row -> pair, this step
  std::array<std::int16_t, 256> row_pair_prev_{};  // ... of the step the warm start comes from
  std::array<double, 256> row_norm_{};             // |A_co| of each HOCBF row
  int last_m_ = 0;
  std::uint64_t step_count_ = 0;
  double last_skip_ = 0.0;

  // References (MATH.md 6).
  Vec6 q_d_ = Vec6::Zero();
  Vec3 theta_d_ = Vec3::Zero(), theta_dot_d_ = Vec3::Zero();
};

}  // namespace sqam
