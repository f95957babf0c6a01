#pragma once
/// \file no_alloca.hpp
/// Included first (before any Eigen header) by the set-up translation units whose Eigen solvers
/// take temporaries from the stack (am_model.cpp's LU, dob.cpp's and dob_bound.cpp's matrix
/// exponentials). Eigen allocates those temporaries with alloca when the platform is Linux / macOS
/// or `alloca` is a macro (newlib's <alloca.h>, pulled in by <stdlib.h>), which gives init() a
/// dynamic stack frame that no static bound covers (docs/firmware.md "Stack"). Removing the macro
/// on the other platforms makes Eigen take them from malloc instead (set-up may allocate; step()
/// never reaches these solvers): the frames are static and the arithmetic is the same.
#include <cstdlib>
#if !defined(__linux__) && !defined(__APPLE__) && defined(alloca)
#undef alloca
#endif
