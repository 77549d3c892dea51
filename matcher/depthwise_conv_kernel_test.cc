#include "matcher/depthwise_conv_kernel.h"

#include <gtest/gtest.h>

#include <stdexcept>

namespace loflat {
namespace {

// Independent reference in float64: every output pixel, channel and tap written out.
torch::Tensor Reference(const torch::Tensor& out, const torch::Tensor& v, int64_t h, int64_t w,
                        const torch::Tensor& weight, const torch::Tensor& bias) {
  const torch::Tensor vd = v.to(torch::kFloat64).contiguous();
  const torch::Tensor wd = weight.to(torch::kFloat64), bd = bias.to(torch::kFloat64);
  torch::Tensor ref = out.to(torch::kFloat64).clone();
  const int64_t k = weight.size(2), r = k / 2, c = out.size(2);
  auto vv = vd.accessor<double, 3>();
  auto ww = wd.accessor<double, 4>();
  auto bb = bd.accessor<double, 1>();
  auto rr = ref.accessor<double, 3>();
  for (int64_t b = 0; b < out.size(0); ++b) {
    for (int64_t y = 0; y < h; ++y) {
      for (int64_t x = 0; x < w; ++x) {
        for (int64_t ch = 0; ch < c; ++ch) {
          double s = bb[ch];
          for (int64_t i = 0; i < k; ++i) {
            for (int64_t j = 0; j < k; ++j) {
              const int64_t yy = y + i - r, xx = x + j - r;
              if (yy < 0 || yy >= h || xx < 0 || xx >= w) continue;
              s += ww[ch][0][i][j] * vv[b][yy * w + xx][ch];
            }
          }
          rr[b][y * w + x][ch] += s;
        }
      }
    }
  }
  return ref;
}

double MaxError(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.to(torch::kFloat64) - b.to(torch::kFloat64)).abs().max().item<double>();
}

struct Case {
  int64_t batch, h, w, c, k;
};

class DepthwiseConvAddTest : public ::testing::TestWithParam<Case> {};

TEST_P(DepthwiseConvAddTest, MatchesTheExplicitSum) {
  const Case p = GetParam();
  torch::manual_seed(p.c * 31 + p.k);
  const torch::Tensor v = torch::randn({p.batch, p.h * p.w, p.c});
  const torch::Tensor weight = torch::randn({p.c, 1, p.k, p.k}) * 0.2;
  const torch::Tensor bias = torch::randn({p.c});
  torch::Tensor out = torch::randn({p.batch, p.h * p.w, p.c});
  const torch::Tensor expected = Reference(out, v, p.h, p.w, weight, bias);
  DepthwiseConvAddInPlace(out, v, p.h, p.w, weight, bias);
  EXPECT_LT(MaxError(out, expected), 1e-4);
}

// Channel counts with and without a remainder beyond the 16-channel blocks, grids smaller than
// the kernel (every tap at a border), 1x1 and 3x3 kernels.
INSTANTIATE_TEST_SUITE_P(Shapes, DepthwiseConvAddTest,
                         ::testing::Values(Case{2, 7, 9, 128, 5}, Case{1, 3, 2, 16, 5},
                                           Case{1, 6, 5, 21, 3}, Case{3, 4, 4, 35, 1},
                                           Case{1, 1, 1, 48, 5}));

TEST(DepthwiseConvAdd, AgreesWithAtenConv2dPlusAdd) {
  // The computation it replaces in the fast path: conv2d on the channels-last image, added.
  torch::manual_seed(3);
  const int64_t b = 2, h = 12, w = 16, c = 64;
  const torch::Tensor v = torch::randn({b, h * w, c});
  const torch::Tensor weight = torch::randn({c, 1, 5, 5}) * 0.1;
  const torch::Tensor bias = torch::randn({c});
  torch::Tensor out = torch::randn({b, h * w, c});
  const torch::Tensor image = v.view({b, h, w, c}).permute({0, 3, 1, 2});
  const torch::Tensor dw = torch::conv2d(image, weight, bias, {1, 1}, {2, 2}, {1, 1}, c);
  const torch::Tensor expected = out + dw.permute({0, 2, 3, 1}).reshape({b, h * w, c});
  DepthwiseConvAddInPlace(out, v, h, w, weight, bias);
  EXPECT_LT(MaxError(out, expected), 1e-4);
}

TEST(DepthwiseConvAdd, ReadsBf16SlicesOfAProductInPlace) {
  // v as the bf16 slice of a wider product row: the same result as from its float32 widening.
  torch::manual_seed(4);
  const int64_t b = 2, h = 5, w = 6, c = 32;
  const torch::Tensor product = torch::randn({b, h * w, 3 * c}).to(torch::kBFloat16);
  const torch::Tensor v = product.narrow(-1, c, c);
  ASSERT_FALSE(v.is_contiguous());
  const torch::Tensor weight = torch::randn({c, 1, 5, 5}) * 0.1;
  const torch::Tensor bias = torch::randn({c});
  const torch::Tensor start = torch::randn({b, h * w, c});
  torch::Tensor from_bf16 = start.clone(), from_float = start.clone();
  DepthwiseConvAddInPlace(from_bf16, v, h, w, weight, bias);
  DepthwiseConvAddInPlace(from_float, v.to(torch::kFloat32).contiguous(), h, w, weight, bias);
  EXPECT_LT(MaxError(from_bf16, from_float), 1e-5);
  EXPECT_LT(MaxError(from_bf16, Reference(start, v, h, w, weight, bias)), 1e-4);
}

TEST(DepthwiseConvAdd, RejectsInconsistentInput) {
  const torch::Tensor v = torch::randn({1, 12, 8});
  const torch::Tensor weight = torch::randn({8, 1, 3, 3});
  const torch::Tensor bias = torch::randn({8});
  torch::Tensor out = torch::zeros({1, 12, 8});
  EXPECT_THROW(DepthwiseConvAddInPlace(out, v, 3, 5, weight, bias), std::invalid_argument);
  EXPECT_THROW(DepthwiseConvAddInPlace(out, v.narrow(1, 0, 6), 3, 4, weight, bias),
               std::invalid_argument);
  EXPECT_THROW(DepthwiseConvAddInPlace(out, v, 3, 4, torch::randn({8, 1, 2, 2}), bias),
               std::invalid_argument);
  EXPECT_THROW(DepthwiseConvAddInPlace(out, v, 3, 4, weight, torch::randn({7})),
               std::invalid_argument);
  EXPECT_THROW(DepthwiseConvAddInPlace(out, v.to(torch::kFloat64), 3, 4, weight, bias),
               std::invalid_argument);
  torch::Tensor strided = torch::zeros({1, 8, 12}).transpose(1, 2);
  EXPECT_THROW(DepthwiseConvAddInPlace(strided, v, 3, 4, weight, bias), std::invalid_argument);
  EXPECT_THROW(DepthwiseConvAddInPlace(out, v.transpose(1, 2).contiguous().transpose(1, 2), 3, 4,
                                       weight, bias),
               std::invalid_argument);
  EXPECT_NO_THROW(DepthwiseConvAddInPlace(out, v, 3, 4, weight, bias));
}

}  // namespace
}  // namespace loflat
