#include "evaluation/pose_estimation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <iostream>
#include <random>

namespace loflat {
namespace {

Eigen::Matrix3d Rotation(double degrees, const Eigen::Vector3d& axis) {
  return Eigen::AngleAxisd(degrees * M_PI / 180.0, axis.normalized()).toRotationMatrix();
}

Eigen::Vector2d Project(const Eigen::Matrix3d& K, const Eigen::Vector3d& x_cam) {
  const Eigen::Vector3d p = K * x_cam;
  return p.head<2>() / p.z();
}

// Random points 4-8 units in front of camera 0, seen by both cameras inside 1024x768, with
// Gaussian pixel noise, plus a share of random (outlier) correspondences.
std::vector<PointMatch> SyntheticMatches(const Eigen::Matrix3d& K0, const Eigen::Matrix3d& K1,
                                         const RelativePose& pose, int inliers, int outliers,
                                         double noise_px, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), depth(4.0, 8.0), px(0.0, 1024.0),
      py(0.0, 768.0);
  std::normal_distribution<double> noise(0.0, noise_px);
  std::vector<PointMatch> matches;
  while (static_cast<int>(matches.size()) < inliers) {
    const double z = depth(rng);
    const Eigen::Vector3d X(u(rng) * 0.6 * z, u(rng) * 0.45 * z, z);
    const Eigen::Vector3d X1 = pose.R * X + pose.t;
    if (X1.z() <= 0.1) continue;
    const Eigen::Vector2d a = Project(K0, X), b = Project(K1, X1);
    if (b.x() < 0 || b.x() > 1023 || b.y() < 0 || b.y() > 767) continue;
    matches.push_back(
        {static_cast<float>(a.x() + noise(rng)), static_cast<float>(a.y() + noise(rng)),
         static_cast<float>(b.x() + noise(rng)), static_cast<float>(b.y() + noise(rng)), 1.0f});
  }
  for (int i = 0; i < outliers; ++i) {
    matches.push_back({static_cast<float>(px(rng)), static_cast<float>(py(rng)),
                       static_cast<float>(px(rng)), static_cast<float>(py(rng)), 0.5f});
  }
  std::shuffle(matches.begin(), matches.end(), rng);
  return matches;
}

TEST(EstimateRelativePoseTest, RecoversKnownPoseFromNoisyMatches) {
  Eigen::Matrix3d K0, K1;
  K0 << 1000, 0, 512, 0, 1010, 384, 0, 0, 1;
  K1 << 900, 0, 500, 0, 905, 390, 0, 0, 1;
  std::mt19937 rng(7);
  for (const RelativePose& gt : {RelativePose{Rotation(12.0, {0.1, 1, 0}), {-1.0, 0.1, 0.2}},
                                 RelativePose{Rotation(5.0, {1, 0.3, 0.2}), {0.2, -0.6, -0.3}}}) {
    const std::vector<PointMatch> matches = SyntheticMatches(K0, K1, gt, 400, 100, 0.3, rng);
    const PoseEstimate estimate = EstimateRelativePose(matches, K0, K1);
    ASSERT_TRUE(estimate.success);
    EXPECT_GT(estimate.inliers, 300);
    EXPECT_LT(estimate.inliers, 480);  // the outliers are mostly rejected
    EXPECT_NEAR(estimate.pose.t.norm(), 1.0, 1e-9);
    EXPECT_LT(RotationErrorDeg(estimate.pose.R, gt.R), 0.2);
    EXPECT_LT(TranslationErrorDeg(estimate.pose.t, gt.t), 1.0);
    // recoverPose resolves the twisted pair and the sign: t points the right way.
    EXPECT_GT(estimate.pose.t.dot(gt.t.normalized()), 0.99);
  }
}

// fx != fy (rgbd_room: 518 / 519; here far apart so that a swap or a shared focal shows): each
// axis must be normalised by its own focal length.
TEST(EstimateRelativePoseTest, NonSquarePixelsAreNormalisedPerAxis) {
  Eigen::Matrix3d K0, K1, K0_swapped;
  K0 << 600, 0, 500, 0, 900, 380, 0, 0, 1;
  K1 << 700, 0, 520, 0, 500, 370, 0, 0, 1;
  K0_swapped << 900, 0, 500, 0, 600, 380, 0, 0, 1;
  std::mt19937 rng(11);
  const RelativePose gt{Rotation(10.0, {0.2, 1, 0.1}), {-1.0, 0.2, 0.3}};
  const std::vector<PointMatch> matches = SyntheticMatches(K0, K1, gt, 300, 0, 0.0, rng);
  const PoseEstimate estimate = EstimateRelativePose(matches, K0, K1);
  ASSERT_TRUE(estimate.success);
  EXPECT_LT(PoseErrorDeg(estimate.pose, gt), 0.05);
  EXPECT_GT(estimate.inliers, 290);
  const PoseEstimate swapped = EstimateRelativePose(matches, K0_swapped, K1);
  EXPECT_TRUE(!swapped.success || PoseErrorDeg(swapped.pose, gt) > 1.0);
}

TEST(EstimateRelativePoseTest, FewerThanFiveMatchesFail) {
  const std::vector<PointMatch> four(4, PointMatch{1, 2, 3, 4, 1});
  EXPECT_FALSE(
      EstimateRelativePose(four, Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity()).success);
  EXPECT_FALSE(
      EstimateRelativePose({}, Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity()).success);
}

TEST(EstimateRelativePoseTest, MagsacRefinedIsAtLeastAsGoodAsTheOpenCvProtocol) {
  Eigen::Matrix3d K0, K1;
  K0 << 1000, 0, 512, 0, 1010, 384, 0, 0, 1;
  K1 << 900, 0, 500, 0, 905, 390, 0, 0, 1;
  EssentialOptions magsac;
  magsac.estimator = PoseEstimator::kMagsac;
  double sum_magsac = 0, sum_unrefined = 0, sum_opencv = 0;
  int runs = 0;
  for (int seed = 1; seed <= 4; ++seed) {
    std::mt19937 rng(seed);
    for (const RelativePose& gt : {RelativePose{Rotation(12.0, {0.1, 1, 0}), {-1.0, 0.1, 0.2}},
                                   RelativePose{Rotation(20.0, {0.3, 1, 0.2}), {1.0, -0.2, 0.5}}}) {
      // 0.5 px noise and 30% outliers.
      const std::vector<PointMatch> matches = SyntheticMatches(K0, K1, gt, 280, 120, 0.5, rng);
      const PoseEstimate refined = EstimateRelativePose(matches, K0, K1, magsac);
      const PoseEstimate opencv = EstimateRelativePose(matches, K0, K1);
      ASSERT_TRUE(refined.success && opencv.success);
      EXPECT_TRUE(refined.refined);
      EXPECT_FALSE(opencv.refined);
      EXPECT_GT(refined.refinement_points, 240);
      EXPECT_LT(refined.refinement_points, 310);
      EXPECT_LT(refined.final_cost, refined.initial_cost);
      EXPECT_NEAR(refined.pose.t.norm(), 1.0, 1e-9);
      EXPECT_GT(refined.pose.t.dot(gt.t.normalized()), 0.99);  // recoverPose's sign is kept
      EXPECT_LT(PoseErrorDeg(refined.pose, gt), 1.0);
      sum_magsac += PoseErrorDeg(refined.pose, gt);
      sum_unrefined += PoseErrorDeg(refined.unrefined_pose, gt);
      sum_opencv += PoseErrorDeg(opencv.pose, gt);
      ++runs;
    }
  }
  std::cout << "mean pose error over " << runs << " scenes (deg): magsac+refinement "
            << sum_magsac / runs << ", magsac alone " << sum_unrefined / runs << ", opencv "
            << sum_opencv / runs << "\n";
  EXPECT_LE(sum_magsac, sum_opencv);
  EXPECT_LE(sum_magsac, sum_unrefined);
}

TEST(PoseEstimatorTest, NamesRoundTrip) {
  for (const PoseEstimator e : {PoseEstimator::kOpenCv, PoseEstimator::kMagsac}) {
    EXPECT_EQ(ParsePoseEstimator(PoseEstimatorName(e)), e);
  }
  EXPECT_EQ(PoseEstimatorName(PoseEstimator::kMagsac), "magsac");
  EXPECT_THROW(ParsePoseEstimator("both"), std::invalid_argument);
}

TEST(EstimateHomographyTest, RecoversKnownHomography) {
  const cv::Matx33d H_gt(0.88, 0.31, -39.4, -0.18, 0.94, 153.2, 2e-4, -1.6e-5, 1.0);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> px(0.0, 800.0), py(0.0, 640.0);
  std::normal_distribution<double> noise(0.0, 0.3);
  std::vector<PointMatch> matches;
  for (int i = 0; i < 300; ++i) {
    const cv::Vec3d x0(px(rng), py(rng), 1.0), x1 = H_gt * x0;
    matches.push_back({static_cast<float>(x0[0] + noise(rng)),
                       static_cast<float>(x0[1] + noise(rng)),
                       static_cast<float>(x1[0] / x1[2] + noise(rng)),
                       static_cast<float>(x1[1] / x1[2] + noise(rng)), 1.0f});
  }
  for (int i = 0; i < 100; ++i) {
    matches.push_back({static_cast<float>(px(rng)), static_cast<float>(py(rng)),
                       static_cast<float>(px(rng)), static_cast<float>(py(rng)), 1.0f});
  }
  const HomographyEstimate estimate = EstimateHomography(matches);
  ASSERT_TRUE(estimate.success);
  EXPECT_GE(estimate.inliers, 295);
  EXPECT_LT(estimate.inliers, 320);
  EXPECT_LT(MeanCornerError(estimate.H_0to1, H_gt, {800, 640}), 1.0);
  matches.resize(3);
  EXPECT_FALSE(EstimateHomography(matches).success);
}

}  // namespace
}  // namespace loflat
