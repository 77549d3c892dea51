// The bf16 coarse transformer's focused attention and its depth-wise branch as one kernel:
//   out = out_scale * phi(q) KV / (phi(q) . ksum + eps) + dwconv(v),
// KV = kv_scale * sum_s phi(k_s)^T v_s and ksum = k_scale * sum_s phi(k_s) per head, phi_p of
// focused_feature_map.h, dwconv the depth-wise convolution (with bias) of v on the token grid:
// FusedFocusedLinearAttention followed by the convolution and the add, in one pass over memory.
//
// The sums run on AVX512-BF16's bf16 dot products (kernels/avx512/, its only variant): phi(k) and
// v in token pairs for K V, phi(q) and K V rounded to bf16 in channel pairs for the queries
// (float32 accumulation throughout; v is already bf16, the product's rows). The depth-wise branch
// is computed per block of queries while their neighbourhood of v is in cache and added as the
// output is stored, instead of the separate steps' extra passes over memory and v's widening.
#pragma once

#include <torch/torch.h>

#include "kernels/focused_feature_map.h"
#include "kernels/linear_attention_kernel.h"

namespace loflat {

struct DepthwiseBranch {
  torch::Tensor weight;           // [C, 1, k, k] float32, k odd: one filter per channel
  torch::Tensor bias;             // [C] float32
  int64_t height = 0, width = 0;  // the tokens' grid, row-major: L = S = height * width
};

// Whether FusedFocusedAttentionBf16 can run for tokens of `channels` in `heads` heads: its variant
// runs at ActiveKernelIsa() (KernelIsa::kAvx512Bf16, cpu_features.h), and the heads are 32 wide.
bool FocusedAttentionBf16Runs(int64_t channels, int64_t heads);

// Whether it runs for these inputs: FocusedAttentionBf16Runs, and q, k and v bf16 [B, N, C] with
// a unit channel stride.
bool FocusedAttentionBf16Applies(const torch::Tensor& q, const torch::Tensor& k,
                                 const torch::Tensor& v, int64_t heads);

// q [B, L, C], k and v [B, S, C] bf16 rows (slices of a fused product included); masks [B, L] and
// [B, S] bool or undefined. Invalid keys contribute to neither branch (v reads as zero there, as
// in the separate steps); invalid queries get the depth-wise branch only. The branch needs
// L = S = height * width. Returns contiguous [B, L, C] in out_type, float32 or bf16 (rounded once,
// for a bf16 consumer: the merge product). Throws std::invalid_argument where
// FocusedAttentionBf16Applies is false or shapes disagree.
torch::Tensor FusedFocusedAttentionBf16(const torch::Tensor& q, const torch::Tensor& k,
                                        const torch::Tensor& v, int64_t heads,
                                        const FocusedFeatureMap& map, const torch::Tensor& q_mask,
                                        const torch::Tensor& kv_mask,
                                        const LinearAttentionScales& scales,
                                        const DepthwiseBranch& depthwise,
                                        torch::ScalarType out_type = torch::kFloat32);

}  // namespace loflat
