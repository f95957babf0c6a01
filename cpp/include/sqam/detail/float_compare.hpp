#pragma once
/// \file detail/float_compare.hpp
/// Exact comparisons of doubles where exactness is the intent.
///
/// PX4's warning set (-Wfloat-equal, SQAM_STRICT_WARNINGS) flags every == and != on doubles,
/// since most are tolerance bugs. Where an inequality says the same thing (a value that cannot
/// exceed its sentinel, a non-negative quantity tested against 0) the core writes the
/// inequality. The comparisons left are identities meant bit for bit: a cached matrix entry
/// against the new one (reuse the factor only if nothing changed), a tie between two step
/// lengths, a multiplier that is exactly zero, a rotor spin that must be +1 or -1. They call
/// this helper, which says so at the call site. Semantics are IEEE ==: NaN equals nothing,
/// -0.0 equals +0.0.

namespace sqam::detail {

/// a == b exactly (IEEE: false when either is NaN; -0.0 == +0.0).
constexpr bool exactly_equal(double a, double b) noexcept { return a <= b && a >= b; }

}  // namespace sqam::detail
