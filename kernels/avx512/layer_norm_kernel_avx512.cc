#include "kernels/avx512/layer_norm_kernel_avx512.h"

#if defined(__GNUC__) && defined(__x86_64__)

#include <cmath>

#include "kernels/avx512/avx512_math.h"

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

// The sum of V (a power of two) vectors as a tree: a chain of V - 1 dependent additions would be
// most of a row's latency.
template <int V>
LOFLAT_AVX512_INLINE __m512 TreeSum(__m512* t) {
  for (int width = V; width > 1; width /= 2) {
    for (int j = 0; j < width / 2; ++j) t[j] = _mm512_add_ps(t[2 * j], t[2 * j + 1]);
  }
  return t[0];
}

// The same steps for C = 16 V (the transformers' 128 and 256): each row's values stay in
// registers between the passes (no buffer round trip, no masks), and R rows go through each step
// together, so that one row's horizontal sums, square root and division overlap another's.
template <int V, int R, typename In, typename Res, typename Out>
LOFLAT_AVX512_INLINE void RowGroup(const LayerNormRows& a, int64_t r) {
  constexpr int64_t c = 16 * V;
  constexpr float inv_c = 1.0f / static_cast<float>(c);
  __m512 x[R][V];
  __m512 mean[R], inv_std[R];
  for (int i = 0; i < R; ++i) {
    const In* src = static_cast<const In*>(a.x) + (r + i) * a.x_stride;
    __m512 t[V];
    for (int j = 0; j < V; ++j) t[j] = x[i][j] = Load(src + 16 * j, __mmask16{0xFFFF});
    mean[i] = _mm512_set1_ps(_mm512_reduce_add_ps(TreeSum<V>(t)) * inv_c);
  }
  for (int i = 0; i < R; ++i) {
    __m512 t[V];
    for (int j = 0; j < V; ++j) {
      x[i][j] = _mm512_sub_ps(x[i][j], mean[i]);
      t[j] = _mm512_mul_ps(x[i][j], x[i][j]);
    }
    inv_std[i] =
        _mm512_set1_ps(1.0f / std::sqrt(_mm512_reduce_add_ps(TreeSum<V>(t)) * inv_c + a.eps));
  }
  for (int i = 0; i < R; ++i) {
    Out* out = static_cast<Out*>(a.out) + (r + i) * c;
    const Res* res = a.residual != nullptr
                         ? static_cast<const Res*>(a.residual) + (r + i) * a.residual_stride
                         : nullptr;
    for (int j = 0; j < V; ++j) {
      const __mmask16 all{0xFFFF};
      __m512 y = _mm512_fmadd_ps(_mm512_mul_ps(x[i][j], inv_std[i]), Load(a.weight + 16 * j, all),
                                 Load(a.bias + 16 * j, all));
      if (res != nullptr) y = _mm512_add_ps(y, Load(res + 16 * j, all));
      Store(out + 16 * j, all, y);
    }
  }
}

// Rows in groups of R (registers: R V row values and the step's temporaries within 32).
template <int V, typename In, typename Res, typename Out>
LOFLAT_AVX512_INLINE void RowsInRegisters(const LayerNormRows& a, int64_t begin, int64_t end) {
  constexpr int R = V <= 8 ? 2 : 1;
  int64_t r = begin;
  for (; r + R <= end; r += R) RowGroup<V, R, In, Res, Out>(a, r);
  for (; r < end; ++r) RowGroup<V, 1, In, Res, Out>(a, r);
}

using RowsFunction = void (*)(const LayerNormRows&, int64_t, int64_t, float*);

#define LOFLAT_LAYER_NORM_AVX512(Name, In, Res, Out)                                        \
  LOFLAT_AVX512 void Name(const LayerNormRows& a, int64_t begin, int64_t end, float* buf) { \
    if (a.c == 128) return RowsInRegisters<8, In, Res, Out>(a, begin, end);                 \
    if (a.c == 256) return RowsInRegisters<16, In, Res, Out>(a, begin, end);                \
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
