#!/usr/bin/env bash
# Cross builds of the real-time core (docs/firmware.md); a stage of scripts/test.sh.
#   m7       Cortex-M7 bare metal (cmake/toolchains/cortex-m7.cmake): SQAM_RT_ONLY with PX4's
#            warnings and -Werror; links cpp/firmware's image (init + set_obstacles + step against
#            newlib-nano); prints .text/.data/.bss, sizeof(Controller) and the stack bound of the
#            real-time entry points against issue 14's limits; asserts that their call graphs
#            reach no allocator.
#   aarch64  aarch64 Linux (cmake/toolchains/aarch64-linux-gnu.cmake): SQAM_RT_ONLY with PX4's
#            warnings and -Werror, -O1; three of the core's C++ suites under qemu-aarch64 through CTest's
#            CMAKE_CROSSCOMPILING_EMULATOR with SQAM_AARCH64_CASES randomized cases.
# Usage: bash scripts/cross_build.sh [m7] [aarch64]   (both when no argument is given)
# Asserted (issue 14): sizeof(Controller) <= 64 KiB with 30 obstacles, and closed stack bounds
# step <= 4 KiB, init <= 8 KiB (an unbounded dynamic frame, an indirect call or recursion on a
# path fails; each call into libm/libc is charged SQAM_EXTERNAL_FRAME bytes, default 256).
# SQAM_STACK_ASSERT=0 prints the same verdicts without failing (local experiments).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
JOBS="${SQAM_JOBS:-2}"
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(m7 aarch64)

STACK_ROOTS=(--root 'step=sqam::Controller::step\(' --root 'init=sqam::Controller::init\('
             --root 'set_obstacles=sqam::Controller::set_obstacles\(' --root 'set_scene=sqam::Controller::set_scene\('
             --root 'qp_solve=sqam::DenseQP<[^>]*>::solve\(' --root 'dob_step=sqam::DobController::step\('
             --root 'flight_step=sqam::FlightInterface::step\(')
STACK_LIMITS=(--limit step=4096 --limit init=8192 --external-frame "${SQAM_EXTERNAL_FRAME:-256}")
ASSERT="${SQAM_STACK_ASSERT:-1}"
[ "$ASSERT" = 1 ] || STACK_LIMITS+=(--warn-only)
CONTROLLER_MAX=65536
# Asserted: no call chain of the real-time entry points (error branches included) reaches the
# allocator. The graph is GCC's after inlining, so Eigen's std::malloc path counts; set-up
# (init) does reach it (Eigen's blocked triangular solve in an LU) and is not checked.
ALLOC='(\bmalloc|\bcalloc|\brealloc|\bfree|_malloc_r|_free_r|memalign|aligned_alloc|sbrk|operator new|operator delete|__cxa_allocate_exception)\b'
NO_ALLOC=(--forbid "step=$ALLOC" --forbid "qp_solve=$ALLOC" --forbid "dob_step=$ALLOC" --forbid "flight_step=$ALLOC")

m7() {
  local B=build/ci-m7
  echo "== Cortex-M7 (arm-none-eabi, newlib-nano, -O2): real-time core, PX4 warnings + -Werror"
  # -O2: the usual level of flight code (and the one the sizes and stack figures are quoted at).
  cmake -S . -B "$B" -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/cortex-m7.cmake \
        -DCMAKE_BUILD_TYPE=Release "-DCMAKE_CXX_FLAGS_RELEASE=-O2 -DNDEBUG" -DSQAM_RT_ONLY=ON \
        -DSQAM_BUILD_TESTS=OFF -DSQAM_STRICT_WARNINGS=ON -DSQAM_STACK_USAGE=ON -DSQAM_BUILD_FIRMWARE_CHECKS=ON >/dev/null
  cmake --build "$B" -j "$JOBS"
  echo "-- static library (per object, then total)"
  arm-none-eabi-size -t "$B/libsqam.a" | sed 's|(ex [^)]*)||'
  echo "-- linked image: init + set_obstacles + reset + one step (cpp/firmware/link_check.cpp)"
  arm-none-eabi-size "$B/cpp/firmware/sqam_link_check"
  local hex
  hex=$(arm-none-eabi-nm -S -C "$B/cpp/firmware/sqam_link_check" | awk '/g_controller$/ {print $2}')
  [ -n "$hex" ] || { echo "g_controller not found in the image"; exit 1; }
  local size=$((16#$hex))
  if [ "$size" -le "$CONTROLLER_MAX" ]; then
    echo "sizeof(Controller) on Cortex-M7: $size B (issue 14: <= $CONTROLLER_MAX B): ok"
  elif [ "$ASSERT" = 1 ]; then
    echo "sizeof(Controller) on Cortex-M7: $size B (issue 14: <= $CONTROLLER_MAX B): EXCEEDED"; exit 1
  else
    echo "sizeof(Controller) on Cortex-M7: $size B (issue 14: <= $CONTROLLER_MAX B): EXCEEDED (not asserted)"
  fi
  echo "-- stack bound (GCC -fcallgraph-info=su, Cortex-M7 -O2; library callees charged ${SQAM_EXTERNAL_FRAME:-256} B each)"
  python3 scripts/stack_usage.py "$B/CMakeFiles/sqam.dir" "${STACK_ROOTS[@]}" "${STACK_LIMITS[@]}" "${NO_ALLOC[@]}"
}

aarch64() {
  local B=build/ci-aarch64
  echo "== aarch64 Linux (g++-aarch64-linux-gnu, -O1): real-time core suites under qemu-aarch64, PX4 warnings + -Werror"
  # Suites: the QP (on x86-64 its dot products take an SSE2 path, so the portable path is tested
  # only here), proximity and the SQ kernels. The allocation-counting suites are not
  # architecture-specific and run natively; the controller's suites need the simulator.
  # test_proximity's dense-sampling oracles cost minutes under qemu at their minimum case
  # counts; its other cases run here, and all of them run natively in the Release stage.
  cmake -S . -B "$B" -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/aarch64-linux-gnu.cmake \
        -DCMAKE_BUILD_TYPE=Release "-DCMAKE_CXX_FLAGS_RELEASE=-O1 -DNDEBUG" -DSQAM_RT_ONLY=ON \
        -DSQAM_BUILD_TESTS=ON -DSQAM_STRICT_WARNINGS=ON -DSQAM_TEST_CASES="${SQAM_AARCH64_CASES:-50}" \
        "-DSQAM_TEST_SUITES=test_dense_qp;test_proximity;test_superquadric" \
        "-DSQAM_TEST_EXCLUDE=*dense sampling*,pointy shapes*" >/dev/null
  cmake --build "$B" -j "$JOBS"
  ctest --test-dir "$B" --output-on-failure --no-tests=error -j "$JOBS"
}

for t in "${targets[@]}"; do
  start=$SECONDS
  case "$t" in
    m7) m7 ;;
    aarch64) aarch64 ;;
    *) echo "unknown target $t (m7, aarch64)"; exit 2 ;;
  esac
  echo "-- $t: $((SECONDS - start)) s"
done
