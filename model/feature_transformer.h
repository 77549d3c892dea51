// A stack of self/cross encoder layers over the tokens of two images (LoFTR's
// LocalFeatureTransformer). Cross layers are sequential: image 1 attends to the updated image 0.
#pragma once

#include <torch/torch.h>

#include "model/encoder_layer.h"
#include "model/model_config.h"

namespace loflat {

class FeatureTransformerImpl : public torch::nn::Module {
 public:
  explicit FeatureTransformerImpl(const TransformerConfig& config);

  // f0 [B, L, C], f1 [B, S, C]; masks [B, L] / [B, S] or undefined. Returns the updated pair.
  std::pair<torch::Tensor, torch::Tensor> forward(torch::Tensor f0, torch::Tensor f1,
                                                  const torch::Tensor& mask0,
                                                  const torch::Tensor& mask1, GridSize grid0,
                                                  GridSize grid1);

  // Every layer's parameters, in order.
  std::vector<EncoderLayerWeights> LayerWeights() const;

 private:
  std::vector<LayerType> layer_types_;
  torch::nn::ModuleList layers_{nullptr};
};
TORCH_MODULE(FeatureTransformer);

}  // namespace loflat
