// The two-view benchmarks of loflat_eval_pairs: which images, which pairs, and the ground truth
// of each pair (relative pose from calibrated scenes, or homographies of a planar sequence).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "reconstruction/scene_cameras.h"

namespace loflat {

struct PairBenchmark {
  std::string name;         // scene or sequence folder name, e.g. "fountain-P11"
  bool homography = false;  // else relative pose
  std::vector<std::string> image_paths;
  std::vector<SceneCamera> cameras;        // pose mode, one per image
  std::vector<std::pair<int, int>> pairs;  // image indices
  std::vector<cv::Matx33d> H_gt;           // homography mode, one per pair: x_j ~ H x_i
  cv::Size first_image_size;               // homography mode: the scored corners are image 0's
  std::vector<double> thresholds;          // AUC thresholds: 5/10/20 deg or 3/5/10 px
  std::string unit;                        // "deg" or "px"
  int cameras_without_image = 0;           // pose mode: ground-truth cameras dropped
  std::vector<std::string> pair_labels;    // empty, or one per pair (MegaDepth: "0022_0.1_0.3#17")
  int duplicate_pairs_removed = 0;         // MegaDepth: rows with an already seen pair identifier
};

// `strecha:IMAGES_DIR:GT_DIR` or `middlebury:PAR_FILE` (the first ':' after strecha splits
// the two folders, so IMAGES_DIR must not contain one).
struct SceneSpec {
  std::string kind;  // "strecha" or "middlebury"
  std::string images_dir, gt_path;
};

// Throws std::invalid_argument (meant as a usage error) for a malformed spec.
SceneSpec ParseSceneSpec(const std::string& spec);

// All pairs i < j of the scene's cameras whose image file exists (templeRing ships 19 of its 47
// images). Throws std::runtime_error naming the file for unreadable ground truth or fewer than
// two images.
PairBenchmark LoadSceneBenchmark(const SceneSpec& spec);

// An Oxford-style sequence: img1, img2, ... (.png, .ppm or .jpg) and H1to<k>p files holding
// 3x3 homographies x_k ~ H x_1; pairs (1, k). Throws std::runtime_error naming the file.
PairBenchmark LoadHomographyBenchmark(const std::string& dir);

// Nine whitespace-separated numbers, row-major. Throws std::runtime_error naming the file.
cv::Matx33d ReadHomographyFile(const std::string& path);

}  // namespace loflat
