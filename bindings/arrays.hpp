#pragma once
// numpy <-> Eigen conversions shared by the binding files: shape-checked, with errors that name
// the argument (ValueError), so a wrong array never reaches the C++ core.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <sqam/status.hpp>
#include <sqam/superquadric.hpp>

#include <cmath>
#include <sstream>
#include <string>

namespace sqam::bind {

namespace py = pybind11;

using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;

/// A length-N vector; may hold NaN (the real-time functions report it as a status).
template <int N>
Eigen::Matrix<double, N, 1> vec(const py::handle& h, const char* name) {
  Arr a = Arr::ensure(h);
  if (!a || a.ndim() != 1 || a.shape(0) != N) {
    std::ostringstream os;
    os << name << ": expected an array of shape (" << N << ",)";
    throw py::value_error(os.str());
  }
  Eigen::Matrix<double, N, 1> v;
  for (int k = 0; k < N; ++k) v[k] = a.data()[k];
  return v;
}

/// A length-N vector whose entries must all be finite (for functions without a status).
template <int N>
Eigen::Matrix<double, N, 1> finite_vec(const py::handle& h, const char* name) {
  const auto v = vec<N>(h, name);
  for (int k = 0; k < N; ++k)
    if (!std::isfinite(v[k])) {
      std::ostringstream os;
      os << name << "[" << k << "] = " << v[k] << " is not finite (" << to_string(Error::NonFiniteInput) << ")";
      throw py::value_error(os.str());
    }
  return v;
}

/// A 4x4 homogeneous pose (the last row is not read).
inline Pose3 pose_of(const py::handle& h, const char* name) {
  Arr a = Arr::ensure(h);
  if (!a || a.ndim() != 2 || a.shape(0) != 4 || a.shape(1) != 4)
    throw py::value_error(std::string(name) + ": expected a 4x4 homogeneous pose");
  Pose3 p;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) p.R(i, j) = a.at(i, j);
    p.t[i] = a.at(i, 3);
  }
  return p;
}

inline py::array_t<double> pose_array(const Pose3& p) {
  py::array_t<double> out({4, 4});
  auto m = out.mutable_unchecked<2>();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) m(i, j) = i < 3 ? (j < 3 ? p.R(i, j) : p.t[i]) : (j == 3 ? 1.0 : 0.0);
  return out;
}

}  // namespace sqam::bind
