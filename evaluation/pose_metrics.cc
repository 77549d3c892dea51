#include "evaluation/pose_metrics.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace loflat {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double Degrees(double radians) {
  return radians * 180.0 / M_PI;
}

}  // namespace

RelativePose RelativeGroundTruthPose(const SceneCamera& camera0, const SceneCamera& camera1) {
  // x1 = R1 (R0^T (x0 - t0)) + t1.
  RelativePose pose;
  pose.R = camera1.R * camera0.R.transpose();
  pose.t = camera1.t - pose.R * camera0.t;
  return pose;
}

double RotationErrorDeg(const Eigen::Matrix3d& R_est, const Eigen::Matrix3d& R_gt) {
  const double cos = ((R_est.transpose() * R_gt).trace() - 1.0) / 2.0;
  return std::abs(Degrees(std::acos(std::clamp(cos, -1.0, 1.0))));
}

double TranslationErrorDeg(const Eigen::Vector3d& t_est, const Eigen::Vector3d& t_gt) {
  const double norms = t_est.norm() * t_gt.norm();
  if (!(norms > 0) || !std::isfinite(norms)) return kInf;
  const double angle = Degrees(std::acos(std::clamp(t_est.dot(t_gt) / norms, -1.0, 1.0)));
  return std::min(angle, 180.0 - angle);
}

double PoseErrorDeg(const RelativePose& estimate, const RelativePose& ground_truth) {
  return std::max(RotationErrorDeg(estimate.R, ground_truth.R),
                  TranslationErrorDeg(estimate.t, ground_truth.t));
}

std::vector<double> ErrorAuc(const std::vector<double>& errors,
                             const std::vector<double>& thresholds) {
  std::vector<double> e = {0.0};
  for (const double error : errors) e.push_back(std::isnan(error) ? kInf : error);
  std::sort(e.begin() + 1, e.end());
  const double n = static_cast<double>(errors.size());
  std::vector<double> aucs;
  for (const double threshold : thresholds) {
    if (!(threshold > 0)) throw std::invalid_argument("AUC thresholds must be positive");
    if (errors.empty()) {
      aucs.push_back(0.0);
      continue;
    }
    // m = number of e_k < T (a left insertion index); e_0 = 0 makes m >= 1.
    const size_t m = std::lower_bound(e.begin(), e.end(), threshold) - e.begin();
    double area = 0.0;
    for (size_t k = 1; k < m; ++k) area += (e[k] - e[k - 1]) * ((k - 1) + k) / (2.0 * n);
    area += (threshold - e[m - 1]) * (m - 1) / n;  // flat to T at the last recall reached
    aucs.push_back(area / threshold);
  }
  return aucs;
}

double MeanCornerError(const cv::Matx33d& H_est, const cv::Matx33d& H_gt, cv::Size image0) {
  const double w = image0.width - 1.0, h = image0.height - 1.0;
  const cv::Vec3d corners[] = {{0, 0, 1}, {w, 0, 1}, {0, h, 1}, {w, h, 1}};
  double sum = 0.0;
  for (const cv::Vec3d& corner : corners) {
    const cv::Vec3d a = H_est * corner, b = H_gt * corner;
    if (a[2] == 0.0 || b[2] == 0.0) return kInf;
    sum += std::hypot(a[0] / a[2] - b[0] / b[2], a[1] / a[2] - b[1] / b[2]);
  }
  const double mean = sum / 4.0;
  return std::isfinite(mean) ? mean : kInf;
}

}  // namespace loflat
