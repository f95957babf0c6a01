#include <sqam/status.hpp>

#include "bind.hpp"

namespace sqam::bind {

void bind_status(py::module_& m) {
  py::enum_<Status>(m, "Status", "Outcome of a solve or control step")
      .value("solved", Status::Solved)
      .value("solved_relaxed", Status::SolvedRelaxed)
      .value("iteration_limit", Status::IterationLimit)
      .value("infeasible", Status::Infeasible)
      .value("intersecting", Status::Intersecting)
      .value("invalid_input", Status::InvalidInput)
      .value("not_initialized", Status::NotInitialized)
      .def("__str__", [](Status s) { return std::string(to_string(s)); });
  py::enum_<Error>(m, "Error", "Misuse of an API: which input was wrong")
      .value("none", Error::None)
      .value("invalid_semi_axis", Error::InvalidSemiAxis)
      .value("invalid_exponent", Error::InvalidExponent)
      .value("non_finite_input", Error::NonFiniteInput)
      .value("invalid_pose", Error::InvalidPose)
      .value("gimbal_lock", Error::GimbalLock)
      .value("invalid_dimension", Error::InvalidDimension)
      .value("invalid_parameter", Error::InvalidParameter)
      .value("not_positive_definite", Error::NotPositiveDefinite)
      .def("__str__", [](Error e) { return std::string(to_string(e)); });
}

}  // namespace sqam::bind
