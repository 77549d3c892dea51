// Error measures of the relative-pose and homography benchmarks (LOFLAT_SPEC.md section 4.4).
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "evaluation/scene_cameras.h"

namespace loflat {

// x_1 = R x_0 + t between the camera frames of two images.
struct RelativePose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
};

// T_0to1 = T_1 inv(T_0) from two world-to-camera poses.
RelativePose RelativeGroundTruthPose(const SceneCamera& camera0, const SceneCamera& camera1);

// Angle of R_est^T R_gt in degrees.
double RotationErrorDeg(const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt);

// Angle between the translation directions in degrees, folded to [0, 90] because an essential
// matrix fixes t only up to sign. Infinity if either vector is zero (no direction to compare).
double TranslationErrorDeg(const Eigen::Vector3d& t_est, const Eigen::Vector3d& t_gt);

// max(rotation error, translation error): the per-pair pose error of the spec.
double PoseErrorDeg(const RelativePose& estimate, const RelativePose& ground_truth);

// Area under the recall-error curve up to each threshold, divided by the threshold, in [0, 1]
// (spec 4.4): errors sorted with 0 prepended, recall k/N over all N errors, trapezoids up to the
// threshold. Non-finite errors (failures) count in N but never as recalled.
std::vector<double> ErrorAuc(const std::vector<double>& errors,
                             const std::vector<double>& thresholds);

// Mean distance in pixels between the four corners of image 0 (size `image0`, pixel centres at
// integers: (0, 0) .. (w - 1, h - 1)) mapped by the estimated and by the ground-truth H.
// Infinity if a corner maps to infinity under the estimate.
double MeanCornerError(const cv::Matx33d& H_est, const cv::Matx33d& H_gt, cv::Size image0);

}  // namespace loflat
