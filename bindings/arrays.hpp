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

/// View an input as (N, d) rows; a 1-D input of length d is one row.
struct Rows {
  Arr arr;
  py::ssize_t n = 0;
  bool single = false;
  const double* row(py::ssize_t i, int d) const { return arr.data() + i * d; }
};

inline Rows as_rows(const py::handle& obj, int d, const char* name) {
  Rows r;
  r.arr = Arr::ensure(obj);
  if (!r.arr) throw py::type_error(std::string(name) + ": expected an array of floats");
  if (r.arr.ndim() == 1 && r.arr.shape(0) == d) {
    r.n = 1;
    r.single = true;
  } else if (r.arr.ndim() == 2 && r.arr.shape(1) == d) {
    r.n = r.arr.shape(0);
  } else {
    std::ostringstream os;
    os << name << ": expected shape (" << d << ",) or (N, " << d << "), got (";
    for (py::ssize_t k = 0; k < r.arr.ndim(); ++k) os << (k ? ", " : "") << r.arr.shape(k);
    os << ")";
    throw py::value_error(os.str());
  }
  for (py::ssize_t i = 0; i < r.n * d; ++i)
    if (!std::isfinite(r.arr.data()[i])) {
      std::ostringstream os;
      os << name << ": entry " << i << " is not finite (" << r.arr.data()[i] << ")";
      throw py::value_error(os.str());
    }
  return r;
}

/// exact_below of the clearance functions: >= 0 (+inf allowed: always exact), never NaN.
inline void check_exact_below(double v, const char* context) {
  if (!(v >= 0.0)) throw py::value_error(std::string(context) + ": exact_below must be >= 0, got " + std::to_string(v));
}

/// The per-frame results of set_clearance / robot_clearance as numpy arrays.
struct ClearanceArrays {
  explicit ClearanceArrays(py::ssize_t n)
      : distance(n), pair({n, py::ssize_t(2)}), point_a({n, py::ssize_t(3)}), point_b({n, py::ssize_t(3)}), exact(n) {}
  template <class R>
  void set(py::ssize_t k, const R& c) {
    distance.mutable_at(k) = c.distance;
    pair.mutable_at(k, 0) = c.a;
    pair.mutable_at(k, 1) = c.b;
    for (int i = 0; i < 3; ++i) {
      point_a.mutable_at(k, i) = c.point_a[i];
      point_b.mutable_at(k, i) = c.point_b[i];
    }
    exact.mutable_at(k) = c.exact;
  }
  py::dict dict(const char* a = "point_robot", const char* b = "point_obstacle") const {
    py::dict d;
    d["distance"] = distance;
    d["pair"] = pair;
    d[a] = point_a;
    d[b] = point_b;
    d["exact"] = exact;
    return d;
  }
  py::array_t<double> distance;
  py::array_t<int> pair;
  py::array_t<double> point_a, point_b;
  py::array_t<bool> exact;
};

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
