// AVX-512 variants of linear_attention_kernel.cc's per-head loops for the presets' head sizes (16
// and 32) and of its elu + 1 map, with the same contracts; the dispatch there calls them only
// where ActiveKernelIsa() is kAvx512. A 16 x 16 K V is 16 registers here; GCC's vectorisation of
// the portable loops left the fine stage's attention at 11 ms where these take 6 (1000 windows
// of loflat, 2 threads).
#pragma once

#include <cstdint>

namespace loflat::avx512 {

// kv[i][j] += sum_t k_t[i] v_t[j], ksum[i] += sum_t k_t[i] over s tokens, 16-wide heads.
void AccumulateKv16(const float* k, int64_t k_stride, const float* v, int64_t v_stride, int64_t s,
                    float* kv, float* ksum);

// out_t = out_scale * (q_t kv) / (q_t . ksum + eps) over l tokens; dh 16 or 32.
void ApplyKv(const float* q, int64_t q_stride, int64_t l, int64_t dh, const float* kv,
             const float* ksum, float out_scale, float eps, float* out, int64_t out_stride);

// elu(x) + 1 of one token's c values.
void EluToken(const float* x, int64_t c, float* out);
void EluToken(const uint16_t* x, int64_t c, float* out);

}  // namespace loflat::avx512
