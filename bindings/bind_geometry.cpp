// Bindings of the superquadric kernels and proximity routines, vectorized over (N, d) arrays.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <sqam/proximity.hpp>
#include <sqam/superquadric.hpp>

#include <cmath>
#include <cstdint>
#include <optional>
#include <vector>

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
      .def(
          "support",
          [](const SQ& sq, const py::handle& v, const py::object& pose) {
            const typename SQ::Pose p = pose_from<SQ>(pose, "pose");
            const Rows r = as_rows(v, D, "directions");
            py::array_t<double> val = out_array(r, {}), pts = out_array(r, {D});
            double *pv = val.mutable_data(), *pp = pts.mutable_data();
            for (py::ssize_t i = 0; i < r.n; ++i) {
              const Vec vw = Eigen::Map<const Vec>(r.row(i, D));
              Vec x;
              pv[i] = sq.support(Vec(p.R.transpose() * vw), &x) + vw.dot(p.t);
              Eigen::Map<Vec>(pp + i * D) = p.R * x + p.t;
            }
            return py::make_tuple(val, pts);
          },
          py::arg("directions"), py::arg("pose") = py::none(),
          "Support function max over the SQ of v . x and a maximizer (world frame when posed).")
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
      .def_readonly("lower_bound", &CP::lower_bound)
      .def_readonly("certificate", &CP::certificate)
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
      .def_readonly("h_lower", &PX::h_lower)
      .def_readonly("certificate", &PX::certificate)
      .def_property_readonly("warm_start", [](const PX& r) { return r.point_local; });
}

/// Poses for a batch: (N, n, n) or one (n, n) shared by every pair, each checked as pose_at does
/// (a bad one raises ValueError naming it, e.g. poses_b[3]).
template <class SQ>
struct PoseBatch {
  std::vector<typename SQ::Pose> poses;
  bool shared = false;
  const typename SQ::Pose& operator[](py::ssize_t i) const { return poses[shared ? 0 : i]; }
};

/// The poses of `obj`; n is the batch size so far (-1: not yet known) and becomes this one's.
template <class SQ>
PoseBatch<SQ> pose_batch(const py::object& obj, const char* name, py::ssize_t& n) {
  constexpr int D = SQ::Dim, m = D + 1;
  PoseBatch<SQ> out;
  const Arr arr = array_of(obj, name);
  if (has_shape(arr, {m, m})) {
    out.shared = true;
    out.poses.push_back(pose_at<D>(arr.data(), name));
    return out;
  }
  if (!has_shape(arr, {kAny, m, m}))
    fail(name, ": expected shape (N, ", m, ", ", m, ") or (", m, ", ", m, "), got ", shape_str(arr));
  if (n >= 0 && arr.shape(0) != n) fail(name, ": ", arr.shape(0), " poses, but the other argument has ", n);
  n = arr.shape(0);
  out.poses.resize(static_cast<size_t>(n));
  for (py::ssize_t i = 0; i < n; ++i) out.poses[static_cast<size_t>(i)] = pose_at<D>(arr.data() + i * m * m, name, {i});
  return out;
}

/// Optional (N, D) warm-start rows (kept alive in `keep`); a row of zeros means "no warm start"
/// for that pair.
const double* warm_rows(const py::object& obj, py::ssize_t n, int D, const char* name, Arr& keep) {
  if (obj.is_none()) return nullptr;
  const Rows r = as_rows(obj, D, name);
  if (r.n != n) fail(name, ": ", r.n, " rows for ", n, " pairs");
  keep = r.arr;
  return keep.data();
}

/// closest_points over N pairs in one call: arrays in, arrays out (a dict of them).
template <class SQ>
py::dict closest_many_py(const SQ& a, const py::object& pa, const SQ& b, const py::object& pb,
                         const py::object& warm, int max_iterations, double tolerance) {
  constexpr int D = SQ::Dim;
  using Vec = Eigen::Matrix<double, D, 1>;
  const ProximitySettings st = proximity_settings(max_iterations, tolerance);
  py::ssize_t n = -1;
  const PoseBatch<SQ> A = pose_batch<SQ>(pa, "poses_a", n);
  const PoseBatch<SQ> B = pose_batch<SQ>(pb, "poses_b", n);
  if (n < 0) n = 1;
  Arr keep_a, keep_b;
  const double *wa = nullptr, *wb = nullptr;
  if (!warm.is_none()) {
    if (!py::isinstance<py::sequence>(warm) || py::len(warm) != 2)
      fail("warm_start: expected a pair (dir_a, dir_b) of (N, d) arrays as returned in .warm_start, got ",
           py::repr(warm).cast<std::string>());
    const py::sequence seq = warm;
    wa = warm_rows(seq[0], n, D, "warm_start[0]", keep_a);
    wb = warm_rows(seq[1], n, D, "warm_start[1]", keep_b);
  }
  py::array_t<std::int8_t> status(n);
  py::array_t<std::int32_t> iters(n);
  py::array_t<double> dist(n), pen(n), xa({n, py::ssize_t(D)}), xb({n, py::ssize_t(D)}), nrm({n, py::ssize_t(D)});
  py::array_t<double> oa({n, py::ssize_t(D)}), ob({n, py::ssize_t(D)});
  auto* ps = status.mutable_data();
  auto* pi = iters.mutable_data();
  double *pd = dist.mutable_data(), *pp = pen.mutable_data(), *pxa = xa.mutable_data(), *pxb = xb.mutable_data();
  double *pn = nrm.mutable_data(), *poa = oa.mutable_data(), *pob = ob.mutable_data();
  {
    py::gil_scoped_release nogil;
    for (py::ssize_t i = 0; i < n; ++i) {
      ProximityWarmStart<D> w;
      if (wa) {
        w.dir_a = Eigen::Map<const Vec>(wa + i * D);
        w.dir_b = Eigen::Map<const Vec>(wb + i * D);
        w.valid = w.dir_a.squaredNorm() > 0.0 && w.dir_b.squaredNorm() > 0.0;
      }
      const ClosestPointsResult<D> r = closest_points(a, A[i], b, B[i], w.valid ? &w : nullptr, st);
      ps[i] = static_cast<std::int8_t>(r.status);
      pi[i] = r.iterations;
      pd[i] = r.distance;
      pp[i] = r.penetration;
      Eigen::Map<Vec>(pxa + i * D) = r.point_a;
      Eigen::Map<Vec>(pxb + i * D) = r.point_b;
      Eigen::Map<Vec>(pn + i * D) = r.normal;
      Eigen::Map<Vec>(poa + i * D) = r.warm.dir_a;
      Eigen::Map<Vec>(pob + i * D) = r.warm.dir_b;
    }
  }
  py::dict out;
  out["status"] = status;
  out["iterations"] = iters;
  out["distance"] = dist;
  out["penetration"] = pen;
  out["point_a"] = xa;
  out["point_b"] = xb;
  out["normal"] = nrm;
  out["warm_start"] = py::make_tuple(oa, ob);
  return out;
}

/// critical_proxy over N pairs in one call.
template <class SQ>
py::dict proxy_many_py(const SQ& a, const py::object& pa, const SQ& b, const py::object& pb,
                       const py::object& warm, int max_iterations, double tolerance) {
  constexpr int D = SQ::Dim;
  using Vec = Eigen::Matrix<double, D, 1>;
  ProximitySettings st = proximity_settings(max_iterations, tolerance);
  st.compute_gamma = false;
  py::ssize_t n = -1;
  const PoseBatch<SQ> A = pose_batch<SQ>(pa, "poses_a", n);
  const PoseBatch<SQ> B = pose_batch<SQ>(pb, "poses_b", n);
  if (n < 0) n = 1;
  Arr keep;
  const double* w = warm_rows(warm, n, D, "warm_start", keep);
  py::array_t<std::int8_t> status(n);
  py::array_t<std::int32_t> iters(n);
  py::array_t<double> h(n), hl(n), x({n, py::ssize_t(D)}), xl({n, py::ssize_t(D)}), xib({n, py::ssize_t(D)});
  auto* ps = status.mutable_data();
  auto* pi = iters.mutable_data();
  double *ph = h.mutable_data(), *phl = hl.mutable_data(), *px = x.mutable_data(), *pxl = xl.mutable_data(),
         *pxib = xib.mutable_data();
  {
    py::gil_scoped_release nogil;
    for (py::ssize_t i = 0; i < n; ++i) {
      Vec seed = Vec::Zero();
      if (w) seed = Eigen::Map<const Vec>(w + i * D);
      const CriticalProxyResult<D> r =
          critical_proxy(a, A[i], b, B[i], seed.squaredNorm() > 0.0 ? &seed : nullptr, st);
      ps[i] = static_cast<std::int8_t>(r.status);
      pi[i] = r.iterations;
      ph[i] = r.h;
      phl[i] = r.h_lower;
      Eigen::Map<Vec>(px + i * D) = r.point;
      Eigen::Map<Vec>(pxl + i * D) = r.point_local;
      Eigen::Map<Vec>(pxib + i * D) = r.point_in_b;
    }
  }
  py::dict out;
  out["status"] = status;
  out["iterations"] = iters;
  out["h"] = h;
  out["h_lower"] = hl;
  out["point"] = x;
  out["point_local"] = xl;
  out["point_in_b"] = xib;
  out["warm_start"] = xl;
  return out;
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
  {
    py::list names;
    for (int k = 0; k <= static_cast<int>(Status::NotInitialized); ++k) names.append(to_string(static_cast<Status>(k)));
    m.attr("STATUS_NAMES") = names;  // the int8 codes of the *_many results index this list
  }
  // Each proximity call in 2D and 3D (pybind11 overloads), with the same trailing arguments.
  auto def_pair = [&m](const char* name, const char* pose_a, const char* pose_b, auto f2, auto f3) {
    m.def(name, f2, py::arg("sq_a"), py::arg(pose_a), py::arg("sq_b"), py::arg(pose_b), py::arg("warm_start") = py::none(),
          py::arg("max_iterations") = 40, py::arg("tolerance") = 1e-12);
    m.def(name, f3, py::arg("sq_a"), py::arg(pose_a), py::arg("sq_b"), py::arg(pose_b), py::arg("warm_start") = py::none(),
          py::arg("max_iterations") = 40, py::arg("tolerance") = 1e-12);
  };
  def_pair("closest_points", "pose_a", "pose_b", &closest_py<Superquadric2>, &closest_py<Superquadric3>);
  def_pair("closest_points_many", "poses_a", "poses_b", &closest_many_py<Superquadric2>, &closest_many_py<Superquadric3>);
  def_pair("critical_proxy_many", "poses_a", "poses_b", &proxy_many_py<Superquadric2>, &proxy_many_py<Superquadric3>);
  def_pair("critical_proxy", "pose_a", "pose_b", &proxy_py<Superquadric2>, &proxy_py<Superquadric3>);
}

}  // namespace sqam::bind
