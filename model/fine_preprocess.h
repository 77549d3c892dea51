// Fine-level preprocessing: a window x window crop of the 1/2 feature map around every coarse
// match, fused with the match's transformed coarse feature.
#pragma once

#include <torch/torch.h>

#include "model/attention.h"
#include "model/coarse_matching.h"

namespace loflat {

// Windows of feat [B, C, Hf, Wf] centred on fine pixel (stride * x, stride * y) of coarse cell
// `ids` of batch element `b_ids` (zero outside the map), as [M, window^2, C] with the window's
// tokens row-major. Only the selected windows are gathered (no full unfold).
torch::Tensor GatherWindows(const torch::Tensor& feat, const torch::Tensor& b_ids,
                            const torch::Tensor& ids, GridSize coarse_grid, int window, int stride);

// Detached views of FinePreprocess's parameters.
struct FinePreprocessWeights {
  torch::Tensor down_weight, down_bias;    // down_proj: coarse [Cc] -> fine [Cf]
  torch::Tensor merge_weight, merge_bias;  // merge_feat on [window token, down_proj(coarse)]
};

class FinePreprocessImpl : public torch::nn::Module {
 public:
  FinePreprocessImpl(int coarse_dim, int fine_dim, int window);

  // fine0/fine1 [B, Cf, Hf, Wf]; coarse0 [B, L, Cc], coarse1 [B, S, Cc] (transformed tokens).
  // Returns the window tokens of both images, [M, window^2, Cf] each.
  std::pair<torch::Tensor, torch::Tensor> forward(
      const torch::Tensor& fine0, const torch::Tensor& fine1, const torch::Tensor& coarse0,
      const torch::Tensor& coarse1, const CoarseMatches& matches, GridSize grid0, GridSize grid1);

  int window() const { return window_; }
  FinePreprocessWeights Weights() const;

 private:
  torch::Tensor Fuse(const torch::Tensor& windows, const torch::Tensor& coarse_tokens);

  int window_;
  torch::nn::Linear down_proj_{nullptr}, merge_feat_{nullptr};
};
TORCH_MODULE(FinePreprocess);

}  // namespace loflat
