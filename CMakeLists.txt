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
option(SQAM_BUILD_BENCHMARKS "Build the C++ micro-benchmarks" OFF)
option(SQAM_CHECK_RUNTIME_MALLOC "Define EIGEN_RUNTIME_NO_MALLOC so Eigen asserts on heap use inside guarded real-time sections" OFF)
option(SQAM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SQAM_GENERATE_STUBS "Generate .pyi stubs for the extension with pybind11-stubgen" ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

configure_file(cmake/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/sqam/version.hpp @ONLY)

file(GLOB SQAM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/*.cpp)
add_library(sqam STATIC ${SQAM_SOURCES})
add_library(sqam::sqam ALIAS sqam)
target_compile_features(sqam PUBLIC cxx_std_17)
set_target_properties(sqam PROPERTIES CXX_EXTENSIONS OFF POSITION_INDEPENDENT_CODE ON)
target_include_directories(sqam PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(sqam PUBLIC Eigen3::Eigen)
target_compile_options(sqam PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow>)
if(SQAM_CHECK_RUNTIME_MALLOC)
  # Must be seen before the first Eigen include of every translation unit: PUBLIC definition.
  target_compile_definitions(sqam PUBLIC EIGEN_RUNTIME_NO_MALLOC SQAM_CHECK_RUNTIME_MALLOC)
endif()
if(SQAM_SANITIZE)
  target_compile_options(sqam PUBLIC -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  target_link_options(sqam PUBLIC -fsanitize=address,undefined)
endif()

if(SQAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(cpp/tests)
  add_subdirectory(examples)  # the firmware loop example, run as a test
endif()

if(SQAM_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

if(SQAM_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()

# ---------------------------------------------------------------- install / export
if(DEFINED SKBUILD)
  # The Python package ships the bundled robot and scenario files (sqam_tools/data).
  install(DIRECTORY config/ DESTINATION sqam_tools/data)
else()
  include(CMakePackageConfigHelpers)
  install(TARGETS sqam EXPORT sqamTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
          INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(DIRECTORY cpp/include/sqam DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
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
