#include "sfm/sim3_alignment.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

namespace loflat {
namespace {

using Points = std::vector<Eigen::Vector3d>;

Sim3 FromUmeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst) {
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, /*with_scaling=*/true);
  Sim3 sim3;
  const Eigen::Matrix3d sR = T.topLeftCorner<3, 3>();
  sim3.s = std::cbrt(sR.determinant());
  sim3.R = sR / sim3.s;
  sim3.t = T.topRightCorner<3, 1>();
  return sim3;
}

Sim3 FitSubset(const Points& est, const Points& gt, const std::vector<int>& indices) {
  Eigen::Matrix3Xd src(3, indices.size()), dst(3, indices.size());
  for (size_t k = 0; k < indices.size(); ++k) {
    src.col(k) = est[indices[k]];
    dst.col(k) = gt[indices[k]];
  }
  return FromUmeyama(src, dst);
}

// Inliers of a hypothesis and a robust score (MSAC: truncated squared residuals).
struct Score {
  std::vector<int> inliers;
  double cost = 0.0;
};

Score Evaluate(const Sim3& sim3, const Points& est, const Points& gt, double threshold) {
  Score score;
  for (size_t i = 0; i < est.size(); ++i) {
    const double r2 = (sim3.Apply(est[i]) - gt[i]).squaredNorm();
    if (r2 < threshold * threshold) {
      score.inliers.push_back(static_cast<int>(i));
      score.cost += r2;
    } else {
      score.cost += threshold * threshold;
    }
  }
  return score;
}

// A triangle is degenerate if its area is tiny against its longest side (collinear points):
// then the rotation about that line is undetermined.
bool Degenerate(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
  if (!(longest > 0)) return true;
  const double twice_area = (b - a).cross(c - a).norm();
  return twice_area < 1e-3 * longest * longest;
}

bool SampleDegenerate(const Points& est, const Points& gt, int i, int j, int k) {
  return Degenerate(est[i], est[j], est[k]) || Degenerate(gt[i], gt[j], gt[k]);
}

struct CentreResidual {
  CentreResidual(const Eigen::Vector3d& est, const Eigen::Vector3d& gt) : est_(est), gt_(gt) {}

  template <typename T>
  bool operator()(const T* log_scale, const T* angle_axis, const T* translation,
                  T* residual) const {
    const T x[3] = {T(est_.x()), T(est_.y()), T(est_.z())};
    T rotated[3];
    ceres::AngleAxisRotatePoint(angle_axis, x, rotated);
    const T s = exp(log_scale[0]);
    for (int k = 0; k < 3; ++k) residual[k] = s * rotated[k] + translation[k] - T(gt_[k]);
    return true;
  }

  Eigen::Vector3d est_, gt_;
};

// Minimises sum rho(|s R e + t - g|^2) over all correspondences, log-scale keeping s > 0.
Sim3 Refine(const Sim3& initial, const Points& est, const Points& gt, double loss_scale) {
  double log_scale = std::log(initial.s);
  double angle_axis[3];
  // Ceres' rotation-matrix conversions take column-major storage, Eigen's default.
  ceres::RotationMatrixToAngleAxis(initial.R.data(), angle_axis);
  double translation[3] = {initial.t.x(), initial.t.y(), initial.t.z()};

  ceres::Problem problem;
  for (size_t i = 0; i < est.size(); ++i) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<CentreResidual, 3, 1, 3, 3>(
                                 new CentreResidual(est[i], gt[i])),
                             new ceres::CauchyLoss(loss_scale), &log_scale, angle_axis,
                             translation);
  }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 100;
  options.function_tolerance = 1e-12;
  options.parameter_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  if (!summary.IsSolutionUsable()) return initial;

  Sim3 refined;
  refined.s = std::exp(log_scale);
  Eigen::Matrix3d R;
  ceres::AngleAxisToRotationMatrix(angle_axis, R.data());
  refined.R = R;
  refined.t = Eigen::Vector3d(translation[0], translation[1], translation[2]);
  return refined;
}

// Scene extent: median (upper middle) distance of the GT centres to their centroid.
double SceneExtent(const Points& gt) {
  const int n = static_cast<int>(gt.size());
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& g : gt) centroid += g;
  centroid /= n;
  std::vector<double> distances;
  for (const Eigen::Vector3d& g : gt) distances.push_back((g - centroid).norm());
  std::nth_element(distances.begin(), distances.begin() + n / 2, distances.end());
  return distances[n / 2];
}

// Samples: every triple when there are few (exhaustive, so deterministic and complete),
// otherwise seeded random triples.
std::vector<std::array<int, 3>> SampleTriples(int n, const AlignmentOptions& options) {
  std::vector<std::array<int, 3>> samples;
  const int64_t triples = static_cast<int64_t>(n) * (n - 1) * (n - 2) / 6;
  if (triples <= options.max_iterations) {
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j)
        for (int k = j + 1; k < n; ++k) samples.push_back({i, j, k});
    return samples;
  }
  std::mt19937 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  while (static_cast<int>(samples.size()) < options.max_iterations) {
    const int i = pick(rng), j = pick(rng), k = pick(rng);
    if (i != j && j != k && i != k) samples.push_back({i, j, k});
  }
  return samples;
}

// The best hypothesis of RANSAC over the samples (most inliers, then lowest cost), then local
// optimisation: Umeyama on the inliers until the set stops growing. Throws if every sample is
// degenerate.
Sim3 ConsensusSim3(const Points& estimated, const Points& gt, double threshold,
                   const AlignmentOptions& options, Score* best_score) {
  Score best;
  best.cost = std::numeric_limits<double>::infinity();
  Sim3 best_sim3;
  for (const auto& [i, j, k] : SampleTriples(static_cast<int>(gt.size()), options)) {
    if (SampleDegenerate(estimated, gt, i, j, k)) continue;
    const Sim3 hypothesis = FitSubset(estimated, gt, {i, j, k});
    if (!std::isfinite(hypothesis.s) || !(hypothesis.s > 0)) continue;
    Score score = Evaluate(hypothesis, estimated, gt, threshold);
    if (score.inliers.size() > best.inliers.size() ||
        (score.inliers.size() == best.inliers.size() && score.cost < best.cost)) {
      best = std::move(score);
      best_sim3 = hypothesis;
    }
  }
  if (best.inliers.empty()) {
    throw std::invalid_argument(
        "AlignCentres: every sample of 3 centres is degenerate (collinear)");
  }
  for (int round = 0; round < 10 && best.inliers.size() >= 3; ++round) {
    const Sim3 fitted = FitSubset(estimated, gt, best.inliers);
    Score score = Evaluate(fitted, estimated, gt, threshold);
    if (score.inliers.size() < best.inliers.size() ||
        (score.inliers.size() == best.inliers.size() && !(score.cost < best.cost))) {
      break;
    }
    best = std::move(score);
    best_sim3 = fitted;
  }
  *best_score = std::move(best);
  return best_sim3;
}

}  // namespace

AlignmentResult AlignCentres(const Points& estimated, const Points& gt,
                             const AlignmentOptions& options) {
  if (estimated.size() != gt.size()) {
    throw std::invalid_argument("AlignCentres: " + std::to_string(estimated.size()) +
                                " estimated centres but " + std::to_string(gt.size()) +
                                " ground-truth centres");
  }
  const int n = static_cast<int>(gt.size());
  if (n < 3) {
    throw std::invalid_argument(
        "AlignCentres: a similarity needs at least 3 correspondences, got " + std::to_string(n));
  }
  if (!(options.inlier_threshold_fraction > 0)) {
    throw std::invalid_argument("AlignCentres: inlier_threshold_fraction must be positive");
  }
  const double extent = SceneExtent(gt);
  if (!(extent > 0)) throw std::invalid_argument("AlignCentres: all ground-truth centres coincide");
  const double threshold = options.inlier_threshold_fraction * extent;
  Score best;
  const Sim3 best_sim3 = ConsensusSim3(estimated, gt, threshold, options, &best);

  // Refinement on the consensus set only: a Cauchy loss on all correspondences would still let
  // gross outliers pull the estimate by about (threshold / residual)^2 of their residual each.
  AlignmentResult result;
  result.sim3 = best_sim3;
  if (options.refine) {
    Points inlier_estimated, inlier_gt;
    for (const int i : best.inliers) {
      inlier_estimated.push_back(estimated[i]);
      inlier_gt.push_back(gt[i]);
    }
    result.sim3 =
        Refine(best_sim3, inlier_estimated, inlier_gt, options.loss_scale_factor * threshold);
  }
  result.inlier_threshold = threshold;
  result.inliers.assign(n, false);
  for (int i = 0; i < n; ++i) {
    result.residuals.push_back((result.sim3.Apply(estimated[i]) - gt[i]).norm());
    result.inliers[i] = result.residuals[i] < threshold;
    result.num_inliers += result.inliers[i] ? 1 : 0;
  }
  return result;
}

}  // namespace loflat
