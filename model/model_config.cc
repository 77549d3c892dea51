#include "model/model_config.h"

#include <sstream>
#include <stdexcept>

namespace loflat {
namespace {

std::vector<LayerType> Interleaved(int pairs) {
  std::vector<LayerType> layers;
  for (int i = 0; i < pairs; ++i) {
    layers.push_back(LayerType::kSelf);
    layers.push_back(LayerType::kCross);
  }
  return layers;
}

// LoFTR outdoor "ds": the sizes of the official checkpoint.
ModelConfig LoftrPreset() {
  ModelConfig c;
  c.name = "loftr";
  c.backbone = BackboneConfig{128, {128, 196, 256}, {2, 2, 2}};
  c.position_encoding = PositionEncodingVariant::kLegacy;
  c.coarse = TransformerConfig{256, 8, Interleaved(4), AttentionType::kLinear, 3.0, 5};
  c.matching = CoarseMatchingConfig{0.1, 0.2, 2};
  c.fine.window = 5;
  c.fine.transformer = TransformerConfig{128, 8, Interleaved(1), AttentionType::kLinear, 3.0, 5};
  return c;
}

// The paper's LoFLAT: LoFTR's sizes with focused linear attention in the coarse transformer.
// The paper only changes the coarse Feature Transformer Module, so the fine level keeps LoFTR's
// elu+1 linear attention.
ModelConfig LoflatPreset() {
  ModelConfig c = LoftrPreset();
  c.name = "loflat";
  c.position_encoding = PositionEncodingVariant::kFixed;
  c.coarse.attention = AttentionType::kFocused;
  return c;
}

// CPU-friendly variant: narrower backbone (64/96/128 channels, one block at 1/2 resolution where
// every channel costs most), 128-d coarse transformer with 4 heads of 32 (the head size of
// loflat, so focusing and DWConv behave alike), 64-d fine level. About a fifth of loflat's
// multiply-adds at 640x480 (see inference/flops.h and its test).
ModelConfig LoflatSmallPreset() {
  ModelConfig c;
  c.name = "loflat-s";
  c.backbone = BackboneConfig{64, {64, 96, 128}, {1, 2, 2}};
  c.position_encoding = PositionEncodingVariant::kFixed;
  c.coarse = TransformerConfig{128, 4, Interleaved(4), AttentionType::kFocused, 3.0, 5};
  c.matching = CoarseMatchingConfig{0.1, 0.2, 2};
  c.fine.window = 5;
  c.fine.transformer = TransformerConfig{64, 4, Interleaved(1), AttentionType::kLinear, 3.0, 5};
  return c;
}

// loflat-s with LoFTR's elu+1 linear attention in the coarse transformer (no focusing, no
// depth-wise branch): the ablation of the paper's one change at the small size.
ModelConfig LoftrSmallPreset() {
  ModelConfig c = LoflatSmallPreset();
  c.name = "loftr-s";
  c.coarse.attention = AttentionType::kLinear;
  return c;
}

void Require(bool condition, const std::string& config, const std::string& what) {
  if (!condition) throw std::invalid_argument("model config '" + config + "': " + what);
}

}  // namespace

void ModelConfig::Validate() const {
  for (int i = 0; i < 3; ++i) {
    Require(backbone.block_dims[i] > 0, name, "backbone.block_dims must be positive");
    Require(backbone.blocks_per_stage[i] >= 1, name, "backbone.blocks_per_stage must be >= 1");
  }
  Require(backbone.initial_dim > 0, name, "backbone.initial_dim must be positive");
  Require(coarse.d_model == coarse_dim(), name,
          "coarse.d_model must equal backbone.block_dims[2] (the 1/8 feature width)");
  Require(fine.transformer.d_model == fine_dim(), name,
          "fine.transformer.d_model must equal backbone.block_dims[0] (the 1/2 feature width)");
  for (const TransformerConfig* t : {&coarse, &fine.transformer}) {
    Require(t->nhead > 0 && t->d_model % t->nhead == 0, name,
            "d_model must divide into nhead heads");
    Require(!t->layers.empty(), name, "a transformer needs at least one layer");
    Require(t->focusing_factor >= 1.0, name, "focusing_factor must be >= 1");
    Require(t->dwconv_kernel >= 1 && t->dwconv_kernel % 2 == 1, name,
            "dwconv_kernel must be odd and positive");
  }
  Require(coarse.d_model % 4 == 0, name, "coarse.d_model must be a multiple of 4 (sine encoding)");
  Require(matching.temperature > 0.0, name, "matching.temperature must be positive");
  Require(matching.threshold >= 0.0 && matching.threshold <= 1.0, name,
          "matching.threshold must lie in [0, 1]");
  Require(matching.border_rm >= 0, name, "matching.border_rm must be >= 0");
  Require(fine.window >= 3 && fine.window % 2 == 1, name, "fine.window must be odd and >= 3");
}

ModelConfig ModelConfig::Preset(const std::string& name) {
  ModelConfig config;
  if (name == "loftr") {
    config = LoftrPreset();
  } else if (name == "loflat") {
    config = LoflatPreset();
  } else if (name == "loflat-s") {
    config = LoflatSmallPreset();
  } else if (name == "loftr-s") {
    config = LoftrSmallPreset();
  } else {
    std::ostringstream msg;
    msg << "unknown model config '" << name << "' (known:";
    for (const auto& known : PresetNames()) msg << ' ' << known;
    msg << ')';
    throw std::invalid_argument(msg.str());
  }
  config.Validate();
  return config;
}

std::vector<std::string> ModelConfig::PresetNames() {
  return {"loflat", "loflat-s", "loftr", "loftr-s"};
}

std::string ToString(AttentionType type) {
  return type == AttentionType::kLinear ? "linear" : "focused";
}

std::string ToString(PositionEncodingVariant variant) {
  return variant == PositionEncodingVariant::kFixed ? "fixed" : "legacy";
}

}  // namespace loflat
