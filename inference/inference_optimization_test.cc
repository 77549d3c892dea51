// The inference fast path against the reference model: folded BatchNorm, fused transformer,
// streamed matching and the whole pipeline in float32; bf16 agreement measured (never timed).
#include "inference/inference_optimization.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>

#include "inference/image_preprocess.h"
#include "inference/pair_matcher.h"
#include "model/io/model_loading.h"
#include "synthetic/homography_pair.h"
#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

namespace nn = torch::nn;

// Eval-mode BatchNorm with non-trivial statistics and affine terms, so that folding is tested.
void RandomiseBatchNorms(nn::Module& module, uint64_t seed) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(seed);
  for (auto& m : module.modules()) {
    if (auto* bn = m->as<nn::BatchNorm2d>()) {
      bn->running_mean.copy_(torch::randn_like(bn->running_mean) * 0.2);
      bn->running_var.copy_(torch::rand_like(bn->running_var) * 1.5 + 0.25);
      bn->weight.copy_(torch::rand_like(bn->weight) + 0.5);
      bn->bias.copy_(torch::randn_like(bn->bias) * 0.1);
    }
  }
}

// Focused attention's scale and DWConv away from their initial values.
void RandomiseFocusedAttention(nn::Module& module, uint64_t seed) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(seed);
  for (auto& p : module.named_parameters()) {
    if (p.key().find("attention.scale") != std::string::npos) {
      p.value().copy_(torch::randn_like(p.value()) * 0.5);
    }
  }
}

double MaxRelError(const torch::Tensor& actual, const torch::Tensor& expected) {
  return ((actual - expected).abs().max() / expected.abs().max()).item<double>();
}

HomographyPair SyntheticPair(cv::Size size, uint32_t seed) {
  std::mt19937 rng(seed);
  HomographySampling mild;
  mild.min_scale = 0.8;
  mild.max_scale = 1.25;
  mild.max_rotation_deg = 20;
  mild.max_tilt = 0.2;
  mild.max_translation = 0.1;
  return MakeHomographyPair(ProceduralTexture({size.width * 3 / 2, size.height * 3 / 2}, seed),
                            size, mild, rng);
}

TEST(FoldConvBatchNorm, EqualsConvolutionThenBatchNorm) {
  torch::manual_seed(5);
  nn::Conv2d conv(nn::Conv2dOptions(6, 10, 3).stride(2).padding(1).bias(false));
  nn::BatchNorm2d bn(10);
  RandomiseBatchNorms(*bn, 6);
  bn->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::randn({2, 6, 17, 14});
  const torch::Tensor expected = bn(conv(x));
  for (const bool channels_last : {false, true}) {
    const FoldedConv folded = FoldConvBatchNorm(*conv, bn.get(), torch::kFloat32, channels_last);
    const torch::Tensor input = channels_last ? x.contiguous(torch::MemoryFormat::ChannelsLast) : x;
    EXPECT_LT(MaxRelError(folded(input), expected), 1e-5) << channels_last;
  }
}

class FastPathPreset : public ::testing::TestWithParam<std::string> {};

TEST_P(FastPathPreset, FusedBackboneEqualsTheTrainableBackbone) {
  torch::manual_seed(1);
  LoflatModel model(ModelConfig::Preset(GetParam()));
  RandomiseBatchNorms(*model, 2);
  model->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor image = torch::rand({1, 1, 96, 128});
  const BackboneFeatures expected = model->ExtractFeatures(image);
  for (const bool channels_last : {false, true}) {
    InferenceOptions options;
    options.precision = Precision::kFloat32;
    options.channels_last = channels_last;
    const InferenceModel fast(*model, options);
    const BackboneFeatures actual = fast.ExtractFeatures(image);
    EXPECT_LT(MaxRelError(actual.coarse, expected.coarse), 1e-4);
    EXPECT_LT(MaxRelError(actual.fine, expected.fine), 1e-4);
  }
}

TEST_P(FastPathPreset, FastTransformerEqualsTheReference) {
  torch::manual_seed(3);
  LoflatModel model(ModelConfig::Preset(GetParam()));
  RandomiseFocusedAttention(*model, 4);
  model->eval();
  torch::NoGradGuard no_grad;
  InferenceOptions options;
  options.precision = Precision::kFloat32;
  const InferenceModel fast(*model, options);
  const int64_t c = model->config().coarse_dim();
  const torch::Tensor c0 = torch::randn({1, c, 6, 8}), c1 = torch::randn({1, c, 6, 8});
  // Unmasked (self layers batched), masked, and grids of different sizes.
  torch::Tensor m0 = torch::ones({1, 6, 8}, torch::kBool), m1 = m0.clone();
  m0.slice(1, 4).fill_(false);
  m1.slice(2, 5).fill_(false);
  const torch::Tensor c1_small = torch::randn({1, c, 5, 7});
  struct Case {
    torch::Tensor a, b, ma, mb;
  };
  for (const Case& k : {Case{c0, c1, {}, {}}, Case{c0, c1, m0, m1}, Case{c0, c1_small, {}, {}}}) {
    const CoarseTokens expected = model->TransformCoarse(k.a, k.b, k.ma, k.mb);
    const CoarseTokens actual = fast.TransformCoarse(k.a, k.b, k.ma, k.mb);
    EXPECT_LT(MaxRelError(actual.f0, expected.f0), 1e-4);
    EXPECT_LT(MaxRelError(actual.f1, expected.f1), 1e-4);
  }
  // SfM's split: each image's leading self layers computed alone, the rest per pair.
  const CoarseTokens expected = model->TransformCoarse(c0, c1, {}, {});
  const GridSize grid{6, 8};
  const torch::Tensor t0 = fast.ImageTokens(c0), t1 = fast.ImageTokens(c1);
  EXPECT_EQ(t0.sizes(), (std::vector<int64_t>{1, 48, c}));
  const CoarseTokens split = fast.TransformImageTokens(t0, t1, {}, {}, grid, grid);
  EXPECT_LT(MaxRelError(split.f0, expected.f0), 1e-4);
  EXPECT_LT(MaxRelError(split.f1, expected.f1), 1e-4);
  // The per-image part is a part: its tokens are not yet the pair's.
  EXPECT_GT(MaxRelError(t0, expected.f0), 1e-2);
  EXPECT_THROW(fast.TransformImageTokens(t0, t1, {}, {}, {5, 8}, grid), std::invalid_argument);
}

// The bf16 transformer with its focused attention as one kernel (FusedFocusedAttentionBf16) and
// step by step: both against the float32 reference, the fused one no further from it.
TEST_P(FastPathPreset, FusedBf16AttentionKeepsTheTransformersAccuracy) {
  if (!CpuHasAvx512Bf16()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  torch::manual_seed(5);
  LoflatModel model(ModelConfig::Preset(GetParam()));
  RandomiseFocusedAttention(*model, 4);
  model->eval();
  torch::NoGradGuard no_grad;
  const auto fast = [&](bool fused) {
    InferenceOptions options;
    options.precision = Precision::kBFloat16;
    options.fused_bf16_attention = fused;
    return InferenceModel(*model, options);
  };
  const InferenceModel fused = fast(true), steps = fast(false);
  const int64_t c = model->config().coarse_dim();
  const torch::Tensor c0 = torch::randn({1, c, 10, 12}), c1 = torch::randn({1, c, 10, 12});
  torch::Tensor m0 = torch::ones({1, 10, 12}, torch::kBool), m1 = m0.clone();
  m0.slice(1, 7).fill_(false);
  m1.slice(2, 9).fill_(false);
  for (const bool masked : {false, true}) {
    const torch::Tensor ma = masked ? m0 : torch::Tensor(), mb = masked ? m1 : torch::Tensor();
    const CoarseTokens expected = model->TransformCoarse(c0, c1, ma, mb);
    const CoarseTokens a = fused.TransformCoarse(c0, c1, ma, mb);
    const CoarseTokens b = steps.TransformCoarse(c0, c1, ma, mb);
    for (const auto& [x, y, e] : {std::tuple{a.f0, b.f0, expected.f0}, {a.f1, b.f1, expected.f1}}) {
      const double fused_error = MaxRelError(x, e), steps_error = MaxRelError(y, e);
      EXPECT_LT(fused_error, 1.5 * steps_error + 1e-3) << (masked ? "masked" : "unmasked");
      EXPECT_LT(fused_error, 0.1);
    }
  }
}

TEST_P(FastPathPreset, WholePipelineGivesTheReferenceMatches) {
  torch::manual_seed(7);
  LoflatModel model(ModelConfig::Preset(GetParam()));
  model->mutable_config().matching.threshold = 0.0;  // random weights: every mutual NN
  model->eval();
  torch::NoGradGuard no_grad;
  InferenceOptions options;
  options.precision = Precision::kFloat32;
  options.matching.block_elements = 1 << 12;  // several slabs
  options.matching.min_slab_rows = 1;
  const InferenceModel fast(*model, options);
  const HomographyPair pair = SyntheticPair({256, 192}, 9);
  const torch::Tensor i0 = PrepareImage(pair.image0, 0).image;
  const torch::Tensor i1 = PrepareImage(pair.image1, 0).image;
  const BackboneFeatures r0 = model->ExtractFeatures(i0), r1 = model->ExtractFeatures(i1);
  const MatchOutput expected = model->MatchFeatures(r0, r1, {}, {});
  const MatchOutput actual =
      fast.MatchFeatures(fast.ExtractFeatures(i0), fast.ExtractFeatures(i1), {}, {});
  ASSERT_GT(expected.coarse.size(), 10);
  // Float32 rounding may flip a near-tie; the match sets must agree almost everywhere.
  std::map<int64_t, int64_t> ref;
  for (int64_t k = 0; k < expected.coarse.size(); ++k) {
    ref[expected.coarse.i_ids[k].item<int64_t>()] = expected.coarse.j_ids[k].item<int64_t>();
  }
  int64_t same = 0;
  for (int64_t k = 0; k < actual.coarse.size(); ++k) {
    const auto it = ref.find(actual.coarse.i_ids[k].item<int64_t>());
    if (it == ref.end() || it->second != actual.coarse.j_ids[k].item<int64_t>()) continue;
    ++same;
    const int64_t e = std::distance(ref.begin(), it);
    EXPECT_LT((actual.mkpts1_f[k] - expected.mkpts1_f[e]).abs().max().item<float>(), 1e-3);
  }
  EXPECT_GE(same, expected.coarse.size() * 99 / 100);
  EXPECT_LE(actual.coarse.size(), expected.coarse.size() + expected.coarse.size() / 100);
}

INSTANTIATE_TEST_SUITE_P(Presets, FastPathPreset,
                         ::testing::Values("loflat", "loflat-s", "loftr", "loftr-s"));

TEST(GatherWindowsUnpadded, EqualsGatherWindows) {
  torch::manual_seed(13);
  const torch::Tensor feat = torch::randn({2, 5, 24, 32});
  const GridSize grid{6, 8};
  const torch::Tensor ids = torch::randint(grid.tokens(), {40}, torch::kLong);
  const torch::Tensor b = torch::randint(2, {40}, torch::kLong);
  const torch::Tensor expected = GatherWindows(feat, b, ids, grid, 5, 4);
  EXPECT_TRUE(torch::equal(GatherWindowsUnpadded(feat, b, ids, grid, 5, 4), expected));
  EXPECT_TRUE(torch::equal(
      GatherWindowsUnpadded(feat.contiguous(torch::MemoryFormat::ChannelsLast), b, ids, grid, 5, 4),
      expected));
  // Row copies by bytes: bf16 maps too.
  EXPECT_TRUE(torch::equal(GatherWindowsUnpadded(feat.to(torch::kBFloat16), b, ids, grid, 5, 4),
                           expected.to(torch::kBFloat16)));
}

TEST(Precision, ResolvesAndParses) {
  EXPECT_EQ(ParsePrecision("fp32"), Precision::kFloat32);
  EXPECT_EQ(ParsePrecision("bf16"), Precision::kBFloat16);
  EXPECT_THROW(ParsePrecision("fp16"), std::invalid_argument);
  EXPECT_EQ(ResolvePrecision(Precision::kFloat32), Precision::kFloat32);
  if (!CpuHasAvx512Bf16()) {
    EXPECT_THROW(ResolvePrecision(Precision::kBFloat16), std::invalid_argument);
  }
}

// bf16 (the default mixed precision) against float32 on a synthetic homographic pair: the share
// of the float32 coarse matches that bf16 finds identically and the median difference of their
// refined image-1 positions (measured, not timed).
struct Bf16Agreement {
  double identical = 0.0;
  double median_px = 0.0;
};

Bf16Agreement MeasureBf16Agreement(LoflatModelImpl& model, cv::Size size, uint32_t seed) {
  torch::NoGradGuard no_grad;
  const HomographyPair pair = SyntheticPair(size, seed);
  const torch::Tensor i0 = PrepareImage(pair.image0, 0).image;
  const torch::Tensor i1 = PrepareImage(pair.image1, 0).image;
  const auto run = [&](Precision p) {
    InferenceOptions options;
    options.precision = p;
    const InferenceModel fast(model, options);
    return fast.MatchFeatures(fast.ExtractFeatures(i0), fast.ExtractFeatures(i1), {}, {});
  };
  const MatchOutput f32 = run(Precision::kFloat32), bf16 = run(Precision::kBFloat16);
  EXPECT_GT(f32.coarse.size(), 20);
  std::map<int64_t, int64_t> ref;
  for (int64_t k = 0; k < f32.coarse.size(); ++k) {
    ref[f32.coarse.i_ids[k].item<int64_t>()] = k;
  }
  int64_t same = 0;
  std::vector<float> diffs;
  for (int64_t k = 0; k < bf16.coarse.size(); ++k) {
    const auto it = ref.find(bf16.coarse.i_ids[k].item<int64_t>());
    if (it == ref.end() ||
        f32.coarse.j_ids[it->second].item<int64_t>() != bf16.coarse.j_ids[k].item<int64_t>()) {
      continue;
    }
    ++same;
    diffs.push_back((bf16.mkpts1_f[k] - f32.mkpts1_f[it->second]).norm().item<float>());
  }
  Bf16Agreement result;
  result.identical = static_cast<double>(same) / std::max<int64_t>(1, f32.coarse.size());
  if (!diffs.empty()) {
    std::nth_element(diffs.begin(), diffs.begin() + diffs.size() / 2, diffs.end());
    result.median_px = diffs[diffs.size() / 2];
  }
  std::cout << "bf16 vs fp32: " << same << " of " << f32.coarse.size()
            << " coarse matches identical (" << 100 * result.identical << "%), bf16 found "
            << bf16.coarse.size() << "; median sub-pixel difference " << result.median_px
            << " px\n";
  return result;
}

// The criterion (at least 95% identical coarse matches, median sub-pixel difference
// under 0.1 px) with the shipped weights at their matching threshold.
TEST(Bf16Agreement, ShippedWeightsKeepTheMatches) {
  if (!CpuHasAvx512Bf16()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  if (DefaultWeightsPath().empty()) GTEST_SKIP() << "no shipped weights";
  LoadedModel loaded = LoadModel("", "");
  const Bf16Agreement a = MeasureBf16Agreement(*loaded.model, {640, 480}, 21);
  RecordProperty("identical_coarse_fraction", std::to_string(a.identical));
  RecordProperty("median_subpixel_difference_px", std::to_string(a.median_px));
  EXPECT_GE(a.identical, 0.95);
  EXPECT_LT(a.median_px, 0.1);
}

// The loflat preset (no trained weights) with random weights and threshold 0: every mutual
// nearest neighbour, most of them near ties, so this measures the worst case. Over pair seeds
// 1-6 and 21 it gave 93.0-97.3% identical and medians 0.092-0.120 px, before and after the
// kernels that keep products in bf16 (the same spread); the bounds catch a broken bf16 step,
// not noise.
TEST(Bf16Agreement, RandomWeightsWorstCase) {
  if (!CpuHasAvx512Bf16()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  torch::manual_seed(0);
  LoflatModel model(ModelConfig::Preset("loflat"));
  model->mutable_config().matching.threshold = 0.0;  // random weights: every mutual NN
  model->eval();
  const Bf16Agreement a = MeasureBf16Agreement(*model, {320, 240}, 21);
  EXPECT_GE(a.identical, 0.90);
  EXPECT_LT(a.median_px, 0.15);
}

}  // namespace
}  // namespace loflat
