// Benchmark-only entry points: timing loops run in C++ so Python call overhead stays out of
// the figures. Used by benchmarks/*.py; not part of the stable API.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "../benchmarks/geometry_timing.hpp"
#include "bind.hpp"

namespace sqam::bind {
namespace {

std::vector<Pose3> poses3(const py::array_t<double, py::array::c_style | py::array::forcecast>& T) {
  if (T.ndim() != 3 || T.shape(1) != 4 || T.shape(2) != 4) throw py::value_error("poses: expected (N, 4, 4)");
  std::vector<Pose3> out(T.shape(0));
  for (py::ssize_t k = 0; k < T.shape(0); ++k) {
    const double* d = T.data() + 16 * k;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) out[k].R(i, j) = d[4 * i + j];
      out[k].t[i] = d[4 * i + 3];
    }
    raise_if(validate_pose(out[k]), "poses");
  }
  return out;
}

}  // namespace

void bind_bench(py::module_& m) {
  // Top-level names (no submodule: pybind11-stubgen then writes one _core.pyi).
  py::module_& b = m;
  b.def("_bench_eval3", [](const Superquadric3& sq, const py::array_t<double, py::array::c_style | py::array::forcecast>& pts,
                    int block) {
    if (pts.ndim() != 2 || pts.shape(1) != 3) throw py::value_error("points: expected (N, 3)");
    std::vector<Vec3> v(pts.shape(0));
    for (py::ssize_t i = 0; i < pts.shape(0); ++i) v[i] = Vec3(pts.at(i, 0), pts.at(i, 1), pts.at(i, 2));
    double sink = 0.0;
    auto t = bench::time_eval(sq, v, block, &sink);
    return py::make_tuple(py::array_t<double>(t.size(), t.data()), sink);
  });
  b.def("_bench_proxy_tracking3", [](const Superquadric3& a, const Eigen::Matrix4d& pa, const Superquadric3& bq,
                              const py::array_t<double, py::array::c_style | py::array::forcecast>& pb,
                              int max_iterations) {
    Pose3 p;
    p.R = pa.topLeftCorner<3, 3>();
    p.t = pa.topRightCorner<3, 1>();
    std::vector<int> it;
    double sink = 0.0;
    auto t = bench::time_proxy_tracking(a, p, bq, poses3(pb), &it, &sink, max_iterations);
    return py::make_tuple(py::array_t<double>(t.size(), t.data()), py::array_t<int>(it.size(), it.data()));
  }, py::arg("a"), py::arg("pose_a"), py::arg("b"), py::arg("poses_b"), py::arg("max_iterations") = 40);
  b.def("_bench_closest_tracking3", [](const Superquadric3& a, const Eigen::Matrix4d& pa, const Superquadric3& bq,
                                const py::array_t<double, py::array::c_style | py::array::forcecast>& pb) {
    Pose3 p;
    p.R = pa.topLeftCorner<3, 3>();
    p.t = pa.topRightCorner<3, 1>();
    std::vector<int> it;
    double sink = 0.0;
    auto t = bench::time_closest_tracking(a, p, bq, poses3(pb), &it, &sink);
    return py::make_tuple(py::array_t<double>(t.size(), t.data()), py::array_t<int>(it.size(), it.data()));
  });
}

}  // namespace sqam::bind
