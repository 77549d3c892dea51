// Linear-cost attention kernels for the coarse and fine transformers.
//
// Both take projected tokens q [B, L, C], k and v [B, S, C] (C = heads * head_dim, channel
// c = head * head_dim + j), optional boolean masks (true = valid token) q_mask [B, L] and
// kv_mask [B, S], and the 2-D grids the tokens were flattened from (row-major), and return the
// message [B, L, C]. Padded tokens never influence valid ones.
#pragma once

#include <torch/torch.h>

namespace loflat {

struct GridSize {
  int64_t height = 0;
  int64_t width = 0;
  int64_t tokens() const { return height * width; }
  bool operator==(const GridSize& o) const { return height == o.height && width == o.width; }
  bool operator!=(const GridSize& o) const { return !(*this == o); }
};

class AttentionBase : public torch::nn::Module {
 public:
  virtual torch::Tensor Attend(const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, const torch::Tensor& q_mask,
                               const torch::Tensor& kv_mask, GridSize q_grid, GridSize kv_grid) = 0;
};

// LoFTR's linear attention ("Transformers are RNNs"): phi(x) = elu(x) + 1,
// out_l = phi(q_l) sum_s phi(k_s)^T v_s / (phi(q_l) . sum_s phi(k_s) + 1e-6), per head.
class LinearAttentionImpl : public AttentionBase {
 public:
  explicit LinearAttentionImpl(int nhead) : nhead_(nhead) {}
  torch::Tensor Attend(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                       const torch::Tensor& q_mask, const torch::Tensor& kv_mask, GridSize q_grid,
                       GridSize kv_grid) override;

  static constexpr double kEps = 1e-6;

 private:
  int nhead_;
};
TORCH_MODULE(LinearAttention);

// f_p(x) = ||x|| / ||x^p|| * x^p over the last dimension, for x > 0. Computed as
// (x / max x)^p, renormalised, so that large activations cannot overflow in x^p.
torch::Tensor FocusingFunction(const torch::Tensor& x, double p);

// LoFLAT's focused linear attention (FLatten):
//   phi_p(x) = f_p((ReLU(x) + 1e-6) / softplus(scale))      on the full C-vector of each token
//   out_l    = phi_p(q_l) mean_s(phi_p(k_s)^T v_s) / (phi_p(q_l) . mean_s phi_p(k_s) + 1e-6)
//              + DWConv(v)_l
// Decisions on what the paper leaves open (LOFLAT_SPEC section 2.4):
//  A1 DWConv(v) is computed on the source grid and added at the same grid position; when the query
//     grid differs, the DWConv map is resized to it bilinearly (the tools pad both images of a
//     pair to one grid, so the resize is a fallback only).
//  A2 focusing acts on the full C-vector before the head split, as FLatten does.
//  A3 no learnable positional term on k (the sine encoding is already in the features, and a
//     fixed-size term would tie the model to one input size).
//  A4 scale starts at 0 (softplus = ln 2), DWConv keeps PyTorch's default init; LoFTR's Xavier
//     reset is not applied to either.
//  A5 LoFTR's masking, applied after focusing (a zero vector has no direction): padded q rows,
//     k rows and v rows are zeroed, so padding acts as the DWConv's zero padding.
//  Mean form of the normaliser, with the mean over the *valid* source tokens, so that padding
//  changes nothing and bf16 sums stay in range.
class FocusedLinearAttentionImpl : public AttentionBase {
 public:
  FocusedLinearAttentionImpl(int d_model, int nhead, double focusing_factor, int kernel_size);
  torch::Tensor Attend(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                       const torch::Tensor& q_mask, const torch::Tensor& kv_mask, GridSize q_grid,
                       GridSize kv_grid) override;

  // phi_p of the spec: kernel, learnable scale and focusing (no masking).
  torch::Tensor FeatureMap(const torch::Tensor& x) const;
  // The depth-wise convolution branch on v [B, S, C], laid out on kv_grid, returned on q_grid.
  torch::Tensor DepthwiseBranch(const torch::Tensor& v, GridSize kv_grid, GridSize q_grid);

  torch::Tensor& scale() { return scale_; }
  const torch::Tensor& scale() const { return scale_; }
  torch::nn::Conv2d& dwc() { return dwc_; }
  const torch::nn::Conv2d& dwc() const { return dwc_; }

  static constexpr double kKernelEps = 1e-6;
  static constexpr double kEps = 1e-6;

 private:
  int nhead_;
  double focusing_factor_;
  torch::Tensor scale_;  // [1, 1, C]
  torch::nn::Conv2d dwc_{nullptr};
};
TORCH_MODULE(FocusedLinearAttention);

// Splits [B, N, C] into [B, N, heads, C / heads].
torch::Tensor SplitHeads(const torch::Tensor& x, int nhead);

}  // namespace loflat
