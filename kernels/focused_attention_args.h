// The arguments of FusedFocusedAttentionBf16's variants (focused_attention_kernel.h): the inputs
// as checked and laid out by its entry point.
#pragma once

#include <cstdint>

namespace loflat {

// The head width the kernel's sums are written for.
constexpr int64_t kFocusedAttentionHead = 32;

// bf16 rows of a [B, N, C] tensor.
struct Bf16Rows {
  const uint16_t* data;
  int64_t batch_stride, row_stride;
  const uint16_t* Row(int64_t b, int64_t t) const {
    return data + b * batch_stride + t * row_stride;
  }
};

struct FocusedAttentionArgs {
  Bf16Rows q, k, v;
  const bool* q_valid;   // [B, L] or null
  const bool* kv_valid;  // [B, S] or null
  int64_t batch, l, s, c, heads;
  const float* inv_scale;  // [C]: 1 / the feature map's scale
  float kernel_eps, p;
  const float* kv_scale;  // [B]
  const float* k_scale;   // [B]
  float out_scale, eps;
  // The depth-wise branch on the tokens' height x width grid: the dw_size x dw_size filter as
  // [dw_size^2][C] float32 taps and its bias [C]; null taps: no branch.
  const float* dw_taps;
  const float* dw_bias;
  int64_t height, width, dw_size;
  void* out;  // [B, L, C] contiguous, float32 or bf16
  bool out_bf16;
};

}  // namespace loflat
