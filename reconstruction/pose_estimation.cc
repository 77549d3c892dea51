#include "reconstruction/pose_estimation.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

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

}  // namespace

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
  const cv::Mat E = cv::findEssentialMat(points0, points1, identity, cv::RANSAC, options.confidence,
                                         threshold, 1000, ransac_mask);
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
  const cv::Mat H = cv::findHomography(points0, points1, cv::RANSAC, threshold_px, mask);
  if (H.empty()) return result;
  result.success = true;
  result.H_0to1 = cv::Matx33d(H);
  result.inliers = cv::countNonZero(mask);
  return result;
}

}  // namespace loflat
