#include "kernels/avx512/bf16_narrowing_avx512.h"

#if defined(__GNUC__) && defined(__x86_64__)

#include "kernels/avx512/avx512_math.h"

namespace loflat::avx512 {

LOFLAT_AVX512_BF16 void NarrowRowsToBf16(const float* in, int64_t in_stride, int64_t rows,
                                         int64_t c, uint16_t* out, int64_t out_stride) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* i = in + r * in_stride;
    uint16_t* o = out + r * out_stride;
    int64_t j = 0;
    for (; j + 32 <= c; j += 32) {
      const __m512bh v = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(i + j + 16), _mm512_loadu_ps(i + j));
      _mm512_storeu_si512(o + j, reinterpret_cast<__m512i>(v));
    }
    for (; j < c; j += kLanes) {
      const __mmask16 m = Lanes(j, c);
      const __m256bh v = _mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(m, i + j));
      _mm256_mask_storeu_epi16(o + j, m, reinterpret_cast<__m256i>(v));
    }
  }
}

}  // namespace loflat::avx512

#endif
