// 64-bit FNV-1a over the bytes of doubles, integers and Eigen matrices: the fingerprints of
// benchmarks/qp_fingerprint.cpp and benchmarks/controller_fingerprint.cpp (bit-identity tools,
// not tests).
#pragma once

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>

namespace sqam_bench {

struct FnvHash {
  std::uint64_t h = 1469598103934665603ull;
  void bytes(const void* p, std::size_t k) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < k; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  void d(double v) { bytes(&v, sizeof v); }
  void i(long long v) { bytes(&v, sizeof v); }
  template <class M>
  void m(const M& a) {
    for (Eigen::Index r = 0; r < a.rows(); ++r)
      for (Eigen::Index c = 0; c < a.cols(); ++c) d(a(r, c));
  }
};

}  // namespace sqam_bench
