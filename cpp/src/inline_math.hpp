#pragma once
// Small inline helpers shared by the library's translation units (not installed).
#include <cmath>

namespace sqam::detail {

// sin and cos of one angle in one call where the compiler offers it (the plant's RHS and the
// kinematics call these several times per evaluation).
inline void sin_cos(double a, double& s, double& c) noexcept {
#if defined(__GNUC__) && !defined(__clang__)
  __builtin_sincos(a, &s, &c);
#else
  s = std::sin(a);
  c = std::cos(a);
#endif
}

}  // namespace sqam::detail
