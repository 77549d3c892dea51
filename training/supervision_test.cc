#include "training/supervision.h"

#include <gtest/gtest.h>

#include <cmath>

namespace loflat {
namespace {

const cv::Size kSize(80, 64);  // grid 8 x 10 at stride 8
const GridSize kGrid{8, 10};

cv::Matx33d Translation(double tx, double ty) {
  return {1, 0, tx, 0, 1, ty, 0, 0, 1};
}

TEST(CoarseSupervision, IdentityMatchesEveryCellToItself) {
  const HomographyGeometry g(cv::Matx33d::eye(), kSize, kSize);
  const CoarseSupervision s = BuildCoarseSupervision({&g}, kGrid, kGrid, 8);
  ASSERT_EQ(s.matches.size(), kGrid.tokens());
  EXPECT_TRUE(torch::equal(s.matches.i_ids, s.matches.j_ids));
  EXPECT_EQ(s.conf_gt.sum().item<float>(), kGrid.tokens());
  EXPECT_FLOAT_EQ(s.conf_gt[0][17][17].item<float>(), 1.0f);
}

TEST(CoarseSupervision, TranslationShiftsCellsAndDropsThoseLeavingTheImage) {
  // +8 px in x: cell (x, y) -> (x + 1, y); the last column leaves image 1 and the first column
  // of image 1 has no source.
  const HomographyGeometry g(Translation(8, 0), kSize, kSize);
  const CoarseSupervision s = BuildCoarseSupervision({&g, &g}, kGrid, kGrid, 8);
  EXPECT_EQ(s.matches.size(), 2 * 8 * 9);
  EXPECT_TRUE(torch::equal(s.matches.j_ids, s.matches.i_ids + 1));
  EXPECT_EQ(s.matches.b_ids.max().item<int64_t>(), 1);
  // A 3 px shift rounds to the same cell and its fine target is 3 / 4 of the window radius.
  const HomographyGeometry small(Translation(3, -1), kSize, kSize);
  const CoarseSupervision t = BuildCoarseSupervision({&small}, kGrid, kGrid, 8);
  const torch::Tensor targets = FineTargets(t, t.matches, kGrid, 8, 4.0);
  const torch::Tensor inside = torch::isfinite(targets).all(1);
  EXPECT_GT(inside.sum().item<int64_t>(), 60);
  const torch::Tensor expected = torch::tensor({{0.75, -0.25}}, torch::kFloat64);
  EXPECT_LT((targets.index({inside}) - expected).abs().max().item<double>(), 1e-12);
}

TEST(CoarseSupervision, MutualCheckUnderScaleChange) {
  // Zoom x2 about the origin: cell i = (x, y) -> (2x, 2y); back-warping cell j = (2x, 2y) gives
  // (x, y) again, but odd cells of image 1 map to half cells that round elsewhere.
  const cv::Matx33d zoom(2, 0, 0, 0, 2, 0, 0, 0, 1);
  const HomographyGeometry g(zoom, kSize, kSize);
  const CoarseSupervision s = BuildCoarseSupervision({&g}, kGrid, kGrid, 8);
  for (int64_t m = 0; m < s.matches.size(); ++m) {
    const int64_t i = s.matches.i_ids[m].item<int64_t>(), j = s.matches.j_ids[m].item<int64_t>();
    EXPECT_EQ(j % kGrid.width, 2 * (i % kGrid.width));
    EXPECT_EQ(j / kGrid.width, 2 * (i / kGrid.width));
  }
  EXPECT_EQ(s.matches.size(), 4 * 5);  // x in 0..4, y in 0..3 stay inside image 1
}

TEST(HomographyPoints, OutsideAndBehindTheCameraAreNaN) {
  const torch::Tensor p =
      torch::tensor({{10.0, 10.0}, {79.4, 63.4}, {79.6, 10.0}}, torch::kFloat64);
  const torch::Tensor out = ApplyHomographyToPoints(cv::Matx33d::eye(), p, kSize);
  EXPECT_TRUE(torch::isfinite(out[0]).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(out[1]).all().item<bool>());
  EXPECT_TRUE(torch::isnan(out[2]).all().item<bool>());
  const cv::Matx33d flip(1, 0, 0, 0, 1, 0, 0, 0, -1);  // w < 0
  EXPECT_TRUE(torch::isnan(ApplyHomographyToPoints(flip, p, kSize)).all().item<bool>());
}

TEST(TrainingFineMatches, PredictionsThenGroundTruthPadding) {
  CoarseMatches pred, truth;
  pred.b_ids = torch::zeros({5}, torch::kLong);
  pred.i_ids = torch::arange(5, torch::kLong);
  pred.j_ids = torch::arange(5, torch::kLong);
  pred.mconf = torch::full({5}, 0.9);
  truth.b_ids = torch::zeros({50}, torch::kLong);
  truth.i_ids = torch::arange(50, torch::kLong) + 100;
  truth.j_ids = truth.i_ids.clone();
  truth.mconf = torch::ones({50});
  // n_train = floor(0.3 * 2 * 1000) = 600: all 5 predictions, then 595 ground-truth pads.
  const CoarseMatches m = TrainingFineMatches(pred, truth, 2, 1000, 1200, 0.3, 200);
  ASSERT_EQ(m.size(), 600);
  EXPECT_TRUE(torch::equal(m.i_ids.slice(0, 0, 5), pred.i_ids));
  EXPECT_EQ(m.mconf.slice(0, 5).abs().sum().item<float>(), 0.0f);
  EXPECT_GE(m.i_ids.slice(0, 5).min().item<int64_t>(), 100);
  // Many predictions: subsampled to n_train - pad_min, plus pad_min pads.
  pred.b_ids = torch::zeros({1000}, torch::kLong);
  pred.i_ids = pred.j_ids = torch::arange(1000, torch::kLong);
  pred.mconf = torch::ones({1000});
  EXPECT_EQ(TrainingFineMatches(pred, truth, 2, 1000, 1200, 0.3, 200).size(), 600);
}

}  // namespace
}  // namespace loflat
