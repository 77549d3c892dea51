// FusedLayerOutput against a float64 evaluation of the same formula that rounds to bf16 where the
// kernel hands bf16 to a product (its input, LN1's output, the ReLU's output).
#include "kernels/layer_output_kernel.h"

#include <gtest/gtest.h>

#include <stdexcept>

#include "kernels/cpu_features.h"
#include "kernels/matrix_product.h"

namespace loflat {
namespace {

torch::Tensor Bf16(const torch::Tensor& t) {
  return t.to(torch::kBFloat16).to(torch::kFloat64);
}

torch::Tensor LayerNorm64(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b,
                          double eps) {
  const torch::Tensor mean = x.mean(-1, true);
  const torch::Tensor var = (x - mean).pow(2).mean(-1, true);
  return (x - mean) / (var + eps).sqrt() * w.to(torch::kFloat64) + b.to(torch::kFloat64);
}

struct Layer {
  torch::Tensor merge, mlp_m, mlp2;  // float32 [out, in]
  LayerOutputWeights w;
};

Layer RandomLayer(int64_t c, int64_t hidden) {
  Layer l;
  l.merge = torch::randn({c, c}) / std::sqrt(static_cast<double>(c));
  l.mlp_m = torch::randn({hidden, c}) / std::sqrt(static_cast<double>(c));
  l.mlp2 = torch::randn({c, hidden}) / std::sqrt(static_cast<double>(hidden));
  l.w.merge = ProductWeight(l.merge, torch::kBFloat16);
  l.w.mlp_m = ProductWeight(l.mlp_m, torch::kBFloat16);
  l.w.mlp2 = ProductWeight(l.mlp2, torch::kBFloat16);
  l.w.norm1_weight = torch::rand({c}) + 0.5;
  l.w.norm1_bias = torch::randn({c}) * 0.1;
  l.w.norm2_weight = torch::rand({c}) + 0.5;
  l.w.norm2_bias = torch::randn({c}) * 0.1;
  l.w.norm1_eps = 1e-5;
  l.w.norm2_eps = 1e-6;
  return l;
}

torch::Tensor Reference(const Layer& l, const torch::Tensor& a, const torch::Tensor& hx,
                        const torch::Tensor& x) {
  const auto w64 = [](const torch::Tensor& t) { return Bf16(t).t(); };
  const torch::Tensor m = torch::matmul(Bf16(a), w64(l.merge));
  const torch::Tensor message = Bf16(LayerNorm64(m, l.w.norm1_weight, l.w.norm1_bias, 1e-5));
  const torch::Tensor h =
      Bf16(torch::relu(torch::matmul(message, w64(l.mlp_m)) + hx.to(torch::kFloat64)));
  const torch::Tensor o = torch::matmul(h, w64(l.mlp2));
  return x.to(torch::kFloat64) + LayerNorm64(o, l.w.norm2_weight, l.w.norm2_bias, 1e-6);
}

// Errors: float32 accumulation, and the rare bf16 intermediate that rounds the other way (one
// value moved by 2^-8 of itself) — small against outputs of about unit size.
void ExpectClose(const torch::Tensor& got, const torch::Tensor& expected) {
  const torch::Tensor err = (got.to(torch::kFloat64) - expected).abs();
  EXPECT_LT(err.max().item<double>(), 2e-2);
  EXPECT_LT(err.mean().item<double>(), 2e-4);
}

TEST(FusedLayerOutputTest, MatchesTheFormulaOnStridedRowsForBothInstructionSets) {
  for (const KernelIsa isa : AvailableKernelIsas()) {
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    // Row counts below, at and above a block, over two threads' blocks; C 32 (not a multiple of
    // the 64-wide bf16 vector pairs) and 48 with a ragged tail.
    for (const auto& [rows, c] :
         {std::pair<int64_t, int64_t>{1, 32}, {300, 48}, {1037, 32}, {2 * 4800, 16}}) {
      SCOPED_TRACE(std::to_string(rows) + " rows, C " + std::to_string(c));
      torch::manual_seed(rows + c);
      const Layer l = RandomLayer(c, 2 * c);
      const torch::Tensor a = torch::randn({1, rows, c});
      // hx as the slice of a wider bf16 product, x as a narrowed float32 view.
      const torch::Tensor product = torch::randn({1, rows, 5 * c}).to(torch::kBFloat16);
      const torch::Tensor hx = product.narrow(-1, 3 * c, 2 * c);
      const torch::Tensor x = torch::randn({1, rows, c + 7}).narrow(-1, 3, c);
      const torch::Tensor expected = Reference(l, a, hx, x);
      const torch::Tensor got = FusedLayerOutput(a, hx, x, l.w);
      EXPECT_EQ(got.sizes(), x.sizes());
      EXPECT_TRUE(got.is_contiguous());
      ExpectClose(got, expected);
      // The attention's output in bf16 (the fine stage's) is read as it is.
      const torch::Tensor a16 = a.to(torch::kBFloat16);
      ExpectClose(FusedLayerOutput(a16, hx, x, l.w), expected);
    }
  }
}

TEST(FusedLayerOutputTest, UsesEveryStep) {
  // Without LN1's output rounding, or with the wrong residual, the result moves well beyond the
  // tolerance above: the reference is sensitive to each step.
  torch::manual_seed(5);
  const Layer l = RandomLayer(32, 64);
  const torch::Tensor a = torch::randn({200, 32}) * 3, x = torch::randn({200, 32});
  const torch::Tensor hx = torch::randn({200, 64}).to(torch::kBFloat16);
  const torch::Tensor got = FusedLayerOutput(a, hx, x, l.w);
  ExpectClose(got, Reference(l, a, hx, x));
  EXPECT_GT((got.to(torch::kFloat64) - Reference(l, a, hx, torch::zeros_like(x)))
                .abs()
                .max()
                .item<double>(),
            1.0);
  EXPECT_GT((got.to(torch::kFloat64) - Reference(l, a, torch::zeros_like(hx), x))
                .abs()
                .mean()
                .item<double>(),
            1e-2);
}

// Into a given tensor (a half of a joined buffer): the same bits there, the other half untouched.
TEST(FusedLayerOutputTest, WritesIntoAGivenTensor) {
  torch::manual_seed(6);
  const Layer l = RandomLayer(32, 64);
  const torch::Tensor a = torch::randn({2, 50, 32}), x = torch::randn({2, 50, 32});
  const torch::Tensor hx = torch::randn({2, 50, 64}).to(torch::kBFloat16);
  const torch::Tensor joined = torch::full({4, 50, 32}, 7.0f);
  const torch::Tensor half = joined.narrow(0, 2, 2);
  const torch::Tensor got = FusedLayerOutput(a, hx, x, l.w, half);
  EXPECT_EQ(got.data_ptr(), half.data_ptr());
  EXPECT_TRUE(torch::equal(half, FusedLayerOutput(a, hx, x, l.w)));
  EXPECT_TRUE(torch::equal(joined.narrow(0, 0, 2), torch::full({2, 50, 32}, 7.0f)));
  EXPECT_THROW(FusedLayerOutput(a, hx, x, l.w, joined), std::invalid_argument);
  EXPECT_THROW(FusedLayerOutput(a, hx, x, l.w, half.to(torch::kBFloat16)), std::invalid_argument);
  EXPECT_THROW(FusedLayerOutput(a, hx, x, l.w, torch::empty({2, 32, 50}).transpose(1, 2)),
               std::invalid_argument);
}

TEST(FusedLayerOutputTest, RejectsInconsistentInput) {
  const Layer l = RandomLayer(16, 32);
  const torch::Tensor a = torch::randn({10, 16}), x = torch::randn({10, 16});
  const torch::Tensor hx = torch::randn({10, 32}).to(torch::kBFloat16);
  EXPECT_THROW(FusedLayerOutput(a, hx.to(torch::kFloat32), x, l.w), std::invalid_argument);
  EXPECT_THROW(FusedLayerOutput(a, hx, x.to(torch::kBFloat16), l.w), std::invalid_argument);
  EXPECT_THROW(FusedLayerOutput(a.narrow(0, 0, 9), hx, x, l.w), std::invalid_argument);
  EXPECT_THROW(FusedLayerOutput(torch::randn({10, 8}), hx, x, l.w), std::invalid_argument);
  EXPECT_THROW(FusedLayerOutput(a.t(), hx, x, l.w), std::invalid_argument);
  LayerOutputWeights f32 = l.w;
  f32.merge = l.w.merge.to(torch::kFloat32);
  EXPECT_THROW(FusedLayerOutput(a, hx, x, f32), std::invalid_argument);
  LayerOutputWeights short_norm = l.w;
  short_norm.norm2_bias = torch::zeros({15});
  EXPECT_THROW(FusedLayerOutput(a, hx, x, short_norm), std::invalid_argument);
  EXPECT_EQ(FusedLayerOutput(torch::randn({0, 16}), torch::randn({0, 32}).to(torch::kBFloat16),
                             torch::randn({0, 16}), l.w)
                .size(0),
            0);
}

// The per-block entry point: float32 hx that bf16 holds exactly gives FusedLayerOutput's bits
// for its bf16 hx, also when the output overwrites the residual rows in place.
TEST(LayerOutputBlock, FloatHxAndInPlaceOutputEqualTheTensorKernel) {
  if (!CpuHasAvx512Bf16()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  torch::manual_seed(23);
  const int64_t c = 32, hidden = 64, rows = 75;
  const Layer l = RandomLayer(c, hidden);
  const torch::Tensor a = torch::randn({rows, c}).to(torch::kBFloat16);
  const torch::Tensor hx = torch::randn({rows, hidden}).to(torch::kBFloat16);
  const torch::Tensor x = torch::randn({rows, c});
  const torch::Tensor expected = FusedLayerOutput(a, hx, x, l.w);
  const LayerOutputBlock block(l.w);
  EXPECT_EQ(block.channels(), c);
  EXPECT_EQ(block.hidden(), hidden);
  LayerOutputBlock::Scratch scratch(block, rows);
  const torch::Tensor hx32 = hx.to(torch::kFloat32);
  torch::Tensor y = x.clone();
  block.Run(static_cast<const uint16_t*>(a.data_ptr()), c, hx32.data_ptr<float>(), hidden,
            y.data_ptr<float>(), c, rows, y.data_ptr<float>(), scratch);
  EXPECT_TRUE(torch::equal(y, expected));
  LayerOutputBlock::Scratch small(block, rows - 1);
  EXPECT_THROW(block.Run(static_cast<const uint16_t*>(a.data_ptr()), c, hx32.data_ptr<float>(),
                         hidden, y.data_ptr<float>(), c, rows, y.data_ptr<float>(), small),
               std::invalid_argument);
}

}  // namespace
}  // namespace loflat
