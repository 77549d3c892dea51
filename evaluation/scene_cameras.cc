#include "evaluation/scene_cameras.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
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

// The non-empty lines of a file, split into tokens, `#` comment lines left out when asked.
std::vector<std::vector<Token>> ReadTokenLines(const std::string& path, bool skip_comments) {
  std::ifstream in = OpenOrThrow(path);
  std::vector<std::vector<Token>> lines;
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    std::vector<Token> words = SplitLine(line, ++line_number);
    if (words.empty() || (skip_comments && words[0].text[0] == '#')) continue;
    lines.push_back(std::move(words));
  }
  return lines;
}

// `path:line` of a token.
std::string Where(const std::string& path, const Token& token) {
  return path + ":" + std::to_string(token.line);
}

// The numbers of one line, which must hold exactly `count` of them.
std::vector<double> LineNumbers(const std::vector<Token>& line, size_t count,
                                const std::string& path, const std::string& what) {
  if (line.size() != count) {
    throw std::runtime_error(Where(path, line[0]) + ": expected " + what + " (" +
                             std::to_string(count) + " numbers), found " +
                             std::to_string(line.size()) + " fields");
  }
  std::vector<double> values;
  for (const Token& token : line) values.push_back(ParseNumber(token, path));
  return values;
}

// The nearest rotation (SVD, Frobenius norm) to a matrix that files give to a few digits.
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& R) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * svd.matrixV().transpose();
}

// Pinhole coordinates of a pixel.
Eigen::Vector2d Normalised(const SceneCamera& camera, const Eigen::Vector2d& pixel) {
  return {(pixel.x() - camera.K(0, 2)) / camera.K(0, 0),
          (pixel.y() - camera.K(1, 2)) / camera.K(1, 1)};
}

// The pixel of pinhole coordinates.
Eigen::Vector2d Pixel(const SceneCamera& camera, const Eigen::Vector2d& n) {
  return {camera.K(0, 2) + camera.K(0, 0) * n.x(), camera.K(1, 2) + camera.K(1, 1) * n.y()};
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

Eigen::Vector2d DistortPixel(const SceneCamera& camera, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d n = Normalised(camera, pixel);
  const double r2 = n.squaredNorm();
  return Pixel(camera, (1.0 + camera.k1 * r2 + camera.k2 * r2 * r2) * n);
}

Eigen::Vector2d UndistortPixel(const SceneCamera& camera, const Eigen::Vector2d& pixel) {
  const Eigen::Vector2d m = Normalised(camera, pixel);
  const double distorted_radius = m.norm();
  if (distorted_radius == 0.0 || (camera.k1 == 0.0 && camera.k2 == 0.0)) return pixel;
  const double k1 = camera.k1, k2 = camera.k2;
  double r = distorted_radius;
  for (int iteration = 0; iteration < 50; ++iteration) {
    const double r2 = r * r;
    const double slope = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2;
    if (slope <= 0.0) break;
    const double step = (r * (1.0 + k1 * r2 + k2 * r2 * r2) - distorted_radius) / slope;
    r -= step;
    if (std::abs(step) < 1e-14 * std::max(1.0, r)) break;
  }
  const double r2 = r * r;
  const double residual = r * (1.0 + k1 * r2 + k2 * r2 * r2) - distorted_radius;
  if (!(r > 0.0) || std::abs(residual) > 1e-9 || 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2 <= 0.0) {
    throw std::runtime_error("camera '" + camera.name + "': radial distortion (k1 " +
                             std::to_string(k1) + ", k2 " + std::to_string(k2) +
                             ") cannot be inverted at pixel (" + std::to_string(pixel.x()) + ", " +
                             std::to_string(pixel.y()) + ")");
  }
  return Pixel(camera, (r / distorted_radius) * m);
}

BundlerCameras ReadBundlerCameras(const std::string& bundle_file,
                                  const std::vector<BundlerImage>& images) {
  const std::vector<std::vector<Token>> lines = ReadTokenLines(bundle_file, false);
  if (lines.empty() || lines[0][0].text != "#" || lines[0].size() < 3 ||
      lines[0][1].text != "Bundle" || lines[0][2].text != "file") {
    throw std::runtime_error(bundle_file + ":1: expected the header '# Bundle file v0.3'");
  }
  if (lines.size() < 2)
    throw std::runtime_error(bundle_file + ": no 'num_cameras num_points' line");
  const std::vector<double> counts =
      LineNumbers(lines[1], 2, bundle_file, "'num_cameras num_points'");
  const double num_cameras = counts[0];
  if (num_cameras < 0 || num_cameras != std::floor(num_cameras) || counts[1] < 0 ||
      counts[1] != std::floor(counts[1])) {
    throw std::runtime_error(Where(bundle_file, lines[1][0]) +
                             ": camera and point counts must be non-negative integers");
  }
  if (static_cast<size_t>(num_cameras) != images.size()) {
    throw std::runtime_error(Where(bundle_file, lines[1][0]) + ": the file has " +
                             std::to_string(static_cast<long>(num_cameras)) +
                             " cameras but there are " + std::to_string(images.size()) +
                             " images (camera k is the k-th image)");
  }
  constexpr size_t kLinesPerCamera = 5;
  if (lines.size() < 2 + kLinesPerCamera * images.size()) {
    throw std::runtime_error(bundle_file + ": the file ends inside camera " +
                             std::to_string((lines.size() - 2) / kLinesPerCamera) + " of " +
                             std::to_string(images.size()));
  }
  // OpenCV's camera looks down +z with y down: flip Bundler's y and z axes.
  const Eigen::Matrix3d flip = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
  BundlerCameras result;
  for (size_t k = 0; k < images.size(); ++k) {
    const size_t first = 2 + kLinesPerCamera * k;
    const std::vector<double> intrinsics = LineNumbers(lines[first], 3, bundle_file, "'f k1 k2'");
    Eigen::Matrix3d R;
    for (int row = 0; row < 3; ++row) {
      const std::vector<double> r =
          LineNumbers(lines[first + 1 + row], 3, bundle_file, "a row of R");
      R.row(row) = Eigen::Vector3d(r[0], r[1], r[2]).transpose();
    }
    const std::vector<double> t = LineNumbers(lines[first + 4], 3, bundle_file, "t");
    const BundlerImage& image = images[k];
    if (intrinsics[0] == 0.0) {
      result.unreconstructed.push_back(image.path);
      continue;
    }
    if (image.width <= 0 || image.height <= 0) {
      throw std::runtime_error("image '" + image.path + "' of '" + bundle_file +
                               "' has no size (the principal point is its centre)");
    }
    SceneCamera camera;
    camera.name = fs::path(image.path).filename().string();
    camera.image_path = image.path;
    camera.width = image.width;
    camera.height = image.height;
    camera.K << intrinsics[0], 0, (image.width - 1) / 2.0, 0, intrinsics[0],
        (image.height - 1) / 2.0, 0, 0, 1;
    camera.k1 = intrinsics[1];
    camera.k2 = intrinsics[2];
    camera.R = flip * R;
    camera.t = flip * Eigen::Vector3d(t[0], t[1], t[2]);
    CheckCamera(camera, Where(bundle_file, lines[first][0]));
    const Eigen::Vector3d centre = -camera.R.transpose() * camera.t;
    camera.R = NearestRotation(camera.R);
    camera.t = -camera.R * centre;
    result.cameras.push_back(camera);
  }
  return result;
}

std::vector<SceneCamera> ReadRgbdCameras(const std::string& dir,
                                         const PinholeIntrinsics& intrinsics) {
  const PinholeIntrinsics& in = intrinsics;
  if (!(in.fx > 0 && in.fy > 0 && std::isfinite(in.cx) && std::isfinite(in.cy))) {
    throw std::runtime_error("RGB-D folder '" + dir +
                             "': intrinsics need positive focal lengths and a finite principal "
                             "point");
  }
  const std::string pose_file = (fs::path(dir) / "pose.txt").string();
  const std::vector<std::vector<Token>> lines = ReadTokenLines(pose_file, true);
  if (lines.empty()) throw std::runtime_error("'" + pose_file + "' lists no frame");
  std::vector<SceneCamera> cameras;
  for (size_t k = 0; k < lines.size(); ++k) {
    const std::vector<double> v = LineNumbers(lines[k], 7, pose_file, "'tx ty tz qx qy qz qw'");
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1.0) > 1e-3) {
      throw std::runtime_error(Where(pose_file, lines[k][0]) + ": quaternion norm " +
                               std::to_string(q.norm()) + " is not 1");
    }
    const Eigen::Matrix3d R_camera_to_world = q.normalized().toRotationMatrix();
    const Eigen::Vector3d centre(v[0], v[1], v[2]);
    const std::string frame = std::to_string(k + 1);
    SceneCamera camera;
    camera.name = frame + ".png";
    camera.image_path = (fs::path(dir) / "color" / camera.name).string();
    camera.depth_path = (fs::path(dir) / "depth" / (frame + ".pgm")).string();
    camera.depth_scale = 1e-3;
    camera.K << in.fx, 0, in.cx, 0, in.fy, in.cy, 0, 0, 1;
    camera.R = R_camera_to_world.transpose();
    camera.t = -camera.R * centre;
    cameras.push_back(camera);
  }
  return cameras;
}

std::vector<SceneCamera> ReadMegaDepthCameras(const std::string& cameras_file) {
  const std::vector<std::vector<Token>> lines = ReadTokenLines(cameras_file, true);
  if (lines.empty()) throw std::runtime_error("'" + cameras_file + "' lists no camera");
  const fs::path folder = fs::path(cameras_file).parent_path();
  std::vector<SceneCamera> cameras;
  for (const std::vector<Token>& line : lines) {
    const std::string where = Where(cameras_file, line[0]);
    if (line.size() != 1 + 9 + 16) {
      throw std::runtime_error(where + ": expected 'name K(9) T(16)' (26 fields), found " +
                               std::to_string(line.size()) + " fields");
    }
    std::vector<double> v;
    for (size_t i = 1; i < line.size(); ++i) v.push_back(ParseNumber(line[i], cameras_file));
    if (v[21] != 0 || v[22] != 0 || v[23] != 0 || v[24] != 1) {
      throw std::runtime_error(where + ": the last row of T must be 0 0 0 1");
    }
    SceneCamera camera;
    camera.name = line[0].text;
    camera.image_path = (folder / camera.name).string();
    camera.depth_path = (folder / fs::path(camera.name).replace_extension(".h5")).string();
    camera.K = RowMajor3x3(v, 0);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) camera.R(r, c) = v[9 + 4 * r + c];
      camera.t(r) = v[9 + 4 * r + 3];
    }
    CheckCamera(camera, where);
    cameras.push_back(camera);
  }
  return cameras;
}

cv::Size ImageFileSize(const std::string& path) {
  const cv::Mat image = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (image.empty()) throw std::runtime_error("cannot read image '" + path + "'");
  return image.size();
}

std::vector<BundlerImage> ListBundlerImages(const std::string& images_dir) {
  std::error_code ec;
  if (!fs::is_directory(images_dir, ec)) {
    throw std::runtime_error("image folder '" + images_dir + "' does not exist");
  }
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(images_dir)) {
    std::string extension = entry.path().extension().string();
    std::transform(extension.begin(), extension.end(), extension.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (entry.is_regular_file() && (extension == ".jpg" || extension == ".jpeg" ||
                                    extension == ".png" || extension == ".ppm")) {
      files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  std::vector<BundlerImage> images;
  for (const fs::path& file : files) {
    const cv::Size size = ImageFileSize(file.string());
    images.push_back({file.string(), size.width, size.height});
  }
  return images;
}

}  // namespace loflat
