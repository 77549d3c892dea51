#include "model/fine_preprocess.h"

#include "model/model_config.h"

namespace loflat {

namespace F = torch::nn::functional;

torch::Tensor GatherWindows(const torch::Tensor& feat, const torch::Tensor& b_ids,
                            const torch::Tensor& ids, GridSize coarse_grid, int window,
                            int stride) {
  const int64_t batch = feat.size(0), channels = feat.size(1);
  const int64_t radius = window / 2;
  const torch::Tensor padded =
      F::pad(feat, F::PadFuncOptions({radius, radius, radius, radius}));  // zero padding
  const int64_t hp = padded.size(2), wp = padded.size(3);

  const auto long_opts = torch::TensorOptions().dtype(torch::kLong).device(feat.device());
  const torch::Tensor xc = torch::remainder(ids, coarse_grid.width) * stride;
  const torch::Tensor yc = torch::div(ids, coarse_grid.width, "floor") * stride;
  // Padded coordinates of window element (dy, dx) are (yc + dy, xc + dx), dy, dx in [0, window).
  const torch::Tensor offsets = torch::arange(window, long_opts);
  const torch::Tensor rows = yc.view({-1, 1, 1}) + offsets.view({1, -1, 1});
  const torch::Tensor cols = xc.view({-1, 1, 1}) + offsets.view({1, 1, -1});
  const torch::Tensor flat = (b_ids.view({-1, 1, 1}) * hp + rows) * wp + cols;  // [M, w, w]

  const torch::Tensor table = padded.permute({0, 2, 3, 1}).reshape({batch * hp * wp, channels});
  return table.index_select(0, flat.reshape({-1})).view({ids.size(0), window * window, channels});
}

FinePreprocessImpl::FinePreprocessImpl(int coarse_dim, int fine_dim, int window) : window_(window) {
  down_proj_ = register_module("down_proj", torch::nn::Linear(coarse_dim, fine_dim));
  merge_feat_ = register_module("merge_feat", torch::nn::Linear(2 * fine_dim, fine_dim));
  torch::NoGradGuard no_grad;
  for (auto* linear : {&down_proj_, &merge_feat_}) {
    torch::nn::init::kaiming_normal_((*linear)->weight, 0.0, torch::kFanOut, torch::kReLU);
  }
}

torch::Tensor FinePreprocessImpl::Fuse(const torch::Tensor& windows,
                                       const torch::Tensor& coarse_tokens) {
  const torch::Tensor context =
      down_proj_(coarse_tokens).unsqueeze(1).expand({-1, windows.size(1), -1});
  return merge_feat_(torch::cat({windows, context}, /*dim=*/2));
}

std::pair<torch::Tensor, torch::Tensor> FinePreprocessImpl::forward(
    const torch::Tensor& fine0, const torch::Tensor& fine1, const torch::Tensor& coarse0,
    const torch::Tensor& coarse1, const CoarseMatches& m, GridSize grid0, GridSize grid1) {
  constexpr int kStride = ModelConfig::kCoarseStride / ModelConfig::kFineStride;
  const torch::Tensor w0 = GatherWindows(fine0, m.b_ids, m.i_ids, grid0, window_, kStride);
  const torch::Tensor w1 = GatherWindows(fine1, m.b_ids, m.j_ids, grid1, window_, kStride);
  if (m.size() == 0) return {w0, w1};
  return {Fuse(w0, coarse0.index({m.b_ids, m.i_ids})), Fuse(w1, coarse1.index({m.b_ids, m.j_ids}))};
}

FinePreprocessWeights FinePreprocessImpl::Weights() const {
  return {down_proj_->weight.detach(), down_proj_->bias.detach(), merge_feat_->weight.detach(),
          merge_feat_->bias.detach()};
}

}  // namespace loflat
