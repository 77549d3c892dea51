#include "evaluation/pose_estimation.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <stdexcept>

#include "evaluation/relative_pose_refinement.h"

namespace loflat {
namespace {

std::vector<cv::Point2d> Normalised(const std::vector<PointMatch>& matches,
                                    const Eigen::Matrix3d& K, bool second) {
  std::vector<cv::Point2d> points;
  points.reserve(matches.size());
  for (const PointMatch& m : matches) {
    const double x = second ? m.x1 : m.x0, y = second ? m.y1 : m.y0;
    points.emplace_back((x - K(0, 2)) / K(0, 0), (y - K(1, 2)) / K(1, 1));
  }
  return points;
}

std::vector<Eigen::Vector2d> ToEigen(const std::vector<cv::Point2d>& points) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(points.size());
  for (const cv::Point2d& p : points) out.emplace_back(p.x, p.y);
  return out;
}

}  // namespace

std::string PoseEstimatorName(PoseEstimator estimator) {
  return estimator == PoseEstimator::kOpenCv ? "opencv" : "magsac";
}

PoseEstimator ParsePoseEstimator(const std::string& name) {
  if (name == "opencv") return PoseEstimator::kOpenCv;
  if (name == "magsac") return PoseEstimator::kMagsac;
  throw std::invalid_argument("unknown pose estimator '" + name + "' (opencv or magsac)");
}

PoseEstimate EstimateRelativePose(const std::vector<PointMatch>& matches, const Eigen::Matrix3d& K0,
                                  const Eigen::Matrix3d& K1, const EssentialOptions& options) {
  PoseEstimate result;
  if (matches.size() < 5) return result;
  const std::vector<cv::Point2d> points0 = Normalised(matches, K0, false);
  const std::vector<cv::Point2d> points1 = Normalised(matches, K1, true);
  // The reference code mixes fx of image 0 with fy of image 1; kept for comparable numbers.
  const double threshold = options.threshold_px / ((K0(0, 0) + K1(1, 1)) / 2.0);
  const cv::Mat identity = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat ransac_mask;
  const bool magsac = options.estimator == PoseEstimator::kMagsac;
  const int iterations = options.max_iterations > 0 ? options.max_iterations
                         : magsac                   ? 10000
                                                    : 1000;
  const cv::Mat E =
      cv::findEssentialMat(points0, points1, identity, magsac ? cv::USAC_MAGSAC : cv::RANSAC,
                           options.confidence, threshold, iterations, ransac_mask);
  if (E.empty() || E.rows % 3 != 0) return result;

  // The 5-point solver may return several stacked solutions: keep the one most points support.
  for (int row = 0; row < E.rows; row += 3) {
    cv::Mat mask = ransac_mask.clone();  // recoverPose narrows the mask it is given
    cv::Mat R, t;
    const int count =
        cv::recoverPose(E.rowRange(row, row + 3), points0, points1, identity, R, t, 1e9, mask);
    if (count > result.inliers) {
      result.success = true;
      result.inliers = count;
      cv::cv2eigen(R, result.pose.R);
      cv::cv2eigen(t, result.pose.t);
    }
  }
  if (!magsac || !result.success) return result;

  result.unrefined_pose = result.pose;
  const std::vector<Eigen::Vector2d> x0 = ToEigen(points0), x1 = ToEigen(points1);
  const std::vector<int> gate =
      SampsonInliers(x0, x1, result.pose, options.refinement_gate * threshold);
  std::vector<Eigen::Vector2d> in0, in1;
  for (const int i : gate) {
    in0.push_back(x0[i]);
    in1.push_back(x1[i]);
  }
  PoseRefinementOptions refinement;
  refinement.loss_scale = threshold;
  refinement.loss = RobustLoss::kCauchy;
  const PoseRefinementResult refined = RefineRelativePose(in0, in1, result.pose, refinement);
  result.refined = refined.refined;
  result.pose = refined.pose;
  result.refinement_points = static_cast<int>(gate.size());
  result.initial_cost = refined.initial_cost;
  result.final_cost = refined.final_cost;
  return result;
}

HomographyEstimate EstimateHomography(const std::vector<PointMatch>& matches, double threshold_px) {
  HomographyEstimate result;
  if (matches.size() < 4) return result;
  std::vector<cv::Point2d> points0, points1;
  for (const PointMatch& m : matches) {
    points0.emplace_back(m.x0, m.y0);
    points1.emplace_back(m.x1, m.y1);
  }
  cv::Mat mask;
  // OpenCV's default cap (2,000) would bind before the confidence at graf's inlier ratios.
  constexpr int kMaxIterations = 20000;
  const cv::Mat H = cv::findHomography(points0, points1, cv::RANSAC, threshold_px, mask,
                                       kMaxIterations, kRansacConfidence);
  if (H.empty()) return result;
  result.success = true;
  result.H_0to1 = cv::Matx33d(H);
  result.inliers = cv::countNonZero(mask);
  return result;
}

}  // namespace loflat
