// doctest main shared by every test executable: parses --cases=N for randomized suites.
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cstdlib>
#include <cstring>

#include "test_support.hpp"

namespace sqam_test {
int g_cases = 2000;
}

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--cases=", 8) == 0) sqam_test::g_cases = std::atoi(argv[i] + 8);
    if (std::strncmp(argv[i], "--seed=", 7) == 0) sqam_test::rng().seed(std::strtoull(argv[i] + 7, nullptr, 10));
  }
  doctest::Context ctx;
  ctx.applyCommandLine(argc, argv);
  return ctx.run();
}
