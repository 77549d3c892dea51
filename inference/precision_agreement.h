// How closely a lower-precision inference path reproduces float32's matches (loflat_bench's bf16
// check): on a synthetic pair, the share of coarse matches that are identical and the median
// distance between the refined positions of those.
#pragma once

#include <cstdint>

#include <torch/torch.h>

#include "model/loflat_model.h"

namespace loflat {

// A smooth random texture (value noise of cells of 4 and 16 pixels, smooth enough for a random
// network) and a crop of it moved by (shift_x, shift_y), each [1, 1, height, width] in [0, 1].
// Draws from LibTorch's generator.
struct ShiftedPair {
  torch::Tensor image0, image1;
};
ShiftedPair MakeShiftedTexturePair(int width, int height, int64_t shift_x = 21,
                                   int64_t shift_y = 13);

struct MatchAgreement {
  int64_t reference_matches = 0, other_matches = 0;
  int64_t identical = 0;  // coarse matches (i, j) of `other` that `reference` has too
  double median_refined_difference_px = 0;  // over the identical ones; 0 if none
  double IdenticalPercent() const {
    return reference_matches ? 100.0 * identical / reference_matches : 0.0;
  }
};

// The agreement of `other`'s matches with `reference`'s, matched by image-0 token.
MatchAgreement CompareMatches(const MatchOutput& reference, const MatchOutput& other);

}  // namespace loflat
