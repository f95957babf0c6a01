// Per-solve time of DenseQP<16, 256> (the bindings' instance) on recorded problem sequences, cold
// and warm, built against a source tree: an A/B tool for solver changes (not a test). The
// sequences are those of bench_qp.py (the same generator and seed), written by
// `python benchmarks/bench_qp.py --dump DIR`; the solutions can be written for a comparison of
// two builds (x and y with 17 digits per solve).
//
//   g++ -std=c++17 -O3 -DNDEBUG -I<tree>/cpp/include -I/usr/include/eigen3 benchmarks/qp_timing.cpp -o qpt_<tree>
//   ./qpt_before DIR/qp_seq_108.bin 3 [solutions.txt]   (repeats [3]; alternate the two binaries,
//   ./qpt_after  DIR/qp_seq_108.bin 3 [solutions.txt]    compare their medians, not single runs)
//
// Timing as in bench_qp: steady_clock around solve() / solve_warm(); the problem is copied into
// the solver before each solve, outside the timed region.
#include <sqam/detail/dense_qp_impl.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

template class sqam::DenseQP<16, 256>;
template sqam::ValidationError sqam::validate<16, 256>(const sqam::DenseQPProblem<16, 256>&) noexcept;
using QP = sqam::DenseQP<16, 256>;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s SEQUENCE.bin [repeats] [solutions.txt]\n", argv[0]);
    return 2;
  }
  const int reps = argc > 2 ? std::atoi(argv[2]) : 3;
  FILE* f = std::fopen(argv[1], "rb");
  long long hdr[3];
  if (f == nullptr || std::fread(hdr, 8, 3, f) != 3) return 1;
  // File layout (little-endian): int64 K, n, m; then per problem diag(P) (n), q (n), G (m x n,
  // row-major), h (m), all float64.
  const int K = int(hdr[0]), n = int(hdr[1]), m = int(hdr[2]);
  if (n < 1 || n > QP::kNMax || m < 0 || m > QP::kMMax) return 1;
  std::vector<std::unique_ptr<QP::Problem>> probs;
  std::vector<double> buf(std::size_t(2 * n + m * n + m));
  for (int k = 0; k < K; ++k) {
    if (std::fread(buf.data(), 8, buf.size(), f) != buf.size()) return 1;
    auto p = std::make_unique<QP::Problem>();
    p->n = n;
    p->m = m;
    p->diagonal_P = true;
    for (int j = 0; j < n; ++j) p->P(j, j) = buf[j];
    for (int j = 0; j < n; ++j) p->q[j] = buf[n + j];
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) p->G(i, j) = buf[2 * n + i * n + j];
    for (int i = 0; i < m; ++i) p->h[i] = buf[2 * n + m * n + i];
    probs.push_back(std::move(p));
  }
  std::fclose(f);
  auto qp = std::make_unique<QP>();
  qp->setup(n, m);
  auto r = std::make_unique<QP::Result>();
  FILE* out = argc > 3 ? std::fopen(argv[3], "w") : nullptr;
  for (int warm = 0; warm < 2; ++warm) {
    std::vector<double> t;
    long iters = 0, active = 0;
    for (int rep = 0; rep < reps; ++rep)
      for (int k = 0; k < K; ++k) {
        qp->problem() = *probs[std::size_t(k)];
        const auto t0 = std::chrono::steady_clock::now();
        if (warm) qp->solve_warm(*r);
        else qp->solve(*r);
        const auto t1 = std::chrono::steady_clock::now();
        t.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
        iters += r->info.iterations;
        active += r->info.active_set;
        if (out != nullptr && rep == reps - 1) {
          std::fprintf(out, "%d %d %d %d", warm, k, int(r->status), r->info.iterations);
          for (int j = 0; j < n; ++j) std::fprintf(out, " %.17g", r->x[j]);
          for (int i = 0; i < m; ++i) std::fprintf(out, " %.17g", r->y[i]);
          std::fprintf(out, "\n");
        }
      }
    std::sort(t.begin(), t.end());
    std::printf("m=%d %s median %.0f ns p90 %.0f ns iterations %.2f active %.2f\n", m, warm ? "warm" : "cold",
                t[t.size() / 2], t[t.size() * 9 / 10], double(iters) / double(t.size()),
                double(active) / double(t.size()));
  }
  if (out != nullptr) std::fclose(out);
  return 0;
}
