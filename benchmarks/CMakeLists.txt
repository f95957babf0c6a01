# C++ micro-benchmarks (SQAM_BUILD_BENCHMARKS=ON). They print medians and percentiles; nothing
# here is a test. The Python scripts next to them compare against the numpy reference and the
# named peers (DAQP, OSQP) in the same run.
add_executable(bench_geometry bench_geometry.cpp)
target_link_libraries(bench_geometry PRIVATE sqam::sqam)
add_executable(bench_plant bench_plant.cpp)
target_link_libraries(bench_plant PRIVATE sqam::sim sqam::sqam)
add_executable(bench_wcet bench_wcet.cpp)
target_link_libraries(bench_wcet PRIVATE sqam::sqam)

# sqam_tools._bench: the C++ timing loops of bench_geometry.py (bench_module.cpp), an optional
# extension module next to _core. Only with SQAM_BUILD_PYTHON; never part of the default wheel
# (pip install . -C cmake.define.SQAM_BUILD_BENCHMARKS=ON installs it, docs/benchmark.md).
if(SQAM_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_bench MODULE bench_module.cpp)
  target_link_libraries(_bench PRIVATE sqam::sqam)
  install(TARGETS _bench DESTINATION sqam_tools)
endif()
