#pragma once
// Counting replacements of the global operator new / delete, shared by the no-allocation tests.
// Include from exactly one translation unit of a test executable (the definitions below are
// the program's replacements). Counting: g_allocations counts every allocation; g_news counts
// those made while g_counting is true.
#include <atomic>
#include <cstdlib>
#include <new>

// GCC (notably with -fsanitize) flags the malloc/free pairing inside the replaced operators as
// mismatched; it is not.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

namespace sqam_test {
inline std::atomic<long> g_allocations{0};
inline std::atomic<long> g_news{0};
inline std::atomic<bool> g_counting{false};
inline void count_allocation() noexcept {
  ++g_allocations;
  if (g_counting.load()) ++g_news;
}
inline void* counted_alloc(std::size_t n) {
  count_allocation();
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
}  // namespace sqam_test

void* operator new(std::size_t n) { return sqam_test::counted_alloc(n); }
void* operator new[](std::size_t n) { return sqam_test::counted_alloc(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  sqam_test::count_allocation();
  return std::malloc(n == 0 ? 1 : n);
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  sqam_test::count_allocation();
  return std::malloc(n == 0 ? 1 : n);
}
void* operator new(std::size_t n, std::align_val_t a) {
  sqam_test::count_allocation();
  const std::size_t al = static_cast<std::size_t>(a);
  if (void* p = std::aligned_alloc(al, (n + al - 1) / al * al)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
