#pragma once
/// \file controller.hpp
/// The safety-critical controller of paper sec. 5: the outer-loop QP (eq. 22, MATH.md 6) with
/// hard thrust-limit rows (eq. 16 -> 18) and soft collision HOCBF rows (eq. 13-14, 19-21,
/// MATH.md 5; hard with SafetySettings::barrier_hard), followed by the DOB inner loop (eq. 15, dob.hpp).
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
///     applies in phase 6. supervised_input: the targets of the step (the input's, or in Hold the
///     held pose, controller_supervisor.cpp); feed_forward: the target's q_dot_t, q_ddot_t (dropped
///     on a tilt-limited roll / pitch axis).
///  4. Assembly, x = [q_dot_d; theta_ddot_d] in R^9:
///     set_cost: 1/2 x'Px + q'x with P = diag(Q_q, Q_theta_ddot), q = -P x_ref (the paper's
///     ||x - x_ref||^2_Q up to a factor 2 and a constant), x_ref = [q_dot_t + Gamma_q (q_t - q_d);
///     theta_ddot_t - 2 Gamma_theta (theta_dot_d - theta_dot_t) + Gamma_theta^2 (theta_t - theta_d)]
///     (eq. 22 with feed-forward; zero target rates give the paper's), the correction
///     Gamma_q (q_t - q_d) bounded (ref_speed_max, ref_rate_max, target tilt within tilt_max; docs
///     "Far targets": without it a far target makes the QP buy acceleration with attitude).
///     thrust_rows (eq. 18): T = B^-1 M^ K_d q_dot_d + B^-1 c0, c0 = M^ u_q + C^ + G^ - d^,
///     u_q = q_ddot_t - K_d q_dot + K_p e, e = q_d - q; T_min <= T <= T_max: 12 hard rows.
///     barrier_rows, HOCBF (eq. 21): A_co x + sigma <= b_co, sigma = max(sigma_co, |g_q| a_d,
///     sum_i |g_i| b_i), g = grad h A_DX,q: the paper's sigma_co bounds |d_co| = |grad h A_DX
///     [M^-1 (d - d^); 0]|, and b is the bound on the DOB's estimation error that follows the
///     observer (dob_bound.hpp, MATH.md 11; d^ itself is cancelled by the inner loop and never
///     enters the rows), normalized to |A_co| = 1 and soft with
///     the penalty slack_l1 s + 1/2 slack_l2 s^2 (s in the normalized units, i.e. in units of x).
///     warm_start: the previous working set, barrier rows re-indexed by pair.
///  5. solve_with_fallback, the QP (eq. 22; dense_qp.hpp). If it fails (iteration limit), it is
///     re-solved with the thrust rows only; if that fails too, the safe command.
///     Success means the thrust rows hold to the QP's primal_tol (1e-10 as a distance), also
///     next to barrier slacks ~1e6 (dense_qp refines its working-set point for that case).
///  6. Inner loop dob().step (eq. 15) with (q_d, q_dot_d) on the same terms, then
///     integrate_references: q_d += dt q_dot_d; theta_dot_d += dt theta_ddot_d;
///     theta_d += dt theta_dot_d (MATH.md 6), theta_d held within the joint limits; fill_output.
///     The inner loop uses the e = q_d - q and the q_ddot_t of the rows, so the thrust rows are
///     exactly the thrusts commanded. Then the observer-error bound advances and the supervisor
///     (SafetySettings "Loss-of-control supervisor") updates the mode.
///
/// Proxy point -> link frame: critical_proxy returns p(gamma_i) in SQ i's own frame. Propeller
/// discs are posed in the body frame (r_b = R_pb p + t_pb); link SQs are centred at [l_k/2, 0, 0]
/// of their link frame with the same axes (r_k = p + [l_k/2, 0, 0]). point_kinematics of that
/// fixed point gives J_i (3x9) and J_dot_i xi_dot; A_DX = R_j^T J_i, b_DX = R_j^T J_dot_i xi_dot.
///
/// Pair skipping (optional, `skip_far_pairs`). Every SQ lies in its box [-a, a], so the boxes'
/// separating-axis gap d_ij (proximity.hpp box_separation; at least the bounding balls' gap
/// |c_i - c_j| - rho_i - rho_j, which is tested first because it is cheaper) is a lower bound of
/// the surface distance. A pair is skipped when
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
/// Scenes beyond kMaxObstacles (issue 21; docs/controller.md "Scenes: selecting the nearby SQs").
/// set_scene() takes an ObstacleScene, a view over caller-owned arrays of kMaxSceneObstacles SQs
/// at most (shapes, poses, and a SceneBound scratch array the controller writes at set-up), and
/// validates every entry. Each step, before the pairs, select_scene scans the whole scene once
/// (O(n), no allocation, no transcendental: a squared-distance test per SQ) and fills the
/// kMaxObstacles slots with the SQs whose bounding ball, inflated by their d_h, is within
/// reach + d_skip of the body origin: the same d_skip as the skip rule of this step, so an SQ left
/// out is one whose every pair the skip rule would skip (the argument of "Pair skipping" applies
/// as it is; the scan runs every step, like the rule's re-test, A3). The slots stay sorted by
/// scene index; an SQ that stays selected keeps its pairs' state (a slot that shifts takes its
/// proxies, flags and warm working-set entries along), a newly selected SQ starts cold (the
/// cold-solve budget applies). Identity-keyed behaviour (the proxy refresh stagger, the QP row
/// order, the reported h_min_obstacle) uses the obstacle's id (obstacle_id(j): the scene index;
/// with set_obstacles the list index or the ids given), never the slot, so the commands equal
/// those of a controller given only the nearby SQs (with their ids) bit for bit. More candidates
/// than kMaxObstacles: the nearest kMaxObstacles by the rule's margin are kept and
/// ControlInfo::scene_overflow is set (the others have no row: not covered by the argument).
///
/// Obstacles that appear mid-flight: set_obstacles() validates and copies every obstacle and
/// cold-starts every pair (allocation-free but an O(kMaxPairs) reset and a step-time spike of
/// cold proxies), so it belongs to set-up. Obstacles that become known later are set up in
/// advance and switched with set_obstacle_enabled(j, on): noexcept, O(1), no allocation; a
/// disabled slot is ignored by step() (no proxy, no row, as if absent), and enabling it
/// cold-starts that obstacle's pairs only (the next step computes them from scratch).
///
/// Work bound: a step does at most one critical-proxy solve per pair of an enabled obstacle
/// (8 per obstacle), each at most kCriticalProxyColdStarts x proxy_cold_iterations Newton
/// iterations (the step runs critical_proxy_newton: the proxy without its certified GJK
/// fallback) when cold (new pair, after set_obstacles / reset / set_safety / enabling, or back
/// from skipping) and proxy_iterations when warm (each iteration at most max_line_search + a few
/// doubling h evaluations), and at most 3 qp_max_iterations QP working-set changes (the first
/// solve, the same QP without the attitude / altitude bands when they made it infeasible, and,
/// when it fails, the thrust-only fallback). work_bound() returns these figures;
/// ControlInfo counts what the step did (proxy_cold_solves, proxy_warm_solves,
/// proxy_iterations, qp_iterations). Without a cold-solve budget the first step after
/// set_obstacles() does all cold solves at once (benchmarks/bench_wcet.cpp measures it); with
/// proxy_cold_budget = B at most B cold solves per step, the rest waiting on conservative rows
/// (SafetySettings), so the bound on cold solves becomes B.
///
/// Real time: init()/set_obstacles() validate and may fail; step() is noexcept, does no I/O and
/// does not allocate (counted by test_controller_noalloc; with SQAM_CHECK_RUNTIME_MALLOC Eigen
/// asserts on any heap use inside step()). Capacity: kMaxObstacles obstacle SQs, i.e. at most
/// kMaxRows = 12 + 8 kMaxObstacles = 252 rows and 9 variables: the QP is sized to exactly that; a
/// scene of up to kMaxSceneObstacles SQs in caller-owned storage is selected into those slots.
///
/// Footprint: between steps each pair keeps only what the next step needs (its proxy point, 24 B,
/// and one byte of flags); the per-step terms of a pair (Delta X, h, Jacobian A_DX, grad h, A_co,
/// b_co, sigma, the row's norm) are computed while its QP row is written and not stored. pair(i,
/// j) recomputes them for diagnostics from the last step's kinematic state with the same
/// functions and expressions, so they are the terms of the row the QP saw (bit for bit where the
/// compiler evaluates the same expression the same way; benchmarks/controller_fingerprint.cpp).
/// The step's rows never form A_DX (barrier_terms: g = grad h A_DX = (R_j grad h)^T J_i); pair()
/// forms it for its diagnostics from the same J_i.
/// sizeof(Controller) = 65,456 B on the Cortex-M7 with kMaxObstacles = 30 (docs/firmware.md).

#include <sqam/am_model.hpp>
#include <sqam/dense_qp.hpp>
#include <sqam/dob.hpp>
#include <sqam/dob_bound.hpp>
#include <sqam/kinematics.hpp>
#include <sqam/proximity.hpp>

#include <array>
#include <cstdint>
#include <limits>

namespace sqam {

constexpr int kMaxObstacles = 30;                          ///< obstacle SQs in the QP (slots) per controller
constexpr int kMaxSceneObstacles = 65535;                  ///< SQs of a scene (set_scene): ids are 16-bit
constexpr int kMaxPairs = kNumRobotSQs * kMaxObstacles;    ///< (robot SQ, obstacle) pairs
constexpr int kControlVars = 9;                            ///< x = [q_dot_d; theta_ddot_d]
constexpr int kThrustRows = 12;
constexpr int kMaxRows = kThrustRows + kMaxPairs;          ///< QP rows: thrust + one per pair
using ControlQP = DenseQP<kControlVars, kMaxRows, 1>;  ///< one penalty pair for every HOCBF row (slack_l1, slack_l2)
using Vec9 = Eigen::Matrix<double, 9, 1>;

/// Outer-loop settings beyond Table 2 (ControllerSettings holds the paper's gains).
struct SafetySettings {
  bool barrier_enabled = true;     ///< false: no HOCBF rows (proxies still evaluated for info)
  bool skip_far_pairs = true;      ///< skip pairs beyond d_skip (see file comment; a scene's selection uses d_skip regardless)
  /// Hard HOCBF rows (eq. 21 as printed: a constraint of eq. 22, no slack). When the thrust rows
  /// and the barrier rows exclude each other the QP reports Infeasible and the step falls back to
  /// the thrust-only QP (ControlInfo status Infeasible, source ThrustOnlyQp: the barrier is lost
  /// for that step). false (default): soft rows with the slack penalties below (MATH.md 6).
  bool barrier_hard = false;
  double slack_l1 = 1e4;           ///< l1 penalty of a normalized HOCBF slack [cost / (x units)]
  double slack_l2 = 1e5;           ///< l2 penalty of a normalized HOCBF slack [cost / (x units)^2]
  int proxy_iterations = 1;        ///< Newton iterations of a warm-started proxy (tracks the moving minimizer) [-]
  int proxy_cold_iterations = 40;  ///< Newton iterations of a cold-started proxy [-]
  /// Cold proxy solves per step at most ("Work bound"): beyond it the cold pairs with the
  /// smallest gap d_ij (box separation, "Pair skipping") are solved first and the others wait on
  /// a conservative row, the HOCBF of the separating-axis gap of the two SQs' boxes (never
  /// optimistic: that gap is a lower bound of the pair's distance; Controller::box_terms,
  /// docs/firmware.md "The conservative row"). kMaxPairs: every cold pair solved in the step that
  /// needs it (no waiting rows). Chosen: 1: one cold solve costs about half a steady step's p99,
  /// so the first step after set_obstacles() (30 obstacles) is ~1.5x the steady p99 in
  /// benchmarks/bench_wcet.cpp (2 gives ~1.9x, at the edge of issue 14's 2x); closed loops
  /// unchanged (benchmarks/cold_budget_flights.py, docs/firmware.md) [-]
  int proxy_cold_budget = 1;
  int proxy_refresh_period = 8;    ///< pairs with h > skip_h_keep re-solve their proxy every N steps [-]
  int qp_max_iterations = 100;     ///< QP working-set changes per step [-]
  double skip_horizon_factor = 1.0;  ///< T_h = factor / alpha_co + dt [-]
  double skip_accel_max = 40.0;    ///< bound on any robot point's acceleration [m/s^2]
  double skip_h_keep = 2.0;        ///< pairs with h <= h_keep are never skipped [-]
  /// Fixed bound a_d on |M^-1 (d^ - d)| (the DOB's estimation error, one norm bound for the
  /// 6-vector): sigma >= |grad h A_DX,q| a_d. 0 (default): the margin comes from the bound that
  /// follows the observer (dob_bound.hpp, the disturbance_* fields below) alone. The version
  /// before that bound used a_d = 0.5 [m/s^2 and rad/s^2].
  double disturbance_bound = 0.0;
  /// Disturbance envelope of the observer-error bound b (dob_bound.hpp, MATH.md 11): the HOCBF
  /// margin is sigma = max(sigma_co, |grad h A_DX,q| a_d, sum_i |(grad h A_DX,q)_i| b_i), b_i =
  /// e0_i |h_i(t - t_reset)| + kappa_i(r_i, Delta_i). Translational axes (per axis of p):
  /// rate r [m/s^3], range Delta [m/s^2], initial error e0 [m/s^2]; rotational axes (per Euler
  /// angle) in rad/s^3, rad/s^2. Defaults (docs/controller.md "Robust barrier"): the sweep
  /// envelope config/sweeps/lab.yaml on the 3.5 kg vehicle, a gust of <= 2.5 N with the plant's
  /// 30 % turbulence: range 2.5 * 1.3 / 3.5 = 0.93 -> 1.0 m/s^2, rate <= 8.4 * 2.5 / 3.5 = 6 m/s^3
  /// (cosine ramp of 0.5 s plus the turbulence's three sines); rotational: chosen (the arm's
  /// reaction, measured in docs); e0: the DOB is warm-started on the hold force.
  double disturbance_rate_trans = 6.0;
  double disturbance_range_trans = 1.0;
  double dob_initial_error_trans = 0.3;
  double disturbance_rate_rot = 5.0;
  double disturbance_range_rot = 0.5;
  double dob_initial_error_rot = 0.5;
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
  /// Attitude and altitude first (docs/controller.md "Attitude and altitude first"): the roll and
  /// pitch components of the QP's reference rate q_dot_d are hard-bounded to x_ref +-
  /// attitude_rate_band [rad/s], the z component to x_ref +- altitude_rate_band [m/s], so neither
  /// the thrust rows (eq. 18) nor the barrier rows (eq. 21) can buy a lateral force or a clearance
  /// with a growing tilt or a climb: q_d's roll, pitch and z stay within band / Gamma_q of the
  /// (tilt-limited) target, and when the rotors saturate the lateral motion gives way. +inf: eq. 22
  /// as printed (free in the QP).
  double attitude_rate_band = 0.1;
  double altitude_rate_band = 0.1;
  /// Loss-of-control supervisor (docs/controller.md "Loss of control"): a latched Hold mode
  /// entered when, while tracking, the thrust rows stay active for loc_saturation_time, the
  /// inner loop's position error |p_d - p| exceeds loc_tracking_error, or the measured |roll| or
  /// |pitch| exceeds loc_tilt. In Hold the targets are replaced by the pose where it stopped
  /// (leaning into the commanded horizontal force, which carries -d^, by at most tilt_max), the arm
  /// holds its command, the feed-forward is dropped, the barrier stays, and the QP weights favour
  /// attitude and altitude (Q_q scaled by hold_weight_level on z, roll, pitch).
  bool supervisor_enabled = true;
  double loc_saturation_time = 0.3;  ///< [s] (chosen: 0.5 let a 7 N gust carry the vehicle into a box 1.3 m away; docs/controller.md)
  double loc_tracking_error = 0.3;   ///< [m] (chosen)
  /// [m] |p_t - p| (the target against the measured position) beyond it -> Hold, reason Blocked:
  /// the vehicle is held off a timed trajectory (by the barrier where the plan's clearance is
  /// below the robust margin's standoff, or by a disturbance) while its own reference q_d may
  /// still follow it within loc_tracking_error. Default +inf (off): a far set-point is a valid
  /// input (the bounded reference flies to it, "Far targets"); sqam_tools.mission, whose targets
  /// are a timed trajectory, sets 0.5 m (10x the 5 cm tracking bar, half the 1 m loss bound).
  double loc_target_error = std::numeric_limits<double>::infinity();
  double loc_tilt = 0.6;             ///< [rad] (chosen; ~34 deg, > tilt_max)
  double hold_weight_level = 10.0;   ///< [-] Q_q factor on z, roll, pitch in Hold (chosen)
  double hold_lean_gain = 1.0;       ///< [-] fraction of the commanded horizontal force taken by leaning in Hold (chosen; 0: stay level)
  /// Feed the arm's weight wrench (kinematics.hpp arm_weight_wrench, at the measured theta)
  /// forward in the inner loop and the thrust rows, and out of the DOB's input (dob.hpp
  /// w_model): the DOB then estimates only what the model with the arm's weight misses, and a
  /// moving arm's changing weight torque reaches the rotors at once instead of through the
  /// Q-filter (eps_dob = 0.95 s). false: eq. 15 as printed (the DOB carries the arm's weight).
  /// Chosen: true (docs/controller.md "Arm weight feed-forward").
  bool arm_weight_feedforward = true;
};
#define SQAM_SAFETY_FIELDS(X)                                                                  \
  X(barrier_enabled) X(skip_far_pairs) X(barrier_hard) X(slack_l1) X(slack_l2) X(proxy_iterations)             \
  X(proxy_cold_iterations) X(proxy_cold_budget) X(proxy_refresh_period) X(qp_max_iterations) X(skip_horizon_factor) X(skip_accel_max) X(skip_h_keep) X(disturbance_bound) \
  X(disturbance_rate_trans) X(disturbance_range_trans) X(dob_initial_error_trans) X(disturbance_rate_rot)        \
  X(disturbance_range_rot) X(dob_initial_error_rot) X(ref_speed_max) X(ref_rate_max) X(tilt_max) X(attitude_rate_band) X(altitude_rate_band) \
  X(supervisor_enabled) X(loc_saturation_time) X(loc_tracking_error) X(loc_target_error) X(loc_tilt) X(hold_weight_level)           \
  X(hold_lean_gain) X(arm_weight_feedforward)

ValidationError validate(const SafetySettings& s) noexcept;

/// Supervisor mode (SafetySettings "Loss-of-control supervisor").
enum class FlightMode : std::uint8_t {
  Track = 0,  ///< following the targets
  Hold,       ///< latched: holding the pose where it stopped (until resume())
};
/// Why the supervisor entered Hold.
enum class HoldReason : std::uint8_t {
  None = 0,
  ThrustSaturation,  ///< thrust rows active for loc_saturation_time
  TrackingError,     ///< |p_d - p| > loc_tracking_error
  Tilt,              ///< |roll| or |pitch| > loc_tilt
  Requested,         ///< request_hold()
  Blocked,           ///< |p_t - p| > loc_target_error: held off the mission's targets
};
constexpr const char* to_string(FlightMode m) noexcept {
  return m == FlightMode::Track ? "track" : m == FlightMode::Hold ? "hold" : "unknown";
}
constexpr const char* to_string(HoldReason r) noexcept {
  switch (r) {
    case HoldReason::None: return "none";
    case HoldReason::ThrustSaturation: return "thrust_saturation";
    case HoldReason::TrackingError: return "tracking_error";
    case HoldReason::Tilt: return "tilt";
    case HoldReason::Requested: return "requested";
    case HoldReason::Blocked: return "blocked";
  }
  return "unknown";
}

/// Which law produced ControlOutput::thrust (the status -> action table of docs/firmware.md).
enum class CommandSource : std::uint8_t {
  Qp = 0,            ///< the full QP of eq. 22 (thrust rows + HOCBF rows), then the DOB inner loop (eq. 15)
  ThrustOnlyQp,      ///< the full QP failed (status IterationLimit / Infeasible): re-solved with the thrust
                     ///< rows only, then the inner loop: tracking kept, the barrier lost this step
  HoverWithEstimate, ///< both QPs failed: the nominal hover thrust rejecting d^ (MATH.md 11), clamped
  SafeThrust,        ///< invalid input or no usable estimate: safe_thrust at the measured attitude
};
constexpr const char* to_string(CommandSource s) noexcept {
  switch (s) {
    case CommandSource::Qp: return "qp";
    case CommandSource::ThrustOnlyQp: return "thrust_only_qp";
    case CommandSource::HoverWithEstimate: return "hover_with_estimate";
    case CommandSource::SafeThrust: return "safe_thrust";
  }
  return "unknown";
}

/// One obstacle SQ with its world pose.
struct Obstacle {
  Superquadric3 shape;
  Pose3 pose;   ///< obstacle frame -> F_W
};

/// What the scene selection reads of one scene SQ (caller-owned, written by Controller::set_scene
/// and set_safety; 32 B): its bounding ball inflated by the distance d_h below which h <= h_keep
/// is possible ("Pair skipping").
struct SceneBound {
  Vec3 centre = Vec3::Zero();  ///< the SQ's centre, its pose's origin, in F_W [m]
  double radius = 0.0;         ///< rho_j + d_h_j = |a_j| (1 + expm1(skip_h_keep eps1_j / 2)) [m]
};

/// A scene of obstacle SQs in caller-owned storage (Controller::set_scene): the controller keeps
/// the pointers, never copies or frees the arrays, which must outlive its use of them (until the
/// next set_scene / set_obstacles). The shapes and poses are read-only and static while set (a
/// moved obstacle: set_scene again); `bounds` is the controller's scratch (one controller per
/// array).
struct ObstacleScene {
  const Superquadric3* shapes = nullptr;  ///< [count] obstacle shapes
  const Pose3* poses = nullptr;           ///< [count] world poses, obstacle frame -> F_W
  SceneBound* bounds = nullptr;           ///< [count] scratch written by set_scene and set_safety
  int count = 0;                          ///< SQs, 0..kMaxSceneObstacles [-]
};

/// Inputs of one step. All vectors in SI units, frames as in MATH.md 1.
struct ControlInput {
  Vec6 q = Vec6::Zero();            ///< measured [p; phi] [m; rad]
  Vec6 q_dot = Vec6::Zero();        ///< measured [p_dot; phi_dot] [m/s; rad/s]
  Vec3 theta = Vec3::Zero();        ///< measured joint angles [rad]
  Vec3 theta_dot = Vec3::Zero();    ///< measured joint rates [rad/s]
  Vec6 q_t = Vec6::Zero();          ///< target pose from the planner (eq. 11) [m; rad]
  Vec3 theta_t = Vec3::Zero();      ///< target joint angles (eq. 11) [rad]
  /// Feed-forward of the timed target (zero: eq. 22 as printed). The velocity reference becomes
  /// q_dot_t + Gamma_q (q_t - q_d) with ref_speed_max / ref_rate_max bounding the correction only;
  /// q_ddot_t enters the inner loop (eq. 15: M^(q_ddot_t + K_d e_dot + K_p e) + ...); the arm's
  /// reference becomes theta_ddot_t - 2 Gamma_theta (theta_dot_d - theta_dot_t) + Gamma_theta^2
  /// (theta_t - theta_d). On a roll / pitch axis whose target is limited to tilt_max the target's
  /// rate and acceleration are dropped.
  Vec6 q_dot_t = Vec6::Zero();      ///< target rate [m/s; rad/s (Euler rates)]
  Vec6 q_ddot_t = Vec6::Zero();     ///< target acceleration [m/s^2; rad/s^2]
  Vec3 theta_dot_t = Vec3::Zero();  ///< target joint rates [rad/s]
  Vec3 theta_ddot_t = Vec3::Zero(); ///< target joint accelerations [rad/s^2]
  /// num_obstacles() world poses for this step, or nullptr to keep the previous ones. With a
  /// scene (set_scene) it must be nullptr (InvalidInput / InvalidDimension otherwise): a scene's
  /// poses are its arrays' (static; set_scene again to move one).
  const Pose3* obstacle_poses = nullptr;
};

/// Diagnostics of one step.
struct ControlInfo {
  Status status = Status::NotInitialized;  ///< Solved, SolvedRelaxed, IterationLimit, InvalidInput, ...
  Error error = Error::None;       ///< why the input was rejected
  Status qp_status = Status::NotInitialized;  ///< status of the full QP's solve (after a release of the bands: of that re-solve)
  CommandSource source = CommandSource::SafeThrust;  ///< which law produced the thrust command
  double h_min = 0.0;              ///< min h over the evaluated pairs (+inf if none) [-]
  int h_min_robot = -1;            ///< robot SQ of the pair achieving h_min (0..7)
  int h_min_obstacle = -1;         ///< obstacle of that pair: its id (obstacle_id; a scene: the scene index)
  int pairs_evaluated = 0;         ///< pairs whose proxy was computed [-]
  int barrier_rows = 0;            ///< HOCBF rows in the QP [-]
  int active_rows = 0;             ///< QP working-set size at the solution [-]
  int relaxed_rows = 0;            ///< HOCBF rows with slack > 0 [-]
  double slack = 0.0;              ///< largest HOCBF slack, in the row's own units [1/s^2]
  int qp_iterations = 0;           ///< [-]
  int proxy_iterations = 0;        ///< Newton iterations summed over pairs [-]
  int proxy_cold_solves = 0;       ///< critical proxies solved from a cold start this step [-]
  int proxy_warm_solves = 0;       ///< ... from the previous step's point (refreshes) [-]
  int pairs_waiting = 0;           ///< live cold pairs beyond proxy_cold_budget (or whose proxy failed) on a
                                   ///< conservative box-separation row this step (not in h_min) [-]
  /// The scene selection (set_scene; all 0 / false with set_obstacles), docs/controller.md "Scenes":
  int scene_candidates = 0;        ///< scene SQs within the selection distance this step [-]
  int scene_entered = 0;           ///< of them, newly selected this step (their pairs start cold) [-]
  /// More candidates than kMaxObstacles: the kMaxObstacles nearest by the rule's margin were
  /// kept; the others have no row this step, so the skip argument does not cover them.
  bool scene_overflow = false;
  /// Degraded tracking (Status stays the QP outcome; these say how far the command is from the
  /// tracking law, docs/controller.md "Far targets"):
  bool reference_limited = false;  ///< x_ref was scaled by ref_speed_max / ref_rate_max or the target tilt limited
  bool bands_released = false;     ///< the attitude / altitude bands made the QP infeasible: solved without them (eq. 22)
  int thrust_limits_active = 0;    ///< thrust rows in the QP's working set at the solution (0..6) [-]
  bool outside_envelope = false;   ///< measured |roll| or |pitch| > tilt_max
  Vec6 error_bound = Vec6::Zero(); ///< b: per-axis bound on |M^-1 (d - d^)| used by the margin [m/s^2; rad/s^2]
  FlightMode mode = FlightMode::Track;     ///< supervisor mode after this step (latched Hold)
  HoldReason hold_reason = HoldReason::None;  ///< why Hold was entered (None while tracking)
  /// Phase times, from the clock of Controller::set_phase_clock (steady_clock when none is set);
  /// all 0 in a build with SQAM_PHASE_TIMERS=0 (the default on bare metal: docs/firmware.md).
  long long t_proxy_ns = 0;        ///< proxies and the HOCBF rows [ns]
  long long t_assembly_ns = 0;     ///< input checks, kinematics, cost, thrust rows, warm start [ns]
  long long t_qp_ns = 0;           ///< QP solve(s) [ns]
  long long t_inner_ns = 0;        ///< DOB inner loop + integration [ns]
  long long t_total_ns = 0;        ///< whole step [ns]
};

/// A monotonic clock for the phase timers (ControlInfo::t_*_ns): nanoseconds from any fixed
/// origin, noexcept, callable from the control loop (e.g. a cycle counter scaled by the core clock).
using PhaseClock = long long (*)() noexcept;

/// Worst-case work of one step, from the caps (controller.hpp "Work bound"); ControlInfo's
/// counters of every step are within it.
struct StepWorkBound {
  int proxy_solves = 0;      ///< critical-proxy solves (cold + warm) [-]
  int proxy_iterations = 0;  ///< Newton iterations over all proxy solves [-]
  int qp_iterations = 0;     ///< QP working-set changes (first solve, without the bands, thrust-only fallback) [-]
  int scene_tests = 0;       ///< scene SQs the selection tests (one squared-distance test each; set_scene) [-]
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

/// Per-pair terms of the last step (tests, diagnostics; Controller::pair recomputes them). Valid
/// for `evaluated` pairs.
struct PairTerms {
  bool evaluated = false;   ///< proxy computed this step
  bool in_qp = false;       ///< row added to the QP
  /// waiting (proxy_cold_budget): the row is the conservative one, h = the boxes' separating-axis
  /// gap [m] (Controller::box_terms), point_local = SQ i's box vertex lowest along the axis (SQ
  /// i's frame), Delta X = that vertex in obstacle j's frame, grad_h = the axis (j's frame)
  bool conservative = false;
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
  /// Set the obstacle SQs (shapes and initial poses), at most kMaxObstacles, into slots 0..count-1.
  /// ids: the obstacles' ids (obstacle_id; strictly increasing, 0..kMaxSceneObstacles-1), e.g. their
  /// indices in a larger scene; nullptr: 0..count-1. Leaves scene mode. Resets warm starts.
  ValidationError set_obstacles(const Obstacle* obstacles, int count, const int* ids = nullptr) noexcept;
  /// Fly a scene of up to kMaxSceneObstacles SQs in caller-owned storage (file comment "Scenes"):
  /// validates every shape and pose (O(count), set-up), writes scene.bounds, keeps the view. The
  /// slots start empty (the next step selects); warm starts reset. count = 0 is an empty scene.
  ValidationError set_scene(const ObstacleScene& scene) noexcept;
  bool scene_mode() const noexcept { return scene_.bounds != nullptr; }
  const ObstacleScene& scene() const noexcept { return scene_; }
  /// Enable or disable obstacle slot j (0 <= j < num_obstacles()); real-time safe (file comment).
  /// set_obstacles() enables every slot. Returns Error::InvalidDimension for a bad j, and in scene
  /// mode (the slots are the selection's).
  Error set_obstacle_enabled(int j, bool enabled) noexcept;
  bool obstacle_enabled(int j) const noexcept { return j >= 0 && j < n_obs_ && obs_enabled_[j]; }
  /// The id of the obstacle in slot j (0 <= j < num_obstacles()): its scene index, or its
  /// set_obstacles id; -1 for a bad j.
  int obstacle_id(int j) const noexcept { return j >= 0 && j < n_obs_ ? int(obs_id_[j]) : -1; }
  /// The slot holding the obstacle with this id, -1 if none (a scene SQ that is not selected).
  int slot_of(int id) const noexcept;
  /// Reset the references to the state (q_d = q, theta_d = theta, theta_dot_d = 0) and the DOB
  /// (at rest, or converged on the hold force tau_hold when given, dob.hpp).
  Error reset(const Vec6& q, const Vec6& q_dot, const Vec3& theta, const Vec3& theta_dot,
              const Vec6* tau_hold = nullptr) noexcept;
  /// Set the internal references explicitly (tests, hand-over from another controller).
  Error set_references(const Vec6& q_d, const Vec3& theta_d, const Vec3& theta_dot_d) noexcept;

  /// Supervisor (SafetySettings): current mode, reason, and the held pose [p; phi] / arm angles.
  FlightMode mode() const noexcept { return mode_; }
  HoldReason hold_reason() const noexcept { return hold_reason_; }
  const Vec6& hold_pose() const noexcept { return hold_q_; }
  /// Enter Hold at the next step (reason Requested), e.g. from a mission supervisor. noexcept.
  void request_hold() noexcept { hold_requested_ = true; }
  /// Leave Hold: back to Track with the references reset at the state of the next step.
  void resume() noexcept;
  /// The observer-error bound of the margin (dob_bound.hpp).
  const DobErrorBound& error_bound() const noexcept { return bound_; }

  /// One control step (see the file comment). noexcept, allocation-free, bounded.
  Status step(const ControlInput& in, ControlOutput& out) noexcept;

  /// The work bound of a step with the current obstacles and settings ("Work bound").
  StepWorkBound work_bound() const noexcept;

  bool initialized() const noexcept { return ready_; }
  double dt() const noexcept { return dt_; }
  int num_obstacles() const noexcept { return n_obs_; }  ///< slots in use (a scene: the SQs selected by the last step)
  const AerialManipulator& model() const noexcept { return am_; }
  const SafetySettings& safety() const noexcept { return safety_; }
  /// Replace the safety settings (a setup call, between flights): validated like init(); on
  /// success everything derived from them is re-derived (the QP's iteration cap, the observer-error
  /// bound, restarted; the per-obstacle skip distances) and warm starts are dropped. On error
  /// nothing changes. The settings are read-only otherwise (no mutable accessor bypasses this).
  ValidationError set_safety(const SafetySettings& safety) noexcept;
  /// The clock of the phase timers (ControlInfo::t_*_ns), e.g. the firmware's cycle counter;
  /// nullptr (default): std::chrono::steady_clock. Read only in a build with SQAM_PHASE_TIMERS=1
  /// (CMake option; without it step() makes no clock call). Set it at set-up.
  void set_phase_clock(PhaseClock clock) noexcept { phase_clock_ = clock; }
  /// Switch the DOB on or off (eq. 15 with / without d^); real-time safe.
  void set_dob_enabled(bool on) noexcept { dob_.set_dob_enabled(on); }
  /// The DOB inner loop (eq. 15); it works on this controller's model and per-step terms.
  const DobInnerLoop& dob() const noexcept { return dob_; }
  const Obstacle& obstacle(int j) const noexcept { return obs_[j]; }
  /// Terms of pair (robot SQ i, obstacle j) from the last step, recomputed from the stored proxy
  /// and the last step's kinematic state by the code that wrote the row (diagnostics: it costs a
  /// few point Jacobians). Default terms (evaluated = false) for an index out of range.
  PairTerms pair(int i, int j) const noexcept;
  /// The QP of the last step (rows 0..11 thrust, then HOCBF rows in pair order).
  const ControlQP::Problem& qp_problem() const noexcept { return qp_.problem(); }
  /// Pair index (i * kMaxObstacles + j) of QP row r >= 12.
  int row_pair(int r) const noexcept { return row_pair_[r]; }
  /// Current skip distance d_skip without the per-obstacle d_h term [m].
  double last_skip_distance() const noexcept { return last_skip_; }
  /// The robot's reach about its body origin: every robot SQ lies in the ball of this radius [m].
  double reach() const noexcept { return reach_; }
  /// Safe command for a measured attitude (see the file comment).
  Vec6 safe_thrust(const Vec3& phi) const noexcept;

 private:
  // Attached-frame Jacobians of one step (controller.cpp): the frame of the pairs being written,
  // recomputed when the frame changes (pairs run robot SQ by robot SQ: the body's six discs, then
  // link 1, then link 2, so each frame is computed once per step, when first needed).
  // J(r) = J(0) + sum_k r_k dJ_k is affine in the attached point r; J's first three columns are
  // the identity for every r (dJ_k's are exactly 0: not stored), and the point's velocity
  // J(r) xi_dot = v(0) + sum_k r_k dv_k is kept per frame too (barrier_terms: no 3x9 product per pair).
  using Mat36 = Eigen::Matrix<double, 3, 6>;
  struct FrameJacobians {
    void reset(const KinematicsState& state, const Vec9& xi_dot) noexcept {
      ks = &state;
      xi = &xi_dot;
      frame = -1;
    }
    void at(RobotFrame f, const Vec3& r_frame, Mat39& J, Vec3& jb) noexcept;
    // The rows' terms at r: J's last six columns, the velocity J(r) xi_dot and J_dot xi_dot.
    void velocity_at(RobotFrame f, const Vec3& r_frame, Mat36& J6, Vec3& v, Vec3& jb) noexcept;
    Vec3 position(const Vec3& r_frame) const noexcept;  // x(r) in F_W of the frame of the last at()
    void compute(RobotFrame f) noexcept;
    const KinematicsState* ks = nullptr;
    const Vec9* xi = nullptr;
    int frame = -1;
    PointKinematics base;
    Vec3 v0;       // J(0) xi_dot
    Mat36 dJ[3];   // last six columns of J(e_k) - J(0)
    Vec3 dv[3];    // (J(e_k) - J(0)) xi_dot
    Vec3 db[3];
    Vec3 dx[3];
  };

  // The phases of step(), in order (file comment). accept_input and solve_with_fallback return
  // false after fail() has written the safe command.
  bool accept_input(const ControlInput& in, DynamicsTerms& dyn, ControlOutput& out) noexcept;
  void prepare(const ControlInput& in, Vec6& d_hat, Vec6& u_q, Vec6& w_arm, Vec6& a_ff, ControlInfo& info) noexcept;
  bool inner_loop(const ControlInput& in, const Vec6& d_hat, const Vec6& w_arm, const Vec6& a_ff, ControlOutput& out) noexcept;
  bool locate_proxy(int i, int j, Vec3& delta_x, ControlInfo& info) noexcept;
  // The proxy row's terms and g = grad h A_DX (row_terms); with_A_dx: also pt.A_dx (pair()'s diagnostics).
  void barrier_terms(int i, int j, FrameJacobians& frames, PairTerms& pt, Eigen::Matrix<double, 1, 9>& g,
                     bool with_A_dx) const noexcept;
  void row_terms(const Vec6& u_q, const Vec6& b_err, const Eigen::Matrix<double, 1, 9>& g, PairTerms& pt) const noexcept;
  void box_terms(int i, int j, const Pose3& sq, const Vec9& xi_dot, FrameJacobians& frames, PairTerms& pt) const noexcept;
  // The last step's terms of pair (i, j) (pair(), the norms of relaxed rows), pa = SQ i's pose.
  void recompute_terms(int i, int j, const Pose3& pa, FrameJacobians& frames, PairTerms& pt, bool with_A_dx = true) const noexcept;
  void feed_forward(const ControlInput& in, Vec6& v_ff, Vec6& a_ff) const noexcept;
  void set_cost(const ControlInput& in, const Vec6& v_ff, ControlInfo& info) noexcept;
  void hover_with_estimate(const DynamicsTerms& dyn, const Vec6& d_hat, const Vec6& w_arm, ControlOutput& out) const noexcept;
  void thrust_rows(const DynamicsTerms& dyn, const Vec6& c0) noexcept;
  // Proxies (eq. 13-14) and the HOCBF rows (eq. 21) of every live pair, in pair order.
  int barrier_rows(const ControlInput& in, const Vec6& u_q, ControlInfo& info) noexcept;
  void mark_live_pairs(double d_skip) noexcept;  // PairState::todo, the cold budget
  // Scene mode: the slots from this step's candidates (file comment "Scenes"); the slot moves.
  void select_scene(const Vec6& q, ControlInfo& info) noexcept;  // q: the measured pose; at last_skip_
  void move_slot(int from, int to) noexcept;
  void fill_slot(int slot, int id) noexcept;
  void set_scene_bounds() noexcept;  // scene_.bounds from the shapes, poses and safety_.skip_h_keep
  bool pair_row(int i, int j, int m, const Vec6& u_q, const Vec6& b_err, ControlInfo& info) noexcept;  // one pair of barrier_rows
  bool write_row(int i, int j, int m, bool solved, const Vec3& delta_x, const Vec6& u_q, const Vec6& b_err,
                 ControlInfo& info) noexcept;
  int new_row(int k) const noexcept;  // this step's row of pair k, or -1
  const Pose3& sq_in_frame(int i) const noexcept {  // robot SQ i's pose in its body/link frame
    return i < kNumRotors ? am_.propeller_pose_body(i) : link_sq_in_frame_[i - kNumRotors];
  }
  void warm_start() noexcept;  // the last working set, re-indexed, in place in res_.active_set
  bool solve_with_fallback(const ControlInput& in, int m, ControlOutput& out) noexcept;
  void integrate_references(const Vec9& x) noexcept;
  void fill_output(const DobOutput& o, const Vec9& x, ControlOutput& out) const noexcept;
  void fail(const ControlInput& in, ControlOutput& out, Status st, Error e) noexcept;
  void set_skip_distance(int j) noexcept;  // obs_rho_[j], obs_dh_[j] from the shape and safety_.skip_h_keep
  // Supervisor (controller_supervisor.cpp): the targets of this step (in, or the held pose in
  // Hold, leaning into d^), the QP weight on q, and the mode update after a solved step.
  const ControlInput& supervised_input(const ControlInput& in, ControlInput& held) noexcept;
  Vec6 supervised_weights() const noexcept;
  void supervise(const ControlInput& in, const ControlInfo& info, const Vec6& tau, const Vec6& d_hat) noexcept;

  AerialManipulator am_;  // the one model: the DOB and the rows consume its DynamicsTerms
  SafetySettings safety_;
  DobInnerLoop dob_;
  ControlQP qp_;
  ControlQP::Result res_;
  double dt_ = 0.0;
  PhaseClock phase_clock_ = nullptr;  // set_phase_clock
  bool ready_ = false;
  bool qp_warm_ = false;

  int n_obs_ = 0;
  std::array<Obstacle, kMaxObstacles> obs_{};
  std::array<double, kMaxObstacles> obs_rho_{};     // bounding radius |a_j|
  std::array<double, kMaxObstacles> obs_dh_{};      // d_h of the file comment
  std::array<bool, kMaxObstacles> obs_enabled_{};   // slot seen by step()
  std::array<std::uint16_t, kMaxObstacles> obs_id_{};  // slot -> the obstacle's id, ascending over 0..n_obs_-1
  ObstacleScene scene_{};                           // scene mode when scene_.bounds (set_scene)
  std::array<double, kNumRobotSQs> robot_rho_{};
  std::array<Pose3, 2> link_sq_in_frame_{};        // link SQ k's pose in its link frame (discs: the model's)
  std::array<RobotFrame, kNumRobotSQs> sq_frame_{};
  double reach_ = 0.0;

  // What a pair keeps between steps (file comment "Footprint"): its proxy point (pair_point_)
  // and these flags, 25 B. Neither Delta X nor h nor the row's norm is kept: the step computes
  // them while it writes the pair's row and pair() recomputes them (Delta X by the same
  // expression: the proxy solver's M r + o after a solve, the held point's pose otherwise); the
  // refresh rule needs only whether h <= skip_h_keep.
  struct PairState {
    bool near : 1;          // h <= skip_h_keep at the last evaluation (refresh every step)
    bool evaluated : 1;     // proxy computed in the last step
    bool in_qp : 1;         // its row was in the last step's QP
    bool warm : 1;          // the point seeds the next proxy solve
    bool conservative : 1;  // its row was the conservative box-separation one (waiting)
    bool solved : 1;        // the last step solved the proxy (Delta X = the solver's)
    std::uint8_t todo : 2;  // this step: dead / solve / wait (barrier_rows)
  };
  std::array<PairState, kMaxPairs> pairs_{};
  std::array<Vec3, kMaxPairs> pair_point_{};  // p(gamma_i) in SQ i's frame [m]
  std::array<std::int16_t, kMaxRows> row_pair_{};       // QP row -> pair, this step
  // The last step's context of the rows, for pair()'s recomputation; step() computes its
  // kinematic state here (not on the stack).
  KinematicsState last_ks_;
  Vec9 last_xi_dot_ = Vec9::Zero();
  Vec6 last_u_q_ = Vec6::Zero();
  Vec6 last_b_err_ = Vec6::Zero();
  // Per-step scratch, kept in the object so that step()'s stack stays small (docs/firmware.md
  // "Stack"); no meaning between steps.
  DynamicsTerms dyn_;   // M^, C^ + G^, R, Q^-1, B^-1 of this step, shared with the DOB
  Pose3 sq_pose_;       // robot SQ i's pose in F_W while barrier_rows writes its pairs
  FrameJacobians frames_;
  std::uint64_t step_count_ = 0;
  double last_skip_ = 0.0;

  // Supervisor and the observer-error bound.
  DobErrorBound bound_;
  FlightMode mode_ = FlightMode::Track;
  HoldReason hold_reason_ = HoldReason::None;
  bool hold_requested_ = false, resume_requested_ = false;
  double saturated_s_ = 0.0;      // time the thrust rows have been active without a break [s]
  Vec6 hold_q_ = Vec6::Zero();    // pose held in Hold [m; rad]
  Vec3 hold_theta_ = Vec3::Zero();
  Vec2 lean_force_ = Vec2::Zero();  // commanded horizontal world force, low-passed [N]

  // References (MATH.md 6).
  Vec6 q_d_ = Vec6::Zero();
  Vec3 theta_d_ = Vec3::Zero(), theta_dot_d_ = Vec3::Zero();
};

}  // namespace sqam
