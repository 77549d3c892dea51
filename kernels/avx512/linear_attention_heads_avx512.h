// AVX-512 variants of the linear attention's per-head loops (linear_attention_heads.h) for the
// presets' head sizes, with the same contracts and signatures (dh is then fixed and num unused):
// a 16 x 16 K V fits in 16 registers, which GCC's vectorisation of the portable loops does not
// keep there.
#pragma once

#include <cstdint>

namespace loflat::avx512 {

// AccumulateKv for 16-wide heads.
void AccumulateKv16(const float* k, int64_t k_stride, const float* v, int64_t v_stride, int64_t s,
                    int64_t dh, float* kv, float* ksum);

// ApplyKv for 16- and 32-wide heads.
void ApplyKv16(const float* q, int64_t q_stride, int64_t l, int64_t dh, const float* kv,
               const float* ksum, float out_scale, float eps, float* out, int64_t out_stride,
               float* num);
void ApplyKv32(const float* q, int64_t q_stride, int64_t l, int64_t dh, const float* kv,
               const float* ksum, float out_scale, float eps, float* out, int64_t out_stride,
               float* num);

}  // namespace loflat::avx512
