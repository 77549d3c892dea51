// Product against a float64 matrix product.
#include "kernels/matrix_product.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <tuple>

#include <ATen/Parallel.h>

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

// The bf16 similarity: float32 sums of the bf16-rounded inputs' exact products, so against the
// float64 product of the rounded inputs it is off by float32 accumulation only (a bf16 result
// would be off by up to 2^-9 of each value). Odd sizes, bf16 inputs as they are, bad shapes.
// GemmNT and GemmNTBf16 against the float64 product of their (rounded) inputs; bf16 inputs
// give float32 results with float32 accumulation, not bf16 ones.
TEST(MatrixProduct, GemmsAreTheProductsOfTheirInputs) {
  torch::manual_seed(23);
  for (const auto& [m, n, k] : {std::tuple<int64_t, int64_t, int64_t>{37, 53, 128}, {1, 7, 3}}) {
    const torch::Tensor a = torch::randn({m, k}), b = torch::randn({n, k});
    const torch::Tensor a16 = a.to(torch::kBFloat16), b16 = b.to(torch::kBFloat16);
    const torch::Tensor exact16 =
        torch::matmul(a16.to(torch::kFloat64), b16.to(torch::kFloat64).t());
    const torch::Tensor exact = torch::matmul(a.to(torch::kFloat64), b.to(torch::kFloat64).t());
    torch::Tensor c16 = torch::empty({m, n}), c = torch::empty({m, n});
    GemmNTBf16(static_cast<const uint16_t*>(a16.data_ptr()),
               static_cast<const uint16_t*>(b16.data_ptr()), m, n, k, c16.data_ptr<float>());
    GemmNT(a.data_ptr<float>(), b.data_ptr<float>(), m, n, k, c.data_ptr<float>());
    EXPECT_LT((c16.to(torch::kFloat64) - exact16).abs().max().item<double>(),
              1e-5 * exact16.abs().max().item<double>());
    EXPECT_LT((c.to(torch::kFloat64) - exact).abs().max().item<double>(),
              1e-5 * exact.abs().max().item<double>());
  }
}

// ProductBf16Rows: float32 sums of the rounded inputs' products, rounded to bf16 once, so within
// half a bf16 step (at most 2^-8 of the value) of the float64 product, plus float32 accumulation.
// Row counts around the block size, float32 and bf16 inputs, a narrowed (strided) input.
TEST(MatrixProduct, BlockedBf16ProductRoundsTheExactProductOnce) {
  torch::manual_seed(24);
  for (const int64_t n : {1, 255, 256, 257, 1000}) {
    SCOPED_TRACE(n);
    const torch::Tensor wide = torch::randn({n, 40}), w = torch::randn({70, 33});
    const torch::Tensor x = wide.narrow(1, 5, 33);
    const torch::Tensor wb = ProductWeight(w, torch::kBFloat16);
    const torch::Tensor exact = torch::matmul(x.to(torch::kBFloat16).to(torch::kFloat64),
                                              w.to(torch::kBFloat16).to(torch::kFloat64).t());
    for (const torch::Tensor& input : {x, x.to(torch::kBFloat16)}) {
      const torch::Tensor y = ProductBf16Rows(input, wb);
      ASSERT_EQ(y.scalar_type(), torch::kBFloat16);
      ASSERT_EQ(y.sizes(), (std::vector<int64_t>{n, 70}));
      const torch::Tensor err = (y.to(torch::kFloat64) - exact).abs();
      const torch::Tensor bound = exact.abs() * std::ldexp(1.0, -8) + 1e-5;
      EXPECT_TRUE((err <= bound).all().item<bool>()) << "worst " << (err - bound).max();
    }
  }
  EXPECT_THROW(ProductBf16Rows(torch::randn({3, 32}),
                               ProductWeight(torch::randn({4, 33}), torch::kBFloat16)),
               std::invalid_argument);
  EXPECT_THROW(
      ProductBf16Rows(torch::randn({3, 33}), ProductWeight(torch::randn({4, 33}), torch::kFloat32)),
      std::invalid_argument);
}

TEST(MatrixProduct, BalancedBlocksSplitRowsEvenlyAmongThreads) {
  const int64_t threads = at::get_num_threads();
  for (const int64_t rows : {1, 7, 255, 256, 4800, 9600, 50000}) {
    const int64_t block = BalancedBlockRows(rows);
    const int64_t blocks = (rows + block - 1) / block;
    EXPECT_LE(block, kProductBlockRows);
    EXPECT_GE(block, 1);
    // A multiple of the threads unless there are fewer rows than threads' worth of blocks.
    if (rows >= threads) {
      EXPECT_EQ(blocks % threads, 0) << rows;
    }
    // No block much smaller than the others: the last one is at least block - blocks rows.
    EXPECT_GT(rows - (blocks - 1) * block, block - blocks) << rows;
  }
  // A smaller bound (the streamed matching's slabs) is kept, with the same evenness.
  for (const auto& [rows, most] :
       {std::pair<int64_t, int64_t>{4800, 64}, {4800, 1}, {30000, 208}}) {
    const int64_t block = BalancedBlockRows(rows, most);
    const int64_t blocks = (rows + block - 1) / block;
    EXPECT_LE(block, most);
    EXPECT_GE(blocks, threads);
    EXPECT_GT(rows - (blocks - 1) * block, block - blocks) << rows;
  }
}

}  // namespace
}  // namespace loflat
