#include "kernels/focused_attention_kernel.h"

#include <gtest/gtest.h>

#include <stdexcept>

namespace loflat {
namespace {

namespace F = torch::nn::functional;

// phi_p in float64, as the trainable model writes it: (y / max y)^p rescaled to ||y||.
torch::Tensor ReferenceMap(const torch::Tensor& x, const torch::Tensor& scale, double p,
                           const torch::Tensor& valid) {
  const auto y = (torch::relu(x.to(torch::kFloat64)) + 1e-6) / scale.to(torch::kFloat64);
  const auto yp = (y / std::get<0>(y.max(-1, true))).pow(p);
  auto phi = yp * y.norm(2, -1, true) / yp.norm(2, -1, true);
  if (valid.defined()) phi = phi * valid.unsqueeze(-1).to(torch::kFloat64);
  return phi;
}

struct Case {
  torch::Tensor q, k, v;  // bf16 [B, N, C] slices of one product
  torch::Tensor q_mask, kv_mask;
  int64_t heads, height, width;
  FocusedFeatureMap map;
  LinearAttentionScales scales;
  DepthwiseBranch dw;
};

// The steps one by one in float64 from the same bf16 inputs: attention weights formed explicitly
// (O(L S)), the depth-wise convolution of the masked v by conv2d, their sum.
torch::Tensor Reference(const Case& t, bool branch = true) {
  const int64_t b = t.q.size(0), l = t.q.size(1), s = t.k.size(1), c = t.q.size(2);
  const int64_t dh = c / t.heads;
  const auto heads_of = [&](const torch::Tensor& x, int64_t n) {
    return x.view({b, n, t.heads, dh}).permute({0, 2, 1, 3});
  };
  const auto pq = heads_of(ReferenceMap(t.q, t.map.scale, t.map.p, t.q_mask), l);
  const auto pk = heads_of(ReferenceMap(t.k, t.map.scale, t.map.p, t.kv_mask), s);
  torch::Tensor v = t.v.to(torch::kFloat64);
  if (t.kv_mask.defined()) v = v * t.kv_mask.unsqueeze(-1).to(torch::kFloat64);
  const auto weights = torch::matmul(pq, pk.transpose(-1, -2));  // [B, h, L, S]
  const auto a = t.scales.kv_scale.to(torch::kFloat64).view({b, 1, 1, 1});
  const auto ks = t.scales.k_scale.to(torch::kFloat64).view({b, 1, 1, 1});
  const auto num = torch::matmul(weights * a, heads_of(v, s));
  const auto den = (weights * ks).sum(-1, true) + t.scales.eps;
  torch::Tensor out = (num / den * t.scales.out_scale).permute({0, 2, 1, 3}).reshape({b, l, c});
  if (!branch) return out;
  const auto image = v.view({b, t.height, t.width, c}).permute({0, 3, 1, 2});
  const int64_t pad = t.dw.weight.size(2) / 2;
  const auto conv =
      F::conv2d(image, t.dw.weight.to(torch::kFloat64),
                F::Conv2dFuncOptions().bias(t.dw.bias.to(torch::kFloat64)).padding(pad).groups(c));
  return out + conv.permute({0, 2, 3, 1}).reshape({b, l, c});
}

Case MakeCase(int64_t batch, int64_t height, int64_t width, int64_t c, int64_t k, bool masked,
              int seed) {
  torch::manual_seed(seed);
  Case t;
  const int64_t n = height * width;
  // q, k, v and the MLP half of one product's rows, as the self layers compute them.
  const auto product = torch::randn({batch, n, 5 * c}).to(torch::kBFloat16);
  t.q = product.narrow(2, 0, c);
  t.k = product.narrow(2, c, c);
  t.v = product.narrow(2, 2 * c, c);
  t.heads = c / 32;
  t.height = height;
  t.width = width;
  t.map = {torch::rand({c}) + 0.3, 3.0, 1e-6};
  torch::Tensor count = torch::full({batch}, static_cast<double>(n));
  if (masked) {
    t.q_mask = torch::rand({batch, n}) > 0.25;
    t.kv_mask = torch::rand({batch, n}) > 0.25;
    count = t.kv_mask.sum(1).to(torch::kFloat32);
  }
  t.scales = {1.0 / count, 1.0 / count, 1.0, 1e-6};
  t.dw = {torch::randn({c, 1, k, k}) * 0.2, torch::randn({c}) * 0.1, height, width};
  return t;
}

torch::Tensor Attend(const Case& t, torch::ScalarType out_type = torch::kFloat32) {
  return FusedFocusedAttentionBf16(t.q, t.k, t.v, t.heads, t.map, t.q_mask, t.kv_mask, t.scales,
                                   t.dw, out_type);
}

// Largest difference relative to the reference's largest value.
double RelativeMaxError(const torch::Tensor& out, const torch::Tensor& ref) {
  return (out.to(torch::kFloat64) - ref).abs().max().item<double>() /
         ref.abs().max().item<double>();
}

bool Skip() {
  return !FocusedAttentionBf16Runs(32, 1);
}

// The sums' operands are rounded to bf16 (phi(q), phi(k) and K V; v is bf16 already): up to 2^-9
// relative each, so the bound is a few of those of the largest output (measured here: largest
// errors 0.0007-0.0046, medians 0.00004-0.0003). The interior taps shifted by one position, the
// border tokens' bias left out or the key sums taking one token of each pair gave 0.06-7.7.
constexpr double kBound = 0.01;

TEST(FusedFocusedAttentionBf16Test, EqualsTheFloat64StepsOnAProductsSlices) {
  if (Skip()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  // Grids with interior runs of every length, border tokens and a batch of two; 8 and 2 heads.
  for (const auto& [height, width, c] :
       {std::tuple<int64_t, int64_t, int64_t>{12, 21, 256}, {9, 14, 64}, {4, 3, 64}}) {
    const Case t = MakeCase(2, height, width, c, 5, false, 21);
    const torch::Tensor out = Attend(t);
    ASSERT_EQ(out.sizes(), t.q.sizes());
    EXPECT_EQ(out.scalar_type(), torch::kFloat32);
    const torch::Tensor ref = Reference(t);
    EXPECT_LT(RelativeMaxError(out, ref), kBound) << height << " x " << width << ", C " << c;
    // Most entries far closer than the bound.
    EXPECT_LT((out.to(torch::kFloat64) - ref).abs().median().item<double>(),
              0.1 * kBound * ref.abs().max().item<double>());
  }
}

TEST(FusedFocusedAttentionBf16Test, MasksOtherFilterSizesAndOddTokenCounts) {
  if (Skip()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  // 5 x 7 = 35 tokens: an odd key count leaves a pair with one token.
  for (const int64_t k : {5, 3, 1}) {
    for (const bool masked : {false, true}) {
      const Case t = MakeCase(3, 5, 7, 64, k, masked, 22 + static_cast<int>(k));
      const torch::Tensor out = Attend(t);
      EXPECT_LT(RelativeMaxError(out, Reference(t)), kBound)
          << "k " << k << (masked ? ", masked" : "");
      if (masked) {
        // An invalid query gets the depth-wise branch alone.
        const torch::Tensor invalid = (~t.q_mask).unsqueeze(-1).to(torch::kFloat64);
        const torch::Tensor branch = Reference(t) - Reference(t, false);
        EXPECT_LT(((out.to(torch::kFloat64) - branch) * invalid).abs().max().item<double>(),
                  kBound * branch.abs().max().item<double>());
      }
    }
  }
}

TEST(FusedFocusedAttentionBf16Test, WithoutTheBranchAndInBf16) {
  if (Skip()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  Case t = MakeCase(2, 6, 10, 128, 5, false, 23);
  const torch::Tensor out = Attend(t);
  // bf16 output: the same values rounded once (round to nearest even, as LibTorch's conversion).
  const torch::Tensor narrow = Attend(t, torch::kBFloat16);
  EXPECT_EQ(narrow.scalar_type(), torch::kBFloat16);
  EXPECT_TRUE(torch::equal(narrow, out.to(torch::kBFloat16)));
  // No filter: the attention alone.
  const DepthwiseBranch none;
  const torch::Tensor attention =
      FusedFocusedAttentionBf16(t.q, t.k, t.v, t.heads, t.map, {}, {}, t.scales, none);
  EXPECT_LT(RelativeMaxError(attention, Reference(t, false)), kBound);
  // The branch made a difference of its own size (the test would see it missing).
  EXPECT_GT(RelativeMaxError(attention, Reference(t)), 10 * kBound);
}

TEST(FusedFocusedAttentionBf16Test, RefusesWhatItDoesNotTake) {
  if (Skip()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  const Case t = MakeCase(1, 4, 4, 64, 5, false, 24);
  const auto call = [&](const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                        int64_t heads, const DepthwiseBranch& dw) {
    return FusedFocusedAttentionBf16(q, k, v, heads, t.map, {}, {}, t.scales, dw);
  };
  EXPECT_TRUE(FocusedAttentionBf16Runs(64, 2));
  EXPECT_FALSE(FocusedAttentionBf16Runs(64, 4));  // 16-wide heads
  EXPECT_FALSE(FocusedAttentionBf16Runs(48, 1));
  EXPECT_TRUE(FocusedAttentionBf16Applies(t.q, t.k, t.v, t.heads));
  EXPECT_FALSE(FocusedAttentionBf16Applies(t.q.to(torch::kFloat32), t.k, t.v, t.heads));
  EXPECT_THROW(call(t.q.to(torch::kFloat32), t.k, t.v, t.heads, t.dw), std::invalid_argument);
  EXPECT_THROW(call(t.q, t.k, t.v, 4, t.dw), std::invalid_argument);  // 16-wide heads
  EXPECT_THROW(call(t.q, t.k, t.v.narrow(1, 0, 15), t.heads, t.dw), std::invalid_argument);
  DepthwiseBranch grid = t.dw;
  grid.width = 5;
  EXPECT_THROW(call(t.q, t.k, t.v, t.heads, grid), std::invalid_argument);
  DepthwiseBranch even = t.dw;
  even.weight = torch::randn({64, 1, 4, 4});
  EXPECT_THROW(call(t.q, t.k, t.v, t.heads, even), std::invalid_argument);
  DepthwiseBranch no_bias = t.dw;
  no_bias.bias = torch::Tensor();
  EXPECT_THROW(call(t.q, t.k, t.v, t.heads, no_bias), std::invalid_argument);
  EXPECT_THROW(FusedFocusedAttentionBf16(t.q, t.k, t.v, t.heads, t.map,
                                         torch::ones({1, 15}, torch::kBool), {}, t.scales, t.dw),
               std::invalid_argument);
  EXPECT_THROW(FusedFocusedAttentionBf16(t.q, t.k, t.v, t.heads, t.map, {}, {}, t.scales, t.dw,
                                         torch::kInt32),
               std::invalid_argument);
}

}  // namespace
}  // namespace loflat
