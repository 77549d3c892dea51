#include "inference/matching_network.h"

namespace loflat {

BackboneFeatures ReferenceNetwork::ExtractFeatures(const torch::Tensor& image) const {
  torch::NoGradGuard no_grad;
  return model_->ExtractFeatures(image);
}

MatchOutput ReferenceNetwork::MatchPair(const BackboneFeatures& feats0,
                                        const BackboneFeatures& feats1, const torch::Tensor& mask0,
                                        const torch::Tensor& mask1,
                                        const torch::Tensor& /*tokens0*/,
                                        const torch::Tensor& /*tokens1*/) const {
  torch::NoGradGuard no_grad;
  return model_->MatchFeatures(feats0, feats1, mask0, mask1);
}

}  // namespace loflat
