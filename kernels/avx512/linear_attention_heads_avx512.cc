#include "kernels/avx512/linear_attention_heads_avx512.h"

#if defined(__GNUC__) && defined(__x86_64__)

#include "kernels/avx512/avx512_math.h"

namespace loflat::avx512 {
namespace {

// Queries of a 32-wide head taken together: each K V row loaded once for all of them.
constexpr int64_t kQueryBlock = 4;

}  // namespace

LOFLAT_AVX512 void AccumulateKv16(const float* k, int64_t k_stride, const float* v,
                                  int64_t v_stride, int64_t s, int64_t dh, float* kv, float* ksum) {
  __m512 acc[16];
#pragma GCC unroll 16
  for (int i = 0; i < 16; ++i) acc[i] = _mm512_loadu_ps(kv + 16 * i);
  __m512 sum = _mm512_loadu_ps(ksum);
  for (int64_t t = 0; t < s; ++t) {
    const float* kt = k + t * k_stride;
    const __m512 vt = _mm512_loadu_ps(v + t * v_stride);
    sum = _mm512_add_ps(sum, _mm512_loadu_ps(kt));
#pragma GCC unroll 16
    for (int i = 0; i < 16; ++i) acc[i] = _mm512_fmadd_ps(_mm512_set1_ps(kt[i]), vt, acc[i]);
  }
#pragma GCC unroll 16
  for (int i = 0; i < 16; ++i) _mm512_storeu_ps(kv + 16 * i, acc[i]);
  _mm512_storeu_ps(ksum, sum);
}

LOFLAT_AVX512 void ApplyKv16(const float* q, int64_t q_stride, int64_t l, int64_t dh,
                             const float* kv, const float* ksum, float out_scale, float eps,
                             float* out, int64_t out_stride, float* num) {
  __m512 rows[16];
#pragma GCC unroll 16
  for (int i = 0; i < 16; ++i) rows[i] = _mm512_loadu_ps(kv + 16 * i);
  const __m512 sum = _mm512_loadu_ps(ksum);
  for (int64_t t = 0; t < l; ++t) {
    const float* qt = q + t * q_stride;
    const float den = _mm512_reduce_add_ps(_mm512_mul_ps(_mm512_loadu_ps(qt), sum));
    // Four partial sums: one chain of 16 dependent FMAs would wait on their latency.
    __m512 part[4] = {_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps(),
                      _mm512_setzero_ps()};
#pragma GCC unroll 16
    for (int i = 0; i < 16; ++i) {
      part[i % 4] = _mm512_fmadd_ps(_mm512_set1_ps(qt[i]), rows[i], part[i % 4]);
    }
    const __m512 num =
        _mm512_add_ps(_mm512_add_ps(part[0], part[1]), _mm512_add_ps(part[2], part[3]));
    _mm512_storeu_ps(out + t * out_stride,
                     _mm512_mul_ps(num, _mm512_set1_ps(out_scale / (den + eps))));
  }
}

LOFLAT_AVX512 void ApplyKv32(const float* q, int64_t q_stride, int64_t l, int64_t dh,
                             const float* kv, const float* ksum, float out_scale, float eps,
                             float* out, int64_t out_stride, float* num) {
  const __m512 sum0 = _mm512_loadu_ps(ksum), sum1 = _mm512_loadu_ps(ksum + 16);
  for (int64_t t0 = 0; t0 < l; t0 += kQueryBlock) {
    const int64_t n = l - t0 < kQueryBlock ? l - t0 : kQueryBlock;
    const float* qb = q + t0 * q_stride;
    __m512 lo[kQueryBlock], hi[kQueryBlock];
#pragma GCC unroll 4
    for (int64_t b = 0; b < kQueryBlock; ++b) lo[b] = hi[b] = _mm512_setzero_ps();
    for (int i = 0; i < 32; ++i) {
      const __m512 r0 = _mm512_loadu_ps(kv + 32 * i), r1 = _mm512_loadu_ps(kv + 32 * i + 16);
      // Short blocks repeat their last query (computed, not stored).
#pragma GCC unroll 4
      for (int64_t b = 0; b < kQueryBlock; ++b) {
        const __m512 a = _mm512_set1_ps(qb[(b < n ? b : n - 1) * q_stride + i]);
        lo[b] = _mm512_fmadd_ps(a, r0, lo[b]);
        hi[b] = _mm512_fmadd_ps(a, r1, hi[b]);
      }
    }
    for (int64_t b = 0; b < n; ++b) {
      const float* qt = qb + b * q_stride;
      const float den = _mm512_reduce_add_ps(_mm512_fmadd_ps(
          _mm512_loadu_ps(qt), sum0, _mm512_mul_ps(_mm512_loadu_ps(qt + 16), sum1)));
      const __m512 f = _mm512_set1_ps(out_scale / (den + eps));
      float* ot = out + (t0 + b) * out_stride;
      _mm512_storeu_ps(ot, _mm512_mul_ps(lo[b], f));
      _mm512_storeu_ps(ot + 16, _mm512_mul_ps(hi[b], f));
    }
  }
}

}  // namespace loflat::avx512

#endif
