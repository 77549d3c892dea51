// One transformer layer of LoFTR's layout: projections without bias, an attention kernel, merge,
// LayerNorm, concat-MLP, LayerNorm and a single residual.
#pragma once

#include <torch/torch.h>

#include "matcher/attention.h"
#include "matcher/model_config.h"

namespace loflat {

class EncoderLayerImpl : public torch::nn::Module {
 public:
  EncoderLayerImpl(const TransformerConfig& config);

  // x [B, L, C] attends to source [B, S, C]; masks may be undefined.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& source,
                        const torch::Tensor& x_mask, const torch::Tensor& source_mask,
                        GridSize x_grid, GridSize source_grid);

  // Xavier-uniform on the LoFTR weights (projections and MLP), as the reference initialises.
  void ResetLoftrParameters();

 private:
  torch::nn::Linear q_proj_{nullptr}, k_proj_{nullptr}, v_proj_{nullptr}, merge_{nullptr};
  std::shared_ptr<AttentionBase> attention_;
  torch::nn::Sequential mlp_{nullptr};
  torch::nn::LayerNorm norm1_{nullptr}, norm2_{nullptr};
};
TORCH_MODULE(EncoderLayer);

}  // namespace loflat
