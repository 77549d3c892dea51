#include "evaluation/megadepth_pairs.h"

#include <Eigen/Dense>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

namespace loflat {
namespace {

namespace fs = std::filesystem;

constexpr int kFields = 12;

class RowError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

std::vector<std::string> Split(const std::string& text, char separator) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream in(text);
  while (std::getline(in, part, separator)) parts.push_back(part);
  if (!text.empty() && text.back() == separator) parts.emplace_back();
  return parts;
}

double ParseDouble(const std::string& text, const std::string& what) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(begin, &end);
  if (text.empty() || end != begin + text.size() || errno == ERANGE || !std::isfinite(value)) {
    throw RowError(what + ": '" + text + "' is not a finite number");
  }
  return value;
}

int ParseInt(const std::string& text, const std::string& what) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const long value = std::strtol(begin, &end, 10);
  if (text.empty() || end != begin + text.size() || errno == ERANGE || value < 0 ||
      value > 1 << 30) {
    throw RowError(what + ": '" + text + "' is not a non-negative integer");
  }
  return static_cast<int>(value);
}

// `count` comma-separated numbers, row-major.
std::vector<double> ParseList(const std::string& text, size_t count, const std::string& what) {
  const std::vector<std::string> parts = Split(text, ',');
  if (parts.size() != count) {
    throw RowError(what + ": expected " + std::to_string(count) + " comma-separated numbers, got " +
                   std::to_string(parts.size()));
  }
  std::vector<double> values;
  for (const std::string& part : parts) values.push_back(ParseDouble(part, what));
  return values;
}

Eigen::Matrix3d ParseK(const std::string& text, const std::string& what) {
  const std::vector<double> v = ParseList(text, 9, what);
  const Eigen::Matrix3d K =
      Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(v.data());
  if (K(2, 0) != 0 || K(2, 1) != 0 || K(2, 2) != 1 || !(K(0, 0) > 0) || !(K(1, 1) > 0)) {
    throw RowError(what + ": not intrinsics (last row must be 0,0,1 and the focals positive)");
  }
  return K;
}

Eigen::Matrix4d ParseT(const std::string& text, const std::string& what, bool rigid) {
  const std::vector<double> v = ParseList(text, 16, what);
  const Eigen::Matrix4d T =
      Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(v.data());
  if (T.row(3) != Eigen::RowVector4d(0, 0, 0, 1)) {
    throw RowError(what + ": last row must be 0,0,0,1");
  }
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  if (rigid && ((R * R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-5 ||
                R.determinant() < 0)) {
    throw RowError(what + ": the 3x3 block is not a rotation");
  }
  return T;
}

MegaDepthPair ParseRow(const std::string& text, int line) {
  const std::vector<std::string> f = Split(text, '\t');
  if (f.size() != kFields) {
    throw RowError("expected " + std::to_string(kFields) + " tab-separated fields, got " +
                   std::to_string(f.size()));
  }
  MegaDepthPair pair;
  pair.line = line;
  pair.scene_file = f[0];
  pair.pair_index = ParseInt(f[1], "pair_idx");
  pair.idx0 = ParseInt(f[2], "idx0");
  pair.idx1 = ParseInt(f[3], "idx1");
  pair.overlap = ParseDouble(f[4], "overlap");
  pair.image0 = f[5];
  pair.image1 = f[6];
  if (pair.scene_file.empty() || pair.image0.empty() || pair.image1.empty()) {
    throw RowError("empty scene file or image path");
  }
  pair.K0 = ParseK(f[7], "K0");
  pair.K1 = ParseK(f[8], "K1");
  pair.T0 = ParseT(f[9], "T0", true);
  pair.T1 = ParseT(f[10], "T1", true);
  pair.T_0to1 = ParseT(f[11], "T_0to1", false);
  const double deviation = (pair.T1 * pair.T0.inverse() - pair.T_0to1).cwiseAbs().maxCoeff();
  const double tolerance = 1e-6 * (1.0 + pair.T_0to1.cwiseAbs().maxCoeff());
  if (!(deviation <= tolerance)) {
    std::ostringstream message;
    message << "T_0to1 differs from T1 * inv(T0) by up to " << deviation << " (corrupt row)";
    throw RowError(message.str());
  }
  return pair;
}

SceneCamera CameraOf(const std::string& image, const Eigen::Matrix3d& K, const Eigen::Matrix4d& T,
                     const fs::path& root) {
  SceneCamera camera;
  camera.name = image;
  camera.image_path = (root / image).string();
  camera.K = K;
  camera.R = T.topLeftCorner<3, 3>();
  camera.t = T.topRightCorner<3, 1>();
  return camera;
}

bool SameCamera(const SceneCamera& a, const SceneCamera& b) {
  return (a.K - b.K).cwiseAbs().maxCoeff() <= 1e-9 && (a.R - b.R).cwiseAbs().maxCoeff() <= 1e-9 &&
         (a.t - b.t).cwiseAbs().maxCoeff() <= 1e-9 * (1.0 + a.t.cwiseAbs().maxCoeff());
}

}  // namespace

std::vector<MegaDepthPair> ReadMegaDepthPairs(const std::string& tsv_path) {
  std::ifstream in(tsv_path);
  if (!in) throw std::runtime_error("cannot open MegaDepth pair list '" + tsv_path + "'");
  std::vector<MegaDepthPair> pairs;
  std::string text;
  for (int line = 1; std::getline(in, text); ++line) {
    if (!text.empty() && text.back() == '\r') text.pop_back();
    if (text.empty() || text[0] == '#') continue;
    try {
      pairs.push_back(ParseRow(text, line));
    } catch (const RowError& e) {
      throw std::runtime_error("'" + tsv_path + "' line " + std::to_string(line) + ": " + e.what());
    }
  }
  if (in.bad()) throw std::runtime_error("failed reading '" + tsv_path + "'");
  if (pairs.empty()) throw std::runtime_error("'" + tsv_path + "' lists no pairs");
  return pairs;
}

std::string MegaDepthPairIdentifier(const MegaDepthPair& pair) {
  return pair.image0 + "#" + pair.image1;
}

PairBenchmark LoadMegaDepthBenchmark(const std::string& tsv_path, const std::string& root) {
  if (!fs::is_directory(root)) {
    throw std::runtime_error("MegaDepth root '" + root + "' is not a folder");
  }
  const std::vector<MegaDepthPair> rows = ReadMegaDepthPairs(tsv_path);
  PairBenchmark benchmark;
  const fs::path tsv = fs::path(tsv_path).lexically_normal();
  benchmark.name = tsv.parent_path().filename().string();
  if (benchmark.name.empty() || benchmark.name == "." || benchmark.name == "..") {
    benchmark.name = tsv.stem().string();
  }
  std::map<std::string, int> seen_pairs;
  std::map<std::string, int> image_index;  // relative path -> index
  std::vector<int> first_line;             // per image
  const auto add_image = [&](const std::string& image, const Eigen::Matrix3d& K,
                             const Eigen::Matrix4d& T, int line) {
    const SceneCamera camera = CameraOf(image, K, T, root);
    const auto [it, inserted] = image_index.emplace(image, static_cast<int>(image_index.size()));
    if (inserted) {
      benchmark.cameras.push_back(camera);
      benchmark.image_paths.push_back(camera.image_path);
      first_line.push_back(line);
    } else if (!SameCamera(benchmark.cameras[it->second], camera)) {
      throw std::runtime_error("'" + tsv_path + "' line " + std::to_string(line) + ": image '" +
                               image + "' has another K or T than on line " +
                               std::to_string(first_line[it->second]));
    }
    return it->second;
  };
  for (const MegaDepthPair& row : rows) {
    if (!seen_pairs.emplace(MegaDepthPairIdentifier(row), row.line).second) {
      ++benchmark.duplicate_pairs_removed;
      continue;
    }
    const int i = add_image(row.image0, row.K0, row.T0, row.line);
    const int j = add_image(row.image1, row.K1, row.T1, row.line);
    benchmark.pairs.emplace_back(i, j);
    benchmark.pair_labels.push_back(row.scene_file + "#" + std::to_string(row.pair_index));
  }
  int missing = 0;
  size_t first_missing = 0;
  for (size_t k = 0; k < benchmark.image_paths.size(); ++k) {
    if (!fs::is_regular_file(benchmark.image_paths[k]) && missing++ == 0) first_missing = k;
  }
  if (missing > 0) {
    throw std::runtime_error(std::to_string(missing) + " of the " +
                             std::to_string(benchmark.image_paths.size()) + " images of '" +
                             tsv_path + "' are missing under the MegaDepth root '" + root +
                             "'; the first is '" + benchmark.image_paths[first_missing] +
                             "' (line " + std::to_string(first_line[first_missing]) + ")");
  }
  benchmark.thresholds = {5.0, 10.0, 20.0};
  benchmark.unit = "deg";
  return benchmark;
}

}  // namespace loflat
