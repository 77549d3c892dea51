// 2-D sine positional encoding added to the coarse features before the transformer.
#pragma once

#include <torch/torch.h>

#include <map>
#include <mutex>
#include <tuple>

#include "model/model_config.h"

namespace loflat {

// Returns the encoding [d_model, height, width] (float32). Channel 4k+0..3 holds
// sin(x' w_k), cos(x' w_k), sin(y' w_k), cos(y' w_k) with 1-based positions x' = x + 1,
// y' = y + 1 and k = 0 .. d_model/4 - 1. kFixed: w_k = 10000^(-2k / (d_model/2)).
// kLegacy: w_k = exp(-2k), the frequencies of LoFTR's temp_bug_fix=False code path.
// Computed on demand (not a stored buffer), so grids of any size are supported.
torch::Tensor SinePositionEncoding(int d_model, int height, int width,
                                   PositionEncodingVariant variant);

// features [B, C, H, W] + encoding; the encoding is built in the features' dtype and device.
torch::Tensor AddPositionEncoding(const torch::Tensor& features, PositionEncodingVariant variant);

// The encodings of the grids met so far as token rows [1, H * W, d_model] in a given dtype
// (rounded from float32 as AddPositionEncoding's), for the fast path, which adds one to every
// image's coarse map, so that it is built once per grid. Thread-safe; holds at most kMaxGrids
// grids (then starts afresh).
class PositionEncodingRows {
 public:
  explicit PositionEncodingRows(PositionEncodingVariant variant) : variant_(variant) {}
  torch::Tensor Get(int d_model, int height, int width, torch::ScalarType dtype) const;

 private:
  static constexpr size_t kMaxGrids = 16;
  PositionEncodingVariant variant_;
  mutable std::mutex mutex_;
  mutable std::map<std::tuple<int, int, int, torch::ScalarType>, torch::Tensor> rows_;
};

}  // namespace loflat
