// The fused bf16 fine stage against the trainable model's fine stage evaluated in float64, and
// against the step-by-step bf16 path; bad inputs.
#include "kernels/fine_stage_kernel.h"

#include <gtest/gtest.h>

#include "inference/inference_optimization.h"
#include "kernels/cpu_features.h"
#include "kernels/matrix_product.h"

namespace loflat {
namespace {

struct FineCase {
  torch::Tensor fine0, fine1;  // [2, Cf, 24, 32]
  CoarseTokens tokens;         // 6 x 8 grids
  CoarseMatches matches;
};

// Random maps and tokens; matches in both batch elements, the first ones at the grid's corners
// so that their windows reach past the map.
FineCase MakeCase(const ModelConfig& config, int64_t count, uint64_t seed) {
  torch::manual_seed(seed);
  FineCase c;
  c.fine0 = torch::randn({2, config.fine_dim(), 24, 32});
  c.fine1 = torch::randn({2, config.fine_dim(), 24, 32});
  c.tokens.grid0 = c.tokens.grid1 = {6, 8};
  c.tokens.f0 = torch::randn({2, 48, config.coarse_dim()});
  c.tokens.f1 = torch::randn({2, 48, config.coarse_dim()});
  c.matches.b_ids = torch::randint(2, {count}, torch::kLong);
  c.matches.i_ids = torch::randint(48, {count}, torch::kLong);
  c.matches.j_ids = torch::randint(48, {count}, torch::kLong);
  const int64_t corners[] = {0, 7, 40, 47};
  for (int64_t k = 0; k < std::min<int64_t>(count, 4); ++k) {
    c.matches.i_ids[k] = corners[k];
    c.matches.j_ids[k] = corners[3 - k];
  }
  c.matches.mconf = torch::ones({count});
  return c;
}

CoarseTokens InDouble(const CoarseTokens& t) {
  CoarseTokens d = t;
  d.f0 = t.f0.to(torch::kFloat64);
  d.f1 = t.f1.to(torch::kFloat64);
  return d;
}

torch::Tensor FastExpectation(const InferenceModel& fast, const FineCase& c) {
  MatchOutput out;
  fast.RefineFine(c.fine0, c.fine1, c.tokens, c.matches, out);
  return out.expec_f;
}

double MaxAbs(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.to(torch::kFloat64) - b.to(torch::kFloat64)).abs().max().item<double>();
}

class FusedFineStagePreset : public ::testing::TestWithParam<const char*> {};

// 37 matches: four blocks of 8 and a tail of 5. The float64 evaluation of the trainable model is
// independent of both fast paths. Measured here (of expectations in [-1, 1]): median differences
// from it 0.0016 / 0.0011 fused (loflat / loflat-s), 0.0021 / 0.0011 step by step, largest 0.022 /
// 0.031 and 0.023 / 0.047; with the windows one tap off the medians were 0.44 / 0.47, with half
// the context 0.14 / 0.16.
TEST_P(FusedFineStagePreset, EqualsTheFloat64ReferenceWithinBf16Rounding) {
  if (!CpuHasAvx512Bf16()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  torch::manual_seed(3);
  LoflatModel model(ModelConfig::Preset(GetParam()));
  model->eval();
  torch::NoGradGuard no_grad;
  InferenceOptions options;
  options.precision = Precision::kBFloat16;
  const InferenceModel fused(*model, options);
  options.fused_fine_stage = false;
  const InferenceModel steps(*model, options);
  const FineCase c = MakeCase(model->config(), 37, 11);
  const torch::Tensor e_fused = FastExpectation(fused, c);
  const torch::Tensor e_steps = FastExpectation(steps, c);

  model->to(torch::kFloat64);
  MatchOutput ref;
  model->RefineFine(c.fine0.to(torch::kFloat64), c.fine1.to(torch::kFloat64), InDouble(c.tokens),
                    c.matches, ref);
  ASSERT_EQ(e_fused.sizes(), ref.expec_f.sizes());
  const double fused_error = MaxAbs(e_fused, ref.expec_f);
  const double steps_error = MaxAbs(e_steps, ref.expec_f);
  // Median and largest difference (a few near-flat heatmaps amplify rounding).
  const auto median = [&](const torch::Tensor& e) {
    return (e.to(torch::kFloat64) - ref.expec_f).abs().median().item<double>();
  };
  const double fused_median = median(e_fused), steps_median = median(e_steps);
  RecordProperty("fused_median_error", std::to_string(fused_median));
  RecordProperty("step_by_step_median_error", std::to_string(steps_median));
  EXPECT_LT(fused_median, 0.005);
  EXPECT_LT(steps_median, 0.005);
  EXPECT_LT(fused_error, 0.1);
  EXPECT_LT(steps_error, 0.1);
  // Float32 products' results: about as close as the path that rounds them.
  EXPECT_LT(fused_median, steps_median * 1.25 + 2e-4);
  // Channels-last maps (the backbone's layout) give the same bits.
  FineCase cl = c;
  cl.fine0 = c.fine0.contiguous(torch::MemoryFormat::ChannelsLast);
  cl.fine1 = c.fine1.contiguous(torch::MemoryFormat::ChannelsLast);
  EXPECT_TRUE(torch::equal(FastExpectation(fused, cl), e_fused));
}

INSTANTIATE_TEST_SUITE_P(Presets, FusedFineStagePreset, ::testing::Values("loflat", "loflat-s"));

TEST(FusedFineStage, BlockBoundariesDoNotChangeAMatch) {
  if (!CpuHasAvx512Bf16()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  torch::manual_seed(5);
  LoflatModel model(ModelConfig::Preset("loflat-s"));
  model->eval();
  torch::NoGradGuard no_grad;
  InferenceOptions options;
  options.precision = Precision::kBFloat16;
  const InferenceModel fused(*model, options);
  const FineCase all = MakeCase(model->config(), 19, 17);
  const torch::Tensor expected = FastExpectation(fused, all);
  // Each match alone (one block of one) gives its row of the 19-match run.
  for (int64_t k : {0, 3, 8, 18}) {
    FineCase one = all;
    one.matches.b_ids = all.matches.b_ids.slice(0, k, k + 1);
    one.matches.i_ids = all.matches.i_ids.slice(0, k, k + 1);
    one.matches.j_ids = all.matches.j_ids.slice(0, k, k + 1);
    one.matches.mconf = all.matches.mconf.slice(0, k, k + 1);
    EXPECT_TRUE(torch::allclose(FastExpectation(fused, one), expected.slice(0, k, k + 1), 0, 1e-6))
        << "match " << k;
  }
  FineCase none = all;
  none.matches.b_ids = none.matches.i_ids = none.matches.j_ids = torch::zeros({0}, torch::kLong);
  none.matches.mconf = torch::zeros({0});
  EXPECT_EQ(FastExpectation(fused, none).size(0), 0);
}

// A one-layer stage of C 16 for the argument checks.
FineStageWeights SmallWeights() {
  const auto filter = [](int64_t out, int64_t in) {
    return ProductWeight(torch::randn({out, in}) * 0.1, torch::kBFloat16);
  };
  FineStageWeights w;
  w.merge_window = filter(16, 16);
  w.heads = 2;
  WindowLayerWeights layer;
  layer.w_self = filter(80, 16);
  layer.out.merge = filter(16, 16);
  layer.out.mlp_m = filter(32, 16);
  layer.out.mlp2 = filter(16, 32);
  layer.out.norm1_weight = layer.out.norm2_weight = torch::ones({16});
  layer.out.norm1_bias = layer.out.norm2_bias = torch::zeros({16});
  w.layers.push_back(layer);
  return w;
}

WindowSource SmallSource(int64_t matches) {
  WindowSource s;
  s.table = torch::randn({2 * 12 * 16, 16});
  s.height = 12;
  s.width = 16;
  s.b_ids = torch::zeros({matches}, torch::kLong);
  s.cell_ids = torch::arange(matches, torch::kLong);
  s.coarse_width = 4;
  s.context = torch::zeros({matches, 16});
  return s;
}

TEST(FusedFineStage, RejectsInconsistentInputs) {
  torch::manual_seed(1);
  const FineStageWeights w = SmallWeights();
  const WindowSource good = SmallSource(6);
  const auto run = [&](const WindowSource& s0, const WindowSource& s1, const FineStageWeights& ws,
                       int window) { return FusedFineStage(s0, s1, ws, window, 4); };
  if (CpuHasAvx512Bf16()) {
    const FineStageResult r = FusedFineStage(good, good, w, 5, 4, /*keep_features=*/true);
    EXPECT_EQ(r.expectation.sizes(), (std::vector<int64_t>{6, 3}));
    EXPECT_EQ(r.features1.sizes(), (std::vector<int64_t>{6, 25, 16}));
    EXPECT_TRUE(torch::isfinite(r.expectation).all().item<bool>());
  }
  WindowSource s = good;
  s.table = torch::randn({2 * 12 * 16, 15});
  EXPECT_THROW(run(s, good, w, 5), std::invalid_argument);
  s = good;
  s.table = torch::randn({100, 16});  // not whole maps
  EXPECT_THROW(run(good, s, w, 5), std::invalid_argument);
  s = good;
  s.b_ids = torch::full({6}, 2, torch::kLong);  // batch of 2
  EXPECT_THROW(run(s, good, w, 5), std::invalid_argument);
  s = good;
  s.cell_ids = -s.cell_ids - 1;
  EXPECT_THROW(run(s, good, w, 5), std::invalid_argument);
  s = good;
  s.context = torch::zeros({5, 16});
  EXPECT_THROW(run(s, good, w, 5), std::invalid_argument);
  EXPECT_THROW(run(good, SmallSource(5), w, 5), std::invalid_argument);  // counts differ
  EXPECT_THROW(run(good, good, w, 4), std::invalid_argument);            // even window
  FineStageWeights bad = w;
  bad.layers[0].w_self = ProductWeight(torch::randn({80, 16}), torch::kFloat32);
  EXPECT_THROW(run(good, good, bad, 5), std::invalid_argument);
  bad = w;
  bad.heads = 3;
  EXPECT_THROW(run(good, good, bad, 5), std::invalid_argument);
  bad = w;
  bad.layers[0].self = false;  // a cross layer without its filters
  EXPECT_THROW(run(good, good, bad, 5), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
