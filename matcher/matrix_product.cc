#include "matcher/matrix_product.h"

#include <vector>

#include "matcher/bf16_conversion.h"

namespace loflat {

torch::Tensor ProductWeight(const torch::Tensor& w, torch::ScalarType dtype) {
  return w.contiguous().view({w.size(0), w.size(1), 1, 1}).to(dtype);
}

torch::Tensor ProductInWeightType(const torch::Tensor& x, const torch::Tensor& w) {
  const int64_t in = x.size(-1), out = w.size(0);
  std::vector<int64_t> sizes = x.sizes().vec();
  sizes.back() = out;
  const torch::Tensor rows = ConvertTo(x.reshape({-1, in}), w.scalar_type());
  const int64_t n = rows.size(0);
  if (n == 0) return torch::empty(sizes, x.options().dtype(w.scalar_type()));
  if (w.scalar_type() != torch::kFloat32) {
    return torch::mm(rows, w.view({out, in}).t()).view(sizes);
  }
  // Rows of x are a channels-last [1, in, N, 1] image: no copy.
  const torch::Tensor image = rows.view({1, n, 1, in}).permute({0, 3, 1, 2});
  const torch::Tensor y = torch::conv2d(image, w).permute({0, 2, 3, 1});  // [1, N, 1, out]
  return y.reshape({n, out}).view(sizes);
}

torch::Tensor Product(const torch::Tensor& x, const torch::Tensor& w) {
  return ToFloat32(ProductInWeightType(x, w));
}

}  // namespace loflat
