#include "sfm/model_statistics.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <opencv2/calib3d.hpp>
#include <random>
#include <sstream>

namespace loflat {
namespace {

namespace fs = std::filesystem;

bool HaveColmap() {
  return std::system("command -v colmap > /dev/null 2>&1") == 0;
}

int RunShell(const std::string& command, std::string* output) {
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return -1;
  output->clear();
  char buffer[4096];
  for (size_t n; (n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0;) output->append(buffer, n);
  return ::pclose(pipe);
}

// `Label: value` lines of `colmap model_analyzer` (stdout in 3.8, glog lines in later versions:
// the label is searched anywhere in the line, the value is its last word without "px").
std::map<std::string, double> ParseAnalyzer(const std::string& text) {
  std::map<std::string, double> values;
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    const size_t colon = line.rfind(':');
    if (colon == std::string::npos) continue;
    std::string label = line.substr(0, colon);
    const size_t bracket = label.rfind(']');  // glog prefix
    if (bracket != std::string::npos) label = label.substr(bracket + 1);
    label.erase(0, label.find_first_not_of(' '));
    std::string value = line.substr(colon + 1);
    if (const size_t px = value.find("px"); px != std::string::npos) value.erase(px);
    try {
      values[label] = std::stod(value);
    } catch (const std::exception&) {
    }
  }
  return values;
}

// The projection done by OpenCV (an independent implementation of the pinhole + Brown
// distortion that COLMAP's PINHOLE..OPENCV models are special cases of).
Eigen::Vector2d OpenCvProject(const ModelCamera& camera, const Eigen::Vector3d& x_cam) {
  const std::vector<double>& p = camera.params;
  double fx, fy, cx, cy;
  cv::Mat dist = cv::Mat::zeros(1, 4, CV_64F);
  switch (camera.model_id) {
    case 0:
      fx = fy = p[0], cx = p[1], cy = p[2];
      break;
    case 1:
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      break;
    case 2:
      fx = fy = p[0], cx = p[1], cy = p[2], dist.at<double>(0) = p[3];
      break;
    case 3:
      fx = fy = p[0], cx = p[1], cy = p[2];
      dist.at<double>(0) = p[3], dist.at<double>(1) = p[4];
      break;
    case 4:
      fx = p[0], fy = p[1], cx = p[2], cy = p[3];
      for (int k = 0; k < 4; ++k) dist.at<double>(k) = p[4 + k];
      break;
    default:
      throw std::logic_error("no OpenCV equivalent");
  }
  const cv::Matx33d K(fx, 0, cx, 0, fy, cy, 0, 0, 1);
  const std::vector<cv::Point3d> object = {{x_cam.x(), x_cam.y(), x_cam.z()}};
  std::vector<cv::Point2d> image;
  cv::projectPoints(object, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, dist, image);
  return {image[0].x, image[0].y};
}

ModelCamera Camera(uint32_t id, int model_id, std::vector<double> params) {
  ModelCamera camera;
  camera.camera_id = id;
  camera.model_id = model_id;
  camera.model_name = CameraModelName(model_id);
  camera.width = 800;
  camera.height = 600;
  camera.params = std::move(params);
  return camera;
}

// Images around the origin looking at it, points near the origin observed with pixel noise;
// stored point errors computed with OpenCV's projection.
ColmapModel NoisyModel(uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.7);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  ColmapModel model;
  model.cameras[1] = Camera(1, 0, {700, 400, 300});
  model.cameras[2] = Camera(2, 1, {720, 710, 401, 299});
  model.cameras[3] = Camera(3, 2, {690, 399, 301, -0.08});
  model.cameras[4] = Camera(4, 3, {705, 400, 300, 0.05, -0.01});
  model.cameras[5] = Camera(5, 4, {700, 695, 402, 298, -0.1, 0.02, 0.002, -0.001});
  for (uint32_t i = 1; i <= 8; ++i) {
    ModelImage image;
    image.image_id = i;
    image.camera_id = (i - 1) % 5 + 1;
    image.name = "img" + std::to_string(i) + ".png";
    const double angle = 0.4 * i;
    const Eigen::Vector3d centre(6 * std::sin(angle), 0.5 * uniform(rng), -6 * std::cos(angle));
    // Look at the origin: z axis towards -centre.
    const Eigen::Vector3d z = (-centre).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    Eigen::Matrix3d R;
    R.row(0) = x.transpose();
    R.row(1) = z.cross(x).transpose();
    R.row(2) = z.transpose();
    image.q = Eigen::Quaterniond(R);
    image.t = -R * centre;
    model.images[i] = image;
  }
  for (uint64_t p = 1; p <= 60; ++p) {
    ModelPoint3D point;
    point.id = p;
    point.xyz = Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng));
    double sum = 0.0;
    const int length = 2 + static_cast<int>(p % 4);
    for (int k = 0; k < length; ++k) {
      ModelImage& image = model.images.at(static_cast<uint32_t>((p + 3 * k) % 8 + 1));
      const Eigen::Vector3d x_cam = image.R() * point.xyz + image.t;
      const Eigen::Vector2d exact = OpenCvProject(model.cameras.at(image.camera_id), x_cam);
      const Eigen::Vector2d observed = exact + Eigen::Vector2d(noise(rng), noise(rng));
      point.track.emplace_back(image.image_id, static_cast<uint32_t>(image.points2D.size()));
      image.points2D.push_back(observed);
      image.point3D_ids.push_back(p);
      sum += (observed - exact).norm();
    }
    point.error = sum / length;
    model.points[p] = point;
  }
  return model;
}

TEST(Projection, MatchesOpenCvForEveryProjectableModel) {
  const std::vector<ModelCamera> cameras = {
      Camera(1, 0, {700, 400, 300}),
      Camera(2, 1, {720, 710, 401, 299}),
      Camera(3, 2, {690, 399, 301, -0.08}),
      Camera(4, 3, {705, 400, 300, 0.05, -0.01}),
      Camera(5, 4, {700, 695, 402, 298, -0.1, 0.02, 0.002, -0.001}),
  };
  const std::vector<Eigen::Vector3d> points = {
      {0, 0, 1}, {0.3, -0.2, 1.5}, {-0.4, 0.35, 2.0}, {1.0, 0.7, 3.0}};
  for (const ModelCamera& camera : cameras) {
    for (const Eigen::Vector3d& x : points) {
      EXPECT_LT((ProjectToPixel(camera, x) - OpenCvProject(camera, x)).norm(), 1e-9)
          << camera.model_name << " at " << x.transpose();
    }
  }
  // A distortion that must matter: OPENCV differs from its undistorted PINHOLE.
  const Eigen::Vector2d distorted = ProjectToPixel(cameras[4], points[3]);
  const Eigen::Vector2d pinhole = ProjectToPixel(Camera(6, 1, {700, 695, 402, 298}), points[3]);
  EXPECT_GT((distorted - pinhole).norm(), 1.0);
  EXPECT_FALSE(CanProjectWithCameraModel(7));
  EXPECT_THROW(ProjectToPixel(Camera(7, 7, {700, 700, 400, 300, 0.9}), points[1]),
               std::invalid_argument);
}

TEST(ModelStatistics, HandCountedSmallModel) {
  ColmapModel model;
  model.cameras[1] = Camera(1, 0, {100, 50, 50});
  for (uint32_t i = 1; i <= 2; ++i) {
    ModelImage image;
    image.image_id = i;
    image.camera_id = 1;
    image.name = std::to_string(i);
    image.points2D.assign(4, Eigen::Vector2d(50, 50));
    image.point3D_ids.assign(4, kInvalidPoint3DId);
    model.images[i] = image;
  }
  // Tracks of length 2, 2, 2 (one image twice is allowed in COLMAP) with errors 0.5, none, 1.
  const double errors[] = {0.5, -1.0, 1.0};
  for (uint64_t p = 0; p < 3; ++p) {
    ModelPoint3D point;
    point.id = p + 1;
    point.xyz = Eigen::Vector3d(0, 0, 5);
    point.error = errors[p];
    point.track = {{1, static_cast<uint32_t>(p)}, {2, static_cast<uint32_t>(p)}};
    model.points[p + 1] = point;
  }
  model.points[3].track.emplace_back(1, 3);  // track length 3
  const ModelStatistics stats = ComputeStatistics(model);
  EXPECT_EQ(stats.cameras, 1);
  EXPECT_EQ(stats.registered_images, 2);
  EXPECT_EQ(stats.points, 3);
  EXPECT_EQ(stats.observations, 7);
  EXPECT_DOUBLE_EQ(stats.mean_track_length, 7.0 / 3.0);
  EXPECT_DOUBLE_EQ(stats.mean_observations_per_image, 3.5);
  EXPECT_DOUBLE_EQ(stats.mean_reprojection_error, 0.75);
  // Every observation sits at the principal point, where (0, 0, 5) projects: zero error.
  EXPECT_NEAR(stats.recomputed_reprojection_error, 0.0, 1e-12);

  model.cameras[1] = Camera(1, 7, {100, 100, 50, 50, 0.5});  // FOV: not projectable
  EXPECT_TRUE(std::isnan(ComputeStatistics(model).recomputed_reprojection_error));
  EXPECT_EQ(ComputeStatistics(ColmapModel{}).mean_reprojection_error, 0.0);
}

TEST(ModelStatistics, RecomputedErrorMatchesStoredOpenCvErrors) {
  const ColmapModel model = NoisyModel(7);
  const ModelStatistics stats = ComputeStatistics(model);
  EXPECT_EQ(stats.registered_images, 8);
  EXPECT_GT(stats.mean_reprojection_error, 0.5);  // about 0.7 * sqrt(pi / 2)
  EXPECT_NEAR(stats.recomputed_reprojection_error, stats.mean_reprojection_error, 1e-9);
}

TEST(ModelStatistics, AgreesWithColmapModelAnalyzer) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap is not on PATH";
  const fs::path dir =
      fs::temp_directory_path() / ("loflat_model_statistics_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ColmapModel model = NoisyModel(11);
  model.points.at(5).error = -1.0;  // COLMAP leaves such points out of the mean
  WriteColmapModelBinary(model, dir.string());
  std::string output;
  ASSERT_EQ(RunShell("colmap model_analyzer --path " + dir.string(), &output), 0) << output;
  fs::remove_all(dir);
  const std::map<std::string, double> analyzer = ParseAnalyzer(output);
  for (const char* label :
       {"Cameras", "Registered images", "Points", "Observations", "Mean track length",
        "Mean observations per image", "Mean reprojection error"}) {
    ASSERT_EQ(analyzer.count(label), 1u) << "no '" << label << "' in:\n" << output;
  }
  const ModelStatistics stats = ComputeStatistics(model);
  EXPECT_EQ(analyzer.at("Cameras"), stats.cameras);
  EXPECT_EQ(analyzer.at("Registered images"), stats.registered_images);
  EXPECT_EQ(analyzer.at("Points"), stats.points);
  EXPECT_EQ(analyzer.at("Observations"), stats.observations);
  // model_analyzer prints six decimals.
  EXPECT_NEAR(analyzer.at("Mean track length"), stats.mean_track_length, 1e-6);
  EXPECT_NEAR(analyzer.at("Mean observations per image"), stats.mean_observations_per_image, 1e-6);
  EXPECT_NEAR(analyzer.at("Mean reprojection error"), stats.mean_reprojection_error, 1e-6);
  // COLMAP's mean of the stored errors (OpenCV projections) against ours recomputed, point 5
  // aside.
  ColmapModel without = model;
  without.points.erase(5);
  EXPECT_NEAR(analyzer.at("Mean reprojection error"),
              ComputeStatistics(without).recomputed_reprojection_error, 1e-6);
}

}  // namespace
}  // namespace loflat
