// Product against a float64 matrix product.
#include "matcher/matrix_product.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

TEST(MatrixProduct, EqualsTheFloat64ProductInBothPrecisions) {
  torch::manual_seed(21);
  const torch::Tensor x = torch::randn({2, 37, 24}), w = torch::randn({40, 24});
  const torch::Tensor expected =
      torch::matmul(x.to(torch::kFloat64), w.to(torch::kFloat64).t()).to(torch::kFloat32);
  const torch::Tensor y = Product(x, ProductWeight(w, torch::kFloat32));
  EXPECT_EQ(y.sizes(), (std::vector<int64_t>{2, 37, 40}));
  EXPECT_TRUE(torch::allclose(y, expected, 1e-4, 1e-4));
  // bf16: inputs rounded to 8 bits of mantissa, sums of 24 products.
  const torch::Tensor h = Product(x, ProductWeight(w, torch::kBFloat16));
  EXPECT_EQ(h.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(torch::allclose(h, expected, 5e-2, 1e-1));
  // A narrowed (strided) input and an empty one.
  const torch::Tensor wide = torch::randn({37, 50});
  EXPECT_TRUE(torch::allclose(Product(wide.narrow(1, 3, 24), ProductWeight(w, torch::kFloat32)),
                              torch::matmul(wide.narrow(1, 3, 24), w.t()), 1e-4, 1e-4));
  EXPECT_EQ(Product(torch::empty({0, 24}), ProductWeight(w, torch::kFloat32)).size(0), 0);
}

TEST(MatrixProduct, InWeightTypeKeepsTheProductsDtype) {
  torch::manual_seed(22);
  const torch::Tensor x = torch::randn({5, 9, 16}), w = torch::randn({12, 16});
  const torch::Tensor wb = ProductWeight(w, torch::kBFloat16);
  const torch::Tensor raw = ProductInWeightType(x, wb);
  EXPECT_EQ(raw.scalar_type(), torch::kBFloat16);
  EXPECT_EQ(raw.sizes(), (std::vector<int64_t>{5, 9, 12}));
  // Product is exactly its widening (bf16 -> float32 is exact).
  EXPECT_TRUE(torch::equal(raw.to(torch::kFloat32), Product(x, wb)));
  const torch::Tensor wf = ProductWeight(w, torch::kFloat32);
  EXPECT_EQ(ProductInWeightType(x, wf).scalar_type(), torch::kFloat32);
  EXPECT_TRUE(torch::equal(ProductInWeightType(x, wf), Product(x, wf)));
  EXPECT_EQ(ProductInWeightType(torch::empty({0, 16}), wb).scalar_type(), torch::kBFloat16);
}

}  // namespace
}  // namespace loflat
