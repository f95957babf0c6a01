#!/usr/bin/env bash
# The whole test suite: C++ (doctest via CTest, incl. the install-consumer check), the
# no-allocation + ASan + UBSan build, the Cortex-M7 and aarch64 cross builds of the real-time
# core (scripts/cross_build.sh), colcon build + test, and pytest (C++ vs numpy
# reference, properties, fault injection, hypothesis fuzz of the controller).
# Exits non-zero on any failure and when no test ran.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_env.sh"
cd "$ROOT"
JOBS="${SQAM_JOBS:-2}"

echo "== C++: configure, build, ctest (Release)"
cmake -S . -B build/ci -G Ninja -DCMAKE_BUILD_TYPE=Release -DSQAM_BUILD_TESTS=ON >/dev/null
cmake --build build/ci -j "$JOBS"
ctest --test-dir build/ci --output-on-failure --no-tests=error -j "$JOBS"

echo "== C++: checked build: EIGEN_RUNTIME_NO_MALLOC asserts + AddressSanitizer + UndefinedBehaviorSanitizer"
# One build serves both checks (they are compatible): Eigen asserts on any heap use inside the
# real-time paths, and ASan/UBSan stop at the first report. -O1 keeps build and run short;
# fewer randomized cases than the Release build.
cmake -S . -B build/ci-checked -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
      -DSQAM_BUILD_TESTS=ON -DSQAM_CHECK_RUNTIME_MALLOC=ON -DSQAM_SANITIZE=ON -DSQAM_TEST_CASES=100 >/dev/null
cmake --build build/ci-checked -j "$JOBS"
ASAN_OPTIONS="halt_on_error=1:abort_on_error=1:detect_stack_use_after_return=1:strict_string_checks=1" \
UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1" \
  ctest --test-dir build/ci-checked --output-on-failure --no-tests=error -j "$JOBS" -E install_consumer

# Cortex-M7 (sizes, sizeof(Controller), stack bound) and aarch64 (three core suites under
# qemu-aarch64), both with PX4's warnings and -Werror on the core; it prints its own headers.
bash "$ROOT/scripts/cross_build.sh" m7 aarch64

echo "== colcon build + test in a scratch workspace holding the repository"
# This stage checks the ROS packaging (package.xml, colcon build/test/test-result, the installed
# package found by a downstream CMake project); the stages above run every suite, so colcon builds
# the consumer check and two suites only (SQAM_TEST_SUITES), not the whole set a third time.
WS="$ROOT/build/colcon_ws"
rm -rf "$WS" && mkdir -p "$WS/src" && ln -s "$ROOT" "$WS/src/sqam"
( cd "$WS" && colcon --log-base log build --base-paths src --cmake-args -DCMAKE_BUILD_TYPE=Release -DSQAM_TEST_CASES=300 "-DSQAM_TEST_SUITES=test_model;test_controller_noalloc" \
    --event-handlers console_cohesion- >/dev/null \
  && colcon --log-base log test --base-paths src --event-handlers console_direct- >/dev/null \
  && colcon --log-base log test-result --all --verbose )

echo "== Python: pytest"
set +e
"$ROOT/.venv/bin/python" -m pytest -q -p no:cacheprovider python/tests "$@"
rc=$?
set -e
if [ $rc -eq 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi
exit $rc
