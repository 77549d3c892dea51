// The ground truth a reconstruction is scored against (--gt): its spec, its cameras, and those
// of them whose photos were given to the reconstruction.
#pragma once

#include <string>
#include <vector>

#include "evaluation/scene_cameras.h"

namespace loflat {

// --gt SPEC: "strecha:GT_DIR", "middlebury:PAR_FILE", "bundler:BUNDLE_FILE" (its cameras are the
// image folder's images in name order) or "colmap:MODEL_DIR".
struct GroundTruthSpec {
  std::string kind;  // "strecha", "middlebury", "bundler" or "colmap"
  std::string path;
};

// Throws std::invalid_argument (a usage error) for another kind or an empty path.
GroundTruthSpec ParseGroundTruthSpec(const std::string& spec);

// The ground-truth cameras; Strecha image paths are `image_path/<name>`. Throws
// std::runtime_error naming the file or folder at fault.
std::vector<SceneCamera> LoadGroundTruth(const GroundTruthSpec& spec,
                                         const std::string& image_path);

// The cameras whose image `image_path`/<name> exists: ground truth of photos that were not given
// to the reconstruction is not part of the experiment (templeRing's file lists 47 cameras, the
// shared folder holds 19 of its images; counting the others as unregistered capped every AUC at
// 171 / 1081 pairs). Throws std::runtime_error naming the folder if none is left.
std::vector<SceneCamera> CamerasWithImages(const std::vector<SceneCamera>& cameras,
                                           const std::string& image_path);

}  // namespace loflat
