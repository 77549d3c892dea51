// The whole model on a synthetic homographic pair (random weights: shapes, coordinates and
// padding invariance, not accuracy).
#include "model/loflat_model.h"

#include <gtest/gtest.h>

#include "inference/pair_matcher.h"
#include "synthetic/homography_pair.h"
#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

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

class EndToEnd : public ::testing::TestWithParam<std::string> {};

TEST_P(EndToEnd, HomographicPairThroughTheWholeModel) {
  torch::manual_seed(0);
  LoflatModel model(ModelConfig::Preset(GetParam()));
  PairMatcherOptions options;
  options.resize_longer_side = 0;
  options.threshold = 0.0;  // random weights: keep every mutual nearest neighbour
  PairMatcher matcher(model, options);
  const HomographyPair pair = SyntheticPair({320, 240}, 7);

  const ImageFeatures a = matcher.Extract(pair.image0), b = matcher.Extract(pair.image1);
  const ModelConfig& c = model->config();
  EXPECT_EQ(a.maps.coarse.sizes(), (std::vector<int64_t>{1, c.coarse_dim(), 30, 40}));
  EXPECT_EQ(a.maps.fine.sizes(), (std::vector<int64_t>{1, c.fine_dim(), 120, 160}));

  const std::vector<PointMatch> matches = matcher.Match(a, b);
  ASSERT_GT(matches.size(), 10u);
  for (const auto& m : matches) {
    for (const auto& [x, y] : {std::pair{m.x0, m.y0}, std::pair{m.x1, m.y1}}) {
      EXPECT_GE(x, -0.5f);
      EXPECT_LE(x, 319.5f);
      EXPECT_GE(y, -0.5f);
      EXPECT_LE(y, 239.5f);
    }
    EXPECT_GE(m.confidence, 0.0f);
    EXPECT_LE(m.confidence, 1.0f);
  }

  // The raw outputs, through forward() on a batch of two identical pairs.
  torch::NoGradGuard no_grad;
  const torch::Tensor i0 = PrepareImage(pair.image0, 0).image.repeat({2, 1, 1, 1});
  const torch::Tensor i1 = PrepareImage(pair.image1, 0).image.repeat({2, 1, 1, 1});
  const MatchOutput out = model->forward(i0, i1);
  const int64_t m = out.coarse.size();
  ASSERT_GT(m, 0);
  // Identical batch elements give identical match counts.
  EXPECT_EQ((out.coarse.b_ids == 0).sum().item<int64_t>(),
            (out.coarse.b_ids == 1).sum().item<int64_t>());
  EXPECT_EQ(out.conf_matrix.sizes(), (std::vector<int64_t>{2, 1200, 1200}));
  EXPECT_EQ(out.mkpts0_f.sizes(), (std::vector<int64_t>{m, 2}));
  EXPECT_EQ(out.mkpts1_f.sizes(), (std::vector<int64_t>{m, 2}));
  EXPECT_EQ(out.expec_f.sizes(), (std::vector<int64_t>{m, 3}));
  // Fine refinement moves image-1 points by at most the window radius (2 fine px = 4 px).
  EXPECT_LE((out.mkpts1_f - out.mkpts1_c).abs().max().item<float>(), 4.0f + 1e-4f);
  EXPECT_TRUE(torch::equal(out.mkpts0_f, out.mkpts0_c));
  EXPECT_LE(out.coarse.b_ids.max().item<int64_t>(), 1);
}

INSTANTIATE_TEST_SUITE_P(Presets, EndToEnd,
                         ::testing::Values("loflat", "loflat-s", "loftr", "loftr-s"));

// Pairs match from their images' coarse tokens (the fast path's per-image cache, zero-padded on
// a padded pair); without those tokens PairMatcher runs the whole transformer on the pair. Both
// give the same matches, for images of one size and of two.
TEST(EndToEnd, PerImageCoarseTokensGiveThePairsMatches) {
  torch::manual_seed(2);
  PairMatcherOptions options;
  options.resize_longer_side = 0;
  options.threshold = 0.0;
  options.precision = Precision::kFloat32;
  PairMatcher matcher(LoflatModel(ModelConfig::Preset("loflat-s")), options);
  const HomographyPair pair = SyntheticPair({256, 192}, 5);
  const cv::Mat cropped = pair.image1(cv::Rect(16, 8, 200, 160)).clone();
  for (const cv::Mat& second : {pair.image1, cropped}) {
    const ImageFeatures a = matcher.Extract(pair.image0), b = matcher.Extract(second);
    ASSERT_TRUE(a.coarse_tokens.defined() && b.coarse_tokens.defined());
    const auto without_tokens = [](const ImageFeatures& f) {
      return ImageFeatures{f.maps, f.transform, f.image, {}};
    };
    EXPECT_EQ(FeatureBytes(a) - FeatureBytes(without_tokens(a)), a.coarse_tokens.numel() * 4);
    for (const bool swap : {false, true}) {
      const ImageFeatures& x = swap ? b : a;
      const ImageFeatures& y = swap ? a : b;
      const std::vector<PointMatch> cached = matcher.Match(x, y);
      const std::vector<PointMatch> whole = matcher.Match(without_tokens(x), without_tokens(y));
      ASSERT_GT(whole.size(), 10u);
      ASSERT_EQ(cached.size(), whole.size()) << second.cols << " px wide, swap " << swap;
      for (size_t k = 0; k < whole.size(); ++k) {
        EXPECT_NEAR(cached[k].x0, whole[k].x0, 1e-3);
        EXPECT_NEAR(cached[k].y0, whole[k].y0, 1e-3);
        EXPECT_NEAR(cached[k].x1, whole[k].x1, 1e-3);
        EXPECT_NEAR(cached[k].y1, whole[k].y1, 1e-3);
        EXPECT_NEAR(cached[k].confidence, whole[k].confidence, 1e-4);
      }
    }
  }
}

// Matching features padded to a bigger grid (with masks) gives the same matches as matching
// them unpadded: masks, border removal and the fine windows all respect the valid extent.
TEST(EndToEnd, PaddingToALargerGridChangesNoMatch) {
  torch::manual_seed(1);
  LoflatModel model(ModelConfig::Preset("loflat-s"));
  model->to(torch::kFloat64);
  model->eval();
  model->mutable_config().matching.threshold = 0.0;
  torch::NoGradGuard no_grad;
  const HomographyPair pair = SyntheticPair({256, 192}, 3);
  const auto extract = [&](const cv::Mat& image) {
    return model->ExtractFeatures(PrepareImage(image, 0).image.to(torch::kFloat64));
  };
  const BackboneFeatures f0 = extract(pair.image0), f1 = extract(pair.image1);
  const MatchOutput plain = model->MatchFeatures(f0, f1, {}, {});

  const GridSize big{f0.coarse.size(2) + 3, f0.coarse.size(3) + 5};
  const auto [p0, mask0] = PadFeatures(f0, big);
  const auto [p1, mask1] = PadFeatures(f1, big);
  const MatchOutput padded = model->MatchFeatures(p0, p1, mask0, mask1);

  ASSERT_GT(plain.coarse.size(), 10);
  ASSERT_EQ(padded.coarse.size(), plain.coarse.size());
  // Same points (row order is by image-0 token, identical in both layouts up to the grid
  // width, which keeps rows sorted the same way).
  EXPECT_TRUE(torch::allclose(padded.mkpts0_f, plain.mkpts0_f, 1e-9, 1e-9));
  EXPECT_TRUE(torch::allclose(padded.mkpts1_f, plain.mkpts1_f, 1e-7, 1e-7))
      << (padded.mkpts1_f - plain.mkpts1_f).abs().max();
  EXPECT_TRUE(torch::allclose(padded.coarse.mconf, plain.coarse.mconf, 1e-9, 1e-9));
}

}  // namespace
}  // namespace loflat
