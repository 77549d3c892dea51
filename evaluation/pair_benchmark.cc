#include "evaluation/pair_benchmark.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "inference/image_preprocess.h"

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

// "518,519,325.5,253.5" -> intrinsics; throws std::invalid_argument for anything else.
PinholeIntrinsics ParseIntrinsics(const std::string& text, const std::string& spec) {
  const std::invalid_argument error(
      "--scene rgbd needs rgbd:DIR:FX,FY,CX,CY (positive focal "
      "lengths), got '" +
      spec + "'");
  std::vector<double> values;
  std::stringstream fields(text);
  for (std::string field; std::getline(fields, field, ',');) {
    size_t used = 0;
    double value = 0;
    try {
      value = std::stod(field, &used);
    } catch (const std::exception&) {
      throw error;
    }
    if (used != field.size() || !std::isfinite(value)) throw error;
    values.push_back(value);
  }
  if (values.size() != 4 || !(values[0] > 0 && values[1] > 0)) throw error;
  return {values[0], values[1], values[2], values[3]};
}

// Splits "A:B" at the first ':' into two non-empty parts; throws std::invalid_argument with
// `usage` otherwise.
std::pair<std::string, std::string> SplitTwoPaths(const std::string& rest, const std::string& usage,
                                                  const std::string& spec) {
  const size_t split = rest.find(':');
  if (split == std::string::npos || split == 0 || split + 1 == rest.size()) {
    throw std::invalid_argument("--scene " + usage + ", got '" + spec + "'");
  }
  return {rest.substr(0, split), rest.substr(split + 1)};
}

// The cameras of a scene spec, before images are checked.
std::vector<SceneCamera> ReadSpecCameras(const SceneSpec& spec, std::vector<std::string>* dropped) {
  if (spec.kind == "strecha") return ReadStrechaCameras(spec.images_dir, spec.gt_path);
  if (spec.kind == "middlebury") return ReadMiddleburyCameras(spec.gt_path);
  if (spec.kind == "bundler") {
    BundlerCameras bundler = ReadBundlerCameras(spec.gt_path, ListBundlerImages(spec.images_dir));
    *dropped = bundler.unreconstructed;
    return bundler.cameras;
  }
  std::vector<SceneCamera> cameras;
  if (spec.kind == "rgbd") {
    cameras = ReadRgbdCameras(spec.gt_path, spec.intrinsics);
  } else if (spec.kind == "megadepth_pair") {
    cameras = ReadMegaDepthCameras((fs::path(spec.gt_path) / "cameras.txt").string());
  } else {
    throw std::invalid_argument("unknown scene kind '" + spec.kind + "'");
  }
  for (SceneCamera& camera : cameras) {
    if (!fs::is_regular_file(camera.image_path)) continue;  // counted as without image
    const cv::Size size = ImageFileSize(camera.image_path);
    camera.width = size.width;
    camera.height = size.height;
    if (!fs::is_regular_file(camera.depth_path)) {
      throw std::runtime_error("depth map '" + camera.depth_path + "' of image '" +
                               camera.image_path + "' does not exist");
    }
  }
  return cameras;
}

}  // namespace

SceneSpec ParseSceneSpec(const std::string& spec) {
  const size_t colon = spec.find(':');
  SceneSpec parsed;
  parsed.kind = spec.substr(0, colon);
  const std::string rest = colon == std::string::npos ? "" : spec.substr(colon + 1);
  if (parsed.kind == "strecha" || parsed.kind == "bundler") {
    const std::string usage = parsed.kind == "strecha"
                                  ? "strecha needs strecha:IMAGES_DIR:GT_DIR"
                                  : "bundler needs bundler:IMAGES_DIR:BUNDLE_FILE";
    std::tie(parsed.images_dir, parsed.gt_path) = SplitTwoPaths(rest, usage, spec);
  } else if (parsed.kind == "middlebury" || parsed.kind == "megadepth_pair") {
    if (rest.empty()) {
      throw std::invalid_argument("--scene " + parsed.kind + " needs " + parsed.kind +
                                  (parsed.kind == "middlebury" ? ":PAR_FILE" : ":DIR"));
    }
    parsed.gt_path = rest;
  } else if (parsed.kind == "rgbd") {
    const size_t split = rest.rfind(':');
    if (split == std::string::npos || split == 0) {
      throw std::invalid_argument("--scene rgbd needs rgbd:DIR:FX,FY,CX,CY, got '" + spec + "'");
    }
    parsed.gt_path = rest.substr(0, split);
    parsed.intrinsics = ParseIntrinsics(rest.substr(split + 1), spec);
  } else {
    throw std::invalid_argument(std::string("--scene must be ") + kSceneSpecForms + ", got '" +
                                spec + "'");
  }
  return parsed;
}

PairBenchmark LoadSceneBenchmark(const SceneSpec& spec) {
  std::vector<std::string> unreconstructed;
  const std::vector<SceneCamera> all = ReadSpecCameras(spec, &unreconstructed);
  PairBenchmark benchmark;
  const bool folder = spec.kind == "rgbd" || spec.kind == "megadepth_pair";
  benchmark.name = FolderName(spec.gt_path, folder ? 0 : 1);
  if (benchmark.name.empty()) benchmark.name = spec.kind;
  benchmark.cameras = CamerasWithImageFiles(all);
  for (const SceneCamera& camera : benchmark.cameras) {
    benchmark.image_paths.push_back(camera.image_path);
  }
  benchmark.cameras_without_image =
      static_cast<int>(all.size() + unreconstructed.size() - benchmark.cameras.size());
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

bool HasDepth(const PairBenchmark& benchmark) {
  if (benchmark.homography || benchmark.cameras.empty()) return false;
  return std::all_of(benchmark.cameras.begin(), benchmark.cameras.end(),
                     [](const SceneCamera& camera) { return !camera.depth_path.empty(); });
}

std::vector<PointMatch> UndistortedMatches(const std::vector<PointMatch>& matches,
                                           const SceneCamera& camera0, const SceneCamera& camera1) {
  const auto distorted = [](const SceneCamera& c) { return c.k1 != 0.0 || c.k2 != 0.0; };
  if (!distorted(camera0) && !distorted(camera1)) return matches;
  std::vector<PointMatch> undistorted = matches;
  for (PointMatch& m : undistorted) {
    const Eigen::Vector2d p0 = UndistortPixel(camera0, Eigen::Vector2d(m.x0, m.y0));
    const Eigen::Vector2d p1 = UndistortPixel(camera1, Eigen::Vector2d(m.x1, m.y1));
    m.x0 = static_cast<float>(p0.x());
    m.y0 = static_cast<float>(p0.y());
    m.x1 = static_cast<float>(p1.x());
    m.y1 = static_cast<float>(p1.y());
  }
  return undistorted;
}

DepthCheck CheckPairWithDepth(const PairBenchmark& benchmark, size_t pair,
                              const std::vector<PointMatch>& matches,
                              const DepthCheckOptions& options) {
  const auto [i, j] = benchmark.pairs.at(pair);
  const SceneCamera &c0 = benchmark.cameras[i], &c1 = benchmark.cameras[j];
  const DepthView view0 =
      LoadDepthView(c0.K, c0.depth_path, c0.depth_scale, cv::Size(c0.width, c0.height));
  const DepthView view1 =
      LoadDepthView(c1.K, c1.depth_path, c1.depth_scale, cv::Size(c1.width, c1.height));
  return CheckMatchesWithDepth(UndistortedMatches(matches, c0, c1), view0, view1,
                               RelativeGroundTruthPose(c0, c1), options);
}

}  // namespace loflat
