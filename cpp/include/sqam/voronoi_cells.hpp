#pragma once
/// \file voronoi_cells.hpp
/// The global planner's SQ-proxy Voronoi cells (paper sec. 3.2; docs/planner.md "Large scenes"):
/// the C++ form of python/sqam_tools/planner/voronoi.py's `_Sites` / `_cell` / `_shared_edges`,
/// which stays the reference (python/tests/test_voronoi_native.py compares the two cell by cell).
///
/// For obstacles i, j of different groups the half-plane of cell i is the proxy bisector HP_ij,
/// n.x <= c with n = p_j - p_i and c = (|p_j|^2 - |p_i|^2) / 2 (p_i, p_j the 2D closest points);
/// within one group it is the line normal to the centre offset n = c_j - c_i through the witness
/// midpoint, c = n.(p_i + p_j) / 2. Cell i is the workspace rectangle clipped by every other
/// obstacle's half-plane, but only the half-planes that the bounding discs cannot prove redundant
/// are solved and clipped (VoronoiSites::cell: its 8 nearest centres first, then, 4 nearest
/// first, those that `unproven` returns, until none is left; the clipping is then redone in
/// increasing j when more than one round was needed). The result is the all-pairs cell: a
/// half-plane left out keeps at least slack / 2 from every point of the cell.
///
/// The arithmetic is the Python code's operation for operation (same order, no fused
/// multiply-adds: x86-64's baseline has none and the file is built without -ffast-math), so the
/// cells are the same numbers; only the choice among centres at an exactly equal distance (the
/// 8 nearest) may differ from scipy's k-d tree, which can change the clip order (round-off).
///
/// Spatial index: a uniform grid over the discs' bounding box; every disc is listed in each grid
/// cell its bounding box overlaps (so a ball query visits the cells of the ball's box and tests the
/// discs it finds exactly). Not flight code: set-up allocates (std::vector), as the planner does
/// before flight; no exceptions, errors are statuses.

#include <sqam/proximity.hpp>
#include <sqam/superquadric.hpp>

#include <array>
#include <cstdint>
#include <unordered_map>
#include <vector>

namespace sqam {

/// Up to this many obstacles every pair is solved and every cell is clipped by all n - 1
/// half-planes (voronoi.py SMALL, and `_cell`'s max(SMALL, k_start + 1)).
constexpr int kVoronoiAllPairs = 9;
constexpr int kVoronoiFirstNearest = 8;  ///< centres clipped first (`_cell` k_start) [-]
constexpr int kVoronoiBatch = 4;         ///< unproven half-planes added per round (`_cell` batch) [-]

/// The closest points of a pair i < j (voronoi.py `_Sites.closest`).
struct VoronoiPair {
  double distance = 0.0;   ///< closest-point distance; -penetration when they overlap [m]
  Vec2 p_i = Vec2::Zero(); ///< closest point on SQ i, world frame [m]
  Vec2 p_j = Vec2::Zero(); ///< closest point on SQ j, world frame [m]
};

/// A half-plane n0 x + n1 y <= c (world frame; n unnormalized [m], c [m^2]).
struct HalfPlane2 {
  double n0 = 0.0, n1 = 0.0, c = 0.0;
};

/// The cells and their labelled sides, flat (voronoi.py build_voronoi's cells and
/// _shared_edges' edges / edge_cells).
struct VoronoiCells {
  std::vector<double> vertices;    ///< (V, 2) every cell's vertices, cell after cell, counter-clockwise [m]
  std::vector<int> counts;         ///< (m,) vertices of each cell (0: empty)
  std::vector<int> keys;           ///< the other obstacles whose half-planes made each cell, sorted per cell
  std::vector<int> key_counts;     ///< (m,) keys of each cell
  std::vector<double> edges;       ///< (E, 4) every cell side longer than 1e-12: p0, p1, q0, q1 [m]
  std::vector<int> edge_cells;     ///< (E, 2) the side's cell and its neighbour (-1 border, wall label)
};

/// The obstacles' bounding discs, grid, closest points (solved on first use, cached) and cells.
class VoronoiSites {
 public:
  /// Copies m shapes and poses; the discs and the grid. Error::InvalidDimension if m < 0.
  Error init(const Superquadric2* shapes, const Pose2* poses, int m);

  int size() const noexcept { return int(centres_.size()); }
  const Vec2& centre(int i) const noexcept { return centres_[i]; }
  double radius(int i) const noexcept { return radii_[i]; }

  /// Closest points of i < j, solved on first use (closest_points, default settings).
  const VoronoiPair& closest(int i, int j);
  /// The half-plane of the pair i < j, cell i's side (needs set_groups).
  HalfPlane2 plane(int i, int j);
  /// The pairs i < j at closest-point distance <= tol, sorted; only pairs whose discs come within
  /// tol + slack are solved (every pair up to kVoronoiAllPairs obstacles).
  std::vector<std::array<int, 2>> touching(double tol, double slack);
  /// The group of every obstacle (m entries), which decides the within-group half-planes.
  void set_groups(const int* gid);
  /// Every cell (workspace [xmin, xmax, ymin, ymax] clipped; then by the `walls`, labelled
  /// wall_labels, of a lone group) and the labelled sides (match tolerance side_tol x the
  /// workspace scale).
  void cells(const double* workspace, double slack, const HalfPlane2* walls, const int* wall_labels, int n_walls,
             double side_tol, VoronoiCells& out);
  /// The solved pairs in the order they were solved: (i, j) and their closest points.
  const std::vector<std::array<int, 2>>& solved_keys() const noexcept { return solved_order_; }
  const VoronoiPair& solved(int k) const noexcept { return pairs_.at(key(solved_order_[k][0], solved_order_[k][1])); }

 private:
  using Poly = std::vector<Vec2>;
  static std::int64_t key(int i, int j) noexcept { return std::int64_t(i) * 2147483648LL + j; }
  HalfPlane2 side(int i, int j);
  void clip_by(Poly& pts, int i, const int* js, int n);
  void cell(int i, const Poly& rect, double slack, Poly& pts, std::vector<int>& keys);
  void nearest(int i, int k, std::vector<int>& out);
  void unproven(int i, const Poly& poly, double slack, std::vector<int>& out);
  template <class F>
  void visit_box(double xlo, double xhi, double ylo, double yhi, F&& f) const;
  void build_grid();

  std::vector<Superquadric2> shapes_;
  std::vector<Pose2> poses_;
  std::vector<Vec2> centres_;
  std::vector<double> radii_;
  std::vector<int> gid_;
  std::unordered_map<std::int64_t, VoronoiPair> pairs_;
  std::vector<std::array<int, 2>> solved_order_;
  // grid: cell (cx, cy) holds items_[start_[cy * nx_ + cx] .. start_[cy * nx_ + cx + 1])
  double gx0_ = 0.0, gy0_ = 0.0, gh_ = 1.0;
  int nx_ = 1, ny_ = 1;
  std::vector<int> start_, items_;
  std::vector<unsigned> stamp_;  // per obstacle: the query that last saw it
  unsigned query_ = 0;
};

/// The search graph of cell sides (voronoi.py _graph): the ends merged into nodes (each end into
/// the first node within tol of it in a hash grid of cell size tol, the 3 x 3 cells round it in
/// order; a new node where there is none), every segment split at the nodes lying inside it
/// (within tol of it, strictly between its ends, in order along it: T-junctions of
/// non-concurrent bisectors), then the distinct undirected pieces (u < v, sorted), each flagged
/// when every copy of it was.
struct VoronoiGraph {
  std::vector<double> nodes;      ///< (N, 2) [m]
  std::vector<int> segs;          ///< (K, 2) node indices, u < v, sorted
  std::vector<unsigned char> inner;  ///< (K,) every copy of the piece lay on a side within one group
};
/// edges: (E, 4) sides p0, p1, q0, q1 [m]; flags: (E,) inner flag of each side; keep: (E,) which
/// sides enter the graph; tol [m].
void voronoi_graph(const double* edges, const unsigned char* flags, const unsigned char* keep, int E, double tol,
                   VoronoiGraph& out);

/// The bounding disc's radius about the pose's translation of a posed 2D SQ (voronoi.py
/// _disc_radius: max(a1, a2) for eps >= 1, hypot(a1, a2) below, times R's spectral norm, grown by
/// a relative 1e-9 and 1e-12 m).
double disc_radius(const Superquadric2& sq, const Pose2& pose) noexcept;

/// Sutherland-Hodgman clip of the convex polygon `pts` (in order) to n.x <= c, in place
/// (voronoi.py _clip_pts' arithmetic); `scratch` is reused storage.
void clip_polygon(std::vector<Vec2>& pts, const HalfPlane2& h, std::vector<Vec2>& scratch);

}  // namespace sqam
