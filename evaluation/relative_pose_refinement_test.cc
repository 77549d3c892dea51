#include "evaluation/relative_pose_refinement.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <random>

namespace loflat {
namespace {

constexpr double kFocal = 1000.0;  // normalised = pixels / kFocal (principal point removed)

Eigen::Matrix3d Rotation(double degrees, const Eigen::Vector3d& axis) {
  return Eigen::AngleAxisd(degrees * M_PI / 180.0, axis.normalized()).toRotationMatrix();
}

// Independent of pose_metrics.cc: the quaternion angle of R_est R_gt^T and atan2 of the
// translation directions (folded, E fixes t only up to sign).
double RotationAngleDeg(const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt) {
  const Eigen::Quaterniond q(R_est * R_gt.transpose());
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())) * 180.0 / M_PI;
}
double DirectionAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double angle = std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
  return std::min(angle, 180.0 - angle);
}
double PoseAngleDeg(const RelativePose& estimate, const RelativePose& gt) {
  return std::max(RotationAngleDeg(estimate.R, gt.R), DirectionAngleDeg(estimate.t, gt.t));
}

struct Correspondences {
  std::vector<Eigen::Vector2d> x0, x1;  // normalised
};

// Points 4-8 units in front of camera 0 seen by both 1000x750 px views (focal 1000), Gaussian
// pixel noise, then `outliers` random pairs; shuffled.
Correspondences SyntheticScene(const RelativePose& pose, int inliers, int outliers, double noise_px,
                               std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), depth(4.0, 8.0), side(-0.5, 0.5);
  std::normal_distribution<double> noise(0.0, noise_px / kFocal);
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> pairs;
  while (static_cast<int>(pairs.size()) < inliers) {
    const double z = depth(rng);
    const Eigen::Vector3d X(u(rng) * 0.5 * z, u(rng) * 0.375 * z, z);
    const Eigen::Vector3d X1 = pose.R * X + pose.t;
    if (X1.z() < 0.5) continue;
    const Eigen::Vector2d a = X.hnormalized(), b = X1.hnormalized();
    if (std::abs(b.x()) > 0.5 || std::abs(b.y()) > 0.375) continue;
    pairs.emplace_back(a + Eigen::Vector2d(noise(rng), noise(rng)),
                       b + Eigen::Vector2d(noise(rng), noise(rng)));
  }
  for (int i = 0; i < outliers; ++i) {
    pairs.emplace_back(Eigen::Vector2d(side(rng), 0.75 * side(rng)),
                       Eigen::Vector2d(side(rng), 0.75 * side(rng)));
  }
  std::shuffle(pairs.begin(), pairs.end(), rng);
  Correspondences c;
  for (const auto& [a, b] : pairs) {
    c.x0.push_back(a);
    c.x1.push_back(b);
  }
  return c;
}

std::vector<cv::Point2d> ToCv(const std::vector<Eigen::Vector2d>& points) {
  std::vector<cv::Point2d> out;
  for (const Eigen::Vector2d& p : points) out.emplace_back(p.x(), p.y());
  return out;
}

struct OpenCvPose {
  bool success = false;
  RelativePose pose;
  std::vector<int> inliers;  // indices recoverPose kept
};

// findEssentialMat + recoverPose on normalised points (what pose_estimation.cc does), written
// here again so that this test needs no LibTorch.
OpenCvPose OpenCvEstimate(const Correspondences& c, int method) {
  const std::vector<cv::Point2d> p0 = ToCv(c.x0), p1 = ToCv(c.x1);
  const cv::Mat I = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat mask;
  const cv::Mat E = cv::findEssentialMat(p0, p1, I, method, 0.99999, 0.5 / kFocal, 1000, mask);
  OpenCvPose best;
  int best_count = 0;
  for (int row = 0; row + 3 <= E.rows; row += 3) {
    cv::Mat m = mask.clone(), R, t;
    const int count = cv::recoverPose(E.rowRange(row, row + 3), p0, p1, I, R, t, 1e9, m);
    if (count <= best_count) continue;
    best_count = count;
    best.success = true;
    cv::cv2eigen(R, best.pose.R);
    cv::cv2eigen(t, best.pose.t);
    best.inliers.clear();
    for (int i = 0; i < m.rows; ++i) {
      if (m.at<uchar>(i)) best.inliers.push_back(i);
    }
  }
  return best;
}

TEST(EssentialFromPoseTest, ExactCorrespondencesSatisfyTheEpipolarConstraint) {
  const RelativePose pose{Rotation(20.0, {0.2, 1, 0.1}), {0.7, -0.2, 0.3}};
  const Eigen::Matrix3d E = EssentialFromPose(pose);
  for (const Eigen::Vector3d& X : {Eigen::Vector3d(0.3, -0.2, 5.0), Eigen::Vector3d(-1, 0.5, 7)}) {
    const Eigen::Vector3d X1 = pose.R * X + pose.t;
    // x1^T [t]x R x0 = (X1 / z1) . (t x (X1 - t)) / z0 = 0: coplanarity of t, X1 and R X.
    EXPECT_NEAR(X1.hnormalized().homogeneous().dot(E * X.hnormalized().homogeneous()), 0.0, 1e-12);
    EXPECT_NEAR(SampsonDistance(E, X.hnormalized(), X1.hnormalized()), 0.0, 1e-12);
  }
  // Singular values of an essential matrix with |t| = s: (s, s, 0).
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3d>(E).singularValues();
  EXPECT_NEAR(sv(0), pose.t.norm(), 1e-12);
  EXPECT_NEAR(sv(1), pose.t.norm(), 1e-12);
  EXPECT_NEAR(sv(2), 0.0, 1e-12);
}

TEST(SampsonDistanceTest, IsTheLengthOfTheFirstOrderCorrection) {
  // The Sampson distance is |delta| for the smallest 4-vector delta that zeroes the linearised
  // constraint; applying that delta must leave a residual of second order only.
  const RelativePose pose{Rotation(10.0, {0, 1, 0.3}), {-1.0, 0.1, 0.2}};
  const Eigen::Matrix3d E = EssentialFromPose(pose);
  const Eigen::Vector3d X(0.4, 0.3, 6.0), X1 = pose.R * X + pose.t;
  const Eigen::Vector2d x0 = X.hnormalized() + Eigen::Vector2d(1.5e-4, -0.7e-4);
  const Eigen::Vector2d x1 = X1.hnormalized() + Eigen::Vector2d(-0.4e-4, 2.0e-4);
  const auto constraint = [&E](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return b.homogeneous().dot(E * a.homogeneous());
  };
  const double e = constraint(x0, x1);
  // Gradient of e with respect to (x0, y0, x1, y1).
  const Eigen::Vector3d Etx1 = E.transpose() * x1.homogeneous(), Ex0 = E * x0.homogeneous();
  const Eigen::Vector4d J(Etx1(0), Etx1(1), Ex0(0), Ex0(1));
  const Eigen::Vector4d delta = -e * J / J.squaredNorm();
  const double d = SampsonDistance(E, x0, x1);
  EXPECT_NEAR(std::abs(d), delta.norm(), 1e-15);
  EXPECT_GT(std::abs(d), 1e-5);  // the perturbation was not along the epipolar lines
  EXPECT_LT(std::abs(constraint(x0 + delta.head<2>(), x1 + delta.tail<2>())), 1e-3 * std::abs(e));
  // Sign follows x1^T E x0.
  EXPECT_EQ(d > 0, e > 0);
}

TEST(RefineRelativePoseTest, ConvergesToTheTruthOnExactPointsFromAPerturbedStart) {
  const RelativePose gt{Rotation(15.0, {0.1, 1, 0}), Eigen::Vector3d(-1.0, 0.1, 0.2).normalized()};
  std::mt19937 rng(11);
  const Correspondences c = SyntheticScene(gt, 60, 0, 0.0, rng);
  RelativePose start{Rotation(1.0, {1, 0.5, 0}) * gt.R,
                     3.0 * (gt.t + Eigen::Vector3d(0.03, -0.05, 0.02))};  // any length
  const PoseRefinementResult r =
      RefineRelativePose(c.x0, c.x1, start, {0.5 / kFocal, RobustLoss::kCauchy, 100});
  ASSERT_TRUE(r.refined);
  EXPECT_GT(PoseAngleDeg(start, gt), 1.0);
  EXPECT_LT(RotationAngleDeg(r.pose.R, gt.R), 1e-5);
  EXPECT_LT(DirectionAngleDeg(r.pose.t, gt.t), 1e-5);
  EXPECT_NEAR(r.pose.t.norm(), 1.0, 1e-12);
  EXPECT_GT(r.pose.t.dot(gt.t), 0.0);  // the start's side of the sign ambiguity
  EXPECT_LT(r.final_cost, 1e-12 * r.initial_cost);
  // Reported costs are the documented function of the pose.
  EXPECT_NEAR(r.initial_cost, RobustSampsonCost(c.x0, c.x1, start, 0.5 / kFocal),
              1e-9 * r.initial_cost);
}

TEST(RefineRelativePoseTest, ImprovesMagsacOnNoisyScenesWithOutliers) {
  const std::vector<RelativePose> poses = {
      {Rotation(12.0, {0.1, 1, 0}), {-1.0, 0.1, 0.2}},
      {Rotation(6.0, {1, 0.3, 0.2}), {0.2, -0.6, -0.3}},
      {Rotation(25.0, {0.2, 1, 0.4}), {1.0, 0.0, 0.4}},
  };
  const double threshold = 0.5 / kFocal;  // the RANSAC threshold, also the loss scale
  double sum_refined = 0, sum_magsac = 0, sum_ransac = 0;
  int runs = 0;
  for (int seed = 1; seed <= 4; ++seed) {
    for (const RelativePose& gt : poses) {
      std::mt19937 rng(100 + seed);
      const Correspondences c = SyntheticScene(gt, 210, 90, 0.5, rng);  // 30% outliers
      const OpenCvPose magsac = OpenCvEstimate(c, cv::USAC_MAGSAC);
      const OpenCvPose ransac = OpenCvEstimate(c, cv::RANSAC);
      ASSERT_TRUE(magsac.success && ransac.success);
      Correspondences in;
      const std::vector<int> inliers = SampsonInliers(c.x0, c.x1, magsac.pose, 3 * threshold);
      for (const int i : inliers) {
        in.x0.push_back(c.x0[i]);
        in.x1.push_back(c.x1[i]);
      }
      // The gate keeps most true inliers (0.5 px noise) and few of the 90 random pairs.
      EXPECT_GT(inliers.size(), 180u);
      EXPECT_LT(inliers.size(), 225u);
      const PoseRefinementResult r = RefineRelativePose(in.x0, in.x1, magsac.pose, {threshold});
      ASSERT_TRUE(r.refined);
      // The cost decreased, by Ceres' account and by this test's own evaluation.
      EXPECT_LT(r.final_cost, r.initial_cost);
      EXPECT_LT(RobustSampsonCost(in.x0, in.x1, r.pose, threshold),
                RobustSampsonCost(in.x0, in.x1, magsac.pose, threshold));
      EXPECT_NEAR(r.final_cost, RobustSampsonCost(in.x0, in.x1, r.pose, threshold),
                  1e-9 * r.final_cost);
      EXPECT_LT(RotationAngleDeg(r.pose.R, gt.R), 0.3) << "seed " << seed;
      EXPECT_LT(DirectionAngleDeg(r.pose.t, gt.t), 2.0) << "seed " << seed;
      sum_refined += PoseAngleDeg(r.pose, gt);
      sum_magsac += PoseAngleDeg(magsac.pose, gt);
      sum_ransac += PoseAngleDeg(ransac.pose, gt);
      ++runs;
    }
  }
  std::cout << "mean pose error over " << runs << " scenes (deg): refined " << sum_refined / runs
            << ", MAGSAC " << sum_magsac / runs << ", OpenCV RANSAC " << sum_ransac / runs << "\n";
  // Clearly better than its starting point (a no-op would fail), and than OpenCV's RANSAC.
  EXPECT_LT(sum_refined, 0.85 * sum_magsac);
  EXPECT_LE(sum_refined, sum_ransac);
}

TEST(RefineRelativePoseTest, KeepsTheInitialPoseWithTooFewPointsAndChecksInputs) {
  const RelativePose initial{Rotation(5.0, {0, 1, 0}), {2.0, 0.0, 0.0}};
  const std::vector<Eigen::Vector2d> four(4, Eigen::Vector2d(0.1, 0.2));
  const PoseRefinementResult r = RefineRelativePose(four, four, initial);
  EXPECT_FALSE(r.refined);
  EXPECT_TRUE(r.pose.R.isApprox(initial.R));
  EXPECT_TRUE(r.pose.t.isApprox(Eigen::Vector3d(1, 0, 0)));
  const std::vector<Eigen::Vector2d> five(5, Eigen::Vector2d(0.1, 0.2));
  EXPECT_THROW(RefineRelativePose(four, five, initial), std::invalid_argument);
  EXPECT_THROW(RobustSampsonCost(five, five, initial, 0.0), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
