#include "evaluation/relative_pose_refinement.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>

namespace loflat {
namespace {

// Sampson distance over the loss scale, so that the Cauchy loss has scale 1 and the cost is of
// order one (Ceres' absolute gradient tolerance would stop early on ~1e-7 costs).
struct SampsonResidual {
  SampsonResidual(const Eigen::Vector2d& x0, const Eigen::Vector2d& x1, double inverse_scale)
      : x0(x0), x1(x1), inverse_scale(inverse_scale) {}

  template <typename T>
  bool operator()(const T* quaternion, const T* t, T* residual) const {
    T R[9];  // row-major; QuaternionToRotation normalises the quaternion
    ceres::QuaternionToRotation(quaternion, R);
    const T p0[3] = {T(x0.x()), T(x0.y()), T(1)};
    const T p1[3] = {T(x1.x()), T(x1.y()), T(1)};
    T Rp0[3];
    for (int i = 0; i < 3; ++i) Rp0[i] = R[3 * i] * p0[0] + R[3 * i + 1] * p0[1] + R[3 * i + 2];
    T Ex0[3], c[3];
    ceres::CrossProduct(t, Rp0, Ex0);  // E x0 = t x (R x0)
    ceres::CrossProduct(p1, t, c);     // E^T x1 = R^T (x1 x t)
    T Etx1[2];
    for (int j = 0; j < 2; ++j) Etx1[j] = R[j] * c[0] + R[3 + j] * c[1] + R[6 + j] * c[2];
    const T e = ceres::DotProduct(p1, Ex0);
    const T denominator = Ex0[0] * Ex0[0] + Ex0[1] * Ex0[1] + Etx1[0] * Etx1[0] + Etx1[1] * Etx1[1];
    if (!(denominator > T(0))) {
      residual[0] = T(0);
      return true;
    }
    residual[0] = e / sqrt(denominator) * T(inverse_scale);
    return true;
  }

  Eigen::Vector2d x0, x1;
  double inverse_scale;
};

void CheckInputs(const std::vector<Eigen::Vector2d>& x0, const std::vector<Eigen::Vector2d>& x1,
                 double loss_scale) {
  if (x0.size() != x1.size()) {
    throw std::invalid_argument("relative pose refinement: " + std::to_string(x0.size()) +
                                " points in image 0 but " + std::to_string(x1.size()) +
                                " in image 1");
  }
  if (!(loss_scale > 0)) throw std::invalid_argument("relative pose refinement: loss_scale <= 0");
}

}  // namespace

Eigen::Matrix3d EssentialFromPose(const RelativePose& pose) {
  Eigen::Matrix3d t_cross;
  t_cross << 0, -pose.t.z(), pose.t.y(), pose.t.z(), 0, -pose.t.x(), -pose.t.y(), pose.t.x(), 0;
  return t_cross * pose.R;
}

double SampsonDistance(const Eigen::Matrix3d& E, const Eigen::Vector2d& x0,
                       const Eigen::Vector2d& x1) {
  const Eigen::Vector3d p0 = x0.homogeneous(), p1 = x1.homogeneous();
  const Eigen::Vector3d Ex0 = E * p0, Etx1 = E.transpose() * p1;
  const double denominator = Ex0.head<2>().squaredNorm() + Etx1.head<2>().squaredNorm();
  return denominator > 0 ? p1.dot(Ex0) / std::sqrt(denominator) : 0.0;
}

std::vector<int> SampsonInliers(const std::vector<Eigen::Vector2d>& x0,
                                const std::vector<Eigen::Vector2d>& x1, const RelativePose& pose,
                                double max_distance) {
  CheckInputs(x0, x1, 1.0);
  const Eigen::Matrix3d E = EssentialFromPose(pose);
  std::vector<int> inliers;
  for (size_t i = 0; i < x0.size(); ++i) {
    if (std::abs(SampsonDistance(E, x0[i], x1[i])) < max_distance) {
      inliers.push_back(static_cast<int>(i));
    }
  }
  return inliers;
}

double RobustSampsonCost(const std::vector<Eigen::Vector2d>& x0,
                         const std::vector<Eigen::Vector2d>& x1, const RelativePose& pose,
                         double loss_scale, RobustLoss loss) {
  CheckInputs(x0, x1, loss_scale);
  const Eigen::Matrix3d E = EssentialFromPose(pose);
  double cost = 0;
  for (size_t i = 0; i < x0.size(); ++i) {
    const double r = std::abs(SampsonDistance(E, x0[i], x1[i]) / loss_scale);
    cost += 0.5 * (loss == RobustLoss::kCauchy ? std::log1p(r * r) : (r <= 1 ? r * r : 2 * r - 1));
  }
  return cost;
}

PoseRefinementResult RefineRelativePose(const std::vector<Eigen::Vector2d>& x0,
                                        const std::vector<Eigen::Vector2d>& x1,
                                        const RelativePose& initial,
                                        const PoseRefinementOptions& options) {
  CheckInputs(x0, x1, options.loss_scale);
  PoseRefinementResult result;
  result.pose = initial;
  const double t_norm = initial.t.norm();
  if (!(t_norm > 0) || !std::isfinite(t_norm)) return result;
  result.pose.t /= t_norm;
  if (x0.size() < 5) return result;

  const Eigen::Quaterniond q_initial(initial.R);
  double quaternion[4] = {q_initial.w(), q_initial.x(), q_initial.y(), q_initial.z()};
  double t[3] = {result.pose.t.x(), result.pose.t.y(), result.pose.t.z()};
  ceres::Problem problem;
  for (size_t i = 0; i < x0.size(); ++i) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<SampsonResidual, 1, 4, 3>(
                                 new SampsonResidual(x0[i], x1[i], 1.0 / options.loss_scale)),
                             options.loss == RobustLoss::kCauchy
                                 ? static_cast<ceres::LossFunction*>(new ceres::CauchyLoss(1.0))
                                 : new ceres::HuberLoss(1.0),
                             quaternion, t);
  }
  problem.SetManifold(quaternion, new ceres::QuaternionManifold);
  problem.SetManifold(t, new ceres::SphereManifold<3>);

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  result.iterations = static_cast<int>(summary.iterations.size());
  if (!summary.IsSolutionUsable() || !(summary.final_cost <= summary.initial_cost)) {
    result.final_cost = result.initial_cost;
    return result;
  }
  result.refined = true;
  result.pose.R = Eigen::Quaterniond(quaternion[0], quaternion[1], quaternion[2], quaternion[3])
                      .normalized()
                      .toRotationMatrix();
  Eigen::Vector3d refined_t(t[0], t[1], t[2]);
  refined_t.normalize();
  // E fixes t up to sign and the cost is even in t: keep the side recoverPose chose.
  result.pose.t = refined_t.dot(initial.t) < 0 ? -refined_t : refined_t;
  return result;
}

}  // namespace loflat
