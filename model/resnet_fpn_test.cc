#include "model/resnet_fpn.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

namespace F = torch::nn::functional;

torch::Tensor ReferenceUpsample(const torch::Tensor& x) {
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .scale_factor(std::vector<double>{2.0, 2.0})
                               .mode(torch::kBilinear)
                               .align_corners(true));
}

TEST(Upsample2x, EqualsNchwBilinearInValueGradientAndLayout) {
  torch::manual_seed(5);
  const torch::Tensor x = torch::randn({2, 3, 5, 7}, torch::kFloat64).requires_grad_();
  const torch::Tensor y = Upsample2x(x);
  const torch::Tensor ref = ReferenceUpsample(x);
  ASSERT_EQ(y.sizes(), (torch::IntArrayRef{2, 3, 10, 14}));
  EXPECT_TRUE(y.is_contiguous());
  EXPECT_LT((y - ref).abs().max().item<double>(), 1e-12);
  // Corners are copied exactly (align_corners).
  EXPECT_EQ(y[1][2][9][13].item<double>(), x[1][2][4][6].item<double>());
  const torch::Tensor g = torch::randn_like(y);
  const torch::Tensor grad = torch::autograd::grad({(y * g).sum()}, {x})[0];
  const torch::Tensor ref_grad = torch::autograd::grad({(ref * g).sum()}, {x})[0];
  EXPECT_LT((grad - ref_grad).abs().max().item<double>(), 1e-12);
  EXPECT_TRUE(Upsample2x(x.detach().contiguous(at::MemoryFormat::ChannelsLast))
                  .is_contiguous(at::MemoryFormat::ChannelsLast));
}

TEST(Upsample2x, Bf16StaysBf16AndCloseToFloatInValueAndGradient) {
  torch::manual_seed(6);
  const torch::Tensor x = torch::randn({1, 4, 6, 8});
  const torch::Tensor xb = x.to(torch::kBFloat16).requires_grad_();
  const torch::Tensor y = Upsample2x(xb);
  EXPECT_EQ(y.scalar_type(), torch::kBFloat16);
  const torch::Tensor ref = ReferenceUpsample(xb.detach().to(torch::kFloat32));
  // bf16 keeps 8 bits of mantissa: the rounding of the output, relative 2^-8.
  EXPECT_LT((y.to(torch::kFloat32) - ref).abs().max().item<double>(),
            ref.abs().max().item<double>() / 128);
  {
    const torch::NoGradGuard no_grad;
    // The channels-last kernel rounds its intermediate sums too.
    EXPECT_LT((Upsample2x(xb).to(torch::kFloat32) - ref).abs().max().item<double>(),
              ref.abs().max().item<double>() / 64);
  }
  // Gradients sum up to four contributions per input; bf16 accumulation would lose several bits.
  const torch::Tensor g = torch::randn(y.sizes());
  const torch::Tensor grad = torch::autograd::grad({(y.to(torch::kFloat32) * g).sum()}, {xb})[0];
  const torch::Tensor x32 = xb.detach().to(torch::kFloat32).requires_grad_();
  const torch::Tensor ref_grad =
      torch::autograd::grad({(ReferenceUpsample(x32) * g).sum()}, {x32})[0];
  EXPECT_LT((grad.to(torch::kFloat32) - ref_grad).abs().max().item<double>(),
            ref_grad.abs().max().item<double>() / 128);
}

}  // namespace
}  // namespace loflat
