# C++ micro-benchmarks (SQAM_BUILD_BENCHMARKS=ON). They print medians and percentiles; nothing
# here is a test. The Python scripts next to them compare against the numpy reference and the
# named peers (DAQP, OSQP) in the same run.
add_executable(bench_geometry bench_geometry.cpp)
target_link_libraries(bench_geometry PRIVATE sqam::sqam)
add_executable(bench_plant bench_plant.cpp)
target_link_libraries(bench_plant PRIVATE sqam::sim sqam::sqam)
add_executable(bench_wcet bench_wcet.cpp)
target_link_libraries(bench_wcet PRIVATE sqam::sqam)
add_executable(bench_scene bench_scene.cpp)
target_link_libraries(bench_scene PRIVATE sqam::sqam)
add_executable(bench_step bench_step.cpp)
target_link_libraries(bench_step PRIVATE sqam::sqam)
# Not a benchmark: the closed loop's bit fingerprint (compare two trees, see its file comment).
add_executable(controller_fingerprint controller_fingerprint.cpp)
target_link_libraries(controller_fingerprint PRIVATE sqam::sim sqam::sqam)
# sqam vs coal in one process (issue 16), when CMake finds coal (pip's coal: see the file comment).
find_package(coal CONFIG QUIET)
if(coal_FOUND)
  add_executable(bench_proximity_coal bench_proximity_coal.cpp)
  target_link_libraries(bench_proximity_coal PRIVATE sqam::sqam coal::coal)
else()
  message(STATUS "coal not found: bench_proximity_coal not built")
endif()
