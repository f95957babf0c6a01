// Bindings of the global planner's Voronoi cells (voronoi_cells.hpp); used by
// python/sqam_tools/planner/voronoi.py's build_voronoi.
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/voronoi_cells.hpp>

#include <string>
#include <vector>

#include "arrays.hpp"
#include "bind.hpp"

namespace sqam::bind {
namespace {

std::unique_ptr<VoronoiSites> make_sites(const std::vector<Superquadric2>& shapes, const py::handle& poses) {
  const py::ssize_t m = py::ssize_t(shapes.size());
  const Arr po = array_of(poses, "poses", {m, 3, 3}, Entries::Any);
  std::vector<Pose2> p(static_cast<size_t>(m));
  for (py::ssize_t k = 0; k < m; ++k) p[size_t(k)] = pose_at<2>(po.data() + 9 * k, "poses", {k});
  auto s = std::make_unique<VoronoiSites>();
  raise_error(s->init(shapes.data(), p.data(), int(m)), "VoronoiSites");
  return s;
}

void check_pair(const VoronoiSites& s, int i, int j) {
  if (!(0 <= i && i < j && j < s.size())) fail("VoronoiSites: need 0 <= i < j < ", s.size(), ", got (", i, ", ", j, ")");
}

template <class T>
py::array_t<T> array_from(const std::vector<T>& v, std::vector<py::ssize_t> shape) {
  py::array_t<T> out(shape);
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

py::dict cells_py(VoronoiSites& s, const py::handle& workspace, double slack, const py::handle& walls,
                  const py::handle& wall_labels, double side_tol) {
  const Arr ws = array_of(workspace, "workspace", {4});
  const Arr w = array_of(walls, "walls", {kAny, 3});
  const py::ssize_t nw = w.shape(0);
  const auto lab = py::array_t<int, py::array::c_style | py::array::forcecast>::ensure(wall_labels);
  if (!lab || lab.ndim() != 1 || lab.shape(0) != nw) fail("wall_labels: expected ", nw, " integers");
  std::vector<HalfPlane2> hp(static_cast<size_t>(nw));
  for (py::ssize_t k = 0; k < nw; ++k) hp[size_t(k)] = {w.data()[3 * k], w.data()[3 * k + 1], w.data()[3 * k + 2]};
  VoronoiCells c;
  s.cells(ws.data(), slack, hp.data(), lab.data(), int(nw), side_tol, c);
  const py::ssize_t E = py::ssize_t(c.edge_cells.size() / 2);
  py::dict d;
  d["vertices"] = array_from(c.vertices, {py::ssize_t(c.vertices.size() / 2), 2});
  d["counts"] = array_from(c.counts, {py::ssize_t(c.counts.size())});
  d["keys"] = array_from(c.keys, {py::ssize_t(c.keys.size())});
  d["key_counts"] = array_from(c.key_counts, {py::ssize_t(c.key_counts.size())});
  d["edges"] = array_from(c.edges, {E, 2, 2});
  d["edge_cells"] = array_from(c.edge_cells, {E, 2});
  return d;
}

py::tuple solved_py(const VoronoiSites& s) {
  const auto& keys = s.solved_keys();
  const py::ssize_t n = py::ssize_t(keys.size());
  py::array_t<int> ij({n, py::ssize_t(2)});
  py::array_t<double> d(n), pi({n, py::ssize_t(2)}), pj({n, py::ssize_t(2)});
  for (py::ssize_t k = 0; k < n; ++k) {
    const VoronoiPair& p = s.solved(int(k));
    ij.mutable_at(k, 0) = keys[size_t(k)][0];
    ij.mutable_at(k, 1) = keys[size_t(k)][1];
    d.mutable_at(k) = p.distance;
    for (int c = 0; c < 2; ++c) {
      pi.mutable_at(k, c) = p.p_i[c];
      pj.mutable_at(k, c) = p.p_j[c];
    }
  }
  return py::make_tuple(ij, d, pi, pj);
}

/// voronoi_graph over numpy arrays: (nodes (N, 2), segs (K, 2), inner (K,)).
py::tuple graph_py(const py::handle& edges, const py::handle& inner, const py::handle& keep, double tol) {
  const Arr e = array_of(edges, "edges", {kAny, 2, 2});
  const py::ssize_t E = e.shape(0);
  using Bools = py::array_t<bool, py::array::c_style | py::array::forcecast>;
  const Bools fl = Bools::ensure(inner), kp = Bools::ensure(keep);
  if (!fl || fl.ndim() != 1 || fl.shape(0) != E) fail("inner: expected ", E, " flags");
  if (!kp || kp.ndim() != 1 || kp.shape(0) != E) fail("keep: expected ", E, " flags");
  static_assert(sizeof(bool) == 1, "numpy bools are bytes");
  VoronoiGraph g;
  voronoi_graph(e.data(), reinterpret_cast<const unsigned char*>(fl.data()),
                reinterpret_cast<const unsigned char*>(kp.data()), int(E), tol, g);
  py::array_t<bool> in(py::ssize_t(g.inner.size()));
  std::copy(g.inner.begin(), g.inner.end(), in.mutable_data());
  return py::make_tuple(array_from(g.nodes, {py::ssize_t(g.nodes.size() / 2), 2}),
                        array_from(g.segs, {py::ssize_t(g.segs.size() / 2), 2}), in);
}

}  // namespace

void bind_voronoi(py::module_& m) {
  py::class_<VoronoiSites>(m, "VoronoiSites",
                           "The global planner's obstacle sites: bounding discs, closest points (solved on first use) "
                           "and SQ-proxy Voronoi cells (voronoi_cells.hpp)")
      .def(py::init(&make_sites), py::arg("shapes"), py::arg("poses"),
           "shapes: list of Superquadric2; poses: (m, 3, 3) homogeneous poses")
      .def_property_readonly("size", &VoronoiSites::size)
      .def_property_readonly("centres",
                             [](const VoronoiSites& s) {
                               py::array_t<double> out({py::ssize_t(s.size()), py::ssize_t(2)});
                               for (int i = 0; i < s.size(); ++i)
                                 for (int c = 0; c < 2; ++c) out.mutable_at(i, c) = s.centre(i)[c];
                               return out;
                             })
      .def_property_readonly("radii",
                             [](const VoronoiSites& s) {
                               py::array_t<double> out(py::ssize_t(s.size()));
                               for (int i = 0; i < s.size(); ++i) out.mutable_at(i) = s.radius(i);
                               return out;
                             })
      .def(
          "closest",
          [](VoronoiSites& s, int i, int j) {
            check_pair(s, i, j);
            const VoronoiPair& p = s.closest(i, j);
            return py::make_tuple(p.distance, py::array_t<double>(2, p.p_i.data()), py::array_t<double>(2, p.p_j.data()));
          },
          py::arg("i"), py::arg("j"), "(distance, p_i, p_j) of the SQs i < j (distance = -penetration if they overlap)")
      .def(
          "plane",
          [](VoronoiSites& s, int i, int j) {
            check_pair(s, i, j);
            const HalfPlane2 h = s.plane(i, j);
            const double n[2] = {h.n0, h.n1};
            return py::make_tuple(py::array_t<double>(2, n), h.c);
          },
          py::arg("i"), py::arg("j"), "(n, c): cell i is n.x <= c (after set_groups)")
      .def(
          "touching",
          [](VoronoiSites& s, double tol, double slack) {
            const auto pairs = s.touching(tol, slack);
            py::array_t<int> out({py::ssize_t(pairs.size()), py::ssize_t(2)});
            for (size_t k = 0; k < pairs.size(); ++k) {
              out.mutable_at(py::ssize_t(k), 0) = pairs[k][0];
              out.mutable_at(py::ssize_t(k), 1) = pairs[k][1];
            }
            return out;
          },
          py::arg("tol"), py::arg("slack"), "(k, 2) pairs i < j at closest-point distance <= tol, sorted")
      .def(
          "set_groups",
          [](VoronoiSites& s, const py::handle& gid) {
            const auto g = py::array_t<int, py::array::c_style | py::array::forcecast>::ensure(gid);
            if (!g || g.ndim() != 1 || g.shape(0) != s.size()) fail("set_groups: expected ", s.size(), " group indices");
            s.set_groups(g.data());
          },
          py::arg("gid"))
      .def("cells", &cells_py, py::arg("workspace"), py::arg("slack"), py::arg("walls"), py::arg("wall_labels"),
           py::arg("side_tol") = 1e-9,
           "dict of vertices (V, 2), counts (m,), keys (K,), key_counts (m,), edges (E, 2, 2), edge_cells (E, 2)")
      .def("solved", &solved_py, "(ij (k, 2), distance (k,), p_i (k, 2), p_j (k, 2)) of the solved pairs, in order");
  m.def("voronoi_graph", &graph_py, py::arg("edges"), py::arg("inner"), py::arg("keep"), py::arg("tol"),
        "The search graph of cell sides (voronoi_cells.hpp voronoi_graph): (nodes (N, 2), segs (K, 2), inner (K,))");
}

}  // namespace sqam::bind
