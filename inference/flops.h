// Analytic multiply-accumulate counts per stage for a pair of model inputs (convolutions,
// linear layers and attention products; normalisation and element-wise work not counted).
#pragma once

#include "model/model_config.h"

namespace loflat {

struct StageMacs {
  double backbone = 0;            // both images
  double coarse_transformer = 0;  // all layers, both images
  double coarse_matching = 0;     // similarity matrix
  double fine_per_match = 0;      // fine preprocessing + fine transformer + heatmap, per match

  // Parts of the above that the bf16 fast path may compute in float32 (so that a stage is set
  // against the peaks of the kinds of work it does): the backbone's stem and its 1/2-resolution
  // FPN head (layer1_outconv, layer1_outconv2), the transformers' attention sums (k^T v and
  // q (K V), all heads; the coarse ones are bf16 dot products where FusedFocusedAttentionBf16
  // runs) and the depth-wise convolutions of focused attention.
  double backbone_stem = 0, backbone_fine_head = 0;
  double coarse_attention = 0, coarse_dwconv = 0;
  double fine_attention_per_match = 0;

  double Total(double matches) const {
    return backbone + coarse_transformer + coarse_matching + fine_per_match * matches;
  }
};

// Sizes of the model inputs (multiples of 8) of images 0 and 1, as (height, width).
double BackboneMacs(const BackboneConfig& config, int height, int width);
StageMacs AnalyticMacs(const ModelConfig& config, int height0, int width0, int height1, int width1);

}  // namespace loflat
