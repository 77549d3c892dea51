#include "inference/turn_search.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <opencv2/core.hpp>

#include "common/statistics.h"
#include "model/io/model_loading.h"
#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

// Median distance of the matches' image-1 ends from where `truth` sends their image-0 ends.
template <typename Truth>
double MedianError(const std::vector<PointMatch>& matches, const Truth& truth) {
  std::vector<double> errors;
  for (const PointMatch& m : matches) {
    const cv::Point2d expected = truth(cv::Point2d(m.x0, m.y0));
    errors.push_back(std::hypot(m.x1 - expected.x, m.y1 - expected.y));
  }
  return Median(errors);
}

class TurnSearchTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (DefaultWeightsPath().empty()) GTEST_SKIP() << "no shipped weights";
    PairMatcherOptions options;
    options.resize_longer_side = 480;
    matcher_ = std::make_unique<PairMatcher>(LoadModel("", "").model, options);
    image_ = ProceduralTexture({480, 360}, 7);
    a_ = matcher_->Extract(image_, "a");
  }

  TurnSearchResult Search(const cv::Mat& b) {
    std::map<int, ImageFeatures> turned;
    return MatchOverQuarterTurns(*matcher_, a_, [&](int turns) -> const ImageFeatures& {
      return turned.try_emplace(turns, matcher_->Extract(b, "b", turns)).first->second;
    });
  }

  std::unique_ptr<PairMatcher> matcher_;
  cv::Mat image_;
  ImageFeatures a_;
};

TEST_F(TurnSearchTest, AnUpsideDownViewIsMatchedTurnedBack) {
  cv::Mat b;
  cv::rotate(image_, b, cv::ROTATE_180);
  const TurnSearchResult result = Search(b);
  EXPECT_EQ(result.quarter_turns, 2);
  EXPECT_GT(result.match_counts[2], 1.5 * result.match_counts[0]);
  ASSERT_GT(result.matches.size(), 100u);
  // The matches are in b's own pixels: a's (x, y) is b's (w - 1 - x, h - 1 - y).
  const double w = image_.cols, h = image_.rows;
  EXPECT_LT(
      MedianError(result.matches,
                  [&](const cv::Point2d& p) { return cv::Point2d(w - 1 - p.x, h - 1 - p.y); }),
      1.0);
}

TEST_F(TurnSearchTest, APortraitViewOfALandscapeOneIsMatchedTurnedBack) {
  cv::Mat b;
  cv::rotate(image_, b, cv::ROTATE_90_CLOCKWISE);
  const TurnSearchResult result = Search(b);
  EXPECT_EQ(result.quarter_turns, 3);  // a further 270 degrees clockwise undo b's 90
  ASSERT_GT(result.matches.size(), 100u);
  const double h = image_.rows;
  EXPECT_LT(MedianError(result.matches,
                        [&](const cv::Point2d& p) { return cv::Point2d(h - 1 - p.y, p.x); }),
            1.0);
}

TEST_F(TurnSearchTest, AWellMatchedPairIsNotSearched) {
  const TurnSearchResult result = Search(image_);
  EXPECT_EQ(result.quarter_turns, 0);
  EXPECT_GE(result.match_counts[0], TurnSearchOptions().enough_matches);
  EXPECT_EQ(result.match_counts[1], -1);
  EXPECT_EQ(result.match_counts[3], -1);
}

}  // namespace
}  // namespace loflat
