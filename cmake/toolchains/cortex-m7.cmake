# Bare-metal Cortex-M7 with a double-precision FPU (STM32H7/F7 class): Debian's
# gcc-arm-none-eabi, libnewlib-arm-none-eabi and libstdc++-arm-none-eabi-newlib.
#   cmake -S . -B build/m7 -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/cortex-m7.cmake \
#         -DSQAM_RT_ONLY=ON -DSQAM_BUILD_TESTS=OFF [-DSQAM_BUILD_FIRMWARE_CHECKS=ON]
# The product is a static library (the autopilot links it); cpp/firmware's image links against
# newlib-nano with the nosys stubs to prove the link. docs/firmware.md has the figures.
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)

set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_CXX_COMPILER arm-none-eabi-g++)
set(CMAKE_AR arm-none-eabi-ar CACHE FILEPATH "")
set(CMAKE_RANLIB arm-none-eabi-ranlib CACHE FILEPATH "")
set(SQAM_SIZE_TOOL arm-none-eabi-size CACHE FILEPATH "size(1) of the target")

# No OS to run or even link a test program on: CMake's compiler checks build a static library.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

# ABI and dialect of every translation unit: Thumb-2, FPv5 double-precision hard float,
# newlib-nano, no exceptions or RTTI; one thread runs the controller, so function-local statics
# need no guards. Sections per function/object so the image drops what it does not reach.
set(_sqam_m7 "-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb --specs=nano.specs")
set(CMAKE_C_FLAGS_INIT "${_sqam_m7} -ffunction-sections -fdata-sections")
# -Wno-psabi: GCC's note that passing some aggregates changed ABI in GCC 7.1 (matters only when
# mixing objects of older compilers; everything here is built by one).
set(CMAKE_CXX_FLAGS_INIT "${_sqam_m7} -ffunction-sections -fdata-sections -fno-exceptions -fno-rtti -fno-threadsafe-statics -Wno-psabi")
set(CMAKE_EXE_LINKER_FLAGS_INIT "--specs=nosys.specs -Wl,--gc-sections")

# Header-only dependencies (Eigen) are found on the host; libraries and programs on the target.
set(CMAKE_FIND_ROOT_PATH /usr/lib/arm-none-eabi)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE BOTH)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)
