// Scores a sparse COLMAP model against ground-truth cameras: Sim3-aligned per-image rotation
// and centre errors, and relative pose errors of all image pairs summarised as AUC (spec 4.4).
#pragma once

#include <string>
#include <vector>

#include "evaluation/scene_cameras.h"
#include "sfm/colmap_model.h"
#include "sfm/sim3_alignment.h"

namespace loflat {

struct EvaluationOptions {
  std::vector<double> auc_thresholds = {1, 3, 5, 10, 20};  // degrees
  AlignmentOptions alignment;
};

struct ModelEvaluation {
  int gt_images = 0;
  int registered = 0;  // GT images found (by name) among the model's registered images
  // Per GT image, in the order given; infinity for unregistered images (and for all images if
  // fewer than 3 are registered, as no alignment exists then).
  std::vector<std::string> names;
  std::vector<bool> is_registered;
  std::vector<double> rotation_errors;  // degrees, after applying the alignment's rotation
  std::vector<double> centre_errors;    // GT units, after the alignment
  bool aligned = false;
  AlignmentResult alignment;  // over the registered images, in GT order
  // Per GT pair (i < j, row-major over the GT order): max(rotation, translation-direction)
  // error of the model's relative pose against the GT one, infinity if i or j is unregistered.
  std::vector<std::pair<int, int>> pairs;
  std::vector<double> pair_errors;
  std::vector<double> auc_thresholds;
  std::vector<double> auc;  // ErrorAuc fractions in [0, 1], one per threshold
  // Medians over the registered images; infinity if none (or no alignment for these two).
  double median_rotation_error = 0.0;
  double median_centre_error = 0.0;
};

// GT rotations are first replaced by the nearest rotation matrices (camera centres kept).
// Model images are matched to GT cameras by name, or by file name (the part after the last '/')
// when the exact name is absent. Throws std::invalid_argument if `gt` is empty, has duplicate
// names, or two model images match the same GT camera.
ModelEvaluation EvaluateModel(const ColmapModel& model, const std::vector<SceneCamera>& gt,
                              const EvaluationOptions& options = {});

// The model of `sparse_dir` (see ListModels) with the most registered images; the first one on
// ties. Throws std::runtime_error if the folder holds no model. `chosen_path`, if given, gets
// the folder of the chosen model.
ColmapModel ReadLargestModel(const std::string& sparse_dir, std::string* chosen_path = nullptr);

}  // namespace loflat
