#include "matcher/layer_norm_kernel_avx512.h"

#if defined(__GNUC__) && defined(__x86_64__)

#include <cmath>

#include "matcher/avx512_math.h"
#include "matcher/kernel_multiversion.h"

namespace loflat::avx512 {
namespace {

// As the portable loop: the row in a float buffer, its mean, then the squared deviations (exact
// where E[x^2] - mean^2 cancels), then the normalised row with the residual added.
template <typename In, typename Res, typename Out>
LOFLAT_AVX512_INLINE void RowsBody(const LayerNormRows& a, int64_t begin, int64_t end, float* buf) {
  const int64_t c = a.c;
  const float inv_c = 1.0f / static_cast<float>(c);
  const auto* weight = a.weight;
  const auto* bias = a.bias;
  for (int64_t r = begin; r < end; ++r) {
    const In* x = static_cast<const In*>(a.x) + r * a.x_stride;
    __m512 sum = _mm512_setzero_ps();
    for (int64_t j = 0; j < c; j += kLanes) {
      const __mmask16 in = Lanes(j, c);
      const __m512 v = Load(x + j, in);
      Store(buf + j, in, v);
      sum = _mm512_add_ps(sum, v);
    }
    const __m512 mean = _mm512_set1_ps(_mm512_reduce_add_ps(sum) * inv_c);
    __m512 squares = _mm512_setzero_ps();
    for (int64_t j = 0; j < c; j += kLanes) {
      const __mmask16 in = Lanes(j, c);
      const __m512 d = _mm512_maskz_sub_ps(in, Load(buf + j, in), mean);
      squares = _mm512_fmadd_ps(d, d, squares);
    }
    const __m512 inv_std =
        _mm512_set1_ps(1.0f / std::sqrt(_mm512_reduce_add_ps(squares) * inv_c + a.eps));
    Out* out = static_cast<Out*>(a.out) + r * c;
    const Res* res = a.residual != nullptr
                         ? static_cast<const Res*>(a.residual) + r * a.residual_stride
                         : nullptr;
    for (int64_t j = 0; j < c; j += kLanes) {
      const __mmask16 in = Lanes(j, c);
      const __m512 d = _mm512_sub_ps(Load(buf + j, in), mean);
      __m512 y =
          _mm512_fmadd_ps(_mm512_mul_ps(d, inv_std), Load(weight + j, in), Load(bias + j, in));
      if (res != nullptr) y = _mm512_add_ps(y, Load(res + j, in));
      Store(out + j, in, y);
    }
  }
}

using RowsFunction = void (*)(const LayerNormRows&, int64_t, int64_t, float*);

#define LOFLAT_LAYER_NORM_AVX512(Name, In, Res, Out)                                        \
  LOFLAT_AVX512 void Name(const LayerNormRows& a, int64_t begin, int64_t end, float* buf) { \
    RowsBody<In, Res, Out>(a, begin, end, buf);                                             \
  }
LOFLAT_LAYER_NORM_DTYPES(LOFLAT_LAYER_NORM_AVX512)

}  // namespace

void NormaliseRows(const LayerNormRows& a, int64_t begin, int64_t end, float* buf) {
  static constexpr RowsFunction kTable[8] = LOFLAT_LAYER_NORM_TABLE;
  kTable[LayerNormVariant(a)](a, begin, end, buf);
}

}  // namespace loflat::avx512

#endif
