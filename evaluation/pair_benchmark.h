// The two-view benchmarks of loflat_eval_pairs: which images, which pairs, and the ground truth
// of each pair (relative pose from calibrated scenes, or homographies of a planar sequence).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "evaluation/depth_check.h"
#include "evaluation/scene_cameras.h"
#include "inference/pair_matcher.h"

namespace loflat {

struct PairBenchmark {
  std::string name;         // scene or sequence folder name, e.g. "fountain-P11"
  bool homography = false;  // else relative pose
  std::vector<std::string> image_paths;
  std::vector<SceneCamera> cameras;        // pose mode, one per image (distortion, depth maps)
  std::vector<std::pair<int, int>> pairs;  // image indices
  std::vector<cv::Matx33d> H_gt;           // homography mode, one per pair: x_j ~ H x_i
  cv::Size first_image_size;               // homography mode: the scored corners are image 0's
  std::vector<double> thresholds;          // AUC thresholds: 5/10/20 deg or 3/5/10 px
  std::string unit;                        // "deg" or "px"
  int cameras_without_image = 0;           // pose mode: ground-truth cameras dropped
  std::vector<std::string> pair_labels;    // empty, or one per pair (MegaDepth: "0022_0.1_0.3#17")
  int duplicate_pairs_removed = 0;         // MegaDepth: rows with an already seen pair identifier
};

// `strecha:IMAGES_DIR:GT_DIR`, `middlebury:PAR_FILE`, `bundler:IMAGES_DIR:BUNDLE_FILE`,
// `rgbd:DIR:FX,FY,CX,CY` or `megadepth_pair:DIR` (the first ':' after the kind splits the two
// paths, so IMAGES_DIR must not contain one; for rgbd the last ':' precedes the intrinsics).
struct SceneSpec {
  std::string kind;              // "strecha", "middlebury", "bundler", "rgbd" or "megadepth_pair"
  std::string images_dir;        // strecha, bundler
  std::string gt_path;           // GT_DIR, PAR_FILE, BUNDLE_FILE or DIR
  PinholeIntrinsics intrinsics;  // rgbd
};

// The `--scene` forms, for usage texts.
constexpr char kSceneSpecForms[] =
    "strecha:IMAGES_DIR:GT_DIR, middlebury:PAR_FILE, bundler:IMAGES_DIR:BUNDLE_FILE, "
    "rgbd:DIR:FX,FY,CX,CY or megadepth_pair:DIR";

// Throws std::invalid_argument (meant as a usage error) for a malformed spec.
SceneSpec ParseSceneSpec(const std::string& spec);

// All pairs i < j of the scene's cameras whose image file exists (templeRing ships 19 of its 47
// images; Bundler cameras with f = 0 count as without image). Bundler camera k is the k-th
// image of IMAGES_DIR by name (.jpg, .jpeg, .png, .ppm), as Bundler's list.txt orders them.
// Bundler, RGB-D and MegaDepth cameras get their image size from the image; RGB-D and MegaDepth
// ones a depth map, which must exist. Throws std::runtime_error naming the file for unreadable
// ground truth or images, a missing depth map, or fewer than two images.
PairBenchmark LoadSceneBenchmark(const SceneSpec& spec);

// Whether every camera of a pose benchmark has a depth map (the depth check applies).
bool HasDepth(const PairBenchmark& benchmark);

// The matches with both ends moved to their pinhole pixels (UndistortPixel); unchanged for
// cameras without distortion.
std::vector<PointMatch> UndistortedMatches(const std::vector<PointMatch>& matches,
                                           const SceneCamera& camera0, const SceneCamera& camera1);

// Pair `pair`'s matches (original pixels, pinhole cameras) against the depth-projected truth of
// its two cameras' depth maps and ground-truth relative pose. Throws std::runtime_error naming a
// depth map that is unreadable or does not fit its image.
DepthCheck CheckPairWithDepth(const PairBenchmark& benchmark, size_t pair,
                              const std::vector<PointMatch>& matches,
                              const DepthCheckOptions& options = {});

// An Oxford-style sequence: img1, img2, ... (.png, .ppm or .jpg) and H1to<k>p files holding
// 3x3 homographies x_k ~ H x_1; pairs (1, k). Throws std::runtime_error naming the file.
PairBenchmark LoadHomographyBenchmark(const std::string& dir);

// Nine whitespace-separated numbers, row-major. Throws std::runtime_error naming the file.
cv::Matx33d ReadHomographyFile(const std::string& path);

}  // namespace loflat
