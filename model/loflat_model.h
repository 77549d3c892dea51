// The full matcher: backbone, coarse transformer, coarse matching, fine transformer and
// sub-pixel refinement. Module names follow LoFTR (backbone, loftr_coarse, fine_preprocess,
// loftr_fine) so that its checkpoint loads by name.
#pragma once

#include <torch/torch.h>

#include <string>

#include "model/coarse_matching.h"
#include "model/feature_transformer.h"
#include "model/fine_preprocess.h"
#include "model/model_config.h"
#include "model/resnet_fpn.h"

namespace loflat {

// Coarse tokens of both images after the transformer.
struct CoarseTokens {
  torch::Tensor f0, f1;        // [B, L, C], [B, S, C]
  torch::Tensor mask0, mask1;  // [B, L], [B, S] bool, or undefined
  GridSize grid0, grid1;
};

struct MatchOutput {
  CoarseMatches coarse;
  torch::Tensor conf_matrix;         // [B, L, S] dual-softmax confidence
  torch::Tensor mkpts0_c, mkpts1_c;  // [M, 2] coarse positions, model-input pixels
  torch::Tensor mkpts0_f, mkpts1_f;  // [M, 2] refined positions, model-input pixels
  torch::Tensor expec_f;             // [M, 3] (mu_x, mu_y, std) of the fine heatmap
};

class LoflatModelImpl : public torch::nn::Module {
 public:
  explicit LoflatModelImpl(ModelConfig config);

  const ModelConfig& config() const { return config_; }
  ModelConfig& mutable_config() { return config_; }

  // image [B, 1, H, W] in [0, 1], H and W multiples of 8.
  BackboneFeatures ExtractFeatures(const torch::Tensor& image);

  // Position encoding and coarse transformer. coarse maps [B, C, Hc, Wc]; masks [B, Hc, Wc]
  // (true = valid) or undefined.
  CoarseTokens TransformCoarse(const torch::Tensor& coarse0, const torch::Tensor& coarse1,
                               const torch::Tensor& mask0, const torch::Tensor& mask1);

  // Fine transformer on the windows of `matches` and sub-pixel expectation; fills everything of
  // `out` but conf_matrix.
  void RefineFine(const torch::Tensor& fine0, const torch::Tensor& fine1,
                  const CoarseTokens& tokens, const CoarseMatches& matches, MatchOutput& out);

  // All stages on backbone features of both images (already padded to any grids, with masks).
  MatchOutput MatchFeatures(const BackboneFeatures& feats0, const BackboneFeatures& feats1,
                            const torch::Tensor& mask0, const torch::Tensor& mask1);

  // Images to matches. The backbone runs once on both images when they have the same size.
  MatchOutput forward(const torch::Tensor& image0, const torch::Tensor& image1,
                      const torch::Tensor& mask0 = {}, const torch::Tensor& mask1 = {});

  // The submodules, for code that folds their weights (the inference fast path).
  const ResNetFpnImpl& backbone() const { return *backbone_; }
  const FeatureTransformerImpl& coarse_transformer() const { return *loftr_coarse_; }
  const FinePreprocessImpl& fine_preprocess() const { return *fine_preprocess_; }
  const FeatureTransformerImpl& fine_transformer() const { return *loftr_fine_; }

 private:
  ModelConfig config_;
  ResNetFpn backbone_{nullptr};
  FeatureTransformer loftr_coarse_{nullptr};
  FinePreprocess fine_preprocess_{nullptr};
  FeatureTransformer loftr_fine_{nullptr};
};
TORCH_MODULE(LoflatModel);

// What every implementation of the matcher shares (the model's forward and the fast path).

// Throws std::invalid_argument naming `who` unless image is [B, 1, H, W] with H, W multiples
// of 8.
void CheckImageBatch(const torch::Tensor& image, const std::string& who);
// [B, H, W] cell masks as [B, H * W] bool; undefined stays undefined.
torch::Tensor FlattenMask(const torch::Tensor& mask);
// out.coarse and the matches' coarse positions (model-input pixels); the fine positions start
// at the coarse ones.
void SetCoarseMatches(const CoarseMatches& matches, GridSize grid0, GridSize grid1,
                      MatchOutput& out);
// out.expec_f and the image-1 fine positions from the fine heatmaps' expectation [M, 3] in the
// normalised window frame, which spans +-(window / 2) fine pixels.
void SetFineExpectation(const torch::Tensor& expectation, int window, MatchOutput& out);

// Learnable parameter count.
int64_t CountParameters(torch::nn::Module& module);

}  // namespace loflat
