// Robust two-view geometry from point matches with OpenCV: the relative pose of spec 4.3
// (essential matrix RANSAC at 0.5 px over the focal length, then recoverPose), a stronger
// MAGSAC++ estimate refined on the Sampson error, and a RANSAC homography for planar scenes.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "evaluation/pose_metrics.h"
#include "inference/pair_matcher.h"

namespace loflat {

enum class PoseEstimator {
  kOpenCv,  // spec 4.3: cv::findEssentialMat with cv::RANSAC, recoverPose (the headline figures)
  // cv::USAC_MAGSAC at the same threshold and confidence, recoverPose, then a Ceres refinement
  // of (R, t) on the robust Sampson error (relative_pose_refinement.h)
  kMagsac,
};

// "opencv" or "magsac".
std::string PoseEstimatorName(PoseEstimator estimator);
// Inverse of PoseEstimatorName; throws std::invalid_argument for another name.
PoseEstimator ParsePoseEstimator(const std::string& name);

// The RANSAC confidence of both protocols (essential matrix and homography). With OpenCV's
// default (0.995) RANSAC stops after a few dozen samples at graf's inlier ratios, and matches
// that differ by float rounding gave 2,096 or 1,845 inliers and AUC@3 38.5 or 28.4 for one matcher.
constexpr double kRansacConfidence = 0.99999;

struct EssentialOptions {
  double threshold_px = 0.5;  // RANSAC threshold in pixels, divided by the mean focal length
  // RANSAC confidence; OpenCV's default iteration cap is kept
  double confidence = kRansacConfidence;
  PoseEstimator estimator = PoseEstimator::kOpenCv;
  // Iteration cap of findEssentialMat; <= 0: 1000 (OpenCV's default, the spec's) for kOpenCv
  // and 10000 (the reference config's unused RANSAC_MAX_ITERS) for kMagsac, which would
  // otherwise stop early on pairs with few inliers.
  int max_iterations = 0;
  // kMagsac: refine on the matches whose Sampson distance to the MAGSAC pose is below this many
  // thresholds (MAGSAC's own mask at 0.5 px drops inliers as noisy as the threshold, and with it
  // the refinement gained nothing on synthetic scenes); the Cauchy loss at the threshold
  // down-weights what the wider gate lets in.
  double refinement_gate = 3.0;
};

struct PoseEstimate {
  bool success = false;  // false: fewer than 5 matches, no E, or no solution in front
  RelativePose pose;     // x_1 = R x_0 + t, |t| = 1 (kMagsac: the refined pose)
  int inliers = 0;       // points recoverPose kept with the chosen solution
  // kMagsac only: the pose before refinement, the points refined on and the robust Sampson
  // cost (0.5 sum log(1 + (d / threshold)^2)) before and after. refined = false: too few points
  // or an unusable solve, and pose = unrefined_pose.
  bool refined = false;
  RelativePose unrefined_pose;
  int refinement_points = 0;
  double initial_cost = 0, final_cost = 0;
};

// Matches in original pixels; K0, K1 the original intrinsics. Points are normalised with their
// own intrinsics; the threshold in normalised units is threshold_px / ((K0(0,0) + K1(1,1)) / 2).
PoseEstimate EstimateRelativePose(const std::vector<PointMatch>& matches, const Eigen::Matrix3d& K0,
                                  const Eigen::Matrix3d& K1, const EssentialOptions& options = {});

struct HomographyEstimate {
  bool success = false;  // false: fewer than 4 matches or no H found
  cv::Matx33d H_0to1 = cv::Matx33d::eye();
  int inliers = 0;
};

// cv::findHomography with RANSAC at `threshold_px` (reprojection error in image 1), confidence
// kRansacConfidence.
HomographyEstimate EstimateHomography(const std::vector<PointMatch>& matches,
                                      double threshold_px = 3.0);

}  // namespace loflat
