#include "model/feature_transformer.h"

namespace loflat {

FeatureTransformerImpl::FeatureTransformerImpl(const TransformerConfig& config)
    : layer_types_(config.layers) {
  layers_ = register_module("layers", torch::nn::ModuleList());
  for (size_t i = 0; i < layer_types_.size(); ++i) layers_->push_back(EncoderLayer(config));
}

std::pair<torch::Tensor, torch::Tensor> FeatureTransformerImpl::forward(
    torch::Tensor f0, torch::Tensor f1, const torch::Tensor& mask0, const torch::Tensor& mask1,
    GridSize grid0, GridSize grid1) {
  for (size_t i = 0; i < layer_types_.size(); ++i) {
    auto& layer = *layers_[i]->as<EncoderLayerImpl>();
    if (layer_types_[i] == LayerType::kSelf) {
      f0 = layer.forward(f0, f0, mask0, mask0, grid0, grid0);
      f1 = layer.forward(f1, f1, mask1, mask1, grid1, grid1);
    } else {
      f0 = layer.forward(f0, f1, mask0, mask1, grid0, grid1);
      f1 = layer.forward(f1, f0, mask1, mask0, grid1, grid0);
    }
  }
  return {std::move(f0), std::move(f1)};
}

std::vector<EncoderLayerWeights> FeatureTransformerImpl::LayerWeights() const {
  std::vector<EncoderLayerWeights> weights;
  for (size_t i = 0; i < layers_->size(); ++i) {
    weights.push_back(layers_->ptr(i)->as<EncoderLayerImpl>()->Weights());
  }
  return weights;
}

}  // namespace loflat
