cmake_minimum_required(VERSION 3.16)
# The version below is the single source of truth: pyproject.toml reads it through
# scikit-build-core's regex provider and a test checks package.xml against it.
project(sqam VERSION 0.1.0 LANGUAGES CXX)

if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  set(SQAM_TOP_LEVEL ON)
else()
  set(SQAM_TOP_LEVEL OFF)
endif()

if(DEFINED SKBUILD)
  set(_sqam_default_tests OFF)
  set(_sqam_default_python ON)
else()
  set(_sqam_default_tests ${SQAM_TOP_LEVEL})
  set(_sqam_default_python OFF)
endif()

option(SQAM_BUILD_TESTS "Build the C++ doctest suites and register them with CTest" ${_sqam_default_tests})
option(SQAM_BUILD_PYTHON "Build the pybind11 extension sqam_tools._core" ${_sqam_default_python})
option(SQAM_BUILD_BENCHMARKS "Build the C++ micro-benchmarks (and, with SQAM_BUILD_PYTHON, the timing module sqam_tools._bench)" OFF)
option(SQAM_CHECK_RUNTIME_MALLOC "Define EIGEN_RUNTIME_NO_MALLOC so Eigen asserts on heap use inside guarded real-time sections" OFF)
option(SQAM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SQAM_GENERATE_STUBS "Generate .pyi stubs for the extension with pybind11-stubgen" ON)
# Flight-software builds (docs/firmware.md, scripts/cross_build.sh).
option(SQAM_RT_ONLY "Build the real-time core only: no simulator, closed loops, planar planner/collision checker, Python module or benchmarks" OFF)
option(SQAM_STRICT_WARNINGS "Compile the real-time core with PX4's warning set and -Werror" OFF)
option(SQAM_STACK_USAGE "Compile the real-time core with -fstack-usage -fcallgraph-info=su (scripts/stack_usage.py reads them)" OFF)
# Phase timers of Controller::step (ControlInfo::t_*_ns) and DenseQP::solve (solve_time_ns): ON
# reads the clock injected with Controller::set_phase_clock, else steady_clock; OFF compiles them
# out (no clock call, the fields stay 0). Default OFF on bare metal (no steady_clock behind newlib).
if(CMAKE_SYSTEM_NAME STREQUAL "Generic")
  set(_sqam_default_timers OFF)
else()
  set(_sqam_default_timers ON)
endif()
option(SQAM_PHASE_TIMERS "Phase timers in Controller::step and DenseQP::solve (docs/firmware.md)" ${_sqam_default_timers})
option(SQAM_BUILD_FIRMWARE_CHECKS "Build cpp/firmware: a small image that links init/set_obstacles/step (sizes, link proof)" OFF)
if(SQAM_RT_ONLY AND (SQAM_BUILD_PYTHON OR SQAM_BUILD_BENCHMARKS))
  message(FATAL_ERROR "SQAM_RT_ONLY=ON builds no simulator, which the Python module and the benchmarks need: "
                      "set SQAM_BUILD_PYTHON=OFF and SQAM_BUILD_BENCHMARKS=OFF")
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

configure_file(cmake/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/sqam/version.hpp @ONLY)

# The real-time core is cpp/src/*.cpp (that folder's top level) less the planar sources below. The
# simulation (the plant and the closed loop around it, namespace sqam::sim) lives in its own folders,
# cpp/src/sim and cpp/include/sqam/sim, and is its own library, sqam_sim (sqam::sim), which links
# the core; the core never depends on it. The planar collision checker and local planner (the
# benchmark's planning baselines, run before flight), the 3D local planner (whole_body_planner,
# offline planning) and the global planner's Voronoi cells (voronoi_cells) stay in sqam::sqam unless
# SQAM_RT_ONLY, which builds none of them.
file(GLOB SQAM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/*.cpp)
file(GLOB SQAM_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/sim/*.cpp)
set(SQAM_NON_RT_NAMES planar_collision planar_planner whole_body_planner voronoi_cells)
if(SQAM_RT_ONLY)
  foreach(name ${SQAM_NON_RT_NAMES})
    list(REMOVE_ITEM SQAM_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/${name}.cpp)
  endforeach()
endif()

# PX4's warning set (-Werror) under SQAM_STRICT_WARNINGS, on the real-time core's sources only;
# Eigen comes in as an imported target, so its headers are system headers and not checked.
set(SQAM_WARNINGS -Wall -Wextra -Wpedantic -Wshadow)
if(SQAM_STRICT_WARNINGS)
  list(APPEND SQAM_WARNINGS -Wfloat-equal -Wdouble-promotion -Werror)
endif()

add_library(sqam STATIC ${SQAM_SOURCES})
add_library(sqam::sqam ALIAS sqam)
target_compile_features(sqam PUBLIC cxx_std_17)
# Position-independent so the Python module can link it; a bare-metal image is linked at fixed
# addresses, where -fPIC would only add GOT indirections.
if(CMAKE_SYSTEM_NAME STREQUAL "Generic")
  set(_sqam_pic OFF)
else()
  set(_sqam_pic ON)
endif()
set_target_properties(sqam PROPERTIES CXX_EXTENSIONS OFF POSITION_INDEPENDENT_CODE ${_sqam_pic})
target_include_directories(sqam PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(sqam PUBLIC Eigen3::Eigen)
target_compile_options(sqam PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:${SQAM_WARNINGS}>)
if(SQAM_STRICT_WARNINGS AND NOT SQAM_RT_ONLY)
  # The simulation and planning sources are not flight code: the strict set is not asked of them.
  foreach(name ${SQAM_NON_RT_NAMES})
    set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/${name}.cpp PROPERTIES
      COMPILE_OPTIONS "-Wno-error;-Wno-float-equal;-Wno-double-promotion")
  endforeach()
endif()
if(SQAM_STACK_USAGE)
  # GCC writes <object>.su (frame per function) and <object>.ci (call graph with the frames).
  target_compile_options(sqam PRIVATE -fstack-usage -fcallgraph-info=su)
endif()
if(SQAM_PHASE_TIMERS)
  target_compile_definitions(sqam PUBLIC SQAM_PHASE_TIMERS=1)  # PUBLIC: dense_qp_impl.hpp and the tests read it
else()
  target_compile_definitions(sqam PUBLIC SQAM_PHASE_TIMERS=0)
endif()
if(SQAM_CHECK_RUNTIME_MALLOC)
  # Must be seen before the first Eigen include of every translation unit: PUBLIC definition.
  target_compile_definitions(sqam PUBLIC EIGEN_RUNTIME_NO_MALLOC SQAM_CHECK_RUNTIME_MALLOC)
endif()
if(SQAM_SANITIZE)
  target_compile_options(sqam PUBLIC -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  target_link_options(sqam PUBLIC -fsanitize=address,undefined)
endif()

# The simulation library (sim/plant.hpp, sim/closed_loop.hpp). Not flight code: the base warning set only, never SQAM_STRICT_WARNINGS' -Werror set.
if(NOT SQAM_RT_ONLY)
  add_library(sqam_sim STATIC ${SQAM_SIM_SOURCES})
  add_library(sqam::sim ALIAS sqam_sim)
  set_target_properties(sqam_sim PROPERTIES CXX_EXTENSIONS OFF POSITION_INDEPENDENT_CODE ${_sqam_pic} EXPORT_NAME sim)
  target_link_libraries(sqam_sim PUBLIC sqam)
  target_compile_options(sqam_sim PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow>)
endif()

if(SQAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(cpp/tests)
  if(NOT SQAM_RT_ONLY)
    add_subdirectory(examples)  # the firmware loop example (it flies the simulator), run as a test
  endif()
endif()

# With SQAM_BUILD_PYTHON the benchmarks also build the optional module sqam_tools._bench.
# Off by default and in the wheel.
if(SQAM_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

if(SQAM_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()

if(SQAM_BUILD_FIRMWARE_CHECKS)
  add_subdirectory(cpp/firmware)
endif()

# ---------------------------------------------------------------- install / export
if(DEFINED SKBUILD)
  # The Python package ships the bundled robot and scenario files (sqam_tools/data).
  install(DIRECTORY config/ DESTINATION sqam_tools/data)
else()
  include(CMakePackageConfigHelpers)
  set(_sqam_install_targets sqam)
  if(NOT SQAM_RT_ONLY)
    list(APPEND _sqam_install_targets sqam_sim)
  endif()
  install(TARGETS ${_sqam_install_targets} EXPORT sqamTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
          INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  # An RT-only install carries only the headers of what it built (no sim/ folder).
  set(_sqam_header_excludes)
  if(SQAM_RT_ONLY)
    list(APPEND _sqam_header_excludes PATTERN sim EXCLUDE)
    foreach(name planar_collision planar_planner planar_scene whole_body_planner voronoi_cells)
      list(APPEND _sqam_header_excludes PATTERN ${name}.hpp EXCLUDE)
    endforeach()
  endif()
  install(DIRECTORY cpp/include/sqam DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} ${_sqam_header_excludes})
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/generated/sqam/version.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/sqam)
  install(EXPORT sqamTargets NAMESPACE sqam:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sqam)
  configure_package_config_file(cmake/sqamConfig.cmake.in
    ${CMAKE_CURRENT_BINARY_DIR}/sqamConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sqam)
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/sqamConfigVersion.cmake
    VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/sqamConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/sqamConfigVersion.cmake
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sqam)
  # colcon / ament: package index marker and manifest, so a ROS workspace can find sqam.
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/ament_index_marker "")
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/ament_index_marker
          DESTINATION ${CMAKE_INSTALL_DATADIR}/ament_index/resource_index/packages RENAME sqam)
  install(FILES package.xml DESTINATION ${CMAKE_INSTALL_DATADIR}/sqam)
endif()
