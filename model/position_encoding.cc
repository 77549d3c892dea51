#include "model/position_encoding.h"

#include <cmath>
#include <stdexcept>

namespace loflat {

torch::Tensor SinePositionEncoding(int d_model, int height, int width,
                                   PositionEncodingVariant variant) {
  if (d_model % 4 != 0 || height <= 0 || width <= 0) {
    throw std::invalid_argument(
        "SinePositionEncoding: d_model must be a multiple of 4 and the grid "
        "non-empty");
  }
  const int frequencies = d_model / 4;
  const auto opts = torch::TensorOptions().dtype(torch::kFloat64);
  const torch::Tensor k = torch::arange(frequencies, opts);
  const torch::Tensor w = variant == PositionEncodingVariant::kFixed
                              ? torch::exp(-2.0 * k * std::log(10000.0) / (d_model / 2.0))
                              : torch::exp(-2.0 * k);
  const torch::Tensor x = torch::arange(1, width + 1, opts);  // 1-based, as the reference
  const torch::Tensor y = torch::arange(1, height + 1, opts);
  const torch::Tensor xw = w.view({-1, 1, 1}) * x.view({1, 1, -1});  // [F, 1, W]
  const torch::Tensor yw = w.view({-1, 1, 1}) * y.view({1, -1, 1});  // [F, H, 1]
  const std::vector<int64_t> shape = {frequencies, height, width};
  const torch::Tensor pe =
      torch::stack({torch::sin(xw).expand(shape), torch::cos(xw).expand(shape),
                    torch::sin(yw).expand(shape), torch::cos(yw).expand(shape)},
                   /*dim=*/1);  // [F, 4, H, W] -> channel 4k + r
  return pe.reshape({d_model, height, width}).to(torch::kFloat32);
}

torch::Tensor AddPositionEncoding(const torch::Tensor& features, PositionEncodingVariant variant) {
  const torch::Tensor pe =
      SinePositionEncoding(static_cast<int>(features.size(1)), static_cast<int>(features.size(2)),
                           static_cast<int>(features.size(3)), variant);
  return features + pe.to(features.options()).unsqueeze(0);
}

torch::Tensor PositionEncodingRows::Get(int d_model, int height, int width,
                                        torch::ScalarType dtype) const {
  const auto key = std::make_tuple(d_model, height, width, dtype);
  const std::lock_guard<std::mutex> lock(mutex_);
  const auto it = rows_.find(key);
  if (it != rows_.end()) return it->second;
  if (rows_.size() >= kMaxGrids) rows_.clear();
  const torch::Tensor rows = SinePositionEncoding(d_model, height, width, variant_)
                                 .to(dtype)
                                 .view({1, d_model, height * width})
                                 .transpose(1, 2)
                                 .contiguous();
  rows_.emplace(key, rows);
  return rows;
}

}  // namespace loflat
