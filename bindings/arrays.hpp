#pragma once
// The one home of numpy <-> Eigen conversion in the binding files, and their one error path.
//
// Inputs: array_of (an N-d array of an expected shape, kAny = any extent, entries checked as asked),
// as_rows ((N, d) rows or one (d,) row), vec / finite_vec (fixed vectors), pose_of<2> / pose_of<3>
// (3x3 / 4x4 homogeneous poses: finite, last row [0, 0, 1] / [0, 0, 0, 1], R a rotation), pose_at
// (the same for one matrix of a stack), obstacles_of and planar_obstacles (obstacle lists).
// Errors: fail() raises ValueError (or the exception named) with a message that starts with the
// function or argument and names the index and the offending value; an input numpy cannot read as
// floats at all raises TypeError. So a wrong array never reaches the C++ core.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <sqam/status.hpp>
#include <sqam/superquadric.hpp>

#include <cmath>
#include <initializer_list>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace sqam::bind {

namespace py = pybind11;

using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;

// -- the error path -------------------------------------------------------------------------------

/// Raise E (ValueError unless told) with `parts` streamed in order as the message.
template <class E = py::value_error, class... Parts>
[[noreturn]] void fail(const Parts&... parts) {
  std::ostringstream os;
  (os << ... << parts);
  throw E(os.str());
}

/// ValueError naming the context, the field (with index) and the offending value.
inline void raise_if(const ValidationError& e, const char* context) {
  if (e.ok()) return;
  std::ostringstream os;
  os << context << ": " << e.field;
  if (e.index >= 0) os << "[" << e.index << "]";
  os << " = " << e.value << " is invalid (" << to_string(e.code) << ")";
  if (e.code == Error::InvalidExponent) os << "; supported range is [" << kEpsMin << ", " << kEpsMax << "]";
  if (e.code == Error::InvalidSemiAxis) os << "; semi-axes must be finite and > 0";
  fail(os.str());
}

/// ValueError "context: <error code>" unless e is Error::None.
inline void raise_error(Error e, const char* context) {
  if (e == Error::None) return;
  fail(context, ": ", to_string(e),
       e == Error::GimbalLock ? " (|cos(pitch)| below vehicle.gimbal_cos_min: Q(phi) is singular)" : "");
}

// -- shapes and entries ---------------------------------------------------------------------------

constexpr py::ssize_t kAny = -1;  ///< an expected extent that may be anything (printed N)

/// A tuple as Python prints it: "(3, 4)", "(4,)", "()"; kAny entries as N.
inline std::string tuple_str(const py::ssize_t* v, py::ssize_t n) {
  std::ostringstream os;
  os << "(";
  for (py::ssize_t k = 0; k < n; ++k) {
    if (k) os << ", ";
    if (v[k] == kAny) os << "N";
    else os << v[k];
  }
  os << (n == 1 ? ",)" : ")");
  return os.str();
}
inline std::string shape_str(const Arr& a) { return tuple_str(a.shape(), a.ndim()); }
inline std::string shape_str(const std::vector<py::ssize_t>& s) { return tuple_str(s.data(), py::ssize_t(s.size())); }

inline bool has_shape(const Arr& a, const std::vector<py::ssize_t>& shape) {
  if (a.ndim() != py::ssize_t(shape.size())) return false;
  for (size_t k = 0; k < shape.size(); ++k)
    if (shape[k] != kAny && a.shape(py::ssize_t(k)) != shape[k]) return false;
  return true;
}

/// Which entries an input may hold.
enum class Entries { Any, NoNaN, Finite };

/// The flat index of the first entry `want` refuses (NaN; or +-inf as well for Finite), -1 if none.
inline py::ssize_t first_bad(const Arr& a, Entries want) {
  if (want == Entries::Any) return -1;
  const double* d = a.data();
  for (py::ssize_t i = 0; i < a.size(); ++i)
    if (std::isnan(d[i]) || (want == Entries::Finite && std::isinf(d[i]))) return i;
  return -1;
}

/// ValueError "name: entry i is not finite (v)" (NoNaN: "name: entry i is NaN (inf is allowed)") at
/// the first entry `want` refuses, i its flat index; an N-d array's adds [r, c], "(inf at [1, 1])".
inline void check_entries(const Arr& a, const char* name, Entries want) {
  const py::ssize_t i = first_bad(a, want);
  if (i < 0) return;
  std::ostringstream at;
  if (a.ndim() > 1) {
    std::vector<py::ssize_t> idx(a.ndim());
    for (py::ssize_t k = a.ndim() - 1, r = i; k >= 0; r /= a.shape(k), --k) idx[k] = r % a.shape(k);
    at << " at [";
    for (size_t k = 0; k < idx.size(); ++k) at << (k ? ", " : "") << idx[k];
    at << "]";
  }
  if (want == Entries::Finite) fail(name, ": entry ", i, " is not finite (", a.data()[i], at.str(), ")");
  fail(name, ": entry ", i, " is NaN (", at.str().empty() ? "" : at.str().substr(1) + "; ", "inf is allowed)");
}

/// ValueError "name: expected shape (N, 3), got (4,)" unless a has `shape`.
inline void check_shape(const Arr& a, const char* name, const std::vector<py::ssize_t>& shape) {
  if (!has_shape(a, shape)) fail(name, ": expected shape ", shape_str(shape), ", got ", shape_str(a));
}

/// An argument already converted by pybind11 (a `const Arr&` parameter): shape, then entries.
inline void check_array(const Arr& a, const char* name, const std::vector<py::ssize_t>& shape,
                        Entries want = Entries::Finite) {
  check_shape(a, name, shape);
  check_entries(a, name, want);
}

// -- inputs ---------------------------------------------------------------------------------------

/// obj as a C-contiguous float array of any shape; TypeError naming `name` if numpy cannot read it
/// as floats.
inline Arr array_of(const py::handle& obj, const char* name) {
  Arr a = Arr::ensure(obj);
  if (!a) fail<py::type_error>(name, ": expected an array of floats, got ", Py_TYPE(obj.ptr())->tp_name);
  return a;
}

/// obj as an array of `shape` (kAny: any extent) whose entries `want` accepts.
inline Arr array_of(const py::handle& obj, const char* name, const std::vector<py::ssize_t>& shape,
                    Entries want = Entries::Finite) {
  Arr a = array_of(obj, name);
  check_array(a, name, shape, want);
  return a;
}

/// An input viewed as (N, d) finite rows; a 1-D input of length d is one row.
struct Rows {
  Arr arr;
  py::ssize_t n = 0;
  bool single = false;
  const double* row(py::ssize_t i, int d) const { return arr.data() + i * d; }
};

inline Rows as_rows(const py::handle& obj, int d, const char* name) {
  Rows r;
  r.arr = array_of(obj, name);
  if (has_shape(r.arr, {d})) {
    r.n = 1;
    r.single = true;
  } else if (has_shape(r.arr, {kAny, d})) {
    r.n = r.arr.shape(0);
  } else {
    fail(name, ": expected shape (", d, ",) or (N, ", d, "), got ", shape_str(r.arr));
  }
  check_entries(r.arr, name, Entries::Finite);
  return r;
}

/// A length-N vector; by default it may hold NaN (the real-time functions report it as a status).
template <int N>
Eigen::Matrix<double, N, 1> vec(const py::handle& h, const char* name, Entries want = Entries::Any) {
  const Arr a = array_of(h, name, {N}, want);
  return Eigen::Map<const Eigen::Matrix<double, N, 1>>(a.data());
}

/// A length-N vector whose entries must all be finite (for functions without a status).
template <int N>
Eigen::Matrix<double, N, 1> finite_vec(const py::handle& h, const char* name) {
  return vec<N>(h, name, Entries::Finite);
}

template <int D>
using PoseD = std::conditional_t<D == 2, Pose2, Pose3>;

namespace detail {
/// "name" or "name[i, j]" (built only for an error message).
inline std::string indexed(const char* name, std::initializer_list<py::ssize_t> index) {
  std::ostringstream os;
  os << name;
  if (index.size()) {
    os << "[";
    for (auto it = index.begin(); it != index.end(); ++it) os << (it == index.begin() ? "" : ", ") << *it;
    os << "]";
  }
  return os.str();
}
}  // namespace detail

/// The pose in the row-major (D+1) x (D+1) homogeneous matrix at T: ValueError naming `name`
/// (with `index`, e.g. poses_a[k, i]) unless its entries are finite, its last row is [0, .., 0, 1]
/// and R is a rotation (validate_pose).
template <int D>
PoseD<D> pose_at(const double* T, const char* name, std::initializer_list<py::ssize_t> index = {}) {
  constexpr int n = D + 1;
  for (int k = 0; k < n * n; ++k)
    if (!std::isfinite(T[k]))
      fail(detail::indexed(name, index), ": pose contains NaN or Inf (entry [", k / n, ", ", k % n, "] = ", T[k], ")");
  bool homogeneous = std::fabs(T[n * n - 1] - 1.0) <= 1e-12;
  for (int j = 0; j < D; ++j) homogeneous = homogeneous && std::fabs(T[D * n + j]) <= 1e-12;
  if (!homogeneous) {
    std::ostringstream want, got;
    for (int j = 0; j < n; ++j) {
      want << (j ? ", " : "") << (j == D ? 1 : 0);
      got << (j ? ", " : "") << T[D * n + j];
    }
    fail(detail::indexed(name, index), ": last row of a ", n, "x", n, " homogeneous pose must be [", want.str(),
         "], got [", got.str(), "]");
  }
  PoseD<D> p;
  for (int i = 0; i < D; ++i) {
    for (int j = 0; j < D; ++j) p.R(i, j) = T[i * n + j];
    p.t[i] = T[i * n + D];
  }
  const ValidationError e = validate_pose(p);
  if (!e.ok()) raise_if(e, detail::indexed(name, index).c_str());
  return p;
}

/// A 3x3 (D = 2) or 4x4 (D = 3) homogeneous pose, checked as pose_at does.
template <int D>
PoseD<D> pose_of(const py::handle& h, const char* name, std::initializer_list<py::ssize_t> index = {}) {
  constexpr int n = D + 1;
  const Arr a = array_of(h, name);
  if (!has_shape(a, {n, n}))
    fail(detail::indexed(name, index), ": expected a ", n, "x", n, " homogeneous pose, got shape ", shape_str(a));
  return pose_at<D>(a.data(), name, index);
}

/// A 4x4 pose read as it is: its shape checked, its entries and last row not. Only for the
/// controller's real-time step, which reports a non-finite or non-rotation pose as a status.
inline Pose3 unchecked_pose3(const py::handle& h, const char* name, py::ssize_t index) {
  const Arr a = array_of(h, name);
  if (!has_shape(a, {4, 4}))
    fail(detail::indexed(name, {index}), ": expected a 4x4 homogeneous pose, got shape ", shape_str(a));
  Pose3 p;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) p.R(i, j) = a.at(i, j);
    p.t[i] = a.at(i, 3);
  }
  return p;
}

/// A list of (Superquadric3, 4x4 pose) as shapes and poses, each pose checked as name[j].
inline void obstacles_of(const std::vector<std::pair<Superquadric3, py::object>>& in, const char* name,
                         std::vector<Superquadric3>& shapes, std::vector<Pose3>& poses) {
  shapes.clear();
  poses.clear();
  for (size_t j = 0; j < in.size(); ++j) {
    shapes.push_back(in[j].first);
    poses.push_back(pose_of<3>(in[j].second, name, {py::ssize_t(j)}));
  }
}

/// 2D obstacles from (m, 3) finite shapes [a1, a2, eps] and (m, 3, 3) homogeneous poses, at most
/// max_count of them; errors name `context` (the class), the argument, the obstacle and the value.
struct PlanarObstacles {
  std::vector<Superquadric2> shapes;
  std::vector<Pose2> poses;
  int count() const { return int(shapes.size()); }
};

inline PlanarObstacles planar_obstacles(const py::handle& shapes, const py::handle& poses, int max_count,
                                        const char* context) {
  const Arr sh = array_of(shapes, "obstacle_shapes", {kAny, 3});
  const py::ssize_t m = sh.shape(0);
  const Arr po = array_of(poses, "obstacle_poses", {m, 3, 3}, Entries::Any);
  if (m > max_count) fail(context, ": at most ", max_count, " obstacles, got ", m);
  PlanarObstacles out;
  out.shapes.assign(m, Superquadric2{});
  out.poses.assign(m, Pose2{});
  for (py::ssize_t j = 0; j < m; ++j) {
    const double* r = sh.data() + 3 * j;
    const ValidationError e = out.shapes[j].init(Vec2(r[0], r[1]), r[2]);
    if (!e.ok()) raise_if(e, (std::string(context) + ": obstacle_shapes[" + std::to_string(j) + "]").c_str());
    out.poses[j] = pose_at<2>(po.data() + 9 * j, "obstacle_poses", {j});
  }
  return out;
}

/// exact_below of the clearance functions: >= 0 (+inf allowed: always exact), never NaN.
inline void check_exact_below(double v, const char* context) {
  if (!(v >= 0.0)) fail(context, ": exact_below must be >= 0, got ", v);
}

// -- outputs --------------------------------------------------------------------------------------

/// A pose as the row-major (D+1) x (D+1) homogeneous matrix at out.
template <class P>
void write_homogeneous(const P& p, double* out) {
  constexpr int D = std::is_same_v<P, Pose2> ? 2 : 3, n = D + 1;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) out[i * n + j] = i < D ? (j < D ? p.R(i, j) : p.t[i]) : (j == D ? 1.0 : 0.0);
}

/// One pose as a homogeneous matrix (3x3 or 4x4).
template <class P>
py::array_t<double> pose_array(const P& p) {
  constexpr py::ssize_t n = std::is_same_v<P, Pose2> ? 3 : 4;
  py::array_t<double> out({n, n});
  write_homogeneous(p, out.mutable_data());
  return out;
}

/// `count` poses as a (count, n, n) stack of homogeneous matrices.
template <class P>
py::array_t<double> pose_stack(const P* poses, int count) {
  constexpr py::ssize_t n = std::is_same_v<P, Pose2> ? 3 : 4;
  py::array_t<double> out({py::ssize_t(count), n, n});
  for (int k = 0; k < count; ++k) write_homogeneous(poses[k], out.mutable_data() + k * n * n);
  return out;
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

}  // namespace sqam::bind
