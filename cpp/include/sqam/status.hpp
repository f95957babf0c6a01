#pragma once
/// \file status.hpp
/// Outcome and misuse codes shared by every sqam component.
///
/// `Status` is the outcome of a solve or a control step (the algorithm ran);
/// `Error` says the call was misused (bad input). Both convert to stable strings,
/// which the Python layer turns into exception messages.

#include <cstdint>

namespace sqam {

/// Outcome of an iterative routine or a control step.
enum class Status : std::uint8_t {
  Solved = 0,            ///< converged to tolerance
  SolvedRelaxed,         ///< converged, but soft constraints were relaxed (slack > 0)
  IterationLimit,        ///< stopped at the iteration cap; result is the best iterate
  Infeasible,            ///< the constraint set is empty
  Intersecting,          ///< proximity: the two bodies overlap (penetration reported)
  InvalidInput,          ///< the input failed validation; see the accompanying Error
  NotInitialized,        ///< the object was used before a successful init()
};

/// Misuse of an API: which kind of input was wrong.
enum class Error : std::uint8_t {
  None = 0,
  InvalidSemiAxis,       ///< a semi-axis is not finite and > 0
  InvalidExponent,       ///< a shape exponent is outside [kEpsMin, kEpsMax] or not finite
  NonFiniteInput,        ///< NaN or Inf in a state, pose or point
  InvalidPose,           ///< rotation part not orthonormal with det +1
  GimbalLock,            ///< |pitch| too close to 90 deg: Q(phi) is singular
  InvalidDimension,      ///< a runtime size exceeds the fixed capacity or is negative
  InvalidParameter,      ///< a setting is out of its documented range
  NotPositiveDefinite,   ///< a matrix that must be SPD is not
};

constexpr const char* to_string(Status s) noexcept {
  switch (s) {
    case Status::Solved: return "solved";
    case Status::SolvedRelaxed: return "solved_relaxed";
    case Status::IterationLimit: return "iteration_limit";
    case Status::Infeasible: return "infeasible";
    case Status::Intersecting: return "intersecting";
    case Status::InvalidInput: return "invalid_input";
    case Status::NotInitialized: return "not_initialized";
  }
  return "unknown";
}

constexpr const char* to_string(Error e) noexcept {
  switch (e) {
    case Error::None: return "none";
    case Error::InvalidSemiAxis: return "invalid_semi_axis";
    case Error::InvalidExponent: return "invalid_exponent";
    case Error::NonFiniteInput: return "non_finite_input";
    case Error::InvalidPose: return "invalid_pose";
    case Error::GimbalLock: return "gimbal_lock";
    case Error::InvalidDimension: return "invalid_dimension";
    case Error::InvalidParameter: return "invalid_parameter";
    case Error::NotPositiveDefinite: return "not_positive_definite";
  }
  return "unknown";
}

/// A validation failure that names the offending field and value, without allocating.
/// `field` points to a string literal; `index` is the component (-1 for scalars).
struct ValidationError {
  Error code = Error::None;
  const char* field = "";
  int index = -1;
  double value = 0.0;
  constexpr bool ok() const noexcept { return code == Error::None; }
};

}  // namespace sqam
