#include "model/attention.h"

#include <stdexcept>

#include "kernels/linear_attention_kernel.h"

namespace loflat {
namespace {

namespace F = torch::nn::functional;

torch::Tensor ApplyMask(const torch::Tensor& x, const torch::Tensor& mask) {
  if (!mask.defined()) return x;
  return x * mask.unsqueeze(-1).to(x.dtype());
}

void CheckShapes(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                 GridSize q_grid, GridSize kv_grid) {
  if (q.dim() != 3 || k.dim() != 3 || v.dim() != 3 || k.sizes() != v.sizes() ||
      q.size(0) != k.size(0) || q.size(2) != k.size(2)) {
    throw std::invalid_argument("attention: expected q [B,L,C], k and v [B,S,C]");
  }
  if (q_grid.tokens() != q.size(1) || kv_grid.tokens() != k.size(1)) {
    throw std::invalid_argument("attention: token grids do not match the token counts");
  }
}

// Many short token sets (the fine stage's 5x5 windows) go through the fused kernel with its
// hand-written backward: as einsums LibTorch runs one tiny gemm per window and head, forward and
// backward, which dominated training steps. The kernel computes in float32; bf16 inputs (autocast)
// are widened, float64 (reference tests) keeps the einsum form. Long sequences (the coarse level,
// under bf16 autocast in training) keep the einsum form, whose products are large.
constexpr int64_t kMaxFusedTokens = 64;

bool FusedKernelType(const torch::Tensor& t) {
  return t.scalar_type() == torch::kFloat32 || t.scalar_type() == torch::kBFloat16 ||
         t.scalar_type() == torch::kHalf;
}

bool UseFusedKernel(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v) {
  return k.size(1) <= kMaxFusedTokens && FusedKernelType(q) && FusedKernelType(k) &&
         FusedKernelType(v) && q.device().is_cpu();
}

torch::Tensor Float32(const torch::Tensor& t) {
  return t.to(torch::kFloat32);
}

LinearAttentionScales UniformScales(int64_t batch, double kv_scale, double k_scale,
                                    double out_scale, double eps) {
  return {torch::full({batch}, kv_scale), torch::full({batch}, k_scale), out_scale, eps};
}

}  // namespace

torch::Tensor SplitHeads(const torch::Tensor& x, int nhead) {
  return x.view({x.size(0), x.size(1), nhead, x.size(2) / nhead});
}

torch::Tensor LinearAttentionImpl::Attend(const torch::Tensor& q_in, const torch::Tensor& k_in,
                                          const torch::Tensor& v_in, const torch::Tensor& q_mask,
                                          const torch::Tensor& kv_mask, GridSize q_grid,
                                          GridSize kv_grid) {
  CheckShapes(q_in, k_in, v_in, q_grid, kv_grid);
  const torch::Tensor q_feat = ApplyMask(F::elu(q_in) + 1, q_mask);
  const torch::Tensor k_feat = ApplyMask(F::elu(k_in) + 1, kv_mask);
  if (UseFusedKernel(q_feat, k_feat, v_in)) {
    const auto s = static_cast<double>(v_in.size(1));
    return LinearAttentionWithGrad(Float32(q_feat), Float32(k_feat),
                                   Float32(ApplyMask(v_in, kv_mask)), nhead_,
                                   UniformScales(q_in.size(0), 1.0 / s, 1.0, s, kEps));
  }
  const torch::Tensor q = SplitHeads(q_feat, nhead_);
  const torch::Tensor k = SplitHeads(k_feat, nhead_);
  // Dividing v by S before the sum and multiplying back afterwards keeps low-precision sums in
  // range; it cancels exactly.
  const double length = static_cast<double>(v_in.size(1));
  const torch::Tensor v = SplitHeads(ApplyMask(v_in, kv_mask), nhead_) / length;
  const torch::Tensor kv = torch::einsum("bshd,bshv->bhdv", {k, v});
  const torch::Tensor z = 1.0 / (torch::einsum("blhd,bhd->blh", {q, k.sum(1)}) + kEps);
  const torch::Tensor out = torch::einsum("blhd,bhdv->blhv", {q, kv}) * z.unsqueeze(-1) * length;
  return out.reshape({q_in.size(0), q_in.size(1), q_in.size(2)});
}

torch::Tensor FocusingFunction(const torch::Tensor& x, double p) {
  const torch::Tensor norm = x.norm(2, -1, /*keepdim=*/true);
  const torch::Tensor powered = (x / x.amax(-1, /*keepdim=*/true)).pow(p);
  return powered / powered.norm(2, -1, /*keepdim=*/true) * norm;
}

FocusedLinearAttentionImpl::FocusedLinearAttentionImpl(int d_model, int nhead,
                                                       double focusing_factor, int kernel_size)
    : nhead_(nhead), focusing_factor_(focusing_factor) {
  const int head_dim = d_model / nhead;
  scale_ = register_parameter("scale", torch::zeros({1, 1, d_model}));
  dwc_ = register_module("dwc",
                         torch::nn::Conv2d(torch::nn::Conv2dOptions(head_dim, head_dim, kernel_size)
                                               .groups(head_dim)
                                               .padding(kernel_size / 2)
                                               .bias(true)));
}

torch::Tensor FocusedLinearAttentionImpl::FeatureMap(const torch::Tensor& x) const {
  const torch::Tensor s = F::softplus(scale_).to(x.dtype());
  return FocusingFunction((torch::relu(x) + kKernelEps) / s, focusing_factor_);
}

torch::Tensor FocusedLinearAttentionImpl::DepthwiseBranch(const torch::Tensor& v, GridSize kv_grid,
                                                          GridSize q_grid) {
  const int64_t batch = v.size(0);
  const int64_t channels = v.size(2);
  const int64_t head_dim = channels / nhead_;
  // Each head's channels as one image: [B, S, h, dh] -> [B*h, Hs, Ws, dh], which is
  // [B*h, dh, Hs, Ws] in the channels-last layout, on which LibTorch's depthwise kernels run
  // several times faster than on NCHW, forward and backward.
  const torch::Tensor image =
      v.view({batch, kv_grid.height, kv_grid.width, nhead_, head_dim})
          .permute({0, 3, 1, 2, 4})
          .reshape({batch * nhead_, kv_grid.height, kv_grid.width, head_dim})
          .permute({0, 3, 1, 2});
  torch::Tensor out = dwc_(image);
  if (kv_grid != q_grid) {
    out = F::interpolate(out, F::InterpolateFuncOptions()
                                  .size(std::vector<int64_t>{q_grid.height, q_grid.width})
                                  .mode(torch::kBilinear)
                                  .align_corners(false));
  }
  // [B*h, dh, Hq, Wq] -> [B, h, L, dh] -> [B, L, C]
  return out.permute({0, 2, 3, 1})
      .reshape({batch, nhead_, q_grid.tokens(), head_dim})
      .permute({0, 2, 1, 3})
      .reshape({batch, q_grid.tokens(), channels});
}

torch::Tensor FocusedLinearAttentionImpl::Attend(
    const torch::Tensor& q_in, const torch::Tensor& k_in, const torch::Tensor& v_in,
    const torch::Tensor& q_mask, const torch::Tensor& kv_mask, GridSize q_grid, GridSize kv_grid) {
  CheckShapes(q_in, k_in, v_in, q_grid, kv_grid);
  const torch::Tensor v_masked = ApplyMask(v_in, kv_mask);
  const torch::Tensor q_feat = ApplyMask(FeatureMap(q_in), q_mask);
  const torch::Tensor k_feat = ApplyMask(FeatureMap(k_in), kv_mask);
  if (UseFusedKernel(q_feat, k_feat, v_masked)) {
    const int64_t batch = q_in.size(0);
    const torch::Tensor inv_count =
        kv_mask.defined() ? 1.0 / kv_mask.sum(1).clamp_min(1).to(torch::kFloat32)
                          : torch::full({batch}, 1.0 / static_cast<double>(k_in.size(1)));
    const torch::Tensor attended =
        LinearAttentionWithGrad(Float32(q_feat), Float32(k_feat), Float32(v_masked), nhead_,
                                {inv_count, inv_count, 1.0, kEps});
    return attended + DepthwiseBranch(v_masked, kv_grid, q_grid);
  }
  const torch::Tensor q = SplitHeads(q_feat, nhead_);
  const torch::Tensor k = SplitHeads(k_feat, nhead_);
  const torch::Tensor v = SplitHeads(v_masked, nhead_);

  // Number of valid source tokens per batch element, [B, 1, 1].
  const torch::Tensor count =
      kv_mask.defined()
          ? kv_mask.sum(1).clamp_min(1).to(q.dtype()).view({-1, 1, 1})
          : torch::full({q.size(0), 1, 1}, static_cast<double>(k_in.size(1)), q.options());
  const torch::Tensor kv =
      torch::einsum("bshd,bshv->bhdv", {k, v}) / count.unsqueeze(-1);  // [B, h, dh, dh]
  const torch::Tensor k_mean = k.sum(1) / count;                       // [B, h, dh]
  const torch::Tensor z = 1.0 / (torch::einsum("blhd,bhd->blh", {q, k_mean}) + kEps);
  const torch::Tensor attended = (torch::einsum("blhd,bhdv->blhv", {q, kv}) * z.unsqueeze(-1))
                                     .reshape({q_in.size(0), q_in.size(1), q_in.size(2)});
  return attended + DepthwiseBranch(v_masked, kv_grid, q_grid);
}

}  // namespace loflat
