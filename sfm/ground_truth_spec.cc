#include "sfm/ground_truth_spec.h"

#include <filesystem>
#include <stdexcept>

#include "sfm/colmap_model.h"

namespace loflat {

namespace fs = std::filesystem;

GroundTruthSpec ParseGroundTruthSpec(const std::string& spec) {
  const size_t colon = spec.find(':');
  GroundTruthSpec parsed;
  if (colon != std::string::npos) {
    parsed.kind = spec.substr(0, colon);
    parsed.path = spec.substr(colon + 1);
  }
  const bool known = parsed.kind == "strecha" || parsed.kind == "middlebury" ||
                     parsed.kind == "bundler" || parsed.kind == "colmap";
  if (!known || parsed.path.empty()) {
    throw std::invalid_argument(
        "--gt must be strecha:GT_DIR, middlebury:PAR_FILE, bundler:BUNDLE_FILE or "
        "colmap:MODEL_DIR, not '" +
        spec + "'");
  }
  return parsed;
}

std::vector<SceneCamera> LoadGroundTruth(const GroundTruthSpec& spec,
                                         const std::string& image_path) {
  std::vector<SceneCamera> cameras;
  if (spec.kind == "strecha") {
    cameras = ReadStrechaCameras(image_path, spec.path);
  } else if (spec.kind == "middlebury") {
    cameras = ReadMiddleburyCameras(spec.path);
  } else if (spec.kind == "bundler") {
    cameras = ReadBundlerCameras(spec.path, ListBundlerImages(image_path)).cameras;
  } else if (spec.kind == "colmap") {
    if (!fs::is_directory(spec.path)) {
      throw std::runtime_error("ground-truth model folder '" + spec.path + "' does not exist");
    }
    cameras = SceneCamerasFromModel(ReadColmapModel(spec.path));
  } else {
    throw std::invalid_argument("unknown ground-truth kind '" + spec.kind + "'");
  }
  if (cameras.empty()) {
    throw std::runtime_error("ground truth '" + spec.path + "' holds no camera");
  }
  return cameras;
}

std::vector<SceneCamera> CamerasWithImages(const std::vector<SceneCamera>& cameras,
                                           const std::string& image_path) {
  const std::vector<SceneCamera> kept = CamerasWithImageFiles(WithImageDir(cameras, image_path));
  if (kept.empty() && !cameras.empty()) {
    throw std::runtime_error("none of the " + std::to_string(cameras.size()) +
                             " ground-truth cameras has its image in '" + image_path + "'");
  }
  return kept;
}

}  // namespace loflat
