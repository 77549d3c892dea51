#include "kernels/linear_attention_kernel.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <tuple>

#include "kernels/cpu_features.h"
#include "model/attention.h"

namespace loflat {
namespace {

// Independent O(L S) reference in float64: out_l = out_scale * sum_s (q_l . k_s) a v_s /
// (sum_s (q_l . k_s) c + eps), per head, i.e. attention weights formed explicitly.
torch::Tensor Reference(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                        int64_t heads, const LinearAttentionScales& sc) {
  const int64_t b = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2), dh = c / heads;
  const auto q4 = q.to(torch::kFloat64).view({b, l, heads, dh}).permute({0, 2, 1, 3});
  const auto k4 = k.to(torch::kFloat64).view({b, s, heads, dh}).permute({0, 2, 1, 3});
  const auto v4 = v.to(torch::kFloat64).view({b, s, heads, dh}).permute({0, 2, 1, 3});
  const auto a = sc.kv_scale.to(torch::kFloat64).view({b, 1, 1, 1});
  const auto cs = sc.k_scale.to(torch::kFloat64).view({b, 1, 1, 1});
  const auto weights = torch::matmul(q4, k4.transpose(-1, -2));  // [B, h, L, S]
  const auto num = torch::matmul(weights * a, v4);
  const auto den = (weights * cs).sum(-1, true) + sc.eps;
  return (num / den * sc.out_scale).permute({0, 2, 1, 3}).reshape({b, l, c});
}

LinearAttentionScales Scales(int64_t b, double a, double c, double out_scale) {
  LinearAttentionScales sc;
  sc.kv_scale = torch::full({b}, a);
  sc.k_scale = torch::full({b}, c);
  sc.out_scale = out_scale;
  return sc;
}

TEST(FusedLinearAttentionTest, MatchesExplicitAttentionOnWindows) {
  torch::manual_seed(3);
  // Fine-stage shape: many 25-token windows, 8 heads of 8 channels; positive features as after
  // the kernel function.
  const auto q = torch::rand({300, 25, 64}), k = torch::rand({300, 25, 64});
  const auto v = torch::randn({300, 25, 64});
  const auto sc = Scales(300, 1.0 / 25, 1.0 / 25, 1.0);
  const auto out = FusedLinearAttention(q, k, v, 8, sc);
  EXPECT_EQ(out.sizes(), q.sizes());
  EXPECT_LT((out.to(torch::kFloat64) - Reference(q, k, v, 8, sc)).abs().max().item<double>(), 1e-5);
}

TEST(FusedLinearAttentionTest, MatchesWithDifferentLengthsScalesAndOddHeadDim) {
  torch::manual_seed(4);
  const auto q = torch::rand({3, 37, 30}), k = torch::rand({3, 50, 30});
  const auto v = torch::randn({3, 50, 30});
  LinearAttentionScales sc;
  sc.kv_scale = torch::tensor({0.1, 0.02, 1.0}, torch::kFloat32);
  sc.k_scale = torch::tensor({1.0, 0.5, 0.25}, torch::kFloat32);
  sc.out_scale = 50.0;
  for (const int64_t heads : {1, 2, 5}) {
    const auto out = FusedLinearAttention(q, k, v, heads, sc);
    const auto ref = Reference(q, k, v, heads, sc);
    EXPECT_LT((out.to(torch::kFloat64) - ref).abs().max().item<double>(),
              1e-4 * ref.abs().max().item<double>())
        << heads << " heads";
  }
}

TEST(FusedLinearAttentionTest, ZeroedKeysContributeNothing) {
  torch::manual_seed(5);
  const auto q = torch::rand({2, 16, 32});
  auto k = torch::rand({2, 20, 32});
  auto v = torch::randn({2, 20, 32});
  // Masking the last 8 keys (zeroed k and v) equals dropping them.
  k.narrow(1, 12, 8).zero_();
  v.narrow(1, 12, 8).zero_();
  const auto sc = Scales(2, 1.0 / 12, 1.0 / 12, 1.0);
  const auto masked = FusedLinearAttention(q, k, v, 4, sc);
  const auto dropped = FusedLinearAttention(q, k.narrow(1, 0, 12), v.narrow(1, 0, 12), 4, sc);
  EXPECT_LT((masked - dropped).abs().max().item<float>(), 1e-6);
}

TEST(FusedLinearAttentionTest, KeepsTheInputDtype) {
  torch::manual_seed(6);
  const auto q = torch::rand({4, 25, 16}), k = torch::rand({4, 25, 16});
  const auto v = torch::randn({4, 25, 16});
  const auto sc = Scales(4, 0.04, 0.04, 1.0);
  const auto out = FusedLinearAttention(q.to(torch::kBFloat16), k.to(torch::kBFloat16),
                                        v.to(torch::kBFloat16), 2, sc);
  EXPECT_EQ(out.scalar_type(), torch::kBFloat16);
  EXPECT_LT(
      (out.to(torch::kFloat32) - FusedLinearAttention(q, k, v, 2, sc)).abs().max().item<float>(),
      0.05);
}

TEST(FusedLinearAttentionTest, RefusesInconsistentShapes) {
  const auto q = torch::rand({2, 5, 8}), k = torch::rand({2, 6, 8});
  EXPECT_THROW(FusedLinearAttention(q, k, torch::rand({2, 7, 8}), 2, Scales(2, 1, 1, 1)),
               std::invalid_argument);
  EXPECT_THROW(FusedLinearAttention(q, k, k, 3, Scales(2, 1, 1, 1)), std::invalid_argument);
  EXPECT_THROW(FusedLinearAttention(q, k, k, 2, Scales(3, 1, 1, 1)), std::invalid_argument);
  EXPECT_THROW(FusedLinearAttention(q, torch::rand({3, 6, 8}), torch::rand({3, 6, 8}), 2,
                                    Scales(2, 1, 1, 1)),
               std::invalid_argument);
}

TEST(FusedLinearAttentionTest, ReadsStridedSlicesOfAFusedProduct) {
  torch::manual_seed(7);
  // q, k, v as narrow()s of one [B, N, 3C] product: no copies, same result as contiguous ones.
  const auto p = torch::rand({2, 40, 96});
  const auto q = p.narrow(2, 0, 32), k = p.narrow(2, 32, 32), v = p.narrow(2, 64, 32);
  const auto sc = Scales(2, 1.0 / 40, 1.0 / 40, 1.0);
  const auto out = FusedLinearAttention(q, k, v, 4, sc);
  const auto ref = FusedLinearAttention(q.contiguous(), k.contiguous(), v.contiguous(), 4, sc);
  EXPECT_TRUE(out.is_contiguous());
  EXPECT_EQ((out - ref).abs().max().item<float>(), 0.0f);
  EXPECT_LT((out.to(torch::kFloat64) - Reference(q, k, v, 4, sc)).abs().max().item<double>(), 1e-5);
}

// Autograd through the explicit float64 reference gives the gradients to compare with.
TEST(FusedLinearAttentionTest, BackwardMatchesAutogradOfTheReference) {
  // Both kernel variants where the CPU has AVX-512.
  for (const KernelIsa isa : AvailableKernelIsas()) {
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    torch::manual_seed(10);
    // Head sizes 8 (general loops), 16 and 32 (compile-time specialisations), forward and backward.
    for (const auto& [windows, heads] : {std::pair{true, 8}, std::pair{true, 4}, std::pair{true, 2},
                                         std::pair{false, 8}, std::pair{false, 2}}) {
      const int64_t b = windows ? 40 : 2, l = windows ? 25 : 37, s = windows ? 25 : 50;
      const int64_t c = 64;
      const auto q = torch::rand({b, l, c}), k = torch::rand({b, s, c});
      const auto v = torch::randn({b, s, c}), g = torch::randn({b, l, c});
      LinearAttentionScales sc;
      sc.kv_scale = torch::rand({b}) + 0.01;
      sc.k_scale = torch::rand({b}) + 0.01;
      sc.out_scale = windows ? 1.0 : 3.0;
      const auto q64 = q.to(torch::kFloat64).requires_grad_();
      const auto k64 = k.to(torch::kFloat64).requires_grad_();
      const auto v64 = v.to(torch::kFloat64).requires_grad_();
      (Reference(q64, k64, v64, heads, sc) * g.to(torch::kFloat64)).sum().backward();

      const auto qg = q.clone().requires_grad_(), kg = k.clone().requires_grad_();
      const auto vg = v.clone().requires_grad_();
      const auto out = LinearAttentionWithGrad(qg, kg, vg, heads, sc);
      EXPECT_LT(
          (out.to(torch::kFloat64) - Reference(q, k, v, heads, sc)).abs().max().item<double>(),
          1e-4);
      (out * g).sum().backward();
      for (const auto& [name, mine, ref] :
           {std::tuple{"q", qg.grad(), q64.grad()}, std::tuple{"k", kg.grad(), k64.grad()},
            std::tuple{"v", vg.grad(), v64.grad()}}) {
        const double scale = ref.abs().max().item<double>();
        EXPECT_GT(scale, 0.0);
        EXPECT_LT((mine.to(torch::kFloat64) - ref).abs().max().item<double>(), 1e-4 * scale)
            << name << (windows ? " windows, " : " long, ") << heads << " heads";
      }
    }
  }
}

// The trainable model's feature map, op by op: relu, + eps, / scale, then FocusingFunction.
torch::Tensor ReferenceFeatureMap(const torch::Tensor& x, const torch::Tensor& scale, double p,
                                  const torch::Tensor& mask) {
  const auto y = FocusingFunction(
      (torch::relu(x.to(torch::kFloat64)) + FocusedLinearAttentionImpl::kKernelEps) /
          scale.to(torch::kFloat64).view({1, 1, -1}),
      p);
  return mask.defined() ? y * mask.unsqueeze(-1).to(torch::kFloat64) : y;
}

TEST(FusedEluLinearAttentionTest, EqualsTheExplicitAttentionOfEluFeatures) {
  // Both kernel variants where the CPU has AVX-512.
  for (const KernelIsa isa : AvailableKernelIsas()) {
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    torch::manual_seed(14);
    // Float32 inputs, both output types; 16- and 8-wide heads, and an odd width. Many small
    // windows (a task per window) and two long sequences (a task per head).
    for (const auto& [batch, n] : {std::pair<int64_t, int64_t>{120, 25}, {2, 300}}) {
      const auto sc = Scales(batch, 1.0 / n, 1.0, static_cast<double>(n));
      for (const int64_t heads : {4, 8, 5}) {
        const int64_t c = heads == 5 ? 40 : 64;
        const auto q = torch::randn({batch, n, c}), k = torch::randn({batch, n, c});
        const auto v = torch::randn({batch, n, c});
        const auto ref = Reference(torch::elu(q) + 1, torch::elu(k) + 1, v, heads, sc);
        const auto out = FusedEluLinearAttention(q, k, v, heads, sc, torch::kFloat32);
        EXPECT_EQ(out.scalar_type(), torch::kFloat32);
        EXPECT_LT((out.to(torch::kFloat64) - ref).abs().max().item<double>(),
                  1e-5 * ref.abs().max().item<double>())
            << heads << " heads, " << n << " tokens";
        const auto out16 = FusedEluLinearAttention(q, k, v, heads, sc, torch::kBFloat16);
        EXPECT_EQ(out16.scalar_type(), torch::kBFloat16);
        EXPECT_TRUE(torch::equal(out16, out.to(torch::kBFloat16))) << heads;
      }
    }
  }
}

TEST(FusedEluLinearAttentionTest, ReadsBf16SlicesOfOneProductAndRefusesBadInput) {
  torch::manual_seed(15);
  // q, k and v as slices of one fused bf16 product, as the fine stage's self layers pass them.
  const auto product = torch::randn({50, 25, 3 * 64}).to(torch::kBFloat16);
  const auto q = product.narrow(2, 0, 64), k = product.narrow(2, 64, 64),
             v = product.narrow(2, 128, 64);
  const auto sc = Scales(50, 1.0 / 25, 1.0, 25.0);
  const auto out = FusedEluLinearAttention(q, k, v, 4, sc, torch::kFloat32);
  const auto qf = q.to(torch::kFloat32), kf = k.to(torch::kFloat32), vf = v.to(torch::kFloat32);
  EXPECT_LT((out.to(torch::kFloat64) - Reference(torch::elu(qf) + 1, torch::elu(kf) + 1, vf, 4, sc))
                .abs()
                .max()
                .item<double>(),
            1e-5);
  // The same as the unfused steps on float32 copies.
  const auto unfused =
      FusedLinearAttention(FusedEluFeatureMap(qf), FusedEluFeatureMap(kf), vf, 4, sc);
  EXPECT_LT((out - unfused).abs().max().item<float>(), 1e-5);
  EXPECT_THROW(FusedEluLinearAttention(q, k, v, 3, sc, torch::kFloat32), std::invalid_argument);
  EXPECT_THROW(FusedEluLinearAttention(q, k, v, 4, sc, torch::kFloat64), std::invalid_argument);
  EXPECT_THROW(FusedEluLinearAttention(q, k.narrow(1, 0, 20), v, 4, sc, torch::kFloat32),
               std::invalid_argument);
}

// One window on the calling thread from strided float32 rows (a fused product's q, k, v slices)
// into strided bf16 rows: FusedEluLinearAttention's window, narrowed.
TEST(EluWindowAttentionTest, EqualsTheTensorKernelOnOneWindow) {
  torch::manual_seed(29);
  const int64_t c = 32, heads = 2, l = 25, s = 25;
  const torch::Tensor p = torch::randn({1, l, 3 * c});  // q, k, v side by side
  const torch::Tensor q = p.narrow(2, 0, c), k = p.narrow(2, c, c), v = p.narrow(2, 2 * c, c);
  const LinearAttentionScales sc{torch::full({1}, 1.0 / s), torch::ones({1}),
                                 static_cast<double>(s), 1e-6};
  const torch::Tensor expected = FusedEluLinearAttention(q, k, v, heads, sc, torch::kBFloat16);
  torch::Tensor out = torch::zeros({l, 2 * c}, torch::kBFloat16);  // rows at stride 2C
  std::vector<float> scratch(EluWindowScratchFloats(l, s, c, heads));
  const float* base = p.data_ptr<float>();
  const EluWindowRows rows{base,
                           3 * c,
                           base + c,
                           3 * c,
                           base + 2 * c,
                           3 * c,
                           l,
                           s,
                           c,
                           1e-6,
                           static_cast<uint16_t*>(out.data_ptr()),
                           2 * c};
  EluWindowAttention(rows, heads, scratch.data());
  EXPECT_TRUE(torch::equal(out.narrow(1, 0, c), expected[0]));
  EXPECT_TRUE(torch::equal(out.narrow(1, c, c), torch::zeros({l, c}, torch::kBFloat16)));
}

TEST(FusedEluFeatureMapTest, EqualsEluPlusOneInFloatAndBf16) {
  torch::manual_seed(13);
  // Wide range: the exponential's domain far below zero, and values either side of it.
  const auto x = torch::randn({3, 25, 64}) * 6;
  const auto mask = torch::rand({3, 25}) > 0.3;
  for (const bool masked : {false, true}) {
    const torch::Tensor m = masked ? mask : torch::Tensor();
    const auto out = FusedEluFeatureMap(x, m);
    torch::Tensor ref = torch::where(x.to(torch::kFloat64) > 0, x.to(torch::kFloat64) + 1,
                                     x.to(torch::kFloat64).exp());
    if (masked) ref = ref * mask.unsqueeze(-1).to(torch::kFloat64);
    EXPECT_LT(((out.to(torch::kFloat64) - ref).abs() / (ref.abs() + 1e-30)).max().item<double>(),
              1e-6)
        << (masked ? "masked" : "");
  }
  // bf16 slices and ragged channel counts.
  const auto product = (torch::randn({2, 9, 3 * 19}) * 3).to(torch::kBFloat16);
  const auto slice = product.narrow(2, 19, 19);
  EXPECT_TRUE(
      torch::equal(FusedEluFeatureMap(slice), FusedEluFeatureMap(slice.to(torch::kFloat32))));
  EXPECT_LT((FusedEluFeatureMap(slice) - (torch::elu(slice.to(torch::kFloat32)) + 1))
                .abs()
                .max()
                .item<float>(),
            1e-6);
  EXPECT_THROW(FusedEluFeatureMap(torch::zeros({4, 8})), std::invalid_argument);
  EXPECT_THROW(FusedEluFeatureMap(x, torch::ones({3, 24}, torch::kBool)), std::invalid_argument);
}

// The fused focused attention against the float64 reference of its parts: the trainable
// model's feature map, explicit attention weights over the valid keys. Lengths that are not a
// multiple of the kernel's token blocks, l != s, masks, 32- and 16-wide heads, and bf16 slices of
// one fused product read as their float values.
TEST(FusedFocusedLinearAttentionTest, EqualsExplicitAttentionOfTheFocusedFeatures) {
  // Both kernel variants where the CPU has AVX-512.
  for (const KernelIsa isa : AvailableKernelIsas()) {
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    torch::manual_seed(14);
    for (const int64_t heads : {4, 8}) {
      const int64_t c = 128, l = 61, s = 45;
      const auto q = torch::randn({3, l, c}), k = torch::randn({3, s, c});
      const auto v = torch::randn({3, s, c});
      const auto scale = torch::rand({c}) + 0.3;
      const auto q_mask = torch::rand({3, l}) > 0.3, kv_mask = torch::rand({3, s}) > 0.3;
      for (const bool masked : {false, true}) {
        const torch::Tensor qm = masked ? q_mask : torch::Tensor();
        const torch::Tensor km = masked ? kv_mask : torch::Tensor();
        const torch::Tensor count =
            masked ? kv_mask.sum(1).to(torch::kFloat32) : torch::full({3}, static_cast<double>(s));
        const LinearAttentionScales sc{1.0 / count, 1.0 / count, 1.0, 1e-6};
        const torch::Tensor vm = masked ? v * kv_mask.unsqueeze(-1) : v;
        const auto out = FusedFocusedLinearAttention(
            q, k, vm, heads, {scale, 3.0, FocusedLinearAttentionImpl::kKernelEps}, qm, km, sc);
        ASSERT_EQ(out.sizes(), q.sizes());
        EXPECT_EQ(out.scalar_type(), torch::kFloat32);
        const auto ref = Reference(ReferenceFeatureMap(q, scale, 3.0, qm),
                                   ReferenceFeatureMap(k, scale, 3.0, km), vm, heads, sc);
        EXPECT_LT((out.to(torch::kFloat64) - ref).abs().max().item<double>(),
                  1e-5 * ref.abs().max().item<double>())
            << heads << " heads" << (masked ? ", masked" : "");
        if (masked) {
          EXPECT_EQ((out * (~q_mask).unsqueeze(-1)).abs().max().item<float>(), 0.0f);
        }
      }
    }
    // bf16 slices of one product (q, k, v and the MLP half, as the self layers' product).
    const auto product = torch::randn({2, 50, 5 * 64}).to(torch::kBFloat16);
    const auto q = product.narrow(2, 0, 64), k = product.narrow(2, 64, 64);
    const auto v = product.narrow(2, 128, 64).to(torch::kFloat32);
    const auto scale = torch::rand({64}) + 0.3;
    const LinearAttentionScales sc{torch::full({2}, 0.02), torch::full({2}, 0.02), 1.0, 1e-6};
    const FocusedFeatureMap map{scale, 3.0, 1e-6};
    const auto out = FusedFocusedLinearAttention(q, k, v, 2, map, {}, {}, sc);
    const auto widened = FusedFocusedLinearAttention(q.to(torch::kFloat32), k.to(torch::kFloat32),
                                                     v, 2, map, {}, {}, sc);
    EXPECT_LT((out - widened).abs().max().item<float>(), 1e-6 * widened.abs().max().item<float>());
  }
}

// Other focusing factors, and channel counts off the feature map's 16 partial sums (its tail
// loops) with odd head sizes (the general attention loops).
TEST(FusedFocusedLinearAttentionTest, OtherPowersAndChannelCounts) {
  torch::manual_seed(15);
  for (const auto& [c, heads] : {std::pair<int64_t, int64_t>{64, 2}, {40, 5}, {7, 1}}) {
    for (const double p : {2.0, 2.5, 1.0, 3.0}) {
      const auto q = torch::randn({2, 23, c}), k = torch::randn({2, 18, c});
      const auto v = torch::randn({2, 18, c});
      const auto scale = torch::rand({c}) + 0.3;
      const LinearAttentionScales sc{torch::full({2}, 1.0 / 18), torch::full({2}, 1.0 / 18), 1.0,
                                     1e-6};
      const auto out = FusedFocusedLinearAttention(
          q, k, v, heads, {scale, p, FocusedLinearAttentionImpl::kKernelEps}, {}, {}, sc);
      const auto ref = Reference(ReferenceFeatureMap(q, scale, p, {}),
                                 ReferenceFeatureMap(k, scale, p, {}), v, heads, sc);
      EXPECT_LT((out.to(torch::kFloat64) - ref).abs().max().item<double>(),
                1e-5 * ref.abs().max().item<double>())
          << c << " channels, p " << p;
    }
  }
}

// Features whose ||y^p||^2 leaves float32's range (huge activations, or a large scale on
// inactive channels) take the kernel's rescaled form and still equal the reference.
TEST(FusedFocusedLinearAttentionTest, FeaturesBeyondFloatRangeOfTheirPowers) {
  torch::manual_seed(16);
  const int64_t c = 64;
  const auto v = torch::randn({1, 20, c});
  const LinearAttentionScales sc{torch::full({1}, 0.05), torch::full({1}, 0.05), 1.0, 1e-6};
  struct Case {
    const char* name;
    torch::Tensor q, k, scale;
  };
  const auto x = torch::randn({1, 20, c});
  for (const Case& t :
       {Case{"huge", x * 1e7, torch::randn({1, 20, c}) * 1e7, torch::rand({c}) + 0.3},
        Case{"tiny", -x.abs(), -torch::randn({1, 20, c}).abs(), torch::full({c}, 20.0)}}) {
    const auto out = FusedFocusedLinearAttention(
        t.q, t.k, v, 2, {t.scale, 3.0, FocusedLinearAttentionImpl::kKernelEps}, {}, {}, sc);
    const auto ref = Reference(ReferenceFeatureMap(t.q, t.scale, 3.0, {}),
                               ReferenceFeatureMap(t.k, t.scale, 3.0, {}), v, 2, sc);
    EXPECT_TRUE(torch::isfinite(out).all().item<bool>()) << t.name;
    EXPECT_LT((out.to(torch::kFloat64) - ref).abs().max().item<double>(),
              1e-5 * ref.abs().max().item<double>())
        << t.name;
  }
}

TEST(FusedFocusedLinearAttentionTest, RefusesBadArguments) {
  const auto x = torch::rand({2, 10, 32});
  const LinearAttentionScales sc{torch::ones({2}), torch::ones({2}), 1.0, 1e-6};
  const FocusedFeatureMap map{torch::ones({32}), 3.0, 1e-6};
  EXPECT_THROW(FusedFocusedLinearAttention(x, x, x, 4, {torch::ones({31}), 3.0, 1e-6}, {}, {}, sc),
               std::invalid_argument);
  EXPECT_THROW(FusedFocusedLinearAttention(x, x, x, 4, {torch::ones({32}), 0.5, 1e-6}, {}, {}, sc),
               std::invalid_argument);
  EXPECT_THROW(
      FusedFocusedLinearAttention(x, x, x, 4, map, torch::ones({2, 9}, torch::kBool), {}, sc),
      std::invalid_argument);
  EXPECT_THROW(
      FusedFocusedLinearAttention(x, x, x, 4, map, {}, torch::ones({10}, torch::kBool), sc),
      std::invalid_argument);
  EXPECT_THROW(FusedFocusedLinearAttention(x, x, x, 3, map, {}, {}, sc), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
