#pragma once
/// \file obstacle_grid.hpp
/// A uniform grid over discs in the plane: the spatial index of the local planners (issue 21).
///
/// Each obstacle j enters as a disc (centre c_j, radius R_j): R_j is the obstacle's bounding
/// radius dilated by the distance beyond which the planner's pair rule culls every pair with it
/// (planar_planner.hpp "Culling"), so an obstacle whose disc misses the bounding box of the
/// robot's SQs is culled with every robot SQ and need not be visited. build() (set-up: allocates,
/// may throw std::bad_alloc) puts j into every cell its disc's bounding box overlaps, in a
/// compressed cell -> obstacles table; query() (noexcept, allocation-free) visits only the cells
/// the query box overlaps and returns each obstacle found once, in increasing index, so a sum
/// over the result runs in the order of a sum over every obstacle.
///
/// Cell size: twice the median disc radius (about one obstacle per cell in a dense field), made
/// larger if the grid would have more than 4 count + 16 cells (a sparse scene or one huge disc);
/// a query then costs O(cells in the box + obstacles found). A non-finite disc (an infinite cull
/// distance) disables the grid: query() returns every obstacle (`all()`).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace sqam {

class ObstacleGrid {
 public:
  /// Index `count` discs (x[j], y[j], radius[j]) [m]. Set-up: allocates (std::bad_alloc).
  void build(const double* x, const double* y, const double* radius, int count) {
    m_ = std::max(count, 0);
    stamp_.assign(static_cast<size_t>(m_), 0u);
    epoch_ = 0;
    all_ = false;
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    std::vector<double> r(radius, radius + m_);
    for (int j = 0; j < m_; ++j) {
      if (!std::isfinite(x[j]) || !std::isfinite(y[j]) || !std::isfinite(radius[j])) all_ = true;
      x0 = std::min(x0, x[j] - radius[j]);
      y0 = std::min(y0, y[j] - radius[j]);
      x1 = std::max(x1, x[j] + radius[j]);
      y1 = std::max(y1, y[j] + radius[j]);
    }
    if (!std::isfinite(x1 - x0) || !std::isfinite(y1 - y0)) all_ = true;  // discs too large to grid
    if (all_ || m_ == 0) return size(0.0, 0.0, 1.0, 1, 1);
    std::nth_element(r.begin(), r.begin() + m_ / 2, r.end());
    const double w = x1 - x0, hgt = y1 - y0;
    double h = std::max(2.0 * r[static_cast<size_t>(m_ / 2)], 1e-6 * (1.0 + std::max(w, hgt)));
    const double max_cells = 4.0 * m_ + 16.0;
    while ((std::floor(w / h) + 1.0) * (std::floor(hgt / h) + 1.0) > max_cells) h *= 1.5;
    size(x0, y0, h, static_cast<int>(w / h) + 1, static_cast<int>(hgt / h) + 1);
    // counting pass, prefix sums, filling pass (cells in row-major order, obstacles ascending)
    std::vector<int> fill;
    for (int pass = 0; pass < 2; ++pass) {
      for (int j = 0; j < m_; ++j) {
        int c0, c1, r0, r1;
        cells(x[j] - radius[j], y[j] - radius[j], x[j] + radius[j], y[j] + radius[j], c0, c1, r0, r1);
        for (int rr = r0; rr <= r1; ++rr)
          for (int cc = c0; cc <= c1; ++cc) {
            if (pass == 0) ++start_[static_cast<size_t>(rr * nx_ + cc) + 1];
            else items_[static_cast<size_t>(fill[static_cast<size_t>(rr * nx_ + cc)]++)] = j;
          }
      }
      if (pass == 0) {
        for (size_t k = 1; k < start_.size(); ++k) start_[k] += start_[k - 1];
        items_.assign(static_cast<size_t>(start_.back()), 0);
        fill.assign(start_.begin(), start_.end() - 1);
      }
    }
  }

  int count() const noexcept { return m_; }
  /// True when every query returns every obstacle (a non-finite disc, or disabled).
  bool all() const noexcept { return all_; }
  /// Visit every obstacle (the all-obstacle path, for tests: the same result by construction).
  void set_all(bool all) noexcept { all_ = all || forced_all_; }
  int cells() const noexcept { return nx_ * ny_; }

  /// The obstacles whose disc's bounding box overlaps [x0, x1] x [y0, y1], each once, ascending,
  /// into out (room for count()); returns how many. Every obstacle when all().
  int query(double x0, double y0, double x1, double y1, int* out) noexcept {
    if (all_ || !(std::isfinite(x0) && std::isfinite(y0) && std::isfinite(x1) && std::isfinite(y1))) {
      for (int j = 0; j < m_; ++j) out[j] = j;  // a non-finite box: the pair rule decides, as without the grid
      return m_;
    }
    if (m_ == 0 || !(x1 >= ox_ && y1 >= oy_ && x0 <= ox_ + nx_ * h_ && y0 <= oy_ + ny_ * h_)) return 0;
    if (++epoch_ == 0) {  // wrapped: forget every stamp
      std::fill(stamp_.begin(), stamp_.end(), 0u);
      epoch_ = 1;
    }
    int c0, c1, r0, r1, n = 0;
    cells(x0, y0, x1, y1, c0, c1, r0, r1);
    for (int rr = r0; rr <= r1; ++rr)
      for (int cc = c0; cc <= c1; ++cc) {
        const size_t cell = static_cast<size_t>(rr * nx_ + cc);
        for (int k = start_[cell]; k < start_[cell + 1]; ++k) {
          const int j = items_[static_cast<size_t>(k)];
          if (stamp_[static_cast<size_t>(j)] == epoch_) continue;
          stamp_[static_cast<size_t>(j)] = epoch_;
          out[n++] = j;
        }
      }
    std::sort(out, out + n);
    return n;
  }

  /// query() of the bounding box of n circles about the (x, y) of P[i].t with radii r[i] (the
  /// robot SQs' bounding circles or the top view of their spheres: Pose2 or Pose3 poses).
  template <class Poses>
  int query_around(const Poses& P, const double* r, int n, int* out) noexcept {
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (int i = 0; i < n; ++i) {
      x0 = std::min(x0, P[i].t.x() - r[i]);
      y0 = std::min(y0, P[i].t.y() - r[i]);
      x1 = std::max(x1, P[i].t.x() + r[i]);
      y1 = std::max(y1, P[i].t.y() + r[i]);
    }
    return query(x0, y0, x1, y1, out);
  }

 private:
  void size(double x0, double y0, double h, int nx, int ny) {
    ox_ = x0;
    oy_ = y0;
    h_ = h;
    nx_ = nx;
    ny_ = ny;
    forced_all_ = all_;
    start_.assign(static_cast<size_t>(nx) * static_cast<size_t>(ny) + 1, 0);
    items_.clear();
  }
  /// The cell range [c0, c1] x [r0, r1] overlapping a box, clamped to the grid.
  void cells(double x0, double y0, double x1, double y1, int& c0, int& c1, int& r0, int& r1) const noexcept {
    auto clamp = [](double v, int n) { return v < 0.0 ? 0 : (v >= n - 1 ? n - 1 : static_cast<int>(v)); };
    c0 = clamp(std::floor((x0 - ox_) / h_), nx_);
    c1 = clamp(std::floor((x1 - ox_) / h_), nx_);
    r0 = clamp(std::floor((y0 - oy_) / h_), ny_);
    r1 = clamp(std::floor((y1 - oy_) / h_), ny_);
  }

  int m_ = 0;
  bool all_ = false, forced_all_ = false;
  double ox_ = 0.0, oy_ = 0.0, h_ = 1.0;
  int nx_ = 1, ny_ = 1;
  std::vector<int> start_{0, 0};   // cell k's obstacles: items_[start_[k] .. start_[k + 1])
  std::vector<int> items_;
  std::vector<std::uint32_t> stamp_;  // query epoch at which obstacle j was last returned
  std::uint32_t epoch_ = 0;
};

}  // namespace sqam
