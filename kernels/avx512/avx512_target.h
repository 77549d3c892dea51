// The target attributes of the hand-written variants: functions with AVX-512 intrinsics
// (KernelIsa::kAvx512) and those that also use AVX512_BF16's (KernelIsa::kAvx512Bf16), and the
// helpers inlined into them. Only kernels/avx512/ compiles for these instruction sets; the
// dispatch (kernels/dispatch.h) calls such a function only where the CPU has them.
#pragma once

#if defined(__GNUC__) && defined(__x86_64__)
#define LOFLAT_AVX512 __attribute__((target("avx512f,avx512dq,avx512bw,avx512vl,fma")))
#define LOFLAT_AVX512_INLINE LOFLAT_AVX512 inline __attribute__((always_inline))
#define LOFLAT_AVX512_BF16 \
  __attribute__((target("avx512f,avx512dq,avx512bw,avx512vl,fma,avx512bf16")))
#define LOFLAT_AVX512_BF16_INLINE LOFLAT_AVX512_BF16 inline __attribute__((always_inline))
#endif
