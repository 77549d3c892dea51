#include "matcher/bf16_narrowing.h"

#include "matcher/bf16_bits.h"
#include "matcher/cpu_features.h"
#include "matcher/kernel_multiversion.h"

#if defined(__GNUC__) && defined(__x86_64__)
#include "matcher/avx512_math.h"
// LOFLAT_AVX512's instruction sets (so that avx512_math.h's helpers inline) and AVX512-BF16.
#define LOFLAT_AVX512_BF16 \
  __attribute__((target("avx512f,avx512dq,avx512bw,avx512vl,fma,avx512bf16")))
#endif

namespace loflat {
namespace {

LOFLAT_MULTIVERSION void NarrowPortable(const float* in, int64_t in_stride, int64_t rows, int64_t c,
                                        uint16_t* out, int64_t out_stride) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t j = 0; j < c; ++j)
      out[r * out_stride + j] = FloatToBf16Bits(in[r * in_stride + j]);
  }
}

#if defined(__GNUC__) && defined(__x86_64__)
LOFLAT_AVX512_BF16 void NarrowAvx512Bf16(const float* in, int64_t in_stride, int64_t rows,
                                         int64_t c, uint16_t* out, int64_t out_stride) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* i = in + r * in_stride;
    uint16_t* o = out + r * out_stride;
    int64_t j = 0;
    for (; j + 32 <= c; j += 32) {
      const __m512bh v = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(i + j + 16), _mm512_loadu_ps(i + j));
      _mm512_storeu_si512(o + j, reinterpret_cast<__m512i>(v));
    }
    for (; j < c; j += avx512::kLanes) {
      const __mmask16 m = avx512::Lanes(j, c);
      const __m256bh v = _mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(m, i + j));
      _mm256_mask_storeu_epi16(o + j, m, reinterpret_cast<__m256i>(v));
    }
  }
}
#endif

}  // namespace

void NarrowRowsToBf16(const float* in, int64_t in_stride, int64_t rows, int64_t c, uint16_t* out,
                      int64_t out_stride) {
#if defined(__GNUC__) && defined(__x86_64__)
  static const bool has_bf16 = CpuHasAvx512Bf16();
  if (has_bf16 && ActiveKernelIsa() == KernelIsa::kAvx512) {
    return NarrowAvx512Bf16(in, in_stride, rows, c, out, out_stride);
  }
#endif
  NarrowPortable(in, in_stride, rows, c, out, out_stride);
}

}  // namespace loflat
