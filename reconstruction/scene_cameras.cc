#include "reconstruction/scene_cameras.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace loflat {
namespace {

namespace fs = std::filesystem;

struct Token {
  std::string text;
  int line;
};

std::ifstream OpenOrThrow(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open '" + path + "'");
  return in;
}

std::vector<Token> SplitLine(const std::string& line, int line_number) {
  std::istringstream words(line);
  std::vector<Token> tokens;
  for (std::string word; words >> word;) tokens.push_back({word, line_number});
  return tokens;
}

double ParseNumber(const Token& token, const std::string& file) {
  const char* begin = token.text.c_str();
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(begin, &end);
  if (end == begin || *end != '\0' || errno == ERANGE || !std::isfinite(value)) {
    throw std::runtime_error(file + ":" + std::to_string(token.line) +
                             ": expected a number, got '" + token.text + "'");
  }
  return value;
}

Eigen::Matrix3d RowMajor3x3(const std::vector<double>& v, size_t offset) {
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m(r, c) = v[offset + 3 * r + c];
  }
  return m;
}

// The files store rotations to about 6 digits; anything further off is not a rotation.
void CheckCamera(const SceneCamera& camera, const std::string& where) {
  const Eigen::Matrix3d& K = camera.K;
  if (!(K(0, 0) > 0 && K(1, 1) > 0) || K(1, 0) != 0 || K(2, 0) != 0 || K(2, 1) != 0 ||
      std::abs(K(2, 2) - 1.0) > 1e-9) {
    throw std::runtime_error(where +
                             ": K is not an upper-triangular intrinsic matrix with "
                             "positive focal lengths and K33 = 1");
  }
  const double orthogonality =
      (camera.R * camera.R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orthogonality > 1e-3 || camera.R.determinant() < 0) {
    throw std::runtime_error(
        where + ": R is not a rotation (|R R^T - I| = " + std::to_string(orthogonality) +
        ", det = " + std::to_string(camera.R.determinant()) + ")");
  }
}

}  // namespace

SceneCamera ReadStrechaCamera(const std::string& camera_file, const std::string& image_path) {
  std::ifstream in = OpenOrThrow(camera_file);
  std::vector<Token> tokens;
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    const std::vector<Token> words = SplitLine(line, ++line_number);
    tokens.insert(tokens.end(), words.begin(), words.end());
  }
  constexpr size_t kCount = 26;
  if (tokens.size() != kCount) {
    throw std::runtime_error(camera_file + ": expected " + std::to_string(kCount) +
                             " numbers (K, 3 distortion, R, C, width, height), found " +
                             std::to_string(tokens.size()));
  }
  std::vector<double> v;
  for (const Token& token : tokens) v.push_back(ParseNumber(token, camera_file));

  SceneCamera camera;
  camera.name = fs::path(camera_file).filename().replace_extension().string();
  camera.image_path = image_path;
  camera.K = RowMajor3x3(v, 0);
  const Eigen::Matrix3d R_cam_to_world = RowMajor3x3(v, 12);
  const Eigen::Vector3d centre(v[21], v[22], v[23]);
  camera.R = R_cam_to_world.transpose();
  camera.t = -camera.R * centre;
  for (const int index : {24, 25}) {
    if (v[index] < 1 || v[index] != std::floor(v[index])) {
      throw std::runtime_error(camera_file + ":" + std::to_string(tokens[index].line) +
                               ": image size must be positive integers, got '" +
                               tokens[index].text + "'");
    }
  }
  camera.width = static_cast<int>(v[24]);
  camera.height = static_cast<int>(v[25]);
  CheckCamera(camera, camera_file);
  // The files give R to ~6 digits; the nearest rotation (SVD, Frobenius norm) keeps pose
  // comparisons and quaternion conversions exact. The centre is kept, so t is recomputed.
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(camera.R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  camera.R = svd.matrixU() * svd.matrixV().transpose();
  camera.t = -camera.R * centre;
  return camera;
}

std::vector<SceneCamera> ReadStrechaCameras(const std::string& image_dir,
                                            const std::string& gt_dir) {
  std::error_code ec;
  if (!fs::is_directory(gt_dir, ec)) {
    throw std::runtime_error("ground-truth folder '" + gt_dir + "' does not exist");
  }
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(gt_dir)) {
    if (entry.is_regular_file() && entry.path().extension() == ".camera") {
      files.push_back(entry.path());
    }
  }
  if (files.empty()) {
    throw std::runtime_error("ground-truth folder '" + gt_dir + "' holds no .camera file");
  }
  std::sort(files.begin(), files.end());
  std::vector<SceneCamera> cameras;
  for (const fs::path& file : files) {
    const std::string image_name = file.filename().replace_extension().string();
    cameras.push_back(
        ReadStrechaCamera(file.string(), (fs::path(image_dir) / image_name).string()));
  }
  return cameras;
}

std::vector<SceneCamera> ReadMiddleburyCameras(const std::string& par_file) {
  std::ifstream in = OpenOrThrow(par_file);
  const fs::path folder = fs::path(par_file).parent_path();
  std::string line;
  int line_number = 0;
  // Skip blank lines before the count.
  std::vector<Token> words;
  while (words.empty() && std::getline(in, line)) words = SplitLine(line, ++line_number);
  if (words.size() != 1) {
    throw std::runtime_error(par_file + ":" + std::to_string(line_number) +
                             ": expected the number of cameras alone on the first line");
  }
  const double count = ParseNumber(words[0], par_file);
  if (count < 1 || count != std::floor(count)) {
    throw std::runtime_error(par_file + ":" + std::to_string(line_number) +
                             ": camera count must be a positive integer, got '" + words[0].text +
                             "'");
  }
  constexpr size_t kFields = 1 + 9 + 9 + 3;
  std::vector<SceneCamera> cameras;
  while (std::getline(in, line)) {
    words = SplitLine(line, ++line_number);
    if (words.empty()) continue;
    const std::string where = par_file + ":" + std::to_string(line_number);
    if (words.size() != kFields) {
      throw std::runtime_error(where +
                               ": expected 'name k11..k33 r11..r33 t1 t2 t3' (22 fields), "
                               "found " +
                               std::to_string(words.size()) + " fields");
    }
    std::vector<double> v;
    for (size_t i = 1; i < words.size(); ++i) v.push_back(ParseNumber(words[i], par_file));
    SceneCamera camera;
    camera.name = words[0].text;
    camera.image_path = (folder / camera.name).string();
    camera.K = RowMajor3x3(v, 0);
    camera.R = RowMajor3x3(v, 9);
    camera.t = Eigen::Vector3d(v[18], v[19], v[20]);
    CheckCamera(camera, where);
    cameras.push_back(camera);
  }
  if (cameras.size() != static_cast<size_t>(count)) {
    throw std::runtime_error(par_file + ": the first line announces " +
                             std::to_string(static_cast<long>(count)) +
                             " cameras, the file lists " + std::to_string(cameras.size()));
  }
  return cameras;
}

std::vector<SceneCamera> CamerasWithImageFiles(const std::vector<SceneCamera>& cameras) {
  std::vector<SceneCamera> kept;
  for (const SceneCamera& camera : cameras) {
    if (std::filesystem::is_regular_file(camera.image_path)) kept.push_back(camera);
  }
  return kept;
}

std::vector<SceneCamera> WithImageDir(std::vector<SceneCamera> cameras,
                                      const std::string& image_dir) {
  for (SceneCamera& camera : cameras) {
    camera.image_path = (std::filesystem::path(image_dir) / camera.name).string();
  }
  return cameras;
}

}  // namespace loflat
