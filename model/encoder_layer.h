// One transformer layer of LoFTR's layout: projections without bias, an attention kernel, merge,
// LayerNorm, concat-MLP, LayerNorm and a single residual.
#pragma once

#include <torch/torch.h>

#include "model/attention.h"
#include "model/model_config.h"

namespace loflat {

// A layer's parameters as code that fuses them reads them (the inference fast path).
struct EncoderLayerWeights {
  torch::Tensor q, k, v, merge;  // projections [C, C] (no biases)
  torch::Tensor mlp1, mlp2;      // [2C, 2C] on [x, message], [C, 2C]
  torch::Tensor norm1_weight, norm1_bias, norm2_weight, norm2_bias;
  double norm1_eps = 0.0, norm2_eps = 0.0;
  // Focused attention only (undefined otherwise): the kernel's learnable scale before softplus
  // and the depth-wise convolution over v, shared by the heads.
  torch::Tensor focused_scale, dwc_weight, dwc_bias;
};

class EncoderLayerImpl : public torch::nn::Module {
 public:
  EncoderLayerImpl(const TransformerConfig& config);

  // x [B, L, C] attends to source [B, S, C]; masks may be undefined.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& source,
                        const torch::Tensor& x_mask, const torch::Tensor& source_mask,
                        GridSize x_grid, GridSize source_grid);

  // Xavier-uniform on the LoFTR weights (projections and MLP), as the reference initialises.
  void ResetLoftrParameters();

  // Detached views of the parameters.
  EncoderLayerWeights Weights() const;

 private:
  torch::nn::Linear q_proj_{nullptr}, k_proj_{nullptr}, v_proj_{nullptr}, merge_{nullptr};
  std::shared_ptr<AttentionBase> attention_;
  torch::nn::Sequential mlp_{nullptr};
  torch::nn::LayerNorm norm1_{nullptr}, norm2_{nullptr};
};
TORCH_MODULE(EncoderLayer);

}  // namespace loflat
