find_package(doctest REQUIRED)

# One executable per area: every cpp/tests/test_*.cpp. Each accepts doctest's flags plus
# --cases=N (seeded randomized property tests; default set per suite).
set(SQAM_TEST_CASES "2000" CACHE STRING "Randomized cases per property test")
# doctest test cases left out of every suite (doctest's --test-case-exclude: comma-separated
# wildcards), e.g. the dense-sampling oracles of test_proximity under qemu (scripts/cross_build.sh).
set(SQAM_TEST_EXCLUDE "" CACHE STRING "doctest --test-case-exclude patterns for every suite (empty: none)")
file(GLOB SQAM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
# doctest's implementation and the shared main are compiled once (an object library) and linked
# into every suite: it is the heaviest translation unit, and CI builds the suites three times.
add_library(sqam_doctest_main OBJECT doctest_main.cpp)
target_link_libraries(sqam_doctest_main PUBLIC sqam::sqam doctest::doctest)
# A subset of the suites (e.g. the colcon stage of scripts/test.sh, which checks the ROS packaging
# while the Release and checked stages run every suite): empty = all.
set(SQAM_TEST_SUITES "" CACHE STRING "Semicolon list of the test suites to build (empty: every test_*.cpp)")
# SQAM_RT_ONLY builds no simulator, closed loop, planar planner/collision checker or 3D local planner: a suite that
# includes one of their headers is left out there.
foreach(src ${SQAM_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  if(SQAM_TEST_SUITES AND NOT name IN_LIST SQAM_TEST_SUITES)
    continue()
  endif()
  file(STRINGS ${src} _sim_includes REGEX "^#include <sqam/sim/[a-z_]+\\.hpp>")
  if(SQAM_RT_ONLY)
    file(STRINGS ${src} _non_rt_includes REGEX "^#include <sqam/(sim/[a-z_]+|planar_[a-z]+|whole_body_planner|voronoi_cells)\\.hpp>")
    if(_non_rt_includes)
      continue()
    endif()
  endif()
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE sqam_doctest_main sqam::sqam doctest::doctest)
  if(_sim_includes)  # the suites that fly the plant link the simulation library
    target_link_libraries(${name} PRIVATE sqam::sim)
  endif()
  target_compile_options(${name} PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
  if(name STREQUAL "test_controller_wcet")
    # the adversarial sequences are shared with benchmarks/bench_wcet.cpp
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/benchmarks)
  endif()
  if(SQAM_TEST_EXCLUDE)
    add_test(NAME ${name} COMMAND ${name} --cases=${SQAM_TEST_CASES} "--test-case-exclude=${SQAM_TEST_EXCLUDE}")
  else()
    add_test(NAME ${name} COMMAND ${name} --cases=${SQAM_TEST_CASES})
  endif()
endforeach()

# A downstream project built against the *installed* package: find_package(sqam) must work.
# It builds and runs with the host's compiler, so a cross build does not register it.
if(NOT CMAKE_CROSSCOMPILING)
  add_test(NAME install_consumer
    COMMAND ${CMAKE_COMMAND}
      -DSQAM_BINARY_DIR=${PROJECT_BINARY_DIR}
      -DCONSUMER_SOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
      -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_check
      -DCMAKE_GENERATOR=${CMAKE_GENERATOR}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
endif()
