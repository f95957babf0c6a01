#pragma once
/// \file whole_body_planner.hpp
/// The equilibrium-manifold local planner in 3D (paper eq. 7-10 with the vehicle's height and the
/// arm's pitch joint; docs/planner.md "3D whole-body planning"). The C++ form of the numpy/Python
/// implementation python/sqam_tools/planner/whole_body.py, which is its reference (tested against
/// it: python/tests/test_whole_body_cpp.py).
///
/// State z = [x, y, h, psi, theta1, theta2, theta3] (eq. 9's z_sys with the height h and the pitch
/// joint theta2; roll and pitch stay at the equilibrium 0), attracting pose u = [u_x, u_y, u_z,
/// u_heading]. The robot is the full 3D model (the tilted propeller discs and the two links,
/// robot_sq_poses), the obstacles are 3D SQs:
///
///   W      = W_px + W_tgt + W_post
///   W_px   = sum_ij 1/2 k(e_ij) e_ij^2,  e_ij = d_ij - d'                  (eq. 7, proxies frozen)
///   W_tgt  = 1/2 (u - z_EEF)^T K (u - z_EEF),  z_EEF = [p_EEF; psi + theta1 + theta3]    (eq. 8)
///   W_post = 1/2 k_post (theta1^2 + theta3^2) + 1/2 k_pitch theta2^2
///
/// with K = diag(K_tgt[0], K_tgt[1], K_tgt[0], K_tgt[2]) and k(e) the proxy stiffness of
/// planar_planner.hpp (proxy_stiffness). The heading error is wrapped to [-pi, pi) (numpy's
/// remainder convention, as the reference). Every (robot SQ i, obstacle j) pair not culled keeps a
/// warm-started 3D closest-point solve (closest_points, 40 iterations, tolerance 1e-12): d_ij the
/// signed distance, p_i the point on the robot, n_ij the unit normal towards the obstacle (the
/// direction to the obstacle's centre when the solver gives none).
///
/// Derivatives with the proxies frozen (p_i attached to its robot frame, d and n fixed): the
/// gradient is exact by the envelope theorem; the Hessian is the Gauss-Newton form without the
/// chain's second derivatives (unlike the planar planner, as the reference):
///
///   d_z W_ij   = -(k' e^2/2 + k e) n^T J_i
///   d2_zz W_ij ~ (k'' e^2/2 + 2 k' e) J_i^T n n^T J_i + k J_i^T J_i
///   d_z W_tgt  = -J_e^T K r,  d2_zz W_tgt ~ J_e^T K J_e,  d2_zu W = -J_e^T K     (r = u - z_EEF)
///
/// J_i: the 3x7 point Jacobian (columns: x, y, h unit; psi: e_z x (p - c); theta1: e_z x (p - m);
/// theta2: a2 x (p - m) with a2 the pitch axis Rz(psi + theta1) e_y; theta3: a3 x (p - j2) with a3
/// link 1's z axis; m the joint-1/2 centre, j2 joint 3). The end-effector heading psi + theta1 +
/// theta3 is exact at theta2 = 0 and a proxy elsewhere (module doc of whole_body.py).
///
/// Culling: a pair whose lower bound (the robot SQ's bounding sphere against the obstacle's box)
/// minus d' exceeds cull_distance is not evaluated. Pairs are kept in obstacle-major order.
/// Spatial index (issue 21): the box's top view lies in the disc of radius rho_j (its corners'
/// largest horizontal distance from the centre) about the centre's (x, y), and the distance to the
/// box is at least the top-view distance, so a pair whose robot sphere centre is farther than
/// r_i + rho_j + d' + cull_distance from c_j horizontally is culled; init() puts each obstacle's
/// disc of radius rho_j + d' + cull_distance (+ 1 um) into a uniform grid (obstacle_grid.hpp, built once), and each proxy update
/// applies the rule to the obstacles in the cells the robot SQs' bounding box (top view) overlaps,
/// in increasing index: the pairs and their order are those of the loop over every obstacle (the
/// same result to the bit, tested with set_spatial_index(false)). Storage is sized by init().
///
/// Integration (eq. 10a-b, the reference's step control): along each via segment, explicit Euler
/// steps z += h v with (d2_zz W) v = -(d2_zu W du/ds + eta d_z W) (Levenberg shift to mu_min),
/// eta h <= 1, h bounded so that no robot point moves more than max_point_step, halved (up to
/// max_halvings times) while a proxy pair penetrates (d < 0); the next step may double. Then a
/// settling phase at the final u: Newton steps, the same bound, accepted only when no pair
/// penetrates and W does not increase, until |d_z W| <= settle_tolerance.
///
/// init() validates, allocates and may fail (the field named as config/am.yaml spells it);
/// evaluate() and run() are noexcept, allocation-free and bounded (fixed capacities, max_steps).

#include <sqam/am_model.hpp>
#include <sqam/kinematics.hpp>
#include <sqam/obstacle_grid.hpp>
#include <sqam/planar_planner.hpp>
#include <sqam/proximity.hpp>

#include <array>
#include <vector>

namespace sqam {

using Vec4 = Eigen::Matrix<double, 4, 1>;
using Vec7 = Eigen::Matrix<double, 7, 1>;
using Mat7 = Eigen::Matrix<double, 7, 7>;
using Mat74 = Eigen::Matrix<double, 7, 4>;
using Mat37 = Eigen::Matrix<double, 3, 7>;
using Mat47 = Eigen::Matrix<double, 4, 7>;

/// The 3D local planner's settings beyond LocalPlannerSettings (whole_body.WholeBodyOptions).
struct WholeBodySettings {
  double k_pitch = 2.0;   ///< posture stiffness on theta2 [N m/rad]: the vehicle climbs, the arm stays level
  int max_steps = 6000;   ///< path-phase steps at most [-]
};
#define SQAM_WHOLE_BODY_FIELDS(X) X(k_pitch) X(max_steps)

/// Checks every field ("whole_body.k_pitch", "whole_body.max_steps").
ValidationError validate(const WholeBodySettings& s) noexcept;

/// One non-culled (robot SQ, obstacle) pair at the last proxy update.
struct WholeBodyProxy {
  int robot = 0;                 ///< robot SQ (0..5 propellers, 6 link 1, 7 link 2)
  int obstacle = 0;
  double distance = 0.0;         ///< signed distance d [m] (negative: penetration)
  Vec3 point = Vec3::Zero();     ///< p_i on the robot, world [m]
  Vec3 normal = Vec3::Zero();    ///< n, unit, from p_i towards the obstacle [-]
};

/// W and its derivatives at (z, u) with the proxies as they are.
struct WholeBodyEval {
  double W = 0.0, W_px = 0.0, W_tgt = 0.0, W_post = 0.0;  ///< [J]
  Vec7 grad = Vec7::Zero();        ///< d_z W
  Mat7 hess = Mat7::Zero();        ///< d2_zz W (Gauss-Newton, frozen proxies)
  Mat74 hess_zu = Mat74::Zero();   ///< d2_zu W
  double min_distance = 0.0;       ///< smallest proxy distance [m] (+inf with no pair)
  int active_pairs = 0;            ///< pairs evaluated [-]
};

struct WholeBodyPlanInfo {
  Status status = Status::NotInitialized;
  ValidationError input;      ///< the bad argument when status is InvalidInput ("u_via", "s_via", "z0", "capacity")
  int samples = 0;            ///< rows written [-]
  int path_samples = 0;       ///< rows of the path phase (the first sample included) [-]
  int steps = 0;              ///< accepted path-phase steps [-]
  int settle_steps = 0;       ///< accepted settling steps [-]
  int evaluations = 0;        ///< proxy updates (closest-point sweeps) [-]
  int halvings = 0;           ///< step-control halvings (both phases) [-]
  int levenberg = 0;          ///< path-phase solves that needed the Levenberg shift [-]
  double final_gradient = 0.0;  ///< |d_z W| at the end [N, N m]
  double min_distance = 0.0;  ///< smallest proxy distance over the evaluations [m] (+inf with none)
};

/// The end-effector [x, y, z, heading] of z and its 4x7 Jacobian (heading psi + theta1 + theta3).
void whole_body_eef(const AerialManipulator& am, const Vec7& z, Vec4& eef, Mat47* J = nullptr) noexcept;

class WholeBodyPlanner {
 public:
  /// Robot geometry from `am` (copied), obstacles as posed 3D SQs (copied).
  ValidationError init(const AerialManipulator& am, const LocalPlannerSettings& settings,
                       const WholeBodySettings& whole_body, const Superquadric3* obstacles, const Pose3* poses,
                       int count) noexcept;

  bool initialized() const noexcept { return initialized_; }
  const AerialManipulator& model() const noexcept { return am_; }
  int obstacle_count() const noexcept { return m_; }
  const LocalPlannerSettings& settings() const noexcept { return s_; }
  const WholeBodySettings& whole_body_settings() const noexcept { return wb_; }
  /// The proxy pairs of the last update (obstacle-major order).
  int pair_count() const noexcept { return n_pairs_; }
  const WholeBodyProxy& pair(int k) const noexcept { return pairs_[k]; }
  /// Forget every warm start (the next update starts the closest-point solves cold).
  void reset() noexcept;
  /// Visit only the obstacles the grid finds near the robot (default), or every obstacle (the
  /// reference path of the tests: the same pairs in the same order).
  void set_spatial_index(bool on) noexcept { grid_.set_all(!on); }
  bool spatial_index() const noexcept { return !grid_.all(); }
  /// Obstacles the last proxy update visited (the grid's candidates) [-].
  int visited_obstacles() const noexcept { return n_cand_; }

  /// Re-solve the proxies at z (warm-started closest points).
  void update_proxies(const Vec7& z) noexcept;
  /// update_proxies(z), then evaluate_frozen(z, u, order). order 0: W only; 1: + gradient; 2: + Hessians.
  void evaluate(const Vec7& z, const Vec4& u, int order, WholeBodyEval& out) noexcept;
  /// W and its derivatives at (z, u) with the proxies as they are (the Jacobians at z).
  void evaluate_frozen(const Vec7& z, const Vec4& u, int order, WholeBodyEval& out) const noexcept;
  /// Upper bound on any robot point's displacement for a state change dz [m].
  double motion_bound(const Vec7& dz) const noexcept;

  /// Integrate eq. 10a-b through the via points u_via (n x 4, row-major) at path parameters
  /// s_via (non-decreasing) from z0, then settle. Writes up to `capacity` rows of s (1), z (7),
  /// u (4); a full buffer ends the run with IterationLimit. InvalidInput (info.input names the
  /// argument) for bad sizes or non-finite values; NotInitialized before a successful init().
  WholeBodyPlanInfo run(const Vec7& z0, const double* u_via, const double* s_via, int n_via, int capacity,
                        double* s_out, double* z_out, double* u_out) noexcept;

 private:
  struct Buffers;
  ValidationError check_run_input(const Vec7& z0, const double* u_via, const double* s_via, int n_via, int capacity,
                                  const double* s_out, const double* z_out, const double* u_out) const noexcept;
  bool path_phase(Vec7& z, const double* u_via, const double* s_via, int n_via, Buffers& b,
                  WholeBodyPlanInfo& info) noexcept;
  void settle_phase(Vec7& z, const Vec4& uf, Buffers& b, WholeBodyPlanInfo& info) noexcept;
  /// Newton-type direction: (H + mu I) v = rhs with the Levenberg shift; returns false on failure.
  bool solve(const Mat7& H, const Vec7& rhs, Vec7& v, bool& shifted) const noexcept;
  void add_pairs(const Vec7& z, int order, WholeBodyEval& out) const noexcept;

  AerialManipulator am_;
  LocalPlannerSettings s_;
  WholeBodySettings wb_;
  bool initialized_ = false;
  int m_ = 0;
  std::vector<Superquadric3> obs_;
  std::vector<Pose3> obs_pose_;
  std::vector<Vec3> obs_a_;
  std::array<double, kNumRobotSQs> robot_radius_{};
  std::vector<ProximityWarmStart<3>> warm_;  // pair (i, j) at j * 8 + i, kept while culled
  std::vector<WholeBodyProxy> pairs_;        // the pairs of the last update (8 m slots)
  int n_pairs_ = 0;
  std::vector<int> cand_;  // the last update's candidate obstacles, ascending
  int n_cand_ = 0;
  ObstacleGrid grid_;
  int updates_ = 0;      // proxy updates since the last run() began
  Vec4 K_ = Vec4::Zero();  // diag K of W_tgt
  double reach_ = 1.0;   // largest distance of a robot point from the body centre (step control) [m]
};

}  // namespace sqam
