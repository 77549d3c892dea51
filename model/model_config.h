// Model hyper-parameters and the named presets (loflat, loftr, loflat-s).
#pragma once

#include <array>
#include <string>
#include <vector>

namespace loflat {

enum class AttentionType { kLinear, kFocused };

// kFixed is the corrected sine encoding; kLegacy reproduces LoFTR's `temp_bug_fix = False`
// frequencies (w_k = exp(-2k)) that the official outdoor_ds.ckpt was trained with.
enum class PositionEncodingVariant { kFixed, kLegacy };

enum class LayerType { kSelf, kCross };

struct BackboneConfig {
  int initial_dim = 128;                            // stem output channels (1/2 resolution)
  std::array<int, 3> block_dims = {128, 196, 256};  // stages at 1/2, 1/4, 1/8
  std::array<int, 3> blocks_per_stage = {2, 2, 2};
};

struct TransformerConfig {
  int d_model = 256;
  int nhead = 8;
  std::vector<LayerType> layers;
  AttentionType attention = AttentionType::kLinear;
  double focusing_factor = 3.0;  // p of f_p (focused attention only)
  int dwconv_kernel = 5;         // depth-wise conv on V (focused attention only)

  int head_dim() const { return d_model / nhead; }
};

struct CoarseMatchingConfig {
  double temperature = 0.1;
  double threshold = 0.2;
  int border_rm = 2;  // coarse cells removed at every border of the valid region
};

struct FineConfig {
  int window = 5;
  TransformerConfig transformer;
};

struct ModelConfig {
  std::string name;
  BackboneConfig backbone;
  PositionEncodingVariant position_encoding = PositionEncodingVariant::kFixed;
  TransformerConfig coarse;
  CoarseMatchingConfig matching;
  FineConfig fine;

  static constexpr int kCoarseStride = 8;
  static constexpr int kFineStride = 2;

  int coarse_dim() const { return backbone.block_dims[2]; }
  int fine_dim() const { return backbone.block_dims[0]; }

  // Throws std::invalid_argument naming the inconsistent field.
  void Validate() const;

  // Throws std::invalid_argument listing the known presets.
  static ModelConfig Preset(const std::string& name);
  static std::vector<std::string> PresetNames();
};

std::string ToString(AttentionType type);
std::string ToString(PositionEncodingVariant variant);

}  // namespace loflat
