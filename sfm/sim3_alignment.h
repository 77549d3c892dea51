// Robust similarity alignment of estimated camera centres to ground-truth centres: Umeyama on
// minimal 3-point samples inside a RANSAC (MSAC scoring, then Umeyama on the inliers until they
// stop growing), then a Ceres refinement of (log scale, angle-axis, translation) with a Cauchy
// loss on the centre residuals of the inliers.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace loflat {

// x_gt = s R x_est + t.
struct Sim3 {
  double s = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Eigen::Vector3d Apply(const Eigen::Vector3d& x) const { return s * (R * x) + t; }
  // A world-to-camera rotation of the estimated frame expressed in the ground-truth frame.
  Eigen::Matrix3d ApplyToCameraRotation(const Eigen::Matrix3d& R_cam) const {
    return R_cam * R.transpose();
  }
};

struct AlignmentOptions {
  // Inlier threshold as a fraction of the GT scene extent (median distance of the GT centres
  // to their centroid).
  double inlier_threshold_fraction = 0.05;
  int max_iterations = 2000;  // RANSAC samples (fewer if all triples are enumerated)
  uint32_t seed = 0;          // deterministic sampling
  bool refine = true;         // Ceres refinement of the RANSAC inliers
  // Cauchy loss scale of the refinement, as a multiple of the inlier threshold.
  double loss_scale_factor = 1.0;
};

struct AlignmentResult {
  Sim3 sim3;
  std::vector<bool> inliers;  // per correspondence: |Apply(est) - gt| < threshold
  int num_inliers = 0;
  double inlier_threshold = 0.0;  // in GT units
  std::vector<double> residuals;  // |Apply(est) - gt| per correspondence
};

// `estimated[i]` corresponds to `gt[i]`. Throws std::invalid_argument if the sizes differ,
// there are fewer than 3 correspondences, or no sample is non-degenerate (all collinear).
AlignmentResult AlignCentres(const std::vector<Eigen::Vector3d>& estimated,
                             const std::vector<Eigen::Vector3d>& gt,
                             const AlignmentOptions& options = {});

}  // namespace loflat
