#include "kernels/add_relu_kernel.h"

#include <gtest/gtest.h>

#include <stdexcept>

namespace loflat {
namespace {

TEST(AddRelu, Float32MatchesAddThenRelu) {
  torch::manual_seed(1);
  torch::Tensor x = torch::randn({3, 50, 70});
  const torch::Tensor y = torch::randn({3, 50, 70});
  const torch::Tensor expected = (x + y).clamp_min(0);
  AddReluInPlace(x, y);
  EXPECT_TRUE(torch::equal(x, expected));
}

TEST(AddRelu, Bf16ReadsANarrowedSliceAndRoundsAsAten) {
  // y as the slice of a wider bf16 product row, as the MLP's precomputed half is.
  torch::manual_seed(2);
  const torch::Tensor product = torch::randn({2, 40, 5 * 32}).to(torch::kBFloat16);
  const torch::Tensor y = product.narrow(-1, 3 * 32, 64);
  ASSERT_FALSE(y.is_contiguous());
  torch::Tensor x = torch::randn({2, 40, 64}).to(torch::kBFloat16);
  torch::Tensor expected = x.clone();
  expected.add_(y).relu_();
  AddReluInPlace(x, y);
  // Bitwise up to the sign of zero.
  EXPECT_TRUE(torch::equal(x.to(torch::kFloat32), expected.to(torch::kFloat32)));
  EXPECT_GE(x.to(torch::kFloat32).min().item<float>(), 0.0f);
}

TEST(AddRelu, RejectsInconsistentInput) {
  torch::Tensor x = torch::zeros({4, 8});
  EXPECT_THROW(AddReluInPlace(x, torch::zeros({4, 7})), std::invalid_argument);
  EXPECT_THROW(AddReluInPlace(x, torch::zeros({4, 8}, torch::kBFloat16)), std::invalid_argument);
  EXPECT_THROW(AddReluInPlace(x, torch::zeros({8, 4}).t()), std::invalid_argument);
  torch::Tensor strided = torch::zeros({8, 4}).t();
  EXPECT_THROW(AddReluInPlace(strided, torch::zeros({4, 8})), std::invalid_argument);
  torch::Tensor wide = torch::zeros({4, 8}, torch::kFloat64);
  EXPECT_THROW(AddReluInPlace(wide, torch::zeros({4, 8}, torch::kFloat64)), std::invalid_argument);
  EXPECT_NO_THROW(AddReluInPlace(x, torch::zeros({4, 16}).narrow(1, 8, 8)));
}

}  // namespace
}  // namespace loflat
