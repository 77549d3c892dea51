#include "evaluation/sift_matcher.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "synthetic/homography_pair.h"
#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

TEST(PreparedGrey8Test, HasTheNetworkInputPixels) {
  const cv::Mat image = ProceduralTexture({700, 500}, 11);
  ImageTransform transform;
  const cv::Mat grey = PreparedGrey8(image, 480, "texture", &transform);
  const PreparedImage prepared = PrepareImage(image, 480, "texture");
  EXPECT_EQ(transform.model, prepared.transform.model);
  ASSERT_EQ(grey.size(), prepared.transform.model);
  cv::Mat as_float;
  grey.convertTo(as_float, CV_32F, 1.0 / 255.0);
  const torch::Tensor back =
      torch::from_blob(as_float.data, {1, 1, grey.rows, grey.cols}, torch::kFloat32);
  EXPECT_TRUE(torch::equal(back, prepared.image));
}

TEST(SiftMatcherTest, MatchesOfAHomographicPairAgreeWithH) {
  std::mt19937 rng(5);
  HomographySampling sampling;
  sampling.min_scale = 0.8;
  sampling.max_scale = 1.25;
  sampling.max_rotation_deg = 25.0;
  sampling.max_tilt = 0.2;
  sampling.max_translation = 0.1;
  const HomographyPair pair =
      MakeHomographyPair(ProceduralTexture({800, 600}, 21), {640, 480}, sampling, rng);
  // Resizing to 480 px exercises the mapping back to original pixels.
  SiftMatcherOptions options;
  options.resize_longer_side = 480;
  const SiftMatcher matcher(options);
  const SiftFeatures a = matcher.Extract(pair.image0, "image0");
  const SiftFeatures b = matcher.Extract(pair.image1, "image1");
  EXPECT_EQ(a.transform.original, pair.image0.size());
  const std::vector<PointMatch> matches = matcher.Match(a, b);
  ASSERT_GT(matches.size(), 100u);
  int within = 0;
  for (const PointMatch& m : matches) {
    const cv::Point2d expected = ApplyHomography(pair.H_0to1, {m.x0, m.y0});
    within += std::hypot(expected.x - m.x1, expected.y - m.y1) < 2.0;
    EXPECT_GE(m.confidence, 0.0f);
    EXPECT_LE(m.confidence, 1.0f);
  }
  EXPECT_GT(within, 0.8 * matches.size()) << within << " of " << matches.size();

  // The mutual check only removes matches.
  SiftMatcherOptions one_way = options;
  one_way.mutual = false;
  EXPECT_GE(SiftMatcher(one_way).Match(a, b).size(), matches.size());
}

TEST(SiftMatcherTest, RejectsBadRatio) {
  SiftMatcherOptions options;
  options.ratio = 1.5;
  EXPECT_THROW(SiftMatcher{options}, std::invalid_argument);
}

}  // namespace
}  // namespace loflat
