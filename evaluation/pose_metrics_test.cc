#include "evaluation/pose_metrics.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>

namespace loflat {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Eigen::Matrix3d Rotation(double degrees, const Eigen::Vector3d& axis) {
  return Eigen::AngleAxisd(degrees * M_PI / 180.0, axis.normalized()).toRotationMatrix();
}

TEST(ErrorAucTest, MatchesHandComputedExample) {
  // Sorted with 0 prepended: e = 0, 1, 3, 7, inf; recall = 0, .25, .5, .75, 1.
  // T = 5: (0,0) (1,.25) (3,.5) (5,.5): .125 + .75 + 1 = 1.875 -> 0.375.
  // T = 10: (0,0) (1,.25) (3,.5) (7,.75) (10,.75): .125 + .75 + 2.5 + 2.25 = 5.625 -> 0.5625.
  const std::vector<double> aucs = ErrorAuc({7.0, 1.0, kInf, 3.0}, {5.0, 10.0});
  ASSERT_EQ(aucs.size(), 2u);
  EXPECT_NEAR(aucs[0], 0.375, 1e-12);
  EXPECT_NEAR(aucs[1], 0.5625, 1e-12);
}

TEST(ErrorAucTest, ErrorAtThresholdIsNotRecalledAndFailuresNeverCount) {
  EXPECT_NEAR(ErrorAuc({5.0}, {5.0})[0], 0.0, 1e-12);
  // e = 0, 1; recall 0, 1: .5 + 1 = 1.5 over T = 2.
  EXPECT_NEAR(ErrorAuc({1.0}, {2.0})[0], 0.75, 1e-12);
  EXPECT_NEAR(ErrorAuc({kInf, kInf}, {20.0})[0], 0.0, 1e-12);
  EXPECT_NEAR(ErrorAuc({std::nan("")}, {20.0})[0], 0.0, 1e-12);
  EXPECT_NEAR(ErrorAuc({}, {5.0})[0], 0.0, 1e-12);
  EXPECT_NEAR(ErrorAuc({0.0, 0.0}, {5.0})[0], 1.0, 1e-12);
  EXPECT_THROW(ErrorAuc({1.0}, {0.0}), std::invalid_argument);
}

TEST(PoseErrorTest, RotationErrorIsTheRelativeAngle) {
  const Eigen::Matrix3d base = Rotation(40.0, {1, 2, 3});
  EXPECT_NEAR(RotationErrorDeg(base, base), 0.0, 1e-6);
  EXPECT_NEAR(RotationErrorDeg(base * Rotation(3.0, {0, 1, 1}), base), 3.0, 1e-9);
  EXPECT_NEAR(RotationErrorDeg(Rotation(7.0, {0, 0, 1}), Eigen::Matrix3d::Identity()), 7.0, 1e-9);
  EXPECT_NEAR(RotationErrorDeg(Rotation(180.0, {1, 0, 0}), Eigen::Matrix3d::Identity()), 180.0,
              1e-6);
}

TEST(PoseErrorTest, TranslationErrorFoldsTheSign) {
  const Eigen::Vector3d t_gt(1, 0, 0);
  const Eigen::Vector3d t30(std::cos(M_PI / 6), std::sin(M_PI / 6), 0);
  EXPECT_NEAR(TranslationErrorDeg(5.0 * t30, t_gt), 30.0, 1e-9);
  EXPECT_NEAR(TranslationErrorDeg(-t30, t_gt), 30.0, 1e-9);  // 150 degrees folded
  EXPECT_NEAR(TranslationErrorDeg(-t_gt, t_gt), 0.0, 1e-9);
  EXPECT_NEAR(TranslationErrorDeg({0, 0, 2}, t_gt), 90.0, 1e-9);
  EXPECT_EQ(TranslationErrorDeg(Eigen::Vector3d::Zero(), t_gt), kInf);
}

TEST(PoseErrorTest, PoseErrorIsTheLargerOfBoth) {
  RelativePose gt{Rotation(20.0, {0, 1, 0}), {1, 0, 0}};
  RelativePose estimate{gt.R * Rotation(2.0, {1, 0, 0}),
                        {std::cos(M_PI / 36), std::sin(M_PI / 36), 0}};  // t off by 5
  EXPECT_NEAR(PoseErrorDeg(estimate, gt), 5.0, 1e-9);
  estimate.R = gt.R * Rotation(8.0, {1, 0, 0});
  EXPECT_NEAR(PoseErrorDeg(estimate, gt), 8.0, 1e-9);
}

TEST(RelativePoseTest, MapsCameraZeroFrameToCameraOneFrame) {
  SceneCamera c0, c1;
  c0.R = Rotation(25.0, {1, -2, 0.5});
  c0.t = {0.3, -1.0, 2.0};
  c1.R = Rotation(-60.0, {0.2, 1, 0.1});
  c1.t = {-1.5, 0.4, 0.7};
  const RelativePose rel = RelativeGroundTruthPose(c0, c1);
  for (const Eigen::Vector3d& X :
       {Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(-4, 0.5, 9), Eigen::Vector3d(0, 0, 0)}) {
    const Eigen::Vector3d x0 = c0.R * X + c0.t, x1 = c1.R * X + c1.t;
    EXPECT_LT((rel.R * x0 + rel.t - x1).norm(), 1e-12);
  }
  const RelativePose self = RelativeGroundTruthPose(c0, c0);
  EXPECT_LT((self.R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_LT(self.t.norm(), 1e-12);
}

TEST(MeanCornerErrorTest, MeasuresCornerDisplacement) {
  const cv::Matx33d H_gt(1.1, 0.05, 10, -0.02, 0.95, 4, 1e-4, 2e-4, 1);
  const cv::Matx33d shift(1, 0, 3, 0, 1, 4, 0, 0, 1);
  EXPECT_NEAR(MeanCornerError(H_gt, H_gt, {800, 640}), 0.0, 1e-9);
  EXPECT_NEAR(MeanCornerError(shift * H_gt, H_gt, {800, 640}), 5.0, 1e-9);
  // A 1-row image has corners (0, 0) and (799, 0) twice; only x = 799 moves, by 8 px: mean 4.
  const cv::Matx33d identity = cv::Matx33d::eye();
  const cv::Matx33d stretch(1 + 8.0 / 799.0, 0, 0, 0, 1, 0, 0, 0, 1);
  EXPECT_NEAR(MeanCornerError(stretch, identity, {800, 1}), 4.0, 1e-9);
  const cv::Matx33d degenerate(1, 0, 0, 0, 1, 0, 0, 0, 0);
  EXPECT_EQ(MeanCornerError(degenerate, identity, {800, 640}), kInf);
}

}  // namespace
}  // namespace loflat
