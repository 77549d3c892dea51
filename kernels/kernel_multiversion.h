// Compiler multiversioning of the portable loops: GCC compiles each LOFLAT_MULTIVERSION function
// for AVX-512 (x86-64-v4), AVX2 + FMA and the build's plain x86-64 baseline, and the loader picks
// one by the CPU's features. It is not a kernel variant (kernels/dispatch.h): one C++ loop whose
// auto-vectorisation needs wider registers than the baseline's SSE2, chosen once per process, so
// ScopedKernelIsa's portable path still runs the widest clone the CPU has.
#pragma once

#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__)
#define LOFLAT_MULTIVERSION \
  __attribute__((target_clones("arch=x86-64-v4", "arch=haswell", "default")))
#else
#define LOFLAT_MULTIVERSION
#endif

// Helpers inlined into each multiversioned caller, so that they are compiled for its instruction
// set.
#define LOFLAT_INLINE inline __attribute__((always_inline))
