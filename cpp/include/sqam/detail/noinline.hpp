#pragma once
/// \file noinline.hpp
/// SQAM_NOINLINE keeps a callee's locals in its own frame: a helper of a real-time entry point
/// whose frame is not on the deepest call chain (docs/firmware.md "Stack") is marked with it so
/// that its locals do not enlarge the caller's frame, which every chain below the caller pays.
#if defined(__GNUC__) || defined(__clang__)
#define SQAM_NOINLINE __attribute__((noinline))
#elif defined(_MSC_VER)
#define SQAM_NOINLINE __declspec(noinline)
#else
#define SQAM_NOINLINE
#endif
