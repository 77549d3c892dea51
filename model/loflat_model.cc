#include "model/loflat_model.h"

#include <stdexcept>

#include "model/fine_matching.h"
#include "model/position_encoding.h"

namespace loflat {
namespace {

torch::Tensor FlattenTokens(const torch::Tensor& map) {  // [B, C, H, W] -> [B, H*W, C]
  return map.flatten(2).transpose(1, 2).contiguous();
}

GridSize GridOf(const torch::Tensor& map) {
  return {map.size(2), map.size(3)};
}

}  // namespace

void CheckImageBatch(const torch::Tensor& image, const std::string& who) {
  if (image.dim() != 4 || image.size(1) != 1 || image.size(2) % 8 != 0 || image.size(3) % 8 != 0) {
    throw std::invalid_argument(who + ": images must be [B, 1, H, W] with H, W multiples of 8");
  }
}

torch::Tensor FlattenMask(const torch::Tensor& mask) {
  return mask.defined() ? mask.flatten(1).to(torch::kBool) : torch::Tensor();
}

void SetCoarseMatches(const CoarseMatches& matches, GridSize grid0, GridSize grid1,
                      MatchOutput& out) {
  constexpr int kStride = ModelConfig::kCoarseStride;
  out.coarse = matches;
  out.mkpts0_c = CellToPixel(matches.i_ids, grid0, kStride);
  out.mkpts1_c = CellToPixel(matches.j_ids, grid1, kStride);
  out.mkpts0_f = out.mkpts0_c;
  out.mkpts1_f = out.mkpts1_c;
  out.expec_f = torch::zeros({0, 3});
}

void SetFineExpectation(const torch::Tensor& expectation, int window, MatchOutput& out) {
  const double radius_px = (window / 2) * ModelConfig::kFineStride;
  out.expec_f = expectation;
  out.mkpts1_f = out.mkpts1_c + expectation.slice(1, 0, 2).to(torch::kFloat32) * radius_px;
}

LoflatModelImpl::LoflatModelImpl(ModelConfig config) : config_(std::move(config)) {
  config_.Validate();
  backbone_ = register_module("backbone", ResNetFpn(config_.backbone));
  loftr_coarse_ = register_module("loftr_coarse", FeatureTransformer(config_.coarse));
  fine_preprocess_ = register_module(
      "fine_preprocess",
      FinePreprocess(config_.coarse_dim(), config_.fine_dim(), config_.fine.window));
  loftr_fine_ = register_module("loftr_fine", FeatureTransformer(config_.fine.transformer));
}

BackboneFeatures LoflatModelImpl::ExtractFeatures(const torch::Tensor& image) {
  CheckImageBatch(image, "LoflatModel");
  return backbone_->forward(image);
}

CoarseTokens LoflatModelImpl::TransformCoarse(const torch::Tensor& coarse0,
                                              const torch::Tensor& coarse1,
                                              const torch::Tensor& mask0,
                                              const torch::Tensor& mask1) {
  CoarseTokens t;
  t.grid0 = GridOf(coarse0);
  t.grid1 = GridOf(coarse1);
  t.mask0 = FlattenMask(mask0);
  t.mask1 = FlattenMask(mask1);
  std::tie(t.f0, t.f1) =
      loftr_coarse_->forward(FlattenTokens(AddPositionEncoding(coarse0, config_.position_encoding)),
                             FlattenTokens(AddPositionEncoding(coarse1, config_.position_encoding)),
                             t.mask0, t.mask1, t.grid0, t.grid1);
  return t;
}

void LoflatModelImpl::RefineFine(const torch::Tensor& fine0, const torch::Tensor& fine1,
                                 const CoarseTokens& tokens, const CoarseMatches& matches,
                                 MatchOutput& out) {
  SetCoarseMatches(matches, tokens.grid0, tokens.grid1, out);
  if (matches.size() == 0) return;
  auto [w0, w1] = fine_preprocess_->forward(fine0, fine1, tokens.f0, tokens.f1, matches,
                                            tokens.grid0, tokens.grid1);
  const int window = config_.fine.window;
  const GridSize window_grid{window, window};
  std::tie(w0, w1) = loftr_fine_->forward(w0, w1, {}, {}, window_grid, window_grid);
  SetFineExpectation(FineExpectation(w0, w1), window, out);
}

MatchOutput LoflatModelImpl::MatchFeatures(const BackboneFeatures& feats0,
                                           const BackboneFeatures& feats1,
                                           const torch::Tensor& mask0, const torch::Tensor& mask1) {
  const CoarseTokens tokens = TransformCoarse(feats0.coarse, feats1.coarse, mask0, mask1);
  MatchOutput out;
  out.conf_matrix = DualSoftmaxConfidence(tokens.f0, tokens.f1, tokens.mask0, tokens.mask1,
                                          config_.matching.temperature);
  const CoarseMatches matches =
      ExtractCoarseMatches(out.conf_matrix, tokens.grid0, tokens.grid1, tokens.mask0, tokens.mask1,
                           config_.matching.threshold, config_.matching.border_rm);
  RefineFine(feats0.fine, feats1.fine, tokens, matches, out);
  return out;
}

MatchOutput LoflatModelImpl::forward(const torch::Tensor& image0, const torch::Tensor& image1,
                                     const torch::Tensor& mask0, const torch::Tensor& mask1) {
  BackboneFeatures f0, f1;
  if (image0.sizes() == image1.sizes()) {
    // One batch, so that training shares BatchNorm statistics across both images.
    const BackboneFeatures both = ExtractFeatures(torch::cat({image0, image1}, 0));
    const int64_t b = image0.size(0);
    f0 = {both.coarse.slice(0, 0, b), both.fine.slice(0, 0, b)};
    f1 = {both.coarse.slice(0, b), both.fine.slice(0, b)};
  } else {
    f0 = ExtractFeatures(image0);
    f1 = ExtractFeatures(image1);
  }
  return MatchFeatures(f0, f1, mask0, mask1);
}

int64_t CountParameters(torch::nn::Module& module) {
  int64_t count = 0;
  for (const auto& p : module.parameters()) count += p.numel();
  return count;
}

}  // namespace loflat
