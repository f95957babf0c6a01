// The global planner's SQ-proxy Voronoi cells (voronoi_cells.hpp); the arithmetic follows
// python/sqam_tools/planner/voronoi.py operation for operation (its reference).
#include <sqam/voronoi_cells.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <utility>

namespace sqam {

namespace {

double norm2(double x, double y) noexcept { return std::sqrt(x * x + y * y); }  // np.linalg.norm of a 2-vector

}  // namespace

double disc_radius(const Superquadric2& sq, const Pose2& pose) noexcept {
  const double a0 = std::fabs(sq.a()[0]), a1 = std::fabs(sq.a()[1]);
  const double r = sq.eps() >= 1.0 ? std::max(a0, a1) : std::hypot(a0, a1);
  const double a11 = pose.R(0, 0), a12 = pose.R(0, 1), a21 = pose.R(1, 0), a22 = pose.R(1, 1);
  const double f2 = a11 * a11 + a12 * a12 + a21 * a21 + a22 * a22;  // largest singular value, closed form
  const double det = a11 * a22 - a12 * a21;
  const double s = std::sqrt(0.5 * (f2 + std::sqrt(std::max(f2 * f2 - 4.0 * (det * det), 0.0))));
  return r * s * (1.0 + 1e-9) + 1e-12;
}

void clip_polygon(std::vector<Vec2>& pts, const HalfPlane2& h, std::vector<Vec2>& scratch) {
  const size_t m = pts.size();
  bool inside = true;
  for (const Vec2& p : pts) inside = inside && (p[0] * h.n0 + p[1] * h.n1 - h.c <= 0.0);
  if (inside) return;
  scratch.clear();
  for (size_t k = 0; k < m; ++k) {
    const Vec2& p = pts[k];
    const Vec2& q = pts[k + 1 == m ? 0 : k + 1];
    const double fp = p[0] * h.n0 + p[1] * h.n1 - h.c, fq = q[0] * h.n0 + q[1] * h.n1 - h.c;
    if (fp <= 0.0) scratch.push_back(p);
    if (fp * fq < 0.0) {
      const double t = fp / (fp - fq);
      scratch.emplace_back(p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]));
    }
  }
  pts.swap(scratch);
}

Error VoronoiSites::init(const Superquadric2* shapes, const Pose2* poses, int m) {
  if (m < 0) return Error::InvalidDimension;
  shapes_.assign(shapes, shapes + m);
  poses_.assign(poses, poses + m);
  centres_.resize(m);
  radii_.resize(m);
  for (int i = 0; i < m; ++i) {
    centres_[i] = poses[i].t;
    radii_[i] = disc_radius(shapes[i], poses[i]);
  }
  gid_.assign(m, 0);
  pairs_.clear();
  solved_order_.clear();
  stamp_.assign(m, 0u);
  query_ = 0;
  build_grid();
  return Error::None;
}

void VoronoiSites::build_grid() {
  const int m = size();
  double xlo = 0.0, xhi = 1.0, ylo = 0.0, yhi = 1.0;
  for (int i = 0; i < m; ++i) {
    const double x0 = centres_[i][0] - radii_[i], x1 = centres_[i][0] + radii_[i];
    const double y0 = centres_[i][1] - radii_[i], y1 = centres_[i][1] + radii_[i];
    xlo = i ? std::min(xlo, x0) : x0;
    xhi = i ? std::max(xhi, x1) : x1;
    ylo = i ? std::min(ylo, y0) : y0;
    yhi = i ? std::max(yhi, y1) : y1;
  }
  const double w = std::max(xhi - xlo, 1e-9), hgt = std::max(yhi - ylo, 1e-9);
  // about one centre a grid cell; at most 4 m + 16 cells
  gh_ = std::sqrt(w * hgt / std::max(m, 1));
  auto extent = [](double len, double h) { return std::max(1.0, std::ceil(len / h)); };
  while (extent(w, gh_) * extent(hgt, gh_) > 4.0 * m + 16.0) gh_ *= 1.5;
  gx0_ = xlo;
  gy0_ = ylo;
  nx_ = int(extent(w, gh_));
  ny_ = int(extent(hgt, gh_));
  std::vector<int> count(size_t(nx_) * ny_ + 1, 0);
  auto range = [&](int i, int& cx0, int& cx1, int& cy0, int& cy1) {
    const auto at = [](double v, double o, double h, int n) {
      return int(std::clamp(std::floor((v - o) / h), 0.0, double(n - 1)));
    };
    cx0 = at(centres_[i][0] - radii_[i], gx0_, gh_, nx_);
    cx1 = at(centres_[i][0] + radii_[i], gx0_, gh_, nx_);
    cy0 = at(centres_[i][1] - radii_[i], gy0_, gh_, ny_);
    cy1 = at(centres_[i][1] + radii_[i], gy0_, gh_, ny_);
  };
  for (int i = 0; i < m; ++i) {
    int cx0, cx1, cy0, cy1;
    range(i, cx0, cx1, cy0, cy1);
    for (int cy = cy0; cy <= cy1; ++cy)
      for (int cx = cx0; cx <= cx1; ++cx) ++count[size_t(cy) * nx_ + cx + 1];
  }
  for (size_t k = 1; k < count.size(); ++k) count[k] += count[k - 1];
  start_ = count;
  items_.assign(size_t(count.back()), 0);
  for (int i = 0; i < m; ++i) {
    int cx0, cx1, cy0, cy1;
    range(i, cx0, cx1, cy0, cy1);
    for (int cy = cy0; cy <= cy1; ++cy)
      for (int cx = cx0; cx <= cx1; ++cx) items_[size_t(count[size_t(cy) * nx_ + cx]++)] = i;
  }
}

template <class F>
void VoronoiSites::visit_box(double xlo, double xhi, double ylo, double yhi, F&& f) const {
  const auto at = [](double v, double o, double h, int n) {
    return int(std::clamp(std::floor((v - o) / h), 0.0, double(n - 1)));
  };
  const int cx0 = at(xlo, gx0_, gh_, nx_), cx1 = at(xhi, gx0_, gh_, nx_);
  const int cy0 = at(ylo, gy0_, gh_, ny_), cy1 = at(yhi, gy0_, gh_, ny_);
  for (int cy = cy0; cy <= cy1; ++cy)
    for (int cx = cx0; cx <= cx1; ++cx) {
      const size_t c = size_t(cy) * nx_ + cx;
      for (int k = start_[c]; k < start_[c + 1]; ++k) f(items_[size_t(k)]);
    }
}

const VoronoiPair& VoronoiSites::closest(int i, int j) {
  auto it = pairs_.find(key(i, j));
  if (it != pairs_.end()) return it->second;
  const ClosestPoints2 r = closest_points(shapes_[i], poses_[i], shapes_[j], poses_[j]);
  VoronoiPair p;
  p.distance = r.status == Status::Intersecting ? -r.penetration : r.distance;
  p.p_i = r.point_a;
  p.p_j = r.point_b;
  solved_order_.push_back({i, j});
  return pairs_.emplace(key(i, j), p).first->second;
}

HalfPlane2 VoronoiSites::plane(int i, int j) {
  const VoronoiPair& p = closest(i, j);
  const Vec2 &a = p.p_i, &b = p.p_j;
  if (gid_[i] != gid_[j])  // the proxy bisector HP_ij
    return {b[0] - a[0], b[1] - a[1], 0.5 * ((b[0] * b[0] + b[1] * b[1]) - (a[0] * a[0] + a[1] * a[1]))};
  // one group: normal to the centre offset, through the witness midpoint
  const double n0 = centres_[j][0] - centres_[i][0], n1 = centres_[j][1] - centres_[i][1];
  const double m0 = 0.5 * (a[0] + b[0]), m1 = 0.5 * (a[1] + b[1]);
  return {n0, n1, n0 * m0 + n1 * m1};
}

HalfPlane2 VoronoiSites::side(int i, int j) {
  const HalfPlane2 h = plane(std::min(i, j), std::max(i, j));
  return i < j ? h : HalfPlane2{-h.n0, -h.n1, -h.c};
}

void VoronoiSites::set_groups(const int* gid) { gid_.assign(gid, gid + size()); }

std::vector<std::array<int, 2>> VoronoiSites::touching(double tol, double slack) {
  const int m = size();
  std::vector<std::array<int, 2>> cand, out;
  if (m <= kVoronoiAllPairs) {
    for (int i = 0; i < m; ++i)
      for (int j = i + 1; j < m; ++j) cand.push_back({i, j});
  } else {
    for (int i = 0; i < m; ++i) {
      const double r = radii_[i] + tol + slack;
      const Vec2& c = centres_[i];
      ++query_;
      visit_box(c[0] - r, c[0] + r, c[1] - r, c[1] + r, [&](int j) {
        if (j <= i || stamp_[j] == query_) return;
        stamp_[j] = query_;
        const double gap = norm2(centres_[j][0] - c[0], centres_[j][1] - c[1]) - (radii_[i] + radii_[j]);
        if (gap <= tol + slack) cand.push_back({i, j});
      });
    }
    std::sort(cand.begin(), cand.end());
  }
  for (const auto& ij : cand)
    if (closest(ij[0], ij[1]).distance <= tol) out.push_back(ij);
  return out;
}

void VoronoiSites::nearest(int i, int k, std::vector<int>& out) {
  // square rings of grid cells round c_i: after ring r every unseen centre is >= r h away
  const Vec2& q = centres_[i];
  const int qx = int(std::clamp(std::floor((q[0] - gx0_) / gh_), 0.0, double(nx_ - 1)));
  const int qy = int(std::clamp(std::floor((q[1] - gy0_) / gh_), 0.0, double(ny_ - 1)));
  std::vector<std::pair<double, int>> found;
  ++query_;
  auto take = [&](int cx, int cy) {
    if (cx < 0 || cy < 0 || cx >= nx_ || cy >= ny_) return;
    const size_t c = size_t(cy) * nx_ + cx;
    for (int s = start_[c]; s < start_[c + 1]; ++s) {
      const int j = items_[size_t(s)];
      if (stamp_[j] == query_) continue;
      stamp_[j] = query_;
      const double dx = centres_[j][0] - q[0], dy = centres_[j][1] - q[1];
      found.emplace_back(dx * dx + dy * dy, j);
    }
  };
  const int rmax = std::max(nx_, ny_);
  for (int r = 0; r <= rmax; ++r) {
    for (int cx = qx - r; cx <= qx + r; ++cx) {
      take(cx, qy - r);
      if (r) take(cx, qy + r);
    }
    for (int cy = qy - r + 1; cy <= qy + r - 1; ++cy) {
      take(qx - r, cy);
      take(qx + r, cy);
    }
    if (int(found.size()) >= k) {
      std::nth_element(found.begin(), found.begin() + (k - 1), found.end());
      const double bound = r * gh_;
      if (found[size_t(k - 1)].first <= bound * bound) break;
    }
  }
  const size_t n = std::min(found.size(), size_t(k));
  std::partial_sort(found.begin(), found.begin() + n, found.end());
  out.clear();
  for (size_t s = 0; s < n; ++s) out.push_back(found[s].second);
}

void VoronoiSites::unproven(int i, const Poly& poly, double slack, std::vector<int>& out) {
  // j is proven redundant when |v - c_j| - r_j >= |v - c_i| + r_i + slack at every vertex v
  // (voronoi.py _Sites.unproven); a j failing it comes within reach of some vertex
  std::vector<double> reach(poly.size());
  for (size_t k = 0; k < poly.size(); ++k)
    reach[k] = norm2(poly[k][0] - centres_[i][0], poly[k][1] - centres_[i][1]) + radii_[i] + slack;
  out.clear();
  ++query_;
  for (size_t k = 0; k < poly.size(); ++k) {
    const Vec2& v = poly[k];
    visit_box(v[0] - reach[k], v[0] + reach[k], v[1] - reach[k], v[1] + reach[k], [&](int j) {
      if (j == i || stamp_[j] == query_) return;
      stamp_[j] = query_;
      for (size_t kk = 0; kk < poly.size(); ++kk) {
        const double D = norm2(poly[kk][0] - centres_[j][0], poly[kk][1] - centres_[j][1]) - radii_[j];
        if (!(D >= reach[kk])) {
          out.push_back(j);
          return;
        }
      }
    });
  }
  std::sort(out.begin(), out.end());
}

void VoronoiSites::clip_by(Poly& pts, int i, const int* js, int n) {
  Poly scratch;
  scratch.reserve(pts.size() + 2);
  for (int k = 0; k < n; ++k) clip_polygon(pts, side(i, js[k]), scratch);
}

void VoronoiSites::cell(int i, const Poly& rect, double slack, Poly& pts, std::vector<int>& keys) {
  const int m = size();
  keys.clear();
  pts = rect;
  if (m <= std::max(kVoronoiAllPairs, kVoronoiFirstNearest + 1)) {  // all of them
    for (int j = 0; j < m; ++j)
      if (j != i) keys.push_back(j);
    clip_by(pts, i, keys.data(), int(keys.size()));
    return;
  }
  std::vector<int> first, fresh, add;
  nearest(i, kVoronoiFirstNearest + 1, first);
  for (int j : first)
    if (j != i) keys.push_back(j);
  std::sort(keys.begin(), keys.end());
  clip_by(pts, i, keys.data(), int(keys.size()));
  int rounds = 1;
  while (!pts.empty()) {
    unproven(i, pts, slack, fresh);
    std::vector<std::pair<double, int>> gap;  // the nearest few first: their clips often prove the farther ones redundant
    for (int j : fresh)
      if (!std::binary_search(keys.begin(), keys.end(), j))
        gap.emplace_back(norm2(centres_[j][0] - centres_[i][0], centres_[j][1] - centres_[i][1]) - radii_[j], j);
    if (gap.empty()) break;
    const size_t nb = std::min(gap.size(), size_t(kVoronoiBatch));
    std::partial_sort(gap.begin(), gap.begin() + nb, gap.end());  // (gap, j): numpy's stable argsort of the sorted j
    add.clear();
    for (size_t s = 0; s < nb; ++s) add.push_back(gap[s].second);
    std::sort(add.begin(), add.end());
    clip_by(pts, i, add.data(), int(add.size()));
    keys.insert(keys.end(), add.begin(), add.end());
    std::sort(keys.begin(), keys.end());
    ++rounds;
  }
  if (rounds > 1) {  // redone in increasing j (the all-pairs construction's order)
    pts = rect;
    clip_by(pts, i, keys.data(), int(keys.size()));
  }
}

void VoronoiSites::cells(const double* ws, double slack, const HalfPlane2* walls, const int* wall_labels, int n_walls,
                         double side_tol, VoronoiCells& out) {
  const int m = size();
  double wscale = 1.0;
  for (int k = 0; k < 4; ++k) wscale = std::max(wscale, std::fabs(ws[k]));
  const Poly rect = {Vec2(ws[0], ws[2]), Vec2(ws[1], ws[2]), Vec2(ws[1], ws[3]), Vec2(ws[0], ws[3])};
  out = VoronoiCells{};
  out.counts.resize(m);
  out.key_counts.resize(m);
  Poly pts, scratch;
  std::vector<int> keys;
  std::vector<HalfPlane2> sides;
  std::vector<int> labels;
  for (int i = 0; i < m; ++i) {
    cell(i, rect, slack, pts, keys);
    for (int w = 0; w < n_walls; ++w) clip_polygon(pts, walls[w], scratch);
    out.counts[i] = int(pts.size());
    out.key_counts[i] = int(keys.size());
    out.keys.insert(out.keys.end(), keys.begin(), keys.end());
    for (const Vec2& v : pts) out.vertices.insert(out.vertices.end(), {v[0], v[1]});
    // sides (voronoi.py _shared_edges): the first half-plane (keys in order, walls last) holding both ends
    sides.clear();
    labels.clear();
    for (int j : keys) {
      sides.push_back(plane(std::min(i, j), std::max(i, j)));
      labels.push_back(j);
    }
    sides.insert(sides.end(), walls, walls + n_walls);
    labels.insert(labels.end(), wall_labels, wall_labels + n_walls);
    const size_t nv = pts.size();
    for (size_t a = 0; a < nv; ++a) {
      const Vec2 &p = pts[a], &q = pts[a + 1 == nv ? 0 : a + 1];
      const double d0 = q[0] - p[0], d1 = q[1] - p[1];
      if (!(std::sqrt(d0 * d0 + d1 * d1) >= 1e-12)) continue;
      int other = -1;
      for (size_t s = 0; s < sides.size(); ++s) {
        const HalfPlane2& h = sides[s];
        const double bound = side_tol * (std::max(norm2(h.n0, h.n1), 1e-300) * wscale);
        if (std::fabs(h.n0 * p[0] + h.n1 * p[1] - h.c) <= bound && std::fabs(h.n0 * q[0] + h.n1 * q[1] - h.c) <= bound) {
          other = labels[s];
          break;
        }
      }
      out.edges.insert(out.edges.end(), {p[0], p[1], q[0], q[1]});
      out.edge_cells.insert(out.edge_cells.end(), {i, other});
    }
  }
}

namespace {

/// Ends merged point by point (voronoi.py _merge_points' definition): of[a] is the node of point a.
void merge_points(const double* X, int n, double tol, std::vector<double>& nodes, std::vector<int>& of) {
  struct CellHash {
    size_t operator()(const std::pair<std::int64_t, std::int64_t>& c) const noexcept {
      return std::hash<std::int64_t>()(c.first * 0x9E3779B97F4A7C15LL ^ c.second);
    }
  };
  std::unordered_map<std::pair<std::int64_t, std::int64_t>, std::vector<int>, CellHash> grid;
  grid.reserve(size_t(n));
  nodes.clear();
  of.assign(size_t(n), -1);
  for (int a = 0; a < n; ++a) {
    const double x = X[2 * a], y = X[2 * a + 1];
    const auto cx = std::int64_t(std::floor(x / tol)), cy = std::int64_t(std::floor(y / tol));
    int found = -1;
    for (int dx = -1; dx <= 1 && found < 0; ++dx)
      for (int dy = -1; dy <= 1 && found < 0; ++dy) {
        const auto it = grid.find({cx + dx, cy + dy});
        if (it == grid.end()) continue;
        for (int k : it->second)
          if (std::hypot(x - nodes[2 * size_t(k)], y - nodes[2 * size_t(k) + 1]) <= tol) {
            found = k;
            break;
          }
      }
    if (found < 0) {
      found = int(nodes.size() / 2);
      nodes.insert(nodes.end(), {x, y});
      grid[{cx, cy}].push_back(found);
    }
    of[size_t(a)] = found;
  }
}

/// Node grid for the T-junction candidates: cell (cx, cy) holds item[start[c] .. start[c + 1]).
struct NodeGrid {
  double x0 = 0.0, y0 = 0.0, h = 1.0;
  int nx = 1, ny = 1;
  std::vector<int> start, item;
  int at(double v, double o, int n) const { return int(std::clamp(std::floor((v - o) / h), 0.0, double(n - 1))); }
  void build(const std::vector<double>& P) {
    const int n = int(P.size() / 2);
    double xlo = P[0], xhi = P[0], ylo = P[1], yhi = P[1];
    for (int k = 1; k < n; ++k) {
      xlo = std::min(xlo, P[2 * size_t(k)]);
      xhi = std::max(xhi, P[2 * size_t(k)]);
      ylo = std::min(ylo, P[2 * size_t(k) + 1]);
      yhi = std::max(yhi, P[2 * size_t(k) + 1]);
    }
    const double w = std::max(xhi - xlo, 1e-9), hh = std::max(yhi - ylo, 1e-9);
    h = std::sqrt(w * hh / n);
    while (std::ceil(w / h) * std::ceil(hh / h) > 2.0 * n + 16.0) h *= 1.5;
    x0 = xlo;
    y0 = ylo;
    nx = std::max(1, int(std::ceil(w / h)));
    ny = std::max(1, int(std::ceil(hh / h)));
    std::vector<int> cellof(static_cast<size_t>(n));
    start.assign(size_t(nx) * ny + 1, 0);
    for (int k = 0; k < n; ++k) {
      cellof[size_t(k)] = at(P[2 * size_t(k) + 1], y0, ny) * nx + at(P[2 * size_t(k)], x0, nx);
      ++start[size_t(cellof[size_t(k)]) + 1];
    }
    for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
    std::vector<int> fill(start.begin(), start.end() - 1);
    item.assign(size_t(n), 0);
    for (int k = 0; k < n; ++k) item[size_t(fill[size_t(cellof[size_t(k)])]++)] = k;
  }
};

}  // namespace

void voronoi_graph(const double* edges, const unsigned char* flags, const unsigned char* keep, int E, double tol,
                   VoronoiGraph& out) {
  std::vector<double> ends;
  std::vector<unsigned char> fl;
  for (int e = 0; e < E; ++e)
    if (keep[e]) {
      ends.insert(ends.end(), edges + 4 * size_t(e), edges + 4 * size_t(e) + 4);
      fl.push_back(flags[e]);
    }
  std::vector<int> of;
  merge_points(ends.data(), int(ends.size() / 2), tol, out.nodes, of);
  const std::vector<double>& P = out.nodes;
  NodeGrid grid;
  if (!P.empty()) grid.build(P);
  // pieces (u, v, flag): every segment split at the nodes strictly inside it, in order along it
  std::vector<std::array<int, 3>> pieces;
  std::vector<std::pair<double, int>> inside;
  for (size_t e = 0; e < fl.size(); ++e) {
    const int u = of[2 * e], v = of[2 * e + 1];
    if (u == v) continue;
    const double pu0 = P[2 * size_t(u)], pu1 = P[2 * size_t(u) + 1];
    const double d0 = P[2 * size_t(v)] - pu0, d1 = P[2 * size_t(v) + 1] - pu1;
    const double L2 = d0 * d0 + d1 * d1, r = 0.5 * std::hypot(d0, d1) + 2.0 * tol;
    const double m0 = pu0 + 0.5 * d0, m1 = pu1 + 0.5 * d1;
    inside.clear();
    for (int cy = grid.at(m1 - r, grid.y0, grid.ny); cy <= grid.at(m1 + r, grid.y0, grid.ny); ++cy)
      for (int cx = grid.at(m0 - r, grid.x0, grid.nx); cx <= grid.at(m0 + r, grid.x0, grid.nx); ++cx) {
        const size_t c = size_t(cy) * grid.nx + cx;
        for (int s = grid.start[c]; s < grid.start[c + 1]; ++s) {
          const int k = grid.item[size_t(s)];
          const double w0 = P[2 * size_t(k)] - pu0, w1 = P[2 * size_t(k) + 1] - pu1;
          const double t = (w0 * d0 + w1 * d1) / L2;
          const double off = std::fabs(w0 * d1 - w1 * d0) / std::sqrt(L2);
          if (t > 1e-9 && t < 1 - 1e-9 && off <= tol) inside.emplace_back(t, k);
        }
      }
    std::sort(inside.begin(), inside.end());  // along the segment; ties by node
    int a = u;
    for (const auto& tk : inside) {
      pieces.push_back({std::min(a, tk.second), std::max(a, tk.second), fl[e]});
      a = tk.second;
    }
    pieces.push_back({std::min(a, v), std::max(a, v), fl[e]});
  }
  // distinct undirected pieces, each flagged when every copy was
  std::sort(pieces.begin(), pieces.end());
  out.segs.clear();
  out.inner.clear();
  for (size_t k = 0; k < pieces.size(); ++k) {
    if (k && pieces[k][0] == pieces[k - 1][0] && pieces[k][1] == pieces[k - 1][1]) continue;
    out.segs.insert(out.segs.end(), {pieces[k][0], pieces[k][1]});
    out.inner.push_back(pieces[k][2]);  // sorted (u, v, flag): the first copy has the smallest flag
  }
}

}  // namespace sqam
