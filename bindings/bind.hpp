#pragma once
// Shared declarations of the per-concept binding files that make up sqam_tools._core.
#include <pybind11/pybind11.h>

#include <sqam/status.hpp>
#include <sqam/superquadric.hpp>

#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace sqam::bind {

namespace py = pybind11;

void bind_status(py::module_& m);
void bind_geometry(py::module_& m);
void bind_qp(py::module_& m);
void bind_model(py::module_& m);
void bind_planner(py::module_& m);
void bind_whole_body(py::module_& m);
void bind_control(py::module_& m);
void bind_baselines(py::module_& m);
void bind_sim(py::module_& m);

/// A settings struct as a Python class with its fields (read-write) and the tuple `_fields` of their
/// names; add_fields(cls, names) applies the struct's field-list macro with the two below.
#define SQAM_DEF_FIELD(name) cls.def_readwrite(#name, &T::name);
#define SQAM_NAME_FIELD(name) names.append(#name);

template <class T, class Fn>
void bind_settings(py::module_& m, const char* pyname, const char* doc, Fn add_fields) {
  py::class_<T> cls(m, pyname, doc);
  cls.def(py::init<>());
  py::list names;
  add_fields(cls, names);
  cls.attr("_fields") = py::tuple(names);
}

/// A local planner's potential evaluation (PotentialEval, WholeBodyEval) as a dict: W and its
/// parts, grad, hess, hess_zu (copies; the caller includes pybind11/eigen.h), min_distance,
/// active_pairs.
template <class Eval>
py::dict potential_dict(const Eval& e) {
  py::dict d;
  d["W"] = e.W;
  d["W_px"] = e.W_px;
  d["W_tgt"] = e.W_tgt;
  d["W_post"] = e.W_post;
  d["grad"] = e.grad;
  d["hess"] = e.hess;
  d["hess_zu"] = e.hess_zu;
  d["min_distance"] = e.min_distance;
  d["active_pairs"] = e.active_pairs;
  return d;
}

/// Raise ValueError naming the context, the field (with index) and the offending value.
inline void raise_if(const ValidationError& e, const char* context) {
  if (e.ok()) return;
  std::ostringstream os;
  os << context << ": " << e.field;
  if (e.index >= 0) os << "[" << e.index << "]";
  os << " = " << e.value << " is invalid (" << to_string(e.code) << ")";
  if (e.code == Error::InvalidExponent) os << "; supported range is [" << 0.1 << ", " << 2.0 << "]";
  if (e.code == Error::InvalidSemiAxis) os << "; semi-axes must be finite and > 0";
  throw py::value_error(os.str());
}

/// 2D obstacles from row-major (m, 3) shapes [a1, a2, eps] and (m, 3, 3) homogeneous poses;
/// a bad shape raises ValueError naming `context`, the obstacle index and the value.
inline void planar_obstacles_from(const double* shapes, const double* poses, int m, const char* context,
                                  std::vector<Superquadric2>& sq, std::vector<Pose2>& P) {
  sq.assign(m, Superquadric2{});
  P.assign(m, Pose2{});
  for (int j = 0; j < m; ++j) {
    const double* r = shapes + 3 * j;
    ValidationError e = sq[j].init(Vec2(r[0], r[1]), r[2]);
    if (!e.ok()) {
      e.index = j;
      raise_if(e, context);
    }
    const double* T = poses + 9 * j;
    P[j].R << T[0], T[1], T[3], T[4];
    P[j].t << T[2], T[5];
  }
}

}  // namespace sqam::bind
