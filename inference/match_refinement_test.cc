#include "inference/match_refinement.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

namespace loflat {
namespace {

cv::Mat Texture(int width, int height, uint64_t seed) {
  cv::Mat noise(height, width, CV_32F);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 1.5);
  cv::normalize(smooth, smooth, 0.0, 1.0, cv::NORM_MINMAX);
  return smooth;
}

Eigen::Vector2d Apply(const cv::Matx33d& H, const Eigen::Vector2d& p) {
  const cv::Vec3d q = H * cv::Vec3d(p.x(), p.y(), 1.0);
  return {q[0] / q[2], q[1] / q[2]};
}

// A textured plane seen with perspective: image 1 = image 0 warped by H. Matches on the 8 px
// grid of image 0, their image-1 ends perturbed by up to +-1.5 px as the fine stage's are.
struct PlaneScene {
  cv::Mat image0, image1;
  cv::Matx33d H{1.1, 0.05, 8.0, -0.04, 0.95, 5.0, 2e-4, -1e-4, 1.0};
  std::vector<Eigen::Vector2d> points0, truth1, noisy1;

  PlaneScene() {
    image0 = Texture(320, 240, 11);
    cv::warpPerspective(image0, image1, H, image0.size(), cv::INTER_CUBIC);
    cv::RNG rng(5);
    for (int y = 24; y < 216; y += 8) {
      for (int x = 24; x < 280; x += 8) {
        const Eigen::Vector2d p0(x, y), p1 = Apply(H, p0);
        if (p1.x() < 24 || p1.y() < 24 || p1.x() > 296 || p1.y() > 216) continue;
        points0.push_back(p0);
        truth1.push_back(p1);
        noisy1.push_back(p1 + Eigen::Vector2d(rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)));
      }
    }
  }
};

std::vector<double> Errors(const std::vector<Eigen::Vector2d>& a,
                           const std::vector<Eigen::Vector2d>& b) {
  std::vector<double> e;
  for (size_t k = 0; k < a.size(); ++k) e.push_back((a[k] - b[k]).norm());
  std::sort(e.begin(), e.end());
  return e;
}

TEST(RefineMatches, MovesNoisyEndsOntoTheTruePositions) {
  const PlaneScene scene;
  ASSERT_GT(scene.points0.size(), 500u);
  std::vector<Eigen::Vector2d> refined = scene.noisy1;
  const MatchRefinementStats stats =
      RefineMatches(scene.image0, scene.image1, scene.points0, refined);
  EXPECT_EQ(stats.matches, static_cast<int64_t>(scene.points0.size()));
  EXPECT_GT(stats.moved, stats.matches * 9 / 10) << DescribeMatchRefinement(stats);
  const std::vector<double> before = Errors(scene.noisy1, scene.truth1);
  const std::vector<double> after = Errors(refined, scene.truth1);
  EXPECT_GT(before[before.size() / 2], 0.8);
  EXPECT_LT(after[after.size() / 2], 0.05);
  EXPECT_LT(after[after.size() * 9 / 10], 0.1);
  EXPECT_EQ(stats.moved + stats.no_warp + stats.low_texture + stats.not_found + stats.low_ncc,
            stats.matches);
}

TEST(RefineMatches, SameResultWithOneThread) {
  const PlaneScene scene;
  std::vector<Eigen::Vector2d> parallel = scene.noisy1, serial = scene.noisy1;
  RefineMatches(scene.image0, scene.image1, scene.points0, parallel);
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  RefineMatches(scene.image0, scene.image1, scene.points0, serial);
  cv::setNumThreads(threads);
  for (size_t k = 0; k < serial.size(); ++k) EXPECT_EQ(parallel[k], serial[k]) << k;
}

TEST(RefineMatches, EightBitImagesToo) {
  const PlaneScene scene;
  cv::Mat grey0, grey1;
  scene.image0.convertTo(grey0, CV_8U, 255.0);
  scene.image1.convertTo(grey1, CV_8U, 255.0);
  std::vector<Eigen::Vector2d> refined = scene.noisy1;
  RefineMatches(grey0, grey1, scene.points0, refined);
  const std::vector<double> after = Errors(refined, scene.truth1);
  EXPECT_LT(after[after.size() / 2], 0.08);
}

TEST(RefineMatches, KeepsEndsItCannotRefine) {
  const PlaneScene scene;
  // Flat images: nothing to correlate.
  const cv::Mat flat(240, 320, CV_32F, cv::Scalar(0.5));
  std::vector<Eigen::Vector2d> ends = scene.noisy1;
  MatchRefinementStats stats = RefineMatches(flat, flat, scene.points0, ends);
  EXPECT_EQ(stats.moved, 0);
  EXPECT_EQ(stats.low_texture, stats.matches);
  EXPECT_EQ(ends, scene.noisy1);
  // Isolated matches: no neighbours to fit a warp to.
  const std::vector<Eigen::Vector2d> sparse0 = {{40, 40}, {200, 40}, {120, 180}};
  std::vector<Eigen::Vector2d> sparse1 = {Apply(scene.H, sparse0[0]), Apply(scene.H, sparse0[1]),
                                          Apply(scene.H, sparse0[2])};
  const std::vector<Eigen::Vector2d> copy = sparse1;
  stats = RefineMatches(scene.image0, scene.image1, sparse0, sparse1);
  EXPECT_EQ(stats.no_warp, 3);
  EXPECT_EQ(sparse1, copy);
  // Nothing at all.
  std::vector<Eigen::Vector2d> none;
  EXPECT_EQ(RefineMatches(scene.image0, scene.image1, {}, none).matches, 0);
}

TEST(DescribeMatchRefinementOptions, EverySettingShows) {
  const MatchRefinementOptions defaults;
  const std::string base = DescribeMatchRefinementOptions(defaults);
  std::vector<MatchRefinementOptions> changed(12, defaults);
  changed[0].patch_size = 9;
  changed[1].search_radius = 4;
  changed[2].later_search_radius = 2;
  changed[3].subpixel_iterations = 2;
  changed[4].min_ncc = 0.75;
  changed[5].min_patch_std = 0.02;
  changed[6].neighbour_radius = 32.0;
  changed[7].min_neighbours = 5;
  changed[8].max_fit_residual = 2.0;
  changed[9].max_scale_change = 3.0;
  changed[10].start_from_fit = false;
  changed[11].passes = 3;
  for (size_t i = 0; i < changed.size(); ++i) {
    EXPECT_NE(DescribeMatchRefinementOptions(changed[i]), base) << i;
  }
}

TEST(RefineMatches, RejectsBadInput) {
  const PlaneScene scene;
  std::vector<Eigen::Vector2d> short1(scene.noisy1.begin(), scene.noisy1.begin() + 3);
  EXPECT_THROW(RefineMatches(scene.image0, scene.image1, scene.points0, short1),
               std::invalid_argument);
  std::vector<Eigen::Vector2d> ends = scene.noisy1;
  EXPECT_THROW(RefineMatches(cv::Mat(240, 320, CV_16U), scene.image1, scene.points0, ends),
               std::invalid_argument);
  MatchRefinementOptions even;
  even.patch_size = 10;
  EXPECT_THROW(RefineMatches(scene.image0, scene.image1, scene.points0, ends, even),
               std::invalid_argument);
  MatchRefinementOptions no_passes;
  no_passes.passes = 0;
  EXPECT_THROW(CheckMatchRefinementOptions(no_passes), std::invalid_argument);
  MatchRefinementOptions few;
  few.min_neighbours = 2;
  EXPECT_THROW(CheckMatchRefinementOptions(few), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
