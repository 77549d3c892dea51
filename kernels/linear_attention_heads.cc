#include "kernels/linear_attention_heads.h"

#include "kernels/avx512/linear_attention_heads_avx512.h"
#include "kernels/dispatch.h"
#include "kernels/head_size_variants.h"

namespace loflat {
namespace {

// Tokens that the specialised loops take together: each row of KV is then loaded and stored once
// per block instead of once per token (one load and one store per FMA would leave the per-token
// loops bound by the store port).
constexpr int64_t kTokenBlock = 4;

// kv[i][j] += sum_t k_t[i] v_t[j], ksum[i] += sum_t k_t[i] over s tokens.
template <int64_t kDh>
LOFLAT_INLINE void PortableAccumulateKvBody(const float* k, int64_t k_stride, const float* v,
                                            int64_t v_stride, int64_t s, int64_t dh_arg,
                                            float* __restrict kv, float* __restrict ksum) {
  const int64_t dh = kDh > 0 ? kDh : dh_arg;
  int64_t t = 0;
  if constexpr (kDh > 0) {
    for (; t + kTokenBlock <= s; t += kTokenBlock) {
      const float* __restrict k0 = k + t * k_stride;
      const float* __restrict v0 = v + t * v_stride;
      const float* __restrict v1 = v0 + v_stride;
      const float* __restrict v2 = v1 + v_stride;
      const float* __restrict v3 = v2 + v_stride;
      for (int64_t i = 0; i < kDh; ++i) {
        const float a0 = k0[i], a1 = k0[k_stride + i], a2 = k0[2 * k_stride + i],
                    a3 = k0[3 * k_stride + i];
        ksum[i] += (a0 + a1) + (a2 + a3);
        float* __restrict row = kv + i * kDh;
        for (int64_t j = 0; j < kDh; ++j) {
          row[j] += (a0 * v0[j] + a1 * v1[j]) + (a2 * v2[j] + a3 * v3[j]);
        }
      }
    }
  }
  for (; t < s; ++t) {
    const float* kt = k + t * k_stride;
    const float* vt = v + t * v_stride;
    for (int64_t i = 0; i < dh; ++i) {
      const float ki = kt[i];
      ksum[i] += ki;
      float* row = kv + i * dh;
      for (int64_t j = 0; j < dh; ++j) row[j] += ki * vt[j];
    }
  }
}

// out_t = out_scale * (q_t kv) / (q_t . ksum + eps) over l tokens; num holds dh floats.
template <int64_t kDh>
LOFLAT_INLINE void PortableApplyKvBody(const float* q, int64_t q_stride, int64_t l, int64_t dh_arg,
                                       const float* kv, const float* ksum, float out_scale,
                                       float eps, float* out, int64_t out_stride, float* num) {
  const int64_t dh = kDh > 0 ? kDh : dh_arg;
  int64_t t = 0;
  if constexpr (kDh > 0) {
    // kTokenBlock rows of num in registers; the denominators as lane-wise partial sums.
    constexpr int64_t kLanes = 16;
    for (; t + kTokenBlock <= l; t += kTokenBlock) {
      const float* __restrict q0 = q + t * q_stride;
      float acc[kTokenBlock][kDh] = {};
      float den[kTokenBlock][kLanes] = {};
      for (int64_t i = 0; i < kDh; ++i) {
        const float* __restrict row = kv + i * kDh;
        for (int64_t b = 0; b < kTokenBlock; ++b) {
          const float qi = q0[b * q_stride + i];
          den[b][i % kLanes] += qi * ksum[i];
          for (int64_t j = 0; j < kDh; ++j) acc[b][j] += qi * row[j];
        }
      }
      for (int64_t b = 0; b < kTokenBlock; ++b) {
        float d = 0.0f;
        for (int64_t u = 0; u < kLanes; ++u) d += den[b][u];
        const float f = out_scale / (d + eps);
        float* __restrict ot = out + (t + b) * out_stride;
        for (int64_t j = 0; j < kDh; ++j) ot[j] = acc[b][j] * f;
      }
    }
  }
  for (; t < l; ++t) {
    const float* qt = q + t * q_stride;
    const float den = QueryKv(qt, kv, ksum, dh, num);
    const float f = out_scale / (den + eps);
    float* ot = out + t * out_stride;
    for (int64_t j = 0; j < dh; ++j) ot[j] = num[j] * f;
  }
}

// Each loop compiled for 16- and 32-wide heads (the presets' fine and coarse heads) and for any.
#define LOFLAT_ACCUMULATE_KV_ARGS                                                             \
  (const float* k, int64_t k_stride, const float* v, int64_t v_stride, int64_t s, int64_t dh, \
   float* kv, float* ksum)
#define LOFLAT_ACCUMULATE_KV_CALL (k, k_stride, v, v_stride, s, dh, kv, ksum)
LOFLAT_HEAD_SIZE_VARIANT(PortableAccumulateKv, 16, 16, LOFLAT_ACCUMULATE_KV_ARGS,
                         LOFLAT_ACCUMULATE_KV_CALL)
LOFLAT_HEAD_SIZE_VARIANT(PortableAccumulateKv, 32, 32, LOFLAT_ACCUMULATE_KV_ARGS,
                         LOFLAT_ACCUMULATE_KV_CALL)
LOFLAT_HEAD_SIZE_VARIANT(PortableAccumulateKv, Any, 0, LOFLAT_ACCUMULATE_KV_ARGS,
                         LOFLAT_ACCUMULATE_KV_CALL)

#define LOFLAT_APPLY_KV_ARGS                                                                    \
  (const float* q, int64_t q_stride, int64_t l, int64_t dh, const float* kv, const float* ksum, \
   float out_scale, float eps, float* out, int64_t out_stride, float* num)
#define LOFLAT_APPLY_KV_CALL (q, q_stride, l, dh, kv, ksum, out_scale, eps, out, out_stride, num)
LOFLAT_HEAD_SIZE_VARIANT(PortableApplyKv, 16, 16, LOFLAT_APPLY_KV_ARGS, LOFLAT_APPLY_KV_CALL)
LOFLAT_HEAD_SIZE_VARIANT(PortableApplyKv, 32, 32, LOFLAT_APPLY_KV_ARGS, LOFLAT_APPLY_KV_CALL)
LOFLAT_HEAD_SIZE_VARIANT(PortableApplyKv, Any, 0, LOFLAT_APPLY_KV_ARGS, LOFLAT_APPLY_KV_CALL)

using AccumulateKvFn = void(const float*, int64_t, const float*, int64_t, int64_t, int64_t, float*,
                            float*);
using ApplyKvFn = void(const float*, int64_t, int64_t, int64_t, const float*, const float*, float,
                       float, float*, int64_t, float*);

// One table per head size. AVX-512 accumulates 16-wide heads only: GCC's vectorisation of the
// 32-wide loop is as fast.
constexpr KernelVariants<AccumulateKvFn> kAccumulateKv16{
    &PortableAccumulateKv16, LOFLAT_AVX512_VARIANT(avx512::AccumulateKv16)};
constexpr KernelVariants<AccumulateKvFn> kAccumulateKv32{&PortableAccumulateKv32};
constexpr KernelVariants<AccumulateKvFn> kAccumulateKvAny{&PortableAccumulateKvAny};

constexpr KernelVariants<ApplyKvFn> kApplyKv16{&PortableApplyKv16,
                                               LOFLAT_AVX512_VARIANT(avx512::ApplyKv16)};
constexpr KernelVariants<ApplyKvFn> kApplyKv32{&PortableApplyKv32,
                                               LOFLAT_AVX512_VARIANT(avx512::ApplyKv32)};
constexpr KernelVariants<ApplyKvFn> kApplyKvAny{&PortableApplyKvAny};

}  // namespace

void AccumulateKv(const float* k, int64_t k_stride, const float* v, int64_t v_stride, int64_t s,
                  int64_t dh, float* kv, float* ksum) {
  const KernelVariants<AccumulateKvFn>& loop = dh == 16   ? kAccumulateKv16
                                               : dh == 32 ? kAccumulateKv32
                                                          : kAccumulateKvAny;
  loop(k, k_stride, v, v_stride, s, dh, kv, ksum);
}

void ApplyKv(const float* q, int64_t q_stride, int64_t l, int64_t dh, const float* kv,
             const float* ksum, float out_scale, float eps, float* out, int64_t out_stride,
             float* num) {
  const KernelVariants<ApplyKvFn>& loop = dh == 16   ? kApplyKv16
                                          : dh == 32 ? kApplyKv32
                                                     : kApplyKvAny;
  loop(q, q_stride, l, dh, kv, ksum, out_scale, eps, out, out_stride, num);
}

}  // namespace loflat
