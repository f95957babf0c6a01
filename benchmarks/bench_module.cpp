// sqam_tools._bench: benchmark-only timing loops run in C++, so that Python call overhead stays
// out of the figures of benchmarks/bench_geometry.py. An optional extension module, built only
// with -DSQAM_BUILD_BENCHMARKS=ON -DSQAM_BUILD_PYTHON=ON (docs/benchmark.md); the shipped
// sqam_tools._core does not contain it. Shapes are passed as any object with `a` (3,) and
// `eps` (2,) (a 3D sqam_tools.Superquadric), poses as 4x4 homogeneous transforms.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <sqam/proximity.hpp>
#include <sqam/status.hpp>
#include <sqam/superquadric.hpp>

#include <string>
#include <vector>

#include "geometry_timing.hpp"

namespace py = pybind11;

namespace sqam::bench {
namespace {

using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;

void raise_if(const ValidationError& e, const std::string& context) {
  if (e.ok()) return;
  throw py::value_error(context + ": " + e.field + " = " + std::to_string(e.value) + " is invalid (" +
                        to_string(e.code) + ")");
}

Superquadric3 shape(const py::handle& sq, const char* name) {
  const Arr a = Arr::ensure(sq.attr("a")), eps = Arr::ensure(sq.attr("eps"));
  if (!a || !eps || a.size() != 3 || eps.size() != 2)
    throw py::value_error(std::string(name) + ": expected a 3D superquadric (a: 3 semi-axes, eps: 2 exponents)");
  Superquadric3 out;
  raise_if(out.init(Vec3(a.data()[0], a.data()[1], a.data()[2]), eps.data()[0], eps.data()[1]), name);
  return out;
}

Pose3 pose(const double* d, const std::string& name) {
  Pose3 p;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) p.R(i, j) = d[4 * i + j];
    p.t[i] = d[4 * i + 3];
  }
  raise_if(validate_pose(p), name);
  return p;
}

Pose3 pose(const Arr& T, const char* name) {
  if (T.ndim() != 2 || T.shape(0) != 4 || T.shape(1) != 4) throw py::value_error(std::string(name) + ": expected (4, 4)");
  return pose(T.data(), name);
}

std::vector<Pose3> poses(const Arr& T, const char* name) {
  if (T.ndim() != 3 || T.shape(1) != 4 || T.shape(2) != 4) throw py::value_error(std::string(name) + ": expected (N, 4, 4)");
  if (T.shape(0) < 1) throw py::value_error(std::string(name) + ": expected at least one pose");
  std::vector<Pose3> out(T.shape(0));
  for (py::ssize_t k = 0; k < T.shape(0); ++k) out[k] = pose(T.data() + 16 * k, std::string(name) + "[" + std::to_string(k) + "]");
  return out;
}

py::tuple timed(const std::vector<double>& t, const std::vector<int>& it) {
  return py::make_tuple(py::array_t<double>(t.size(), t.data()), py::array_t<int>(it.size(), it.data()));
}

}  // namespace
}  // namespace sqam::bench

PYBIND11_MODULE(_bench, m) {
  using namespace sqam;
  using namespace sqam::bench;
  m.doc() = "Benchmark-only C++ timing loops (benchmarks/bench_geometry.py); not part of the API";
  m.def("eval3", [](const py::handle& sq, const Arr& pts, int block) {
    if (pts.ndim() != 2 || pts.shape(1) != 3) throw py::value_error("points: expected (N, 3)");
    if (block < 1) throw py::value_error("block: expected >= 1");
    const Superquadric3 s = shape(sq, "sq");
    std::vector<Vec3> v(pts.shape(0));
    for (py::ssize_t i = 0; i < pts.shape(0); ++i) v[i] = Vec3(pts.at(i, 0), pts.at(i, 1), pts.at(i, 2));
    double sink = 0.0;
    const std::vector<double> t = time_eval(s, v, block, &sink);
    return py::make_tuple(py::array_t<double>(t.size(), t.data()), sink);
  }, py::arg("sq"), py::arg("points"), py::arg("block"),
     "Per-evaluation time [ns] of F + grad F + hess F over blocks of `block` points, and a sink value.");
  m.def("proxy_tracking3", [](const py::handle& a, const Arr& pa, const py::handle& b, const Arr& pb,
                              int max_iterations) {
    std::vector<int> it;
    double sink = 0.0;
    const std::vector<double> t = time_proxy_tracking(shape(a, "a"), pose(pa, "pose_a"), shape(b, "b"),
                                                      poses(pb, "poses_b"), &it, &sink, max_iterations);
    return timed(t, it);
  }, py::arg("a"), py::arg("pose_a"), py::arg("b"), py::arg("poses_b"), py::arg("max_iterations") = 40,
     "Warm-started critical-proxy tracking: per-update times [ns] and iterations.");
  m.def("closest_tracking3", [](const py::handle& a, const Arr& pa, const py::handle& b, const Arr& pb) {
    std::vector<int> it;
    double sink = 0.0;
    const std::vector<double> t = time_closest_tracking(shape(a, "a"), pose(pa, "pose_a"), shape(b, "b"),
                                                        poses(pb, "poses_b"), &it, &sink);
    return timed(t, it);
  }, py::arg("a"), py::arg("pose_a"), py::arg("b"), py::arg("poses_b"),
     "Warm-started closest-point tracking: per-update times [ns] and iterations.");
}
