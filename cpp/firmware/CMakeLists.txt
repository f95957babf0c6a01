# Firmware checks (SQAM_BUILD_FIRMWARE_CHECKS; on in scripts/cross_build.sh's Cortex-M7 build).
#
# sqam_link_check: a bare-metal program that sets a Controller up and runs one step, linked
# against newlib-nano with the nosys stubs: every symbol the real-time core needs must resolve
# on the target, and its size(1) is the footprint of an image that flies the controller.
add_executable(sqam_link_check link_check.cpp)
target_link_libraries(sqam_link_check PRIVATE sqam::sqam)
target_compile_options(sqam_link_check PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:${SQAM_WARNINGS}>)
target_link_options(sqam_link_check PRIVATE -Wl,-Map=$<TARGET_FILE:sqam_link_check>.map)
