# examples/firmware_loop.cpp: an autopilot-style module on the firmware interface
# (flight_interface.hpp), flown against the simulator in both frame conventions and checked against
# the Euler-angle interface; CTest runs it (it exits non-zero on a mismatch).
add_executable(firmware_loop firmware_loop.cpp)
target_link_libraries(firmware_loop PRIVATE sqam::sim sqam::sqam)
target_compile_options(firmware_loop PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
add_test(NAME firmware_loop_flu_enu COMMAND firmware_loop flu_enu)
add_test(NAME firmware_loop_frd_ned COMMAND firmware_loop frd_ned)
