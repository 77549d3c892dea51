#include "evaluation/pair_evaluation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <sstream>

namespace loflat {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

PairResult PairWithError(double error, bool refined = false, double unrefined = 2.0) {
  PairResult pair;
  EstimateResult estimate;
  estimate.error = error;
  estimate.refined = refined;
  estimate.unrefined_error = unrefined;
  pair.estimates = {estimate};
  pair.run_errors.resize(1);
  return pair;
}

// Errors 1, 4, 8 and a failure: the recall curve through (0, 0), (1, 1/4), (4, 2/4), (8, 3/4),
// flat after the last error below the threshold. Its area over [0, T] by hand:
//   T = 3:  1 * 1/8 + 2 * 1/4                       = 0.625 -> 0.625 / 3
//   T = 5:  0.125 + 3 * (1/4 + 2/4) / 2 + 1 * 2/4   = 1.75  -> 0.35
//   T = 10: 1.25 + 4 * (2/4 + 3/4) / 2 + 2 * 3/4    = 5.25  -> 0.525
const std::vector<double> kThresholds = {3, 5, 10};
const std::vector<double> kPlantedAucs = {0.625 / 3, 0.35, 0.525};
// Four errors of 2: the curve rises to (2, 1/4) (area 2 * 1/4 / 2), jumps to recall 1 there and
// stays flat: T = 3: (0.25 + 1) / 3; T = 5: (0.25 + 3) / 5; T = 10: (0.25 + 8) / 10.
const std::vector<double> kAllTwoAucs = {1.25 / 3, 0.65, 0.825};

std::vector<PairResult> PlantedPairs() {
  return {PairWithError(1, true), PairWithError(4), PairWithError(8, true), PairWithError(kInf)};
}

TEST(SummarizeEstimatorTest, PlantedErrorsGiveTheHandComputedAucs) {
  const EstimatorSummary summary = SummarizeEstimator(PlantedPairs(), 0, kThresholds, 1, true, 2.0);
  ASSERT_EQ(summary.aucs.size(), 3u);
  for (size_t t = 0; t < 3; ++t) EXPECT_NEAR(summary.aucs[t], kPlantedAucs[t], 1e-12) << t;
  EXPECT_EQ(summary.failures, 1);
  EXPECT_EQ(summary.refined, 2);
  EXPECT_DOUBLE_EQ(summary.seconds_per_pair, 0.5);
  EXPECT_TRUE(summary.run_aucs.empty());
  ASSERT_EQ(summary.unrefined_aucs.size(), 3u);  // every unrefined error is 2
  for (size_t t = 0; t < 3; ++t) EXPECT_NEAR(summary.unrefined_aucs[t], kAllTwoAucs[t], 1e-12);
  EXPECT_TRUE(
      SummarizeEstimator(PlantedPairs(), 0, kThresholds, 1, false, 0).unrefined_aucs.empty());
}

TEST(SummarizeEstimatorTest, RansacRunsAverageTheRunsAucs) {
  std::vector<PairResult> pairs = PlantedPairs();
  for (PairResult& pair : pairs) pair.run_errors[0] = {2.0, kInf};  // run 1 all 2, run 2 failed
  const EstimatorSummary summary = SummarizeEstimator(pairs, 0, kThresholds, 3, false, 0);
  ASSERT_EQ(summary.run_aucs.size(), 3u);
  for (size_t t = 0; t < 3; ++t) {
    EXPECT_NEAR(summary.run_aucs[0][t], kPlantedAucs[t], 1e-12);
    EXPECT_NEAR(summary.run_aucs[1][t], kAllTwoAucs[t], 1e-12);
    EXPECT_EQ(summary.run_aucs[2][t], 0.0);
    EXPECT_NEAR(summary.aucs[t], (kPlantedAucs[t] + kAllTwoAucs[t]) / 3, 1e-12);
  }
  EXPECT_EQ(summary.failures, 1);  // failures count the first run only
  EXPECT_EQ(summary.seconds_per_pair, 0.0);
}

TEST(BenchEstimatorsTest, WhichAndModeChooseTheEstimators) {
  const auto names = [](const std::vector<Estimator>& estimators) {
    std::vector<std::string> out;
    for (const Estimator& e : estimators) out.push_back(e.name);
    return out;
  };
  EXPECT_EQ(names(BenchEstimators("opencv", false)), std::vector<std::string>{"opencv"});
  EXPECT_EQ(names(BenchEstimators("magsac", false)), std::vector<std::string>{"magsac"});
  EXPECT_EQ(names(BenchEstimators("both", false)), (std::vector<std::string>{"opencv", "magsac"}));
  const std::vector<Estimator> homography = BenchEstimators("both", true);
  ASSERT_EQ(homography.size(), 1u);
  EXPECT_EQ(homography[0].name, "ransac");
  EXPECT_NE(homography[0].description.find("cv::findHomography RANSAC 3 px"), std::string::npos);
  EXPECT_TRUE(ReportsRefinement(BenchEstimators("magsac", false)[0], false));
  EXPECT_FALSE(ReportsRefinement(BenchEstimators("magsac", false)[0], true));
  EXPECT_FALSE(ReportsRefinement(BenchEstimators("opencv", false)[0], false));
}

TEST(VisitOrderTest, AscendingLowerIndexKeepsTiesInOrder) {
  PairBenchmark benchmark;
  benchmark.pairs = {{2, 3}, {1, 0}, {1, 2}, {0, 3}, {4, 1}};
  EXPECT_EQ(VisitOrder(benchmark, 5), (std::vector<size_t>{1, 3, 2, 4, 0}));
  EXPECT_EQ(VisitOrder(benchmark, 2), (std::vector<size_t>{1, 0}));
}

TEST(RunOrderTest, SeededPermutationOfTheMatches) {
  std::vector<PointMatch> matches;
  for (int k = 0; k < 20; ++k) matches.push_back({float(k), 0, 0, 0, 1});
  const std::vector<PointMatch> a = RunOrder(matches, 1), b = RunOrder(matches, 1);
  const std::vector<PointMatch> c = RunOrder(matches, 2);
  ASSERT_EQ(a.size(), 20u);
  std::vector<float> xa, xb, xc;
  for (size_t k = 0; k < 20; ++k) {
    xa.push_back(a[k].x0);
    xb.push_back(b[k].x0);
    xc.push_back(c[k].x0);
  }
  EXPECT_EQ(xa, xb);
  EXPECT_NE(xa, xc);
  std::sort(xc.begin(), xc.end());
  for (size_t k = 0; k < 20; ++k) EXPECT_EQ(xc[k], float(k));
}

// A matcher whose matches follow a planted homography per pair, recording the pairs it saw.
class PlantedMatcher : public BenchMatcher {
 public:
  // Pair (i, j) gets matches x1 = H x0 on a grid of image 0, or only 3 when H is empty.
  std::map<std::pair<int, int>, cv::Matx33d> homographies;
  std::vector<std::pair<int, int>> visited;

  std::string name() const override { return "planted"; }
  std::string description() const override { return "matches of planted homographies"; }
  std::vector<PointMatch> Match(int i, int j) override {
    visited.push_back({i, j});
    const auto found = homographies.find({i, j});
    std::vector<PointMatch> matches;
    for (int y = 10; y < 480; y += 40) {
      for (int x = 10; x < 640; x += 40) {
        if (found == homographies.end() && matches.size() == 3) return matches;
        const cv::Matx33d H = found == homographies.end() ? cv::Matx33d::eye() : found->second;
        const cv::Vec3d p = H * cv::Vec3d(x, y, 1);
        matches.push_back({float(x), float(y), float(p[0] / p[2]), float(p[1] / p[2]), 1});
      }
    }
    return matches;
  }
};

cv::Matx33d Shifted(const cv::Matx33d& H, double dx) {
  return cv::Matx33d(1, 0, dx, 0, 1, 0, 0, 0, 1) * H;
}

// The estimated homographies are the planted ones, each the truth moved by d px: the mean
// corner error is d, so the errors are 1, 4, 8 and a failure (3 matches) as above.
TEST(EvaluateTest, HomographyPairsScoreThePlantedErrors) {
  PairBenchmark benchmark;
  benchmark.name = "planted";
  benchmark.homography = true;
  benchmark.image_paths = {"a", "b", "c", "d"};
  benchmark.pairs = {{2, 3}, {0, 1}, {1, 2}, {0, 3}};
  const cv::Matx33d H(0.9, 0.05, 12, -0.03, 1.1, -7, 1e-5, -2e-5, 1);
  benchmark.H_gt = {H, H, H, H};
  benchmark.first_image_size = cv::Size(640, 480);
  benchmark.thresholds = kThresholds;
  PlantedMatcher matcher;
  matcher.homographies = {
      {{2, 3}, Shifted(H, 1)}, {{0, 1}, Shifted(H, 4)}, {{0, 3}, Shifted(H, 8)}};  // (1, 2) fails
  EvaluationOptions options;
  options.ransac_runs = 2;
  options.progress_label = "test";
  std::ostringstream progress;
  const MatcherResult result =
      Evaluate(benchmark, matcher, BenchEstimators("opencv", true), options, progress);

  EXPECT_EQ(matcher.visited, (std::vector<std::pair<int, int>>{{0, 1}, {0, 3}, {1, 2}, {2, 3}}));
  EXPECT_EQ(result.name, "planted");
  ASSERT_EQ(result.pairs.size(), 4u);
  const double expected_errors[] = {1, 4, kInf, 8};  // the benchmark's order
  for (size_t p = 0; p < 4; ++p) {
    const PairResult& pair = result.pairs[p];
    EXPECT_EQ(pair.image0, benchmark.pairs[p].first);
    EXPECT_EQ(pair.image1, benchmark.pairs[p].second);
    ASSERT_EQ(pair.estimates.size(), 1u);
    ASSERT_EQ(pair.run_errors[0].size(), 1u);
    if (std::isinf(expected_errors[p])) {
      EXPECT_EQ(pair.matches, 3u);
      EXPECT_TRUE(std::isinf(pair.estimates[0].error));
      EXPECT_TRUE(std::isinf(pair.run_errors[0][0]));
    } else {
      EXPECT_EQ(pair.matches, 192u);  // 16 x 12 grid
      EXPECT_EQ(pair.estimates[0].inliers, 192);
      EXPECT_NEAR(pair.estimates[0].error, expected_errors[p], 1e-3) << p;
      EXPECT_NEAR(pair.run_errors[0][0], expected_errors[p], 1e-3) << p;
    }
  }
  ASSERT_EQ(result.by.size(), 1u);
  for (size_t t = 0; t < 3; ++t) EXPECT_NEAR(result.by[0].aucs[t], kPlantedAucs[t], 1e-3);
  EXPECT_EQ(result.by[0].run_aucs.size(), 2u);
  EXPECT_EQ(result.by[0].failures, 1);
  EXPECT_DOUBLE_EQ(result.mean_matches, (3 * 192 + 3) / 4.0);
  EXPECT_GE(result.seconds_per_pair, 0.0);
  EXPECT_EQ(result.depth.matches, 0);  // no depth maps
  EXPECT_NE(progress.str().find("test  4/4 pairs"), std::string::npos) << progress.str();
}

TEST(EvaluateTest, MaxPairsTakesTheFirstPairs) {
  PairBenchmark benchmark;
  benchmark.homography = true;
  benchmark.pairs = {{0, 1}, {0, 2}, {0, 3}};
  benchmark.H_gt.assign(3, cv::Matx33d::eye());
  benchmark.first_image_size = cv::Size(640, 480);
  benchmark.thresholds = kThresholds;
  PlantedMatcher matcher;
  for (const auto& pair : benchmark.pairs) matcher.homographies[pair] = cv::Matx33d::eye();
  EvaluationOptions options;
  options.max_pairs = 2;
  std::ostringstream progress;
  const MatcherResult result =
      Evaluate(benchmark, matcher, BenchEstimators("opencv", true), options, progress);
  EXPECT_EQ(result.pairs.size(), 2u);
  EXPECT_EQ(matcher.visited.size(), 2u);
  EXPECT_TRUE(result.pairs[0].run_errors[0].empty());  // one RANSAC run
  for (size_t t = 0; t < 3; ++t) EXPECT_NEAR(result.by[0].aucs[t], 1.0, 1e-3);
  EXPECT_NE(progress.str().find("planted  2/2 pairs"), std::string::npos) << progress.str();
}

// Two calibrated cameras looking at random points: exact matches give the true pose with either
// estimator, and the pose-mode fields.
TEST(EstimatePairTest, ExactPoseMatchesGiveTheTruePose) {
  PairBenchmark benchmark;
  SceneCamera c0, c1;
  c0.K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  c1.K = c0.K;
  c1.R = Eigen::AngleAxisd(0.1, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  c1.t = Eigen::Vector3d(-1, 0.1, 0.05);
  benchmark.cameras = {c0, c1};
  benchmark.pairs = {{0, 1}};
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> xy(-2, 2), z(4, 8);
  std::vector<PointMatch> matches;
  while (matches.size() < 200) {
    const Eigen::Vector3d X(xy(rng), xy(rng), z(rng));
    const Eigen::Vector3d p0 = c0.K * X, p1 = c1.K * (c1.R * X + c1.t);
    if (p1.z() <= 0) continue;
    matches.push_back({float(p0.x() / p0.z()), float(p0.y() / p0.z()), float(p1.x() / p1.z()),
                       float(p1.y() / p1.z()), 1});
  }
  for (const Estimator& estimator : BenchEstimators("both", false)) {
    const EstimateResult r = EstimatePair(benchmark, 0, matches, estimator);
    EXPECT_GT(r.inliers, 190) << estimator.name;
    EXPECT_LT(r.error, 0.1) << estimator.name;
    EXPECT_LT(r.rotation_error, 0.1) << estimator.name;
    EXPECT_LT(r.translation_error, 0.1) << estimator.name;
    EXPECT_EQ(r.error, std::max(r.rotation_error, r.translation_error)) << estimator.name;
  }
  const EstimateResult failed = EstimatePair(benchmark, 0, {matches.begin(), matches.begin() + 3},
                                             BenchEstimators("opencv", false)[0]);
  EXPECT_TRUE(std::isinf(failed.error));
  EXPECT_TRUE(std::isinf(failed.rotation_error));
}

}  // namespace
}  // namespace loflat
