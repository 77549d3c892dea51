#include "kernels/layer_norm_kernel.h"

#include <gtest/gtest.h>

#include <stdexcept>

#include "kernels/cpu_features.h"

namespace loflat {
namespace {

// Independent reference in float64: mean and biased variance per row, written out.
torch::Tensor Reference(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b,
                        double eps, const torch::Tensor& residual = {}) {
  const torch::Tensor xd = x.to(torch::kFloat64);
  const torch::Tensor mean = xd.mean(-1, /*keepdim=*/true);
  const torch::Tensor var = (xd - mean).pow(2).mean(-1, /*keepdim=*/true);
  torch::Tensor y =
      (xd - mean) / (var + eps).sqrt() * w.to(torch::kFloat64) + b.to(torch::kFloat64);
  if (residual.defined()) y = y + residual.to(torch::kFloat64);
  return y;
}

double MaxError(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.to(torch::kFloat64) - b.to(torch::kFloat64)).abs().max().item<double>();
}

struct Params {
  torch::Tensor w, b;
};

Params RandomParams(int64_t c) {
  return {torch::rand({c}) + 0.5, torch::randn({c}) * 0.1};
}

TEST(FusedLayerNormTest, Float32RowsMatchTheReference) {
  for (const KernelIsa isa : AvailableKernelIsas()) {  // both variants where the CPU has AVX-512
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    torch::manual_seed(1);
    // The widths the AVX-512 variant keeps in registers (two rows at a time for 128: 123 rows
    // leave one alone), another multiple of the lanes, and a ragged width.
    for (const int64_t c : {256, 128, 64, 37}) {
      const torch::Tensor x = torch::randn({3, 41, c}) * 3 + 1;
      const Params p = RandomParams(c);
      const torch::Tensor out = FusedLayerNorm(x, p.w, p.b, 1e-5, torch::kFloat32);
      EXPECT_EQ(out.sizes(), x.sizes());
      EXPECT_EQ(out.scalar_type(), torch::kFloat32);
      EXPECT_TRUE(out.is_contiguous());
      EXPECT_LT(MaxError(out, Reference(x, p.w, p.b, 1e-5)), 2e-5) << "C = " << c;
    }
  }
}

TEST(FusedLayerNormTest, LargeOffsetsDoNotCancel) {
  for (const KernelIsa isa : AvailableKernelIsas()) {  // both variants where the CPU has AVX-512
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    // Mean 1000, spread 1e-2: E[x^2] - mean^2 would lose every digit in float32.
    torch::manual_seed(2);
    for (const int64_t c : {64, 128, 256}) {
      const torch::Tensor x = torch::randn({20, c}) * 1e-2 + 1000;
      const Params p = RandomParams(c);
      const torch::Tensor out = FusedLayerNorm(x, p.w, p.b, 1e-5, torch::kFloat32);
      EXPECT_LT(MaxError(out, Reference(x, p.w, p.b, 1e-5)), 2e-2) << "C = " << c;
    }
  }
}

TEST(FusedLayerNormTest, Bf16NarrowedRowsWithAFloatResidual) {
  for (const KernelIsa isa : AvailableKernelIsas()) {  // both variants where the CPU has AVX-512
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    torch::manual_seed(3);
    // A slice of a fused product's output, as the transformer passes it: rows 3C apart.
    for (const int64_t c : {32, 128}) {
      const torch::Tensor product = (torch::randn({2, 50, 3 * c}) * 2).to(torch::kBFloat16);
      const torch::Tensor x = product.narrow(-1, c, c);
      ASSERT_FALSE(x.is_contiguous());
      const torch::Tensor residual = torch::randn({2, 50, c});
      const Params p = RandomParams(c);
      const torch::Tensor out = FusedLayerNorm(x, p.w, p.b, 1e-5, torch::kFloat32, residual);
      EXPECT_EQ(out.scalar_type(), torch::kFloat32);
      EXPECT_LT(MaxError(out, Reference(x, p.w, p.b, 1e-5, residual)), 2e-5) << "C = " << c;
    }
  }
}

TEST(FusedLayerNormTest, Bf16OutputIsTheRoundedResult) {
  for (const KernelIsa isa : AvailableKernelIsas()) {  // both variants where the CPU has AVX-512
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    torch::manual_seed(4);
    const torch::Tensor x = torch::randn({64, 128});
    const torch::Tensor residual = torch::randn({64, 128}).to(torch::kBFloat16);
    const Params p = RandomParams(128);
    const torch::Tensor out = FusedLayerNorm(x, p.w, p.b, 1e-5, torch::kBFloat16, residual);
    EXPECT_EQ(out.scalar_type(), torch::kBFloat16);
    const torch::Tensor ref = Reference(x, p.w, p.b, 1e-5, residual);
    // Within half a bf16 step (at most 2^-8 of the value: 8 significant bits) of the exact value,
    // plus float32 rounding.
    const torch::Tensor tolerance = ref.abs() * (1.0 / 256) + 1e-5;
    EXPECT_TRUE(((out.to(torch::kFloat64) - ref).abs() <= tolerance).all().item<bool>());
    // And exactly what rounding the float32 result gives in nearly every element.
    const torch::Tensor f32 = FusedLayerNorm(x, p.w, p.b, 1e-5, torch::kFloat32, residual);
    const double same = out.eq(f32.to(torch::kBFloat16)).to(torch::kFloat64).mean().item<double>();
    EXPECT_EQ(same, 1.0);
  }
}

TEST(FusedLayerNormTest, StridedInputIsCopiedAndStillCorrect) {
  for (const KernelIsa isa : AvailableKernelIsas()) {  // both variants where the CPU has AVX-512
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    torch::manual_seed(5);
    const torch::Tensor x = torch::randn({48, 10}).t();  // [10, 48], innermost stride 10
    const Params p = RandomParams(48);
    const torch::Tensor out = FusedLayerNorm(x, p.w, p.b, 1e-6, torch::kFloat32);
    EXPECT_LT(MaxError(out, Reference(x, p.w, p.b, 1e-6)), 2e-5);
    // Leading dimensions that do not collapse into one row stride.
    const torch::Tensor y = torch::randn({4, 6, 20}).narrow(1, 1, 4);
    const Params q = RandomParams(20);
    EXPECT_LT(
        MaxError(FusedLayerNorm(y, q.w, q.b, 1e-5, torch::kFloat32), Reference(y, q.w, q.b, 1e-5)),
        2e-5);
  }
}

TEST(FusedLayerNormTest, AgreesWithTorchLayerNorm) {
  for (const KernelIsa isa : AvailableKernelIsas()) {  // both variants where the CPU has AVX-512
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    torch::manual_seed(6);
    const torch::Tensor x = torch::randn({500, 128});
    const Params p = RandomParams(128);
    const torch::Tensor ref = torch::layer_norm(x, {128}, p.w, p.b, 1e-5);
    EXPECT_LT(MaxError(FusedLayerNorm(x, p.w, p.b, 1e-5, torch::kFloat32), ref), 1e-5);
  }
}

TEST(FusedLayerNormTest, EmptyRowsGiveAnEmptyResult) {
  const Params p = RandomParams(8);
  EXPECT_EQ(FusedLayerNorm(torch::zeros({0, 8}), p.w, p.b, 1e-5, torch::kFloat32).numel(), 0);
}

TEST(FusedLayerNormTest, RefusesInconsistentInput) {
  const torch::Tensor x = torch::randn({4, 8});
  const Params p = RandomParams(8);
  EXPECT_THROW(FusedLayerNorm(x, torch::ones({7}), p.b, 1e-5, torch::kFloat32),
               std::invalid_argument);
  EXPECT_THROW(FusedLayerNorm(x, p.w, p.b, 1e-5, torch::kFloat32, torch::zeros({4, 9})),
               std::invalid_argument);
  EXPECT_THROW(FusedLayerNorm(x.to(torch::kFloat64), p.w, p.b, 1e-5, torch::kFloat32),
               std::invalid_argument);
  EXPECT_THROW(FusedLayerNorm(x, p.w, p.b, 1e-5, torch::kInt32), std::invalid_argument);
  EXPECT_THROW(FusedLayerNorm(x, p.w, p.b, -1.0, torch::kFloat32), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
