// Non-linear refinement of a calibrated relative pose (R, t) on inlier correspondences: robust
// Sampson error, R on the quaternion manifold, t on the unit sphere (Ceres). No LibTorch here:
// Ceres pulls in ATLAS's BLAS on Debian, so binaries that also run LibTorch link OpenBLAS first.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "evaluation/pose_metrics.h"

namespace loflat {

// E = [t]_x R, so that x1^T E x0 = 0 for x_1 = R x_0 + t (homogeneous normalised coordinates).
Eigen::Matrix3d EssentialFromPose(const RelativePose& pose);

// Signed Sampson distance of a correspondence of normalised points under E (first-order
// geometric distance to the epipolar constraint, in normalised units). 0 for a degenerate E.
double SampsonDistance(const Eigen::Matrix3d& E, const Eigen::Vector2d& x0,
                       const Eigen::Vector2d& x1);

enum class RobustLoss {
  kCauchy,  // rho(r^2) = log(1 + r^2): far outliers have a vanishing say
  kHuber,   // quadratic up to the scale, linear beyond
};

struct PoseRefinementOptions {
  // Loss scale in normalised units: residuals beyond it count less and less. Callers use the
  // RANSAC threshold (0.5 px / focal).
  double loss_scale = 1e-3;
  RobustLoss loss = RobustLoss::kCauchy;
  int max_iterations = 50;
};

struct PoseRefinementResult {
  bool refined = false;  // false: fewer than 5 points or an unusable solve; pose = initial
  RelativePose pose;     // |t| = 1, t on the same side as the initial t
  // 0.5 sum rho((d_i / s)^2), s = loss_scale, d_i the Sampson distances (RobustSampsonCost).
  double initial_cost = 0, final_cost = 0;
  int iterations = 0;
};

// Minimises the robust Sampson cost over (R, t) starting from `initial` (t of any non-zero
// length). x0[i] <-> x1[i] are normalised coordinates ((x - cx) / fx, (y - cy) / fy).
PoseRefinementResult RefineRelativePose(const std::vector<Eigen::Vector2d>& x0,
                                        const std::vector<Eigen::Vector2d>& x1,
                                        const RelativePose& initial,
                                        const PoseRefinementOptions& options = {});

// Indices i with |SampsonDistance(E(pose), x0[i], x1[i])| < max_distance: the points to refine
// on. A gate of a few RANSAC thresholds around the RANSAC pose keeps the inliers that a tight
// threshold (0.5 px, about the matching noise) cuts off; the robust loss tames the rest.
std::vector<int> SampsonInliers(const std::vector<Eigen::Vector2d>& x0,
                                const std::vector<Eigen::Vector2d>& x1, const RelativePose& pose,
                                double max_distance);

// The cost RefineRelativePose minimises, for a given pose.
double RobustSampsonCost(const std::vector<Eigen::Vector2d>& x0,
                         const std::vector<Eigen::Vector2d>& x1, const RelativePose& pose,
                         double loss_scale, RobustLoss loss = RobustLoss::kCauchy);

}  // namespace loflat
