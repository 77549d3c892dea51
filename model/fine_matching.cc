#include "model/fine_matching.h"

#include <cmath>

namespace loflat {

torch::Tensor FineExpectation(const torch::Tensor& feat0, const torch::Tensor& feat1) {
  const int64_t m = feat0.size(0), tokens = feat0.size(1), channels = feat0.size(2);
  const auto window = static_cast<int64_t>(std::lround(std::sqrt(static_cast<double>(tokens))));
  if (m == 0) return torch::zeros({0, 3}, feat0.options());

  const torch::Tensor centre = feat0.select(1, tokens / 2);  // [M, C]
  // A broadcast product and sum: as an einsum this is a bmm of M 1 x C x w*w products, which
  // LibTorch's CPU bmm runs one by one, far slower.
  const torch::Tensor sim =
      (feat1 * centre.unsqueeze(1)).sum(2) / std::sqrt(static_cast<double>(channels));
  const torch::Tensor heat = torch::softmax(sim, 1);  // [M, w*w], row-major (row = y)

  const torch::Tensor axis = torch::linspace(-1.0, 1.0, window, feat0.options());
  const torch::Tensor gx = axis.repeat({window});           // column coordinate of token r
  const torch::Tensor gy = axis.repeat_interleave(window);  // row coordinate of token r
  const torch::Tensor mu_x = (heat * gx).sum(1);
  const torch::Tensor mu_y = (heat * gy).sum(1);
  const torch::Tensor var_x = (heat * gx * gx).sum(1) - mu_x * mu_x;
  const torch::Tensor var_y = (heat * gy * gy).sum(1) - mu_y * mu_y;
  const torch::Tensor std =
      torch::sqrt(torch::clamp_min(var_x, 1e-10)) + torch::sqrt(torch::clamp_min(var_y, 1e-10));
  return torch::stack({mu_x, mu_y, std}, 1);
}

}  // namespace loflat
