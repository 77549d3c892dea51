// Fused CPU kernels for the linear attention of the inference fast path and of training.
//
// FusedLinearAttention: per head,
//   out[b, l] = out_scale * (q_l K V) / (q_l . k_sum + eps),
//   K V = kv_scale[b] * sum_s k_s^T v_s,  k_sum = k_scale[b] * sum_s k_s.
// The 1/2-resolution fine stage runs it on about a thousand 25-token windows, where LibTorch's
// batched products would dispatch thousands of tiny gemms for a few hundred MFLOP of work.
//
// FusedFocusedLinearAttention: the attention of phi_p(q) and phi_p(k), phi_p the focused feature
// map (focused_feature_map.h) computed per token as it is read, instead of ten element-wise
// passes over [B, N, C] (the coarse transformer is memory-bound on these at 2 cores).
//
// FusedEluFeatureMap: elu(x) + 1, the kernel function of LoFTR's linear attention (the fine
// stage), in one pass instead of three.
//
// Inputs may be strided views (e.g. slices of a fused q/k/v product) as long as the channel
// dimension is contiguous; other dtypes are computed in float32. The implementation is split by
// concern: linear_attention_forward.cc, elu_window_attention.cc, linear_attention_backward.cc,
// the per-head loops in linear_attention_heads.h and the maps in focused_feature_map.h and
// elu_feature_map.h.
#pragma once

#include <torch/torch.h>

#include "kernels/focused_feature_map.h"

namespace loflat {

struct LinearAttentionScales {
  torch::Tensor kv_scale;  // [B] float32: scale of K^T V (e.g. 1 / valid key count)
  torch::Tensor k_scale;   // [B] float32: scale of the key sum
  double out_scale = 1.0;
  double eps = 1e-6;
};

// q [B, L, C], k and v [B, S, C] with C = heads * head_dim (channel = head * head_dim + j).
// Masked tokens must already be zero (they then contribute nothing). Returns a contiguous
// [B, L, C] tensor in q's dtype. Throws std::invalid_argument for inconsistent shapes.
torch::Tensor FusedLinearAttention(const torch::Tensor& q, const torch::Tensor& k,
                                   const torch::Tensor& v, int64_t heads,
                                   const LinearAttentionScales& scales);

// FusedLinearAttention of elu(q) + 1 and elu(k) + 1 (LoFTR's linear attention, the fine stage)
// straight from the products' rows: q, k, v float32 or bf16 with a unit channel stride (slices
// of a fused product included), no masks. Per batch element (a window) the rows go into L1
// buffers, through the feature map and each head's sums, and out in `out_type` (float32 or bf16):
// the fine stage's thousands of 25-token windows make it memory-bound, and the separate feature
// maps and conversions wrote and read each of its tensors three more times.
torch::Tensor FusedEluLinearAttention(const torch::Tensor& q, const torch::Tensor& k,
                                      const torch::Tensor& v, int64_t heads,
                                      const LinearAttentionScales& scales,
                                      torch::ScalarType out_type);

// FusedEluLinearAttention of one window on the calling thread, for kernels that hold its rows
// (the fused fine stage): q (l rows), k and v (s rows) float32, c = heads * head_dim wide, at row
// strides; scales as the fine stage's (1 / s for K V, 1 for the key sum, s for the output); out
// l rows of bf16 bits at out_stride. `scratch` holds EluWindowScratchFloats(l, s, c, heads).
struct EluWindowRows {
  const float* q;
  int64_t q_stride;
  const float* k;
  int64_t k_stride;
  const float* v;
  int64_t v_stride;
  int64_t l, s, c;
  double eps;
  uint16_t* out;
  int64_t out_stride;
};
size_t EluWindowScratchFloats(int64_t l, int64_t s, int64_t c, int64_t heads);
void EluWindowAttention(const EluWindowRows& rows, int64_t heads, float* scratch);

// Gradients of FusedLinearAttention's output with respect to q, k and v (float32, contiguous),
// for `grad_out` [B, L, C]. Recomputes K V per head instead of storing it.
struct LinearAttentionGrads {
  torch::Tensor q, k, v;
};
LinearAttentionGrads FusedLinearAttentionBackward(const torch::Tensor& grad_out,
                                                  const torch::Tensor& q, const torch::Tensor& k,
                                                  const torch::Tensor& v, int64_t heads,
                                                  const LinearAttentionScales& scales);

// FusedLinearAttention with autograd (the scales are constants): the trainable model's path for
// the fine stage's many small windows, where the einsum form spends most of a training step in
// per-window bmm dispatch forward and backward.
torch::Tensor LinearAttentionWithGrad(const torch::Tensor& q, const torch::Tensor& k,
                                      const torch::Tensor& v, int64_t heads,
                                      const LinearAttentionScales& scales);

// elu(x) + 1 of x [B, N, C] float32 or bf16 (other dtypes are converted); mask [B, N] bool
// (true = valid) or undefined: invalid tokens come out zero. Returns contiguous float32.
torch::Tensor FusedEluFeatureMap(const torch::Tensor& x, const torch::Tensor& mask = {});

// FusedLinearAttention(phi_p(q), phi_p(k), v) without materialising the feature maps (the coarse
// transformer's focused attention): q [B, L, C] and k [B, S, C] float32 or bf16 rows (slices of
// a fused product included) go through phi_p a few tokens at a time in L1, into per-thread K V
// sums over all heads, then the queries the same way into the output, instead of writing the
// maps in float32 and reading them back. v [B, S, C] float32; masks [B, L] / [B, S] bool or
// undefined (invalid tokens contribute nothing and come out zero). Returns contiguous float32
// [B, L, C].
torch::Tensor FusedFocusedLinearAttention(const torch::Tensor& q, const torch::Tensor& k,
                                          const torch::Tensor& v, int64_t heads,
                                          const FocusedFeatureMap& map, const torch::Tensor& q_mask,
                                          const torch::Tensor& kv_mask,
                                          const LinearAttentionScales& scales);

}  // namespace loflat
