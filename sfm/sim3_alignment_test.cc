#include "sfm/sim3_alignment.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

namespace loflat {
namespace {

struct Case {
  std::vector<Eigen::Vector3d> estimated, gt;
  Sim3 truth;  // gt = truth.Apply(estimated) for the inliers
};

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180.0 / M_PI;
}

// GT centres in a 10 m box; estimated centres in an arbitrary frame: est = truth^-1(gt + noise).
Case MakeCase(int n, double noise_sigma, const std::vector<int>& outliers, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  Case c;
  c.truth.s = 0.37;
  c.truth.R =
      Eigen::AngleAxisd(2.1, Eigen::Vector3d(0.3, -0.8, 0.5).normalized()).toRotationMatrix();
  c.truth.t = Eigen::Vector3d(12.0, -4.0, 7.5);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d g = 5.0 * Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng));
    const Eigen::Vector3d noisy =
        g + noise_sigma * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    c.gt.push_back(g);
    // Inverse similarity, written out: est = R^T (x - t) / s.
    c.estimated.push_back(c.truth.R.transpose() * (noisy - c.truth.t) / c.truth.s);
  }
  for (const int i : outliers) {
    c.estimated[i] += Eigen::Vector3d(30.0, -20.0, 25.0) * (1.0 + i);  // far away, estimated frame
  }
  return c;
}

TEST(Sim3, ApplyIsScaledRotationPlusTranslation) {
  Sim3 sim3;
  sim3.s = 2.0;
  sim3.R = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  sim3.t = Eigen::Vector3d(1, 0, 0);
  // (1, 0, 0) -> R: (0, 1, 0) -> x2: (0, 2, 0) -> +t: (1, 2, 0).
  EXPECT_LT((sim3.Apply(Eigen::Vector3d(1, 0, 0)) - Eigen::Vector3d(1, 2, 0)).norm(), 1e-12);
}

TEST(AlignCentres, ExactSimilarityIsRecoveredExactly) {
  const Case c = MakeCase(8, 0.0, {}, 1);
  const AlignmentResult result = AlignCentres(c.estimated, c.gt);
  EXPECT_NEAR(result.sim3.s, c.truth.s, 1e-10);
  EXPECT_LT(AngleDeg(result.sim3.R, c.truth.R), 1e-7);
  EXPECT_LT((result.sim3.t - c.truth.t).norm(), 1e-9);
  EXPECT_EQ(result.num_inliers, 8);
  for (const double r : result.residuals) EXPECT_LT(r, 1e-9);
}

TEST(AlignCentres, RecoversNoisySimilarityDespiteGrossOutliers) {
  // 1 cm noise on a 10 m scene, two centres tens of metres off.
  const Case c = MakeCase(25, 0.01, {3, 17}, 2);
  AlignmentOptions options;
  options.inlier_threshold_fraction = 0.05;  // about 0.25 m here
  const AlignmentResult result = AlignCentres(c.estimated, c.gt, options);
  EXPECT_NEAR(result.sim3.s / c.truth.s, 1.0, 2e-3);
  EXPECT_LT(AngleDeg(result.sim3.R, c.truth.R), 0.1);
  // Translation error at the scene: compare where both map the estimated centroid.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& e : c.estimated) mean += e;
  mean /= c.estimated.size();
  EXPECT_LT((result.sim3.Apply(mean) - c.truth.Apply(mean)).norm(), 0.02);
  EXPECT_EQ(result.num_inliers, 23);
  for (int i = 0; i < 25; ++i) EXPECT_EQ(result.inliers[i], i != 3 && i != 17) << i;
  EXPECT_GT(result.residuals[3], 10.0);
  EXPECT_GT(result.residuals[17], 10.0);
  EXPECT_GT(result.inlier_threshold, 0.1);
  EXPECT_LT(result.inlier_threshold, 0.5);
}

TEST(AlignCentres, RobustRefinementBeatsThePlainUmeyamaOnAllPoints) {
  // With the outliers included, a least-squares similarity is far off; ours is not.
  const Case c = MakeCase(12, 0.005, {0, 5}, 3);
  Eigen::Matrix3Xd src(3, 12), dst(3, 12);
  for (int i = 0; i < 12; ++i) src.col(i) = c.estimated[i], dst.col(i) = c.gt[i];
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, true);
  const double naive_scale = std::cbrt(T.topLeftCorner<3, 3>().determinant());
  EXPECT_GT(std::abs(naive_scale / c.truth.s - 1.0), 0.05);
  const AlignmentResult result = AlignCentres(c.estimated, c.gt);
  EXPECT_NEAR(result.sim3.s / c.truth.s, 1.0, 3e-3);
  EXPECT_EQ(result.num_inliers, 10);
}

TEST(AlignCentres, RandomSamplingIsDeterministicForAGivenSeed) {
  // 40 centres: more triples than max_iterations, so samples are drawn at random.
  const Case c = MakeCase(40, 0.01, {1, 2, 30}, 4);
  AlignmentOptions options;
  options.max_iterations = 200;
  const AlignmentResult a = AlignCentres(c.estimated, c.gt, options);
  const AlignmentResult b = AlignCentres(c.estimated, c.gt, options);
  EXPECT_EQ(a.sim3.s, b.sim3.s);
  EXPECT_EQ(a.sim3.R, b.sim3.R);
  EXPECT_EQ(a.sim3.t, b.sim3.t);
  EXPECT_EQ(a.inliers, b.inliers);
  EXPECT_EQ(a.num_inliers, 37);
  EXPECT_NEAR(a.sim3.s / c.truth.s, 1.0, 2e-3);
}

TEST(AlignCentres, RejectsTooFewMismatchedOrCollinearCentres) {
  const std::vector<Eigen::Vector3d> two = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0)};
  EXPECT_THROW(AlignCentres(two, two), std::invalid_argument);
  std::vector<Eigen::Vector3d> three = two;
  three.emplace_back(0, 1, 0);
  EXPECT_THROW(AlignCentres(three, two), std::invalid_argument);
  const std::vector<Eigen::Vector3d> line = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0),
                                             Eigen::Vector3d(2, 0, 0), Eigen::Vector3d(3, 0, 0)};
  EXPECT_THROW(AlignCentres(line, line), std::invalid_argument);
  // Three non-collinear points suffice.
  EXPECT_EQ(AlignCentres(three, three).num_inliers, 3);
}

}  // namespace
}  // namespace loflat
