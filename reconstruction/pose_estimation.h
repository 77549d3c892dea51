// Robust two-view geometry from point matches with OpenCV: the relative pose of spec 4.3
// (essential matrix RANSAC at 0.5 px over the focal length, then recoverPose) and a RANSAC
// homography for planar scenes.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "matcher/pair_matcher.h"
#include "reconstruction/pose_metrics.h"

namespace loflat {

struct EssentialOptions {
  double threshold_px = 0.5;    // RANSAC threshold in pixels, divided by the mean focal length
  double confidence = 0.99999;  // RANSAC confidence; OpenCV's default iteration cap is kept
};

struct PoseEstimate {
  bool success = false;  // false: fewer than 5 matches, no E, or no solution in front
  RelativePose pose;     // x_1 = R x_0 + t, |t| = 1
  int inliers = 0;       // points recoverPose kept with the chosen solution
};

// Matches in original pixels; K0, K1 the original intrinsics.
PoseEstimate EstimateRelativePose(const std::vector<PointMatch>& matches, const Eigen::Matrix3d& K0,
                                  const Eigen::Matrix3d& K1, const EssentialOptions& options = {});

struct HomographyEstimate {
  bool success = false;  // false: fewer than 4 matches or no H found
  cv::Matx33d H_0to1 = cv::Matx33d::eye();
  int inliers = 0;
};

// cv::findHomography with RANSAC at `threshold_px` (reprojection error in image 1).
HomographyEstimate EstimateHomography(const std::vector<PointMatch>& matches,
                                      double threshold_px = 3.0);

}  // namespace loflat
