#include "sfm/model_evaluation.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>

#include "common/statistics.h"
#include "evaluation/pose_metrics.h"

namespace loflat {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string Basename(const std::string& name) {
  const size_t slash = name.find_last_of("/\\");
  return slash == std::string::npos ? name : name.substr(slash + 1);
}

Eigen::Vector3d GtCentre(const SceneCamera& camera) {
  return -(camera.R.transpose() * camera.t);
}

// The nearest rotation to R (SVD), keeping the camera centre. Strecha files give rotations to
// about 6 digits; |R R^T - I| ~ 1e-6 moves the trace formula's angle by ~0.05 degrees.
SceneCamera Orthonormalised(const SceneCamera& camera) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(camera.R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) {
    Eigen::Matrix3d U = svd.matrixU();
    U.col(2) *= -1;
    R = U * svd.matrixV().transpose();
  }
  const Eigen::Vector3d centre = -(camera.R.inverse() * camera.t);
  SceneCamera out = camera;
  out.R = R;
  out.t = -R * centre;
  return out;
}

// GT index -> the model image of that name (exact, else by basename; ambiguous basenames: the
// first ground-truth camera wins), nullptr if unregistered. Throws std::invalid_argument for a
// ground truth that names an image twice or two model images that match one camera.
std::vector<const ModelImage*> MatchToGroundTruth(const ColmapModel& model,
                                                  const std::vector<SceneCamera>& gt) {
  const int n = static_cast<int>(gt.size());
  std::map<std::string, int> by_name, by_basename;
  for (int i = 0; i < n; ++i) {
    if (!by_name.emplace(gt[i].name, i).second) {
      throw std::invalid_argument("EvaluateModel: ground truth names image '" + gt[i].name +
                                  "' twice");
    }
    by_basename.emplace(Basename(gt[i].name), i);
  }
  std::vector<const ModelImage*> matched(n, nullptr);
  for (const auto& [id, image] : model.images) {
    int index = -1;
    if (const auto exact = by_name.find(image.name); exact != by_name.end()) {
      index = exact->second;
    } else if (const auto base = by_basename.find(Basename(image.name));
               base != by_basename.end()) {
      index = base->second;
    }
    if (index < 0) continue;  // not in the ground truth
    if (matched[index] != nullptr) {
      throw std::invalid_argument("EvaluateModel: model images '" + matched[index]->name +
                                  "' and '" + image.name + "' both match ground-truth image '" +
                                  gt[index].name + "'");
    }
    matched[index] = &image;
  }
  return matched;
}

// The Sim3 alignment of the registered centres (at least 3, not collinear) and the per-camera
// rotation and centre errors after it; medians are infinite without an alignment.
void AlignRegistered(const std::vector<const ModelImage*>& matched,
                     const std::vector<SceneCamera>& gt, const std::vector<int>& registered,
                     const EvaluationOptions& options, ModelEvaluation& eval) {
  if (registered.size() >= 3) {
    std::vector<Eigen::Vector3d> estimated_centres, gt_centres;
    for (const int i : registered) {
      estimated_centres.push_back(matched[i]->Centre());
      gt_centres.push_back(GtCentre(gt[i]));
    }
    try {
      eval.alignment = AlignCentres(estimated_centres, gt_centres, options.alignment);
      eval.aligned = true;
    } catch (const std::invalid_argument&) {
      eval.aligned = false;  // collinear centres: no similarity is defined
    }
  }
  if (!eval.aligned) {
    eval.median_rotation_error = kInf;
    eval.median_centre_error = kInf;
    return;
  }
  std::vector<double> rotation, centre;
  for (size_t k = 0; k < registered.size(); ++k) {
    const int i = registered[k];
    const Eigen::Matrix3d R = eval.alignment.sim3.ApplyToCameraRotation(matched[i]->R());
    eval.rotation_errors[i] = RotationErrorDeg(R, gt[i].R);
    eval.centre_errors[i] = eval.alignment.residuals[k];
    rotation.push_back(eval.rotation_errors[i]);
    centre.push_back(eval.centre_errors[i]);
  }
  eval.median_rotation_error = rotation.empty() ? kInf : Median(rotation);
  eval.median_centre_error = centre.empty() ? kInf : Median(centre);
}

// The relative pose error of every ground-truth pair (infinite unless both are registered).
// Relative poses need no alignment: x_j = R_j R_i^T x_i + (t_j - R_j R_i^T t_i).
void EvaluatePairs(const std::vector<const ModelImage*>& matched,
                   const std::vector<SceneCamera>& gt, ModelEvaluation& eval) {
  const int n = static_cast<int>(gt.size());
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      eval.pairs.emplace_back(i, j);
      if (matched[i] == nullptr || matched[j] == nullptr) {
        eval.pair_errors.push_back(kInf);
        continue;
      }
      RelativePose estimate;
      estimate.R = matched[j]->R() * matched[i]->R().transpose();
      estimate.t = matched[j]->t - estimate.R * matched[i]->t;
      eval.pair_errors.push_back(PoseErrorDeg(estimate, RelativeGroundTruthPose(gt[i], gt[j])));
    }
  }
}

}  // namespace

ModelEvaluation EvaluateModel(const ColmapModel& model, const std::vector<SceneCamera>& gt_in,
                              const EvaluationOptions& options) {
  if (gt_in.empty()) throw std::invalid_argument("EvaluateModel: no ground-truth cameras");
  std::vector<SceneCamera> gt;
  for (const SceneCamera& camera : gt_in) gt.push_back(Orthonormalised(camera));
  const int n = static_cast<int>(gt.size());
  const std::vector<const ModelImage*> matched = MatchToGroundTruth(model, gt);

  ModelEvaluation eval;
  eval.gt_images = n;
  eval.auc_thresholds = options.auc_thresholds;
  eval.rotation_errors.assign(n, kInf);
  eval.centre_errors.assign(n, kInf);
  std::vector<int> registered;
  for (int i = 0; i < n; ++i) {
    eval.names.push_back(gt[i].name);
    eval.is_registered.push_back(matched[i] != nullptr);
    if (matched[i] != nullptr) registered.push_back(i);
  }
  eval.registered = static_cast<int>(registered.size());
  AlignRegistered(matched, gt, registered, options, eval);
  EvaluatePairs(matched, gt, eval);
  eval.auc = ErrorAuc(eval.pair_errors, options.auc_thresholds);
  return eval;
}

ColmapModel ReadLargestModel(const std::string& sparse_dir, std::string* chosen_path) {
  const std::vector<std::string> paths = ListModels(sparse_dir);
  if (paths.empty()) {
    throw std::runtime_error("'" + sparse_dir + "' holds no model (no numbered subfolder with " +
                             "cameras.bin or cameras.txt)");
  }
  ColmapModel best;
  std::string best_path;
  bool first = true;
  for (const std::string& path : paths) {
    ColmapModel model = ReadColmapModel(path);
    if (first || model.images.size() > best.images.size()) {
      best = std::move(model);
      best_path = path;
      first = false;
    }
  }
  if (chosen_path != nullptr) *chosen_path = best_path;
  return best;
}

}  // namespace loflat
