// The per-head loops of the linear attention kernels: one head's K V and key sum accumulated over
// keys, and applied to queries. Each is specialised for the presets' head sizes
// (head_size_variants.h) and has AVX-512 variants for some of them (kernels/dispatch.h).
#pragma once

#include <cstdint>

#include "kernels/kernel_multiversion.h"

namespace loflat {

// kv[i][j] += sum_t k_t[i] v_t[j], ksum[i] += sum_t k_t[i] over s tokens of a dh-wide head.
void AccumulateKv(const float* k, int64_t k_stride, const float* v, int64_t v_stride, int64_t s,
                  int64_t dh, float* kv, float* ksum);

// out_t = out_scale * (q_t kv) / (q_t . ksum + eps) over l tokens; num holds dh floats.
void ApplyKv(const float* q, int64_t q_stride, int64_t l, int64_t dh, const float* kv,
             const float* ksum, float out_scale, float eps, float* out, int64_t out_stride,
             float* num);

// num = q_t KV (dh floats); returns q_t . ksum. Inlined into the multiversioned loops that call
// it, so that it is compiled for their instruction sets.
LOFLAT_INLINE float QueryKv(const float* qt, const float* kv, const float* ksum, int64_t dh,
                            float* num) {
  for (int64_t j = 0; j < dh; ++j) num[j] = 0.0f;
  float den = 0.0f;
  for (int64_t i = 0; i < dh; ++i) {
    const float qi = qt[i];
    den += qi * ksum[i];
    const float* row = kv + i * dh;
    for (int64_t j = 0; j < dh; ++j) num[j] += qi * row[j];
  }
  return den;
}

}  // namespace loflat
