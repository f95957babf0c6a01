// Bindings of the superquadric kernels and proximity routines, vectorized over (N, d) arrays.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/proximity.hpp>
#include <sqam/superquadric.hpp>

#include <cmath>
#include <optional>

#include "arrays.hpp"
#include "bind.hpp"

namespace sqam::bind {
namespace {

py::array_t<double> make(const std::vector<py::ssize_t>& shape) { return py::array_t<double>(shape); }

/// Output of shape (N, tail...) or (tail...) for a single row.
py::array_t<double> out_array(const Rows& r, std::vector<py::ssize_t> tail) {
  if (!r.single) tail.insert(tail.begin(), r.n);
  if (tail.empty()) return py::array_t<double>(std::vector<py::ssize_t>{});
  return make(tail);
}

/// A pose argument: None is the identity; otherwise checked (arrays.hpp pose_of).
template <class SQ>
typename SQ::Pose pose_from(const py::object& obj, const char* name) {
  if (obj.is_none()) return typename SQ::Pose{};
  return pose_of<SQ::Dim>(obj, name);
}

/// eval over rows: returns (h, G, F, grad_h, hess_h); derivative arrays are None below `order`.
template <class SQ>
py::tuple eval_rows(const SQ& sq, const py::handle& pts, int order, const py::object& pose_obj) {
  constexpr int D = SQ::Dim;
  if (order < 0 || order > 2) fail("order must be 0, 1 or 2, got ", order);
  const Rows r = as_rows(pts, D, "points");
  const bool posed = !pose_obj.is_none();
  const typename SQ::Pose pose = pose_from<SQ>(pose_obj, "pose");
  py::array_t<double> h = out_array(r, {}), G = out_array(r, {}), F = out_array(r, {});
  py::array_t<double> g = out_array(r, {D}), H = out_array(r, {D, D});
  double *ph = h.mutable_data(), *pG = G.mutable_data(), *pF = F.mutable_data();
  double *pg = g.mutable_data(), *pH = H.mutable_data();
  typename SQ::Eval ev;
  for (py::ssize_t i = 0; i < r.n; ++i) {
    const Eigen::Map<const Eigen::Matrix<double, D, 1>> x(r.row(i, D));
    if (posed) sq.eval_world(pose, x, ev, order);
    else sq.eval(x, ev, order);
    ph[i] = ev.h;
    pG[i] = ev.G;
    pF[i] = ev.F;
    for (int k = 0; k < D; ++k) pg[i * D + k] = ev.grad_h[k];
    for (int k = 0; k < D * D; ++k) pH[i * D * D + k] = ev.hess_h(k / D, k % D);
  }
  return py::make_tuple(h, G, F, order >= 1 ? py::object(g) : py::none(), order >= 2 ? py::object(H) : py::none());
}

template <class SQ, class Fn>
py::array_t<double> map_rows(const py::handle& in, int din, int dout, const char* name, Fn fn) {
  const Rows r = as_rows(in, din, name);
  py::array_t<double> out = out_array(r, {dout});
  double* po = out.mutable_data();
  for (py::ssize_t i = 0; i < r.n; ++i) fn(r.row(i, din), po + i * dout);
  return out;
}

template <class SQ>
py::array_t<double> apply_pose(const typename SQ::Pose& p, py::array_t<double> pts, bool vectors) {
  constexpr int D = SQ::Dim;
  const py::ssize_t n = pts.size() / D;
  double* d = pts.mutable_data();
  for (py::ssize_t i = 0; i < n; ++i) {
    Eigen::Map<Eigen::Matrix<double, D, 1>> x(d + i * D);
    x = vectors ? Eigen::Matrix<double, D, 1>(p.R * x) : Eigen::Matrix<double, D, 1>(p.R * x + p.t);
  }
  return pts;
}

template <class SQ>
void bind_common(py::class_<SQ>& c) {
  constexpr int D = SQ::Dim;
  using Vec = Eigen::Matrix<double, D, 1>;
  c.def("eval", &eval_rows<SQ>, py::arg("points"), py::arg("order") = 2, py::arg("pose") = py::none(),
        "Evaluate at points (SQ frame, or world frame when `pose` is given). Returns (h, G, F, grad_h, hess_h).")
      .def(
          "surface_radial",
          [](const SQ& sq, const py::handle& d, const py::object& pose) {
            py::array_t<double> out = map_rows<SQ>(d, D, D, "directions", [&](const double* in, double* o) {
              const Eigen::Map<const Vec> v(in);
              if (v.squaredNorm() == 0.0) fail("directions: a zero direction has no surface point");
              Eigen::Map<Vec>{o} = sq.surface_radial(v);
            });
            return pose.is_none() ? out : apply_pose<SQ>(pose_from<SQ>(pose, "pose"), out, false);
          },
          py::arg("directions"), py::arg("pose") = py::none())
      .def(
          "normal",
          [](const SQ& sq, const py::handle& x, const py::object& pose) {
            const typename SQ::Pose p = pose_from<SQ>(pose, "pose");
            return map_rows<SQ>(x, D, D, "points", [&](const double* in, double* o) {
              const Vec local = p.R.transpose() * (Eigen::Map<const Vec>(in) - p.t);
              Eigen::Map<Vec>{o} = p.R * sq.normal(local);
            });
          },
          py::arg("points"), py::arg("pose") = py::none())
      .def_property_readonly("a", [](const SQ& sq) { return Vec(sq.a()); })
      .def_property_readonly("dim", [](const SQ&) { return D; });
}

ProximitySettings proximity_settings(int max_iterations, double tolerance) {
  if (max_iterations < 0) fail("max_iterations must be >= 0, got ", max_iterations);
  if (!(tolerance > 0.0)) fail("tolerance must be > 0, got ", tolerance);
  ProximitySettings st;
  st.max_iterations = max_iterations;
  st.tolerance = tolerance;
  return st;
}

template <class SQ>
py::object closest_py(const SQ& a, const py::object& pa, const SQ& b, const py::object& pb,
                      const py::object& warm, int max_iterations, double tolerance) {
  constexpr int D = SQ::Dim;
  const ProximitySettings st = proximity_settings(max_iterations, tolerance);
  ProximityWarmStart<D> w;
  if (!warm.is_none()) {
    // Validate here: a NaN warm start would otherwise come back as a silent invalid_input status.
    if (!py::isinstance<py::sequence>(warm) || py::len(warm) != 2)
      fail("warm_start: expected a pair (dir_a, dir_b) as returned in .warm_start, got ", py::repr(warm).cast<std::string>());
    const py::sequence seq = warm;
    w.dir_a = finite_vec<D>(seq[0], "warm_start[0]");
    w.dir_b = finite_vec<D>(seq[1], "warm_start[1]");
    w.valid = true;
  }
  const auto res = closest_points(a, pose_from<SQ>(pa, "pose_a"), b, pose_from<SQ>(pb, "pose_b"),
                                  warm.is_none() ? nullptr : &w, st);
  return py::cast(res);
}

template <class SQ>
py::object proxy_py(const SQ& a, const py::object& pa, const SQ& b, const py::object& pb, const py::object& warm,
                    int max_iterations, double tolerance) {
  constexpr int D = SQ::Dim;
  const ProximitySettings st = proximity_settings(max_iterations, tolerance);
  std::optional<Eigen::Matrix<double, D, 1>> w;
  if (!warm.is_none()) w = finite_vec<D>(warm, "warm_start");
  const auto res = critical_proxy(a, pose_from<SQ>(pa, "pose_a"), b, pose_from<SQ>(pb, "pose_b"),
                                  w ? &*w : nullptr, st);
  return py::cast(res);
}

template <int D>
void bind_results(py::module_& m, const char* cp_name, const char* px_name) {
  using CP = ClosestPointsResult<D>;
  using PX = CriticalProxyResult<D>;
  py::class_<CP>(m, cp_name)
      .def_readonly("status", &CP::status)
      .def_readonly("error", &CP::error)
      .def_readonly("distance", &CP::distance)
      .def_readonly("penetration", &CP::penetration)
      .def_readonly("point_a", &CP::point_a)
      .def_readonly("point_b", &CP::point_b)
      .def_readonly("normal", &CP::normal)
      .def_readonly("iterations", &CP::iterations)
      .def_property_readonly("warm_start", [](const CP& r) { return py::make_tuple(r.warm.dir_a, r.warm.dir_b); });
  py::class_<PX>(m, px_name)
      .def_readonly("status", &PX::status)
      .def_readonly("error", &PX::error)
      .def_readonly("h", &PX::h)
      .def_readonly("point", &PX::point)
      .def_readonly("point_local", &PX::point_local)
      .def_readonly("point_in_b", &PX::point_in_b)
      .def_readonly("gamma", &PX::gamma)
      .def_readonly("iterations", &PX::iterations)
      .def_readonly("decrement", &PX::decrement)
      .def_property_readonly("warm_start", [](const PX& r) { return r.point_local; });
}

/// set_clearance at each frame k: A[i] at poses_a[k, i] (K, len(A), 4, 4) against the fixed B.
py::dict set_clearance_py(const std::vector<Superquadric3>& A, const py::handle& poses_a,
                          const std::vector<std::pair<Superquadric3, py::object>>& B, double exact_below) {
  check_exact_below(exact_below, "set_clearance");
  const py::ssize_t na = py::ssize_t(A.size());
  const Arr P = array_of(poses_a, "set_clearance: poses_a", {kAny, na, 4, 4}, Entries::Any);
  std::vector<Superquadric3> SB;
  std::vector<Pose3> PB;
  obstacles_of(B, "set_clearance: B", SB, PB);
  const py::ssize_t K = P.shape(0);
  ClearanceArrays out(K);
  std::vector<Pose3> PA(A.size());
  for (py::ssize_t k = 0; k < K; ++k) {
    for (py::ssize_t i = 0; i < na; ++i) PA[i] = pose_at<3>(P.data() + 16 * (k * na + i), "set_clearance: poses_a", {k, i});
    out.set(k, set_clearance(A.data(), PA.data(), int(na), SB.data(), PB.data(), int(SB.size()), exact_below));
  }
  return out.dict("point_a", "point_b");
}

}  // namespace

void bind_geometry(py::module_& m) {
  m.attr("EPS_MIN") = kEpsMin;
  m.attr("EPS_MAX") = kEpsMax;

  py::class_<Superquadric2> s2(m, "Superquadric2", "2D superquadric (a1, a2, eps), eq. 3-4 in the plane");
  s2.def(py::init([](const Vec2& a, double eps) {
           Superquadric2 sq;
           raise_if(sq.init(a, eps), "Superquadric2");
           return sq;
         }),
         py::arg("a"), py::arg("eps"))
      .def_property_readonly("eps", [](const Superquadric2& s) { return s.eps(); })
      .def(
          "surface",
          [](const Superquadric2& sq, const py::handle& g, const py::object& pose) {
            py::array_t<double> out = map_rows<Superquadric2>(g, 1, 2, "gamma", [&](const double* in, double* o) {
              Eigen::Map<Vec2>{o} = sq.surface(in[0]);
            });
            return pose.is_none() ? out : apply_pose<Superquadric2>(pose_of<2>(pose, "pose"), out, false);
          },
          py::arg("gamma"), py::arg("pose") = py::none())
      .def("surface_derivative",
           [](const Superquadric2& sq, const py::handle& g) {
             return map_rows<Superquadric2>(g, 1, 2, "gamma", [&](const double* in, double* o) {
               Eigen::Map<Vec2>{o} = sq.surface_derivative(in[0]);
             });
           })
      .def("gamma_of", [](const Superquadric2& sq, const py::handle& p) {
        return map_rows<Superquadric2>(p, 2, 1, "points", [&](const double* in, double* o) {
          o[0] = sq.gamma_of(Eigen::Map<const Vec2>(in));
        });
      });
  bind_common(s2);

  py::class_<Superquadric3> s3(m, "Superquadric3", "3D superquadric (a1, a2, a3, eps1, eps2), eq. 3-4");
  s3.def(py::init([](const Vec3& a, double e1, double e2) {
           Superquadric3 sq;
           raise_if(sq.init(a, e1, e2), "Superquadric3");
           return sq;
         }),
         py::arg("a"), py::arg("eps1"), py::arg("eps2"))
      .def_property_readonly("eps", [](const Superquadric3& s) { return Vec2(s.eps1(), s.eps2()); })
      .def(
          "surface",
          [](const Superquadric3& sq, const py::handle& g, const py::object& pose) {
            py::array_t<double> out = map_rows<Superquadric3>(g, 2, 3, "gamma", [&](const double* in, double* o) {
              Eigen::Map<Vec3>{o} = sq.surface(Eigen::Map<const Vec2>(in));
            });
            return pose.is_none() ? out : apply_pose<Superquadric3>(pose_of<3>(pose, "pose"), out, false);
          },
          py::arg("gamma"), py::arg("pose") = py::none())
      .def("surface_derivative",
           [](const Superquadric3& sq, const py::handle& g) {
             return map_rows<Superquadric3>(g, 2, 6, "gamma", [&](const double* in, double* o) {
               Eigen::Map<Eigen::Matrix<double, 3, 2, Eigen::RowMajor>>{o} = sq.surface_derivative(Eigen::Map<const Vec2>(in));
             });
           })
      .def("gamma_of", [](const Superquadric3& sq, const py::handle& p) {
        return map_rows<Superquadric3>(p, 3, 2, "points", [&](const double* in, double* o) {
          Eigen::Map<Vec2>{o} = sq.gamma_of(Eigen::Map<const Vec3>(in));
        });
      });
  bind_common(s3);

  bind_results<2>(m, "ClosestPoints2", "CriticalProxy2");
  bind_results<3>(m, "ClosestPoints3", "CriticalProxy3");

  m.def("set_clearance", &set_clearance_py, py::arg("A"), py::arg("poses_a"), py::arg("B"), py::arg("exact_below"),
        "set_clearance (proximity.hpp) per frame: dict of distance (K,), pair (K, 2), point_a / point_b (K, 3), exact (K,)");
  m.def("closest_points", &closest_py<Superquadric2>, py::arg("sq_a"), py::arg("pose_a"), py::arg("sq_b"),
        py::arg("pose_b"), py::arg("warm_start") = py::none(), py::arg("max_iterations") = 40,
        py::arg("tolerance") = 1e-12);
  m.def("closest_points", &closest_py<Superquadric3>, py::arg("sq_a"), py::arg("pose_a"), py::arg("sq_b"),
        py::arg("pose_b"), py::arg("warm_start") = py::none(), py::arg("max_iterations") = 40,
        py::arg("tolerance") = 1e-12);
  m.def("critical_proxy", &proxy_py<Superquadric2>, py::arg("sq_a"), py::arg("pose_a"), py::arg("sq_b"),
        py::arg("pose_b"), py::arg("warm_start") = py::none(), py::arg("max_iterations") = 40,
        py::arg("tolerance") = 1e-12);
  m.def("critical_proxy", &proxy_py<Superquadric3>, py::arg("sq_a"), py::arg("pose_a"), py::arg("sq_b"),
        py::arg("pose_b"), py::arg("warm_start") = py::none(), py::arg("max_iterations") = 40,
        py::arg("tolerance") = 1e-12);
}

}  // namespace sqam::bind
