#pragma once
// Shared declarations of the per-concept binding files that make up sqam_tools._core (their numpy
// conversions and error path: arrays.hpp).
#include <pybind11/pybind11.h>

namespace sqam::bind {

namespace py = pybind11;

void bind_status(py::module_& m);
void bind_geometry(py::module_& m);
void bind_qp(py::module_& m);
void bind_model(py::module_& m);
void bind_planner(py::module_& m);
void bind_voronoi(py::module_& m);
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

}  // namespace sqam::bind
