#pragma once
// Shared helpers for the doctest suites.
#include <random>

namespace sqam_test {
extern int g_cases;  ///< randomized cases per property test (--cases=N)

/// Seeded generator so every failure is reproducible from the printed seed.
inline std::mt19937_64& rng(unsigned long long seed = 20261213ULL) {
  static std::mt19937_64 g(seed);
  return g;
}
inline double uniform(double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng());
}
}  // namespace sqam_test
