#include "reconstruction/pair_benchmark.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "matcher/image_preprocess.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

// "a/b/fountain-P11/gt/" -> "fountain-P11" for levels_up = 1.
std::string FolderName(const std::string& path, int levels_up) {
  fs::path p = fs::path(path).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();  // trailing separator
  for (int k = 0; k < levels_up; ++k) p = p.parent_path();
  return p.filename().string();
}

std::vector<std::pair<int, int>> AllPairs(int n) {
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) pairs.emplace_back(i, j);
  }
  return pairs;
}

}  // namespace

SceneSpec ParseSceneSpec(const std::string& spec) {
  const size_t colon = spec.find(':');
  SceneSpec parsed;
  parsed.kind = spec.substr(0, colon);
  const std::string rest = colon == std::string::npos ? "" : spec.substr(colon + 1);
  if (parsed.kind == "strecha") {
    const size_t split = rest.find(':');
    if (split == std::string::npos || split == 0 || split + 1 == rest.size()) {
      throw std::invalid_argument("--scene strecha needs strecha:IMAGES_DIR:GT_DIR, got '" + spec +
                                  "'");
    }
    parsed.images_dir = rest.substr(0, split);
    parsed.gt_path = rest.substr(split + 1);
  } else if (parsed.kind == "middlebury") {
    if (rest.empty()) throw std::invalid_argument("--scene middlebury needs middlebury:PAR_FILE");
    parsed.gt_path = rest;
  } else {
    throw std::invalid_argument(
        "--scene must be strecha:IMAGES_DIR:GT_DIR or middlebury:PAR_FILE, got '" + spec + "'");
  }
  return parsed;
}

PairBenchmark LoadSceneBenchmark(const SceneSpec& spec) {
  const bool strecha = spec.kind == "strecha";
  const std::vector<SceneCamera> all = strecha ? ReadStrechaCameras(spec.images_dir, spec.gt_path)
                                               : ReadMiddleburyCameras(spec.gt_path);
  PairBenchmark benchmark;
  benchmark.name = FolderName(spec.gt_path, 1);
  if (benchmark.name.empty()) benchmark.name = spec.kind;
  benchmark.cameras = CamerasWithImageFiles(all);
  for (const SceneCamera& camera : benchmark.cameras) {
    benchmark.image_paths.push_back(camera.image_path);
  }
  benchmark.cameras_without_image = static_cast<int>(all.size() - benchmark.cameras.size());
  if (benchmark.cameras.size() < 2) {
    throw std::runtime_error("'" + spec.gt_path + "': fewer than two of its " +
                             std::to_string(all.size()) + " cameras have an image file (" +
                             (all.empty() ? std::string("none") : all[0].image_path) + ", ...)");
  }
  benchmark.pairs = AllPairs(static_cast<int>(benchmark.cameras.size()));
  benchmark.thresholds = {5.0, 10.0, 20.0};
  benchmark.unit = "deg";
  return benchmark;
}

cv::Matx33d ReadHomographyFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open homography file '" + path + "'");
  cv::Matx33d H;
  for (int k = 0; k < 9; ++k) {
    if (!(in >> H.val[k]) || !std::isfinite(H.val[k])) {
      throw std::runtime_error("'" + path + "': expected 9 numbers (3x3 homography), number " +
                               std::to_string(k + 1) + " is missing or not a number");
    }
  }
  std::string extra;
  if (in >> extra) throw std::runtime_error("'" + path + "': more than 9 numbers");
  return H;
}

PairBenchmark LoadHomographyBenchmark(const std::string& dir) {
  if (!fs::is_directory(dir)) throw std::runtime_error("folder '" + dir + "' does not exist");
  PairBenchmark benchmark;
  benchmark.homography = true;
  benchmark.name = FolderName(dir, 0);
  for (int k = 1;; ++k) {
    std::string path;
    for (const char* ext : {".png", ".ppm", ".jpg"}) {
      const fs::path candidate = fs::path(dir) / ("img" + std::to_string(k) + ext);
      if (path.empty() && fs::is_regular_file(candidate)) path = candidate.string();
    }
    if (path.empty()) break;
    if (k > 1) {
      const fs::path h_file = fs::path(dir) / ("H1to" + std::to_string(k) + "p");
      benchmark.H_gt.push_back(ReadHomographyFile(h_file.string()));
      benchmark.pairs.emplace_back(0, k - 1);
    }
    benchmark.image_paths.push_back(path);
  }
  if (benchmark.pairs.empty()) {
    throw std::runtime_error("folder '" + dir + "' holds no img1 and img2 (.png, .ppm or .jpg)");
  }
  benchmark.first_image_size = ReadGreyImage(benchmark.image_paths[0]).size();
  benchmark.thresholds = {3.0, 5.0, 10.0};
  benchmark.unit = "px";
  return benchmark;
}

}  // namespace loflat
