#pragma once
/// \file planar_planner.hpp
/// Local planner on the equilibrium manifold (paper sec. 3.3-3.5, eq. 9-10; MATH.md 7).
///
/// The manipulation potential over z_sys = [x, y, psi, theta1, theta3] and the attracting pose
/// u = [u_x, u_y, u_theta]:
///
///   W(z, u) = W_px(z) + W_tgt(z, u) + W_post(z)
///   W_px    = sum_{i<8} sum_{j<m} 1/2 k(e_ij) |p_i - q_j|^2,   e_ij = d_ij - d'
///   k(e)    = k_min + 1/2 (1 - tanh(e / d0)) k_max
///   W_tgt   = 1/2 (u - z_EEF)^T K_tgt (u - z_EEF)   (heading error wrapped to (-pi, pi])
///   W_post  = 1/2 k_post (theta1^2 + theta3^2)      (regularization, MATH.md 7)
///
/// The paper's W_px (`paper_potential`, sec. 3.4 (1)): W_px = sum 1/2 k(d_ij - d') |p_i - p_j|^2
/// with d_ij = F_j(^j p_i) (eq. 3 of obstacle j at the robot proxy, dimensionless): d' (`margin`)
/// and d0 are then read in F's units, with the numbers as given (Table 2's d0 = 1.0 mm -> 1e-3;
/// the paper gives d' no value: the same number as the metric margin). p_j is the obstacle-side
/// proxy itself (no margin shift): inside the band 0 < F < d' the spring pulls p_i towards the
/// obstacle's surface and the wall is k'(e) at F = d'. The proxies are the closest points as
/// below, or (`proxy_flow`) follow eq. 10c: dGamma/ds = -alpha d_gamma W, one (gamma_i, gamma_j)
/// per pair on the signed-power parameterization of eq. 4 (2D), initialized at the closest
/// points of every pair at the start of run() and integrated after each step of eq. 10b with z
/// held (explicit Euler sub-steps that move no proxy point more than proxy_point_step and do not
/// raise the pair's W, halving up to 8 times, at most proxy_substeps per pair and step). With the flow, d_ij for the step control and min_distance
/// is sign(F_j(p_i)) |p_i - p_j| [m].
///
/// Proxies (the alpha -> infinity limit of eq. 10c): every (robot SQ i, obstacle j) pair keeps
/// its proxies at the warm-started 2D closest points of the two SQs at every evaluation. d_ij
/// is the signed metric distance (closest_points: negative = radial penetration), n the unit
/// normal from p_i towards the obstacle, the obstacle-side anchor p_j = p_i + d n and the
/// margin-dilated proxy q_j = p_j - d' n. Derivatives are those of the pair potential with the
/// proxies frozen (p_i attached to its robot frame at fixed local coordinates, p_j, n fixed):
/// the gradient is then exactly that of sum 1/2 k(e) e^2 with e the true signed distance
/// (envelope theorem); the Hessian adds the frozen spring's tangential stiffness k J^T J.
///
/// Culling: a pair whose bounding-circle lower bound on e exceeds `cull_distance` has
/// k = k_min to relative 1e-40 and contributes at most 1/2 k_min |delta|^2 (~1e-7 J); it is
/// skipped (not evaluated) by both this class and the numpy reference. With paper_potential the
/// bound on e is in F's units: every point of robot SQ i is at least lb (the bounding circles'
/// gap) from obstacle j, so F_j >= (1 + lb / rho_j)^(2 / eps_j) - 1 (rho_j the bounding radius;
/// the gauge G^(eps/2) is homogeneous of degree 1, docs/controller.md "Pair skipping").
///
/// Spatial index (issue 21): the rule above culls every pair with obstacle j once the distance
/// between the robot SQ's centre and c_j exceeds r_i + r_j + L_j, L_j = d' + cull_distance
/// (paper_potential: the lb at which F's bound reaches d' + cull_distance, rho_j ((1 + d' +
/// cull_distance)^(eps_j / 2) - 1)). init() puts each obstacle's disc of radius r_j + L_j (+ 1 um)
/// into a uniform grid (obstacle_grid.hpp), built once; each proxy update visits only the cells
/// the robot SQs' bounding box overlaps and applies the same rule to the obstacles found, in
/// increasing index. The evaluated pairs and the order of every sum are those of the loop over
/// all obstacles, so the result is the same to the bit (tested with set_spatial_index(false));
/// a step costs O(obstacles near the robot). Storage (obstacles, the 8 x m proxy pairs with their
/// warm starts, the list of active pairs) is sized by init(): no obstacle capacity.
/// init_proxies (proxy_flow, once per run) still solves every pair: its gammas are state.
///
/// Integration of eq. 10a-b: s in [0, 1] by arc-length fraction of the via-point polyline;
/// explicit Euler steps with step control (see LocalPlannerSettings), then a settling phase at
/// the final u (Newton steps with du = 0) until |d_z W| <= settle_tolerance.
///
/// init() validates, allocates and may fail; evaluate() and run() are noexcept, allocation-free
/// and bounded (fixed capacities below, storage sized by init()).

#include <sqam/am_model.hpp>
#include <sqam/kinematics.hpp>
#include <sqam/proximity.hpp>

#include <sqam/obstacle_grid.hpp>

#include <array>
#include <vector>

namespace sqam {

constexpr int kPlannerMaxVia = 2048;       ///< via points (attracting poses) per run [-]
constexpr int kPlannerMaxSamples = 8192;   ///< stored integration samples per run [-]

using Mat5 = Eigen::Matrix<double, 5, 5>;
using Mat53 = Eigen::Matrix<double, 5, 3>;
using Mat35 = Eigen::Matrix<double, 3, 5>;

/// Settings of the local planner. Table 2 values come from PlannerSettings (config/am.yaml).
struct LocalPlannerSettings {
  double d0 = 1e-3;                    ///< stiffness transition scale [m] (Table 2)
  double k_min = 1e-7;                 ///< [N/m] (Table 2)
  double k_max = 1e3;                  ///< [N/m] (Table 2)
  Vec3 K_tgt{1600.0, 1600.0, 800.0};   ///< diag K_tgt [N/m, N/m, N m/rad] (Table 2)
  double margin = 0.04;                ///< d', safety margin dilating the obstacles [m]
  double k_post = 2.0;                 ///< posture stiffness on theta1, theta3 [N m/rad]
  double eta = 100.0;                  ///< correction gain of eq. 10b [1 / unit s]
  double mu_min = 1e-6;                ///< smallest eigenvalue kept by the Levenberg shift [N/m]
  double cull_distance = 0.05;         ///< pairs with a lower bound on e above this are skipped [m]
  double max_point_step = 0.02;        ///< step control: max motion of any robot point per step [m]
  int settle_max_steps = 400;          ///< settling-phase step cap [-]
  double settle_tolerance = 1e-4;      ///< settling stops when |d_z W| <= this [N, N m]
  int max_halvings = 12;               ///< step-control halvings per step (penetration / size) [-]
  /// W_px as the paper writes it (file comment): d_ij = F_j(^j p_i), margin and d0 in F's units.
  /// false (default): the metric form above (docs/planner.md "Potential").
  bool paper_potential = false;
  /// Proxies by eq. 10c (needs paper_potential) instead of re-solved closest points [-].
  bool proxy_flow = false;
  double alpha = 20.0;                 ///< proxy flow gain of eq. 10c [-] (Table 2: planner.alpha)
  double proxy_point_step = 2e-3;      ///< eq. 10c sub-step: largest motion of a proxy point [m]
  int proxy_substeps = 64;             ///< eq. 10c sub-steps per pair and integration step at most [-]
};
#define SQAM_LOCAL_PLANNER_FIELDS(X)                                                                  \
  X(d0) X(k_min) X(k_max) X(K_tgt) X(margin) X(k_post) X(eta) X(mu_min) X(cull_distance) X(max_point_step) \
  X(settle_max_steps) X(settle_tolerance) X(max_halvings) X(paper_potential) X(proxy_flow) X(alpha)           \
  X(proxy_point_step) X(proxy_substeps)

/// Checks every field (finite where a number, in range); the field is named as config/am.yaml
/// spells it ("planner.d0", "local_planner.margin"). Called by PlanarPlanner::init.
ValidationError validate(const LocalPlannerSettings& s) noexcept;

/// One (robot SQ, obstacle) proxy pair at the last evaluation.
struct ProxyPair {
  bool active = false;      ///< evaluated (not culled) at the last evaluation
  double distance = 0.0;    ///< signed distance d [m]
  Vec2 p_robot = Vec2::Zero();     ///< p_i, world [m]
  Vec2 p_obstacle = Vec2::Zero();  ///< p_j = p_i + d n, world [m]
  Vec2 normal = Vec2::Zero();      ///< n, unit, from p_i towards the obstacle [-]
  Vec2 r_local = Vec2::Zero();     ///< p_i in its robot frame (body / link 1 / link 2 joint frame) [m]
  double gamma_robot = 0.0;        ///< proxy_flow: gamma_i of eq. 4 on robot SQ i [rad]
  double gamma_obstacle = 0.0;     ///< proxy_flow: gamma_j on obstacle j [rad]
  bool gamma_valid = false;        ///< proxy_flow: gammas initialized (run(), or the first evaluation)
  ProximityWarmStart<2> warm;
};

/// W and its derivatives at (z, u).
struct PotentialEval {
  double W = 0.0, W_px = 0.0, W_tgt = 0.0, W_post = 0.0;  ///< [J]
  Vec5 grad = Vec5::Zero();      ///< d_z W
  Mat5 hess = Mat5::Zero();      ///< d2_zz W (frozen proxies)
  Mat53 hess_zu = Mat53::Zero(); ///< d2_zu W = d/du d_z W
  double min_distance = 0.0;     ///< smallest signed d_ij over evaluated pairs [m] (1e300 if none)
  int active_pairs = 0;          ///< pairs evaluated [-]
};

struct LocalPlanInfo {
  Status status = Status::NotInitialized;
  int samples = 0;            ///< rows written [-]
  int steps = 0;              ///< accepted integration steps (path phase) [-]
  int settle_steps = 0;       ///< steps of the settling phase [-]
  int evaluations = 0;        ///< potential evaluations [-]
  int halvings = 0;           ///< step-control halvings [-]
  int levenberg = 0;          ///< evaluations that needed the Levenberg shift [-]
  double final_gradient = 0.0;  ///< |d_z W| at the end [N, N m]
  double min_distance = 0.0;  ///< smallest signed proxy distance seen [m]
  int proxy_substeps = 0;     ///< proxy_flow: eq. 10c sub-steps taken, all pairs [-]
  int proxy_capped = 0;       ///< proxy_flow: pair steps cut short by proxy_substeps [-]
  bool stalled = false;       ///< the path phase stopped: penetrating whatever the step, s no longer advanced
};

class PlanarPlanner {
 public:
  /// Robot geometry from `am` (copied), obstacles as 2D SQs with planar poses.
  ValidationError init(const AerialManipulator& am, const LocalPlannerSettings& settings,
                       const Superquadric2* obstacles, const Pose2* poses, int count) noexcept;

  int obstacle_count() const noexcept { return m_; }
  const LocalPlannerSettings& settings() const noexcept { return s_; }
  const ProxyPair& pair(int robot_sq, int obstacle) const noexcept { return pairs_[slot(robot_sq, obstacle)]; }
  /// Visit only the obstacles the grid finds near the robot (default), or every obstacle (the
  /// reference path of the tests: the same pairs and sums). The next proxy update uses it.
  void set_spatial_index(bool on) noexcept { grid_.set_all(!on); }
  bool spatial_index() const noexcept { return !grid_.all(); }
  /// Obstacles the last proxy update visited (the grid's candidates) [-].
  int visited_obstacles() const noexcept { return n_cand_; }
  /// Forget every warm start (next evaluation starts the proximity solves cold).
  void reset() noexcept;

  /// Update the proxies at z (warm-started closest points) and evaluate W, d_z W, d2_zz W,
  /// d2_zu W at (z, u). order 0: W only; 1: + gradient; 2: + Hessians.
  void evaluate(const Vec5& z, const Vec3& u, int order, PotentialEval& out) noexcept;
  /// Evaluate at (z, u) with the proxies frozen as they are (no proximity update).
  void evaluate_frozen(const Vec5& z, const Vec3& u, int order, PotentialEval& out) const noexcept;
  /// proxy_flow: integrate eq. 10c over ds at z held (sub-steps as in the file comment), then
  /// place the proxies at z. Returns the sub-steps taken; `capped` counts pairs cut short.
  int flow_proxies(const Vec5& z, double ds, int& capped) noexcept;
  /// proxy_flow: (re)initialize every pair's gammas at the closest points at z (run() does it at z0).
  void init_proxies(const Vec5& z) noexcept;

  /// Integrate eq. 10a-b through the via points u_via (n x 3, row-major) at path parameters
  /// s_via (increasing, s_via[0] = 0, s_via[n-1] = 1) from z0, then settle. Writes up to
  /// `capacity` rows of s (1), z (5), u (3). Returns InvalidInput for bad sizes or NaN.
  LocalPlanInfo run(const Vec5& z0, const double* u_via, const double* s_via, int n_via, int capacity,
                    double* s_out, double* z_out, double* u_out) noexcept;

 private:
  void update_proxies(const Vec5& z) noexcept;
  int slot(int i, int j) const noexcept { return i * m_ + j; }
  bool culled(double lb, int j) const noexcept;  // the pair's contribution is below k_min's (file comment)
  double cull_reach(int j) const noexcept;       // L_j: every pair with lb > L_j is culled (file comment) [m]
  void place_flow_proxy(ProxyPair& pp, int i, int j, const Pose2& P_i, const Vec2& joint, const Mat2& R_f) const noexcept;
  double flow_energy(int i, int j, const Pose2& P_i, double gi, double gj) const noexcept;  // W_ij at (gamma_i, gamma_j)
  void accumulate(const Vec5& z, const Vec3& u, int order, PotentialEval& out) const noexcept;
  /// Newton-type direction: solve (H + mu I) v = rhs with the Levenberg shift.
  bool solve(const Mat5& H, const Vec5& rhs, Vec5& v) noexcept;
  double point_motion_bound(const Vec5& dz) const noexcept;
  /// One step of the settling phase at the final u; false when it stops (no descent step).
  bool settle_step(Vec5& z, const Vec3& uf, PotentialEval& ev, LocalPlanInfo& info) noexcept;

  /// run()'s output rows (s 1, z 5, u 3 per row) in the caller's buffers.
  struct Samples {
    double* s;
    double* z;
    double* u;
    int capacity;
    int count = 0;
    bool store(double s_row, const Vec5& z_row, const Vec3& u_row) noexcept;  ///< false when full
  };
  /// Path phase on one via segment (eq. 10a-b): u from u0 to u1 over s in [s0, s0 + ds], with
  /// the step control of the file comment. Solved: segment done; IterationLimit: the samples are
  /// full or the path stalled (info.stalled); InvalidInput: no Newton direction.
  Status integrate_segment(Vec5& z, const Vec3& u0, const Vec3& u1, double s0, double ds, Samples& out,
                           LocalPlanInfo& info) noexcept;
  /// Settling phase at the final u from ev = W at z: settle_step until |d_z W| <= settle_tolerance,
  /// settle_max_steps or no descent step; ev holds W at z on return. False when the samples are full.
  bool settle(Vec5& z, const Vec3& uf, PotentialEval& ev, Samples& out, LocalPlanInfo& info) noexcept;

  AerialManipulator am_;
  LocalPlannerSettings s_;
  int m_ = 0;
  std::vector<Superquadric2> obs_;
  std::vector<Pose2> obs_pose_;
  std::vector<double> obs_radius_;
  std::array<double, kNumRobotSQs> robot_radius_{};
  std::vector<ProxyPair> pairs_;  // pair (i, j) at slot(i, j): 8 x m, warm starts kept while culled
  std::vector<int> active_;       // slots of the pairs active at the last update, i-major, j ascending
  int n_active_ = 0;
  std::vector<int> cand_;         // the last update's candidate obstacles, ascending
  int n_cand_ = 0;
  ObstacleGrid grid_;
  double reach_ = 1.0;  // largest distance of a robot point from the body centre [m]
  int levenberg_count_ = 0;
};

/// Stiffness k(e) of the proxy springs and its first two derivatives w.r.t. e.
void proxy_stiffness(const LocalPlannerSettings& s, double e, double& k, double& dk, double& ddk) noexcept;

}  // namespace sqam
