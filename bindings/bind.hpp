#pragma once
// Shared declarations of the per-concept binding files that make up sqam_tools._core.
#include <pybind11/pybind11.h>

#include <sqam/status.hpp>

#include <sstream>
#include <stdexcept>
#include <string>

namespace sqam::bind {

namespace py = pybind11;

void bind_status(py::module_& m);
void bind_geometry(py::module_& m);
void bind_bench(py::module_& m);
void bind_qp(py::module_& m);
void bind_model(py::module_& m);
void bind_planner(py::module_& m);
void bind_control(py::module_& m);
void bind_baselines(py::module_& m);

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

}  // namespace sqam::bind
