#include "kernels/avx512/elu_feature_map_avx512.h"

#if defined(__GNUC__) && defined(__x86_64__)

#include "kernels/avx512/avx512_math.h"

namespace loflat::avx512 {
namespace {

template <typename T>
LOFLAT_AVX512_INLINE void EluPlusOneBody(const T* x, int64_t c, float* out) {
  const __m512 zero = _mm512_setzero_ps(), one = _mm512_set1_ps(1.0f);
  for (int64_t j = 0; j < c; j += kLanes) {
    const __mmask16 in = Lanes(j, c);
    const __m512 v = Load(x + j, in);
    const __mmask16 positive = _mm512_cmp_ps_mask(v, zero, _CMP_GT_OQ);
    const __m512 y = _mm512_mask_add_ps(Exp(_mm512_min_ps(v, zero)), positive, v, one);
    Store(out + j, in, y);
  }
}

}  // namespace

LOFLAT_AVX512 void EluPlusOneToken(const float* x, int64_t c, float* out) {
  EluPlusOneBody(x, c, out);
}
LOFLAT_AVX512 void EluPlusOneToken(const uint16_t* x, int64_t c, float* out) {
  EluPlusOneBody(x, c, out);
}

// In place: each vector is read before it is written.
LOFLAT_AVX512 void EluPlusOneInPlace(float* x, int64_t n, float* scratch) {
  EluPlusOneBody(x, n, x);
}

}  // namespace loflat::avx512

#endif
