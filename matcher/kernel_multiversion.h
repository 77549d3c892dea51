// Function attributes of the project's hand-written CPU kernels.
#pragma once

// The inner loops, compiled also for AVX-512 (x86-64-v4) and AVX2+FMA and picked at load time
// (the build's baseline is plain x86-64, whose SSE2 code ran them at about 3 GFLOP/s).
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__)
#define LOFLAT_MULTIVERSION \
  __attribute__((target_clones("arch=x86-64-v4", "arch=haswell", "default")))
#else
#define LOFLAT_MULTIVERSION
#endif

// Helpers inlined into each multiversioned caller, so that they are compiled for its instruction
// set.
#define LOFLAT_INLINE inline __attribute__((always_inline))

// Kernels written with AVX-512 intrinsics (called only where CpuHasAvx512(), cpu_features.h), and
// the helpers inlined into them.
#if defined(__GNUC__) && defined(__x86_64__)
#define LOFLAT_AVX512 __attribute__((target("avx512f,avx512dq,avx512bw,avx512vl,fma")))
#define LOFLAT_AVX512_INLINE LOFLAT_AVX512 inline __attribute__((always_inline))
#endif
