// Inference fast path for a trained LoflatModel: the same function as the model's forward (to
// float32 rounding in float32 mode), computed with BatchNorm folded into the convolutions,
// channels-last activations, fused projections (q/k/v and the first MLP layer in one product),
// both images' self-attention in one batch, streamed dual-softmax matching, and optionally bf16
// products on CPUs with AVX512-BF16.
//
// The fast path snapshots the model's weights when it is built: rebuild it after the weights
// change (training, loading). The trainable LoflatModel and its weights format are untouched.
#pragma once

#include <torch/torch.h>
#include <memory>
#include <string>
#include <vector>

#include "inference/coarse_matching_streamed.h"
#include "inference/matching_network.h"
#include "kernels/cpu_features.h"
#include "kernels/fine_stage_kernel.h"
#include "model/loflat_model.h"
#include "model/position_encoding.h"

namespace loflat {

enum class Precision {
  kAuto,  // bf16 where the CPU has AVX512-BF16, unless LOFLAT_PRECISION=fp32 says otherwise
  kFloat32,
  kBFloat16,  // convolutions and matrix products in bf16 (float32 accumulation); softmaxes,
              // normalisation and attention reductions stay in float32
};

// kAuto -> kBFloat16 or kFloat32 as above; the environment variable LOFLAT_PRECISION (fp32, bf16,
// auto) overrides kAuto only. Throws std::invalid_argument for kBFloat16 without CPU support.
Precision ResolvePrecision(Precision requested);
std::string ToString(Precision precision);
Precision ParsePrecision(const std::string& text);  // "auto", "fp32", "bf16"

struct InferenceOptions {
  Precision precision = Precision::kAuto;
  // Where bf16 applies when `precision` resolves to it. The backbone's 1/2-resolution FPN head
  // (which alone makes the fine map, about a third of the backbone's work) stays in float32 for
  // sub-pixel accuracy (float32_fine_head; `loflat_bench --weights W --paths bf16,bf16all`
  // measures both).
  bool bf16_coarse_transformer = true;
  bool bf16_fine_stage = true;
  // The bf16 fine stage run per block of matches in cache (FusedFineStage) rather than step by
  // step over all matches; the same arithmetic except that its products' results stay float32.
  bool fused_fine_stage = true;
  // The bf16 coarse transformer's focused attention and depth-wise branch as one AVX512-BF16
  // kernel (FusedFocusedAttentionBf16: bf16 dot products, v read as the product's bf16 rows)
  // rather than float32 sums, oneDNN's depth-wise convolution and an add.
  bool fused_bf16_attention = true;
  // The coarse similarity's product (float32 accumulation and output; the dual-softmax
  // reductions stay float32): sets matching.bf16_similarity.
  bool bf16_matching = true;
  bool float32_fine_head = true;
  // The stem (1-channel 7x7 convolution, under 1% of the work) always reads the image in
  // float32: bf16 cannot hold 8-bit grey levels exactly.
  bool channels_last = true;  // oneDNN's faster convolution layout on this LibTorch
  StreamedMatchingOptions matching;
};

// A convolution with its BatchNorm (eval statistics) folded in:
// W' = W * g / sqrt(var + eps), b' = beta + (b - mean) * g / sqrt(var + eps), folded in float64.
struct FoldedConv {
  torch::Tensor weight, bias;
  int64_t stride = 1, padding = 0, groups = 1;
  torch::Tensor operator()(const torch::Tensor& x) const;
};
FoldedConv FoldConvBatchNorm(const torch::nn::Conv2dImpl& conv,
                             const torch::nn::BatchNorm2dImpl* bn, torch::ScalarType dtype,
                             bool channels_last);

// ResNet-FPN with every BatchNorm folded; outputs float32 (channels-last when so computed).
class FusedBackbone {
 public:
  FusedBackbone(const ResNetFpnImpl& backbone, const BackboneConfig& config,
                torch::ScalarType dtype, bool channels_last, bool float32_fine_head = false);
  // Images [B, 1, H, W], run one at a time: a batch would hold every image's 1/2-resolution
  // maps at once, and those set the peak memory.
  BackboneFeatures Forward(const torch::Tensor& images) const;

 private:
  BackboneFeatures ForwardOne(const torch::Tensor& image) const;

  struct Block {
    FoldedConv conv1, conv2;
    bool has_downsample = false;
    FoldedConv downsample;
  };
  torch::ScalarType dtype_, fine_head_dtype_;
  bool channels_last_;
  FoldedConv stem_;
  std::vector<std::vector<Block>> stages_;
  FoldedConv layer3_out_, layer2_out_, layer2_merge_a_, layer2_merge_b_, layer1_out_,
      layer1_merge_a_, layer1_merge_b_;
};

// The coarse or fine FeatureTransformer with fused products; tokens stay float32.
class FastTransformer {
 public:
  // fused_bf16_attention: InferenceOptions::fused_bf16_attention (applied where it can run).
  FastTransformer(const FeatureTransformerImpl& transformer, const TransformerConfig& config,
                  torch::ScalarType dtype, bool fused_bf16_attention = true);
  // From layer `first` on: the layers before it have already been applied to f0 and f1.
  std::pair<torch::Tensor, torch::Tensor> Forward(torch::Tensor f0, torch::Tensor f1,
                                                  torch::Tensor mask0, torch::Tensor mask1,
                                                  GridSize grid0, GridSize grid1,
                                                  size_t first = 0) const;
  // The self layers before the first cross layer: they see one image only.
  size_t LeadingSelfLayers() const;
  // Whether the focused attention runs as FusedFocusedAttentionBf16 (bf16 sums) where the query
  // and key grids agree.
  bool FusedBf16Attention() const { return fused_bf16_attention_; }
  // x [B, N, C], unmasked tokens of one image each, through the leading self layers.
  torch::Tensor ForwardLeadingSelf(torch::Tensor x, GridSize grid) const;
  // The layers' product filters for FusedFineStage (bf16 transformers only).
  std::vector<WindowLayerWeights> WindowLayers() const;

 private:
  struct Layer;
  torch::Tensor LayerForward(const Layer& layer, const torch::Tensor& x,
                             const torch::Tensor& source, const torch::Tensor& x_mask,
                             const torch::Tensor& source_mask, GridSize x_grid,
                             GridSize source_grid, bool self,
                             const torch::Tensor& out = {}) const;  // see FusedLayerOutput
  torch::Tensor Attend(const Layer& layer, const torch::Tensor& q, const torch::Tensor& k,
                       const torch::Tensor& v, const torch::Tensor& q_mask,
                       const torch::Tensor& kv_mask, GridSize q_grid, GridSize kv_grid) const;

  TransformerConfig config_;
  torch::ScalarType dtype_;
  bool fused_bf16_attention_;
  std::vector<std::shared_ptr<const Layer>> layers_;
};

// The whole matcher's inference on the fast path.
class InferenceModel final : public MatchingNetwork {
 public:
  explicit InferenceModel(const LoflatModelImpl& model, const InferenceOptions& options = {});

  Precision precision() const { return precision_; }
  // The coarse transformer's FastTransformer::FusedBf16Attention.
  bool coarse_attention_in_bf16() const { return coarse_->FusedBf16Attention(); }
  const ModelConfig& config() const { return config_; }

  // As LoflatModelImpl's functions of the same names (no autograd).
  BackboneFeatures ExtractFeatures(const torch::Tensor& image) const override;
  CoarseTokens TransformCoarse(const torch::Tensor& coarse0, const torch::Tensor& coarse1,
                               const torch::Tensor& mask0, const torch::Tensor& mask1) const;
  CoarseMatches MatchCoarse(const CoarseTokens& tokens) const;  // streamed dual softmax

  // For SfM, where an image takes part in many pairs: its coarse tokens through the position
  // encoding and the coarse transformer's leading self layers, which depend on this image alone
  // (one of loflat's eight layers), [1, N, C] float32. The pair's transformer then continues
  // from them: the same result as TransformCoarse. On a padded pair the tokens come zero-padded
  // to the pair's grid with the masks (as TransformCoarse's): masked attention and the masked
  // depth-wise branch make the valid tokens independent of the padding.
  torch::Tensor ImageTokens(const torch::Tensor& coarse_map) const override;
  CoarseTokens TransformImageTokens(const torch::Tensor& tokens0, const torch::Tensor& tokens1,
                                    const torch::Tensor& mask0, const torch::Tensor& mask1,
                                    GridSize grid0, GridSize grid1) const;

  void RefineFine(const torch::Tensor& fine0, const torch::Tensor& fine1,
                  const CoarseTokens& tokens, const CoarseMatches& matches, MatchOutput& out) const;
  // All stages; out.conf_matrix is left undefined (never materialised).
  MatchOutput MatchFeatures(const BackboneFeatures& feats0, const BackboneFeatures& feats1,
                            const torch::Tensor& mask0, const torch::Tensor& mask1) const;
  // The same from the images' ImageTokens (padded as the features, masks as MatchFeatures').
  MatchOutput MatchImageTokens(const BackboneFeatures& feats0, const BackboneFeatures& feats1,
                               const torch::Tensor& tokens0, const torch::Tensor& tokens1,
                               const torch::Tensor& mask0, const torch::Tensor& mask1) const;
  // MatchImageTokens where both token sets are defined, else MatchFeatures.
  MatchOutput MatchPair(const BackboneFeatures& feats0, const BackboneFeatures& feats1,
                        const torch::Tensor& mask0, const torch::Tensor& mask1,
                        const torch::Tensor& tokens0, const torch::Tensor& tokens1) const override;

 private:
  torch::Tensor TokensOf(const torch::Tensor& coarse_map) const;  // position encoding, rows
  torch::Tensor FuseWindows(const torch::Tensor& windows, const torch::Tensor& coarse) const;
  torch::Tensor WindowContext(const torch::Tensor& coarse) const;  // merge_feat's coarse share

  ModelConfig config_;
  Precision precision_;
  InferenceOptions options_;
  std::unique_ptr<FusedBackbone> backbone_;
  std::unique_ptr<FastTransformer> coarse_, fine_;
  std::shared_ptr<const PositionEncodingRows> position_rows_;
  torch::Tensor down_w_, down_b_;            // fine_preprocess.down_proj, as a Product filter
  torch::Tensor merge_win_w_, merge_ctx_w_;  // merge_feat split into window / context halves
  torch::Tensor merge_b_;
  // The bf16 fine stage fused per block of matches (InferenceOptions::fused_fine_stage).
  bool fused_fine_ = false;
  FineStageWeights fine_weights_;
};

// GatherWindows without padding the whole map: out-of-map taps read a zero row. Same result.
torch::Tensor GatherWindowsUnpadded(const torch::Tensor& feat, const torch::Tensor& b_ids,
                                    const torch::Tensor& ids, GridSize coarse_grid, int window,
                                    int stride);

}  // namespace loflat
