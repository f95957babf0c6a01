#pragma once
/// \file proximity.hpp
/// Proximity between two posed superquadrics (2D and 3D):
///
/// * `closest_points`  - separation distance and the two closest boundary points, with a
///   disjointness certificate, or, when the bodies overlap, status Intersecting and a
///   penetration measure.
/// * `critical_proxy`  - the point of SQ A's surface that minimizes G_B (equivalently h_B);
///   this is the proxy the controller's collision barrier evaluates (eq. 13-14). For convex
///   SQs, h_B > 0 at the exact minimizer <=> no point of A's surface lies in B.
///
/// Method (both routines): every boundary point is represented through the smooth radial map
/// r(d) = d / N(d), N = G^(eps1/2) the SQ's gauge (homogeneous of degree 1), so the unknown is a
/// direction: 1 DOF per body in 2D, 2 in 3D (tangent-plane steps, re-based every iteration).
/// Exact Newton steps (Hessian from the analytic second derivatives of the radial map and of
/// h) with a Levenberg shift when the Hessian is not positive definite, and a backtracking
/// line search. A step longer than half the radius becomes a Levenberg-Marquardt step of at most
/// that length (nearly flat directions shortened, well-curved ones kept); when the decrement falls
/// by less than 20x per iteration (linear convergence on the near-flat faces of small-eps shapes)
/// a full accepted step is followed by longer trials (x2 ... x32) while they descend. When the
/// Newton step fails, or from the second iteration on is shorter than 1e-2 of the radius (near the
/// (near-)vertices of eps -> 2 shapes, where the curvature is unbounded), a steepest-descent step
/// and, for closest points, a Newton step of each body alone are tried too; the best is kept.
/// Iterations are capped; nothing allocates; every function is noexcept.
///
/// Certificates (docs/geometry.md): closest_points is Solved only when the distance between its
/// two surface points is within certificate_tolerance * L of a support-function lower bound
/// phi(n) = min_B n.y - max_A n.x (closed-form SQ support functions), reported as lower_bound
/// with its direction `certificate`. When the Newton iterate is not certified (edges and vertices
/// of eps -> 2 shapes), GJK with the exact support maps runs to the same gap and its witnesses
/// restart Newton. Pairs GJK finds overlapping are classified with the two critical proxies
/// (A's surface in B, B's surface in A) and a centre-in-body test (which catches one body wholly
/// inside the other). The critical proxy (B's centre outside A) is certified by gauge duality,
/// min h_B >= (1/c) ln(g.(t_A - t_B) - h_A(-R_A^T g)), g = grad N_B at the proxy, with a scale
/// search (closest points between A and B scaled about its centre) as its fallback; uncertified
/// results are IterationLimit. Truncated solves (max_iterations < 4) run no fallback.
///
/// Penetration measure (when Intersecting): the largest radial depth — distance from the deepest
/// proxy (or the contained centre) to the other body's surface along the ray from that body's
/// centre [m]. `distance` is then minus it.

#include <sqam/status.hpp>
#include <sqam/superquadric.hpp>

#include <limits>

namespace sqam {

/// Local solves of a cold-started critical_proxy (no seed): the best of at most this many starts
/// (3 A-centred + 2 B-centred ray seeds, see critical_proxy), each at most
/// ProximitySettings::max_iterations Newton iterations; a warm start runs one. The controller's
/// work bound (controller.hpp "Work bound") is derived from it.
constexpr int kCriticalProxyColdStarts = 5;

/// Iteration controls shared by the proximity routines.
struct ProximitySettings {
  int max_iterations = 40;        ///< Newton iterations per solve [-]
  double tolerance = 1e-12;       ///< relative tolerance on the Newton decrement [-]
  int max_line_search = 30;       ///< backtracking halvings per iteration [-]
  bool compute_gamma = true;      ///< fill CriticalProxyResult::gamma (eq. 4 parameters; ~8 transcendentals)
  double certificate_tolerance = 1e-9;  ///< duality gap for status Solved, relative to the largest semi-axis [-]
  int fallback_iterations = 256;  ///< iterations of the certified fallback (GJK / scale search); 0: none [-]
};

/// Warm start: the surface points (in each SQ's own frame) of a previous answer.
template <int D>
struct ProximityWarmStart {
  Eigen::Matrix<double, D, 1> dir_a = Eigen::Matrix<double, D, 1>::Zero();  ///< A frame [m]
  Eigen::Matrix<double, D, 1> dir_b = Eigen::Matrix<double, D, 1>::Zero();  ///< B frame [m]
  bool valid = false;
};

template <int D>
struct ClosestPointsResult {
  using Vec = Eigen::Matrix<double, D, 1>;
  Status status = Status::NotInitialized;
  Error error = Error::None;
  double distance = 0.0;        ///< separation [m]; negative (= -penetration) if Intersecting
  double penetration = 0.0;     ///< >= 0; radial penetration depth when Intersecting [m]
  Vec point_a = Vec::Zero();    ///< closest point on A's surface, world frame [m]
  Vec point_b = Vec::Zero();    ///< closest point on B's surface, world frame [m]
  Vec normal = Vec::Zero();     ///< unit vector from point_a to point_b (disjoint) [-]
  int iterations = 0;           ///< Newton (and fallback GJK) iterations used, all phases [-]
  double lower_bound = -std::numeric_limits<double>::infinity();  ///< certified: distance >= this [m]
  Vec certificate = Vec::Zero();  ///< unit n (A -> B) with lower_bound = min_B n.y - max_A n.x [-]
  ProximityWarmStart<D> warm;   ///< feed back to the next call
};

template <int D>
struct CriticalProxyResult {
  using Vec = Eigen::Matrix<double, D, 1>;
  Status status = Status::NotInitialized;
  Error error = Error::None;
  double h = 0.0;                  ///< h_B at the proxy [-]; > 0 means outside B
  Vec point = Vec::Zero();         ///< proxy on A's surface, world frame [m]
  Vec point_local = Vec::Zero();   ///< proxy in A's own frame: p(gamma_A) of eq. 13 [m]
  Vec point_in_b = Vec::Zero();    ///< proxy in B's frame: Delta X of eq. 13 [m]
  Eigen::Matrix<double, D == 2 ? 1 : 2, 1> gamma;  ///< eq. 4 parameters of point_local
  int iterations = 0;              ///< Newton (and fallback GJK) iterations, all phases [-]
  double decrement = 0.0;          ///< final Newton decrement (optimality measure) [-]
  /// Certified: min of h_B over A's surface >= h_lower [-] (B's centre outside A and a solve of at least
  /// 4 iterations; -inf otherwise). Solved means h - h_lower is within the tolerance (proximity.hpp).
  double h_lower = -std::numeric_limits<double>::infinity();
  /// Unit n (world, from B's centre towards A) with h_lower = (2/eps1_B) ln([n.(t_A - t_B) -
  /// h_A(-R_A^T n)] / h_B(R_B^T n)), h_A, h_B the support functions (Superquadric*::support) [-]
  Vec certificate = Vec::Zero();
};

using ClosestPoints2 = ClosestPointsResult<2>;
using ClosestPoints3 = ClosestPointsResult<3>;
using CriticalProxy2 = CriticalProxyResult<2>;
using CriticalProxy3 = CriticalProxyResult<3>;

/// Closest points between posed SQs. `warm` may be nullptr (cold start from the centres).
ClosestPoints2 closest_points(const Superquadric2& a, const Pose2& pa, const Superquadric2& b,
                              const Pose2& pb, const ProximityWarmStart<2>* warm = nullptr,
                              const ProximitySettings& settings = {}) noexcept;
ClosestPoints3 closest_points(const Superquadric3& a, const Pose3& pa, const Superquadric3& b,
                              const Pose3& pb, const ProximityWarmStart<3>* warm = nullptr,
                              const ProximitySettings& settings = {}) noexcept;

/// A lower bound [m] on the distance between two SQs (any eps <= 2: each lies inside its box of
/// half-extents a): the larger of the bounding spheres' gap and the boxes' separations along their six
/// face normals (a separation along any unit axis bounds the distance from below). Negative if the boxes
/// may overlap.
double box_distance_bound(const Vec3& a, const Pose3& pa, const Vec3& b, const Pose3& pb) noexcept;

/// A separating-axis lower bound on the distance between two posed SQs, with the axis attaining it
/// (the controller's conservative HOCBF row, controller.hpp "Work bound"). Every SQ lies in its box of
/// half-extents a (any eps: G <= 1 bounds each coordinate), and for any unit axis n the gap of the boxes'
/// projections, |n.d| - s_A(n) - s_B(n) with d = t_A - t_B and s(n) = sum_k a_k |n.R e_k| (a box's support
/// half-width), is at most the distance of the boxes, hence of the SQs. Candidates: A's and B's three face
/// normals and the centre direction d/|d| (whose gap is >= the bounding balls' |d| - |a_A| - |a_B| by
/// Cauchy-Schwarz); the largest wins. Negative when the boxes may overlap along every candidate.
struct BoxSeparation {
  double distance = 0.0;      ///< max over the candidates of the projection gap; <= the SQs' distance [m]
  Vec3 axis = Vec3::UnitZ();  ///< that candidate, unit, world frame, signed from B towards A (axis.d >= 0) [-]
  /// A's box vertex lowest along axis, in A's frame (v_k = -a_k sign(axis.R_A e_k), +a_k at a tie) [m]:
  /// distance = axis.(t_A + R_A v - t_B) - s_B(axis), i.e. how far that vertex is from the plane
  /// {x : axis.(x - t_B) = s_B(axis)} that bounds B's box.
  Vec3 vertex_a = Vec3::Zero();
};
BoxSeparation box_separation(const Vec3& a, const Pose3& pa, const Vec3& b, const Pose3& pb) noexcept;
/// s(n) = sum_k a_k |n.R e_k| for n in the box's own frame: sum_k a_k |n_k| [m].
inline double box_support(const Vec3& a, const Vec3& n_local) noexcept { return a.dot(n_local.cwiseAbs()); }

/// The smallest distance between two sets of posed SQs (set_clearance).
struct SetClearance {
  double distance = 0.0;          ///< [m]; negative (= -penetration) if the closest pair intersects; +inf if a set is empty
  int a = -1, b = -1;             ///< the pair attaining it; -1 when a culled pair's lower bound is the value
  Vec3 point_a = Vec3::Zero();    ///< its closest points (world) when a >= 0 [m]
  Vec3 point_b = Vec3::Zero();
  int solved_pairs = 0;           ///< closest_points calls made
  bool exact = true;              ///< false if a solved pair ended without a certified answer (iteration limit)
};

/// min over (i, j) of the distance between A[i] and B[j], by branch and bound on box_distance_bound:
/// the pair with the smallest bound is solved first, then only pairs whose bound is below the best
/// distance found (and every pair whose boxes may overlap: an intersecting pair's -penetration is not
/// bounded by the box separation). Pairs whose bound exceeds exact_below are not solved (their bound counts), so the
/// result is exact where it is <= exact_below and a lower bound above it (exact_below = +inf: always
/// exact). For analysis (flight checks, the timing's speed cap, the replay), not the control step: up to
/// na * nb closest_points solves.
SetClearance set_clearance(const Superquadric3* A, const Pose3* pa, int na, const Superquadric3* B,
                           const Pose3* pb, int nb, double exact_below) noexcept;

/// The point of A's surface minimizing h_B. `warm_local` is a previous point_local (or any
/// nonzero direction in A's frame): one Newton run. nullptr for a cold start (multi-start, lowest h
/// kept): Newton from the best 3 of the direction to B's centre and the discrete local minima of h_B
/// over a seed grid of A-scaled directions (2D: ring of 64; 3D: 8 x 16 latitude-longitude), and from
/// the best 2 local minima over the same grid of B-scaled rays from B's centre, each taken to its first
/// crossing with A's surface (at most 6 gauge Newton steps a ray). Cost bound of a cold call: 2 x 64
/// (2D) / 2 x 128 (3D) seed evaluations of h_B, as many rays, and at most 5 Newton runs of
/// settings.max_iterations each (iterations <= 5 x 40 = 200 with the defaults; a warm call <= 40).
CriticalProxy2 critical_proxy(const Superquadric2& a, const Pose2& pa, const Superquadric2& b,
                              const Pose2& pb, const Vec2* warm_local = nullptr,
                              const ProximitySettings& settings = {}) noexcept;
CriticalProxy3 critical_proxy(const Superquadric3& a, const Pose3& pa, const Superquadric3& b,
                              const Pose3& pb, const Vec3* warm_local = nullptr,
                              const ProximitySettings& settings = {}) noexcept;
/// critical_proxy without the certified fallback (the multi-start / warm Newton solve and its
/// certificate check only; no GJK in its call graph): the controller's step, whose stack and work
/// bounds count Newton solves (controller.hpp "Work bound", docs/firmware.md).
CriticalProxy3 critical_proxy_newton(const Superquadric3& a, const Pose3& pa, const Superquadric3& b,
                                     const Pose3& pb, const Vec3* warm_local = nullptr,
                                     const ProximitySettings& settings = {}) noexcept;

}  // namespace sqam
