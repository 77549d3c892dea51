// The matching network as the pair matcher sees it: per-image features (and, where the network
// has them, per-image coarse tokens), then a pair's matches. Two implementations compute the same
// function: ReferenceNetwork (the trainable model's own forward) and InferenceModel (the fast
// path of inference_optimization.h).
#pragma once

#include <torch/torch.h>

#include "model/loflat_model.h"

namespace loflat {

class MatchingNetwork {
 public:
  virtual ~MatchingNetwork() = default;

  // image [B, 1, H, W] in [0, 1], H and W multiples of 8.
  virtual BackboneFeatures ExtractFeatures(const torch::Tensor& image) const = 0;

  // The image's coarse tokens through the layers that see it alone, from which each of its pairs
  // continues; undefined where the network runs every layer per pair.
  virtual torch::Tensor ImageTokens(const torch::Tensor& coarse_map) const = 0;

  // All matching stages on a pair's features, padded to one grid with their cell masks (or
  // undefined masks). tokens0 and tokens1: both images' ImageTokens padded likewise, or undefined
  // to start from the features.
  virtual MatchOutput MatchPair(const BackboneFeatures& feats0, const BackboneFeatures& feats1,
                                const torch::Tensor& mask0, const torch::Tensor& mask1,
                                const torch::Tensor& tokens0,
                                const torch::Tensor& tokens1) const = 0;
};

// LoflatModel's own forward (any dtype, no autograd): the reference the fast path is checked
// against, and the path for float64 models.
class ReferenceNetwork final : public MatchingNetwork {
 public:
  explicit ReferenceNetwork(LoflatModel model) : model_(model.ptr()) {}

  BackboneFeatures ExtractFeatures(const torch::Tensor& image) const override;
  torch::Tensor ImageTokens(const torch::Tensor& coarse_map) const override { return {}; }
  MatchOutput MatchPair(const BackboneFeatures& feats0, const BackboneFeatures& feats1,
                        const torch::Tensor& mask0, const torch::Tensor& mask1,
                        const torch::Tensor& tokens0, const torch::Tensor& tokens1) const override;

 private:
  std::shared_ptr<LoflatModelImpl> model_;
};

}  // namespace loflat
