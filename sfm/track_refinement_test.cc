#include "sfm/track_refinement.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <random>

#include "colmap/colmap_database.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

// A textured plane Z = kDepth (texture over X, Y in [-2, 2]) seen by three cameras; the texture
// is flat (grey 128) for X > kFlatFrom.
constexpr double kDepth = 5.0;
constexpr double kFlatFrom = 1.0;
constexpr int kTexture = 512;
constexpr int kWidth = 640, kHeight = 480;
constexpr double kFocal = 500.0;

cv::Mat MakeTexture(uint32_t seed) {
  cv::Mat noise(kTexture, kTexture, CV_32F);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 255.0);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 1.5);
  cv::normalize(noise, noise, 20, 235, cv::NORM_MINMAX);
  cv::Mat texture;
  noise.convertTo(texture, CV_8U);
  const int flat_from = static_cast<int>((kFlatFrom + 2.0) / 4.0 * kTexture);
  texture.colRange(flat_from, kTexture).setTo(128);
  return texture;
}

Eigen::Matrix3d LookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;  // rows: camera axes in world coordinates (world-to-camera)
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  return R;
}

struct Scene {
  ColmapModel model;  // the true poses and points; points2D are set by the test
  ColmapModel truth;  // points2D = the exact projections
  std::map<uint32_t, cv::Mat> images;
};

// Undistorted rendering by the plane homography, then SIMPLE_RADIAL distortion k by remap.
cv::Mat Render(const cv::Mat& texture, const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
               double k) {
  const double s = 4.0 / kTexture;
  Eigen::Matrix3d A;  // texture array coords -> (X, Y, 1)
  A << s, 0, -2.0 + 0.5 * s, 0, s, -2.0 + 0.5 * s, 0, 0, 1;
  Eigen::Matrix3d K;
  K << kFocal, 0, kWidth / 2.0, 0, kFocal, kHeight / 2.0, 0, 0, 1;
  Eigen::Matrix3d P;  // (X, Y, 1) on the plane -> camera
  P.col(0) = R.col(0);
  P.col(1) = R.col(1);
  P.col(2) = R.col(2) * kDepth + t;
  Eigen::Matrix3d shift;  // COLMAP pixels -> array indices
  shift << 1, 0, -0.5, 0, 1, -0.5, 0, 0, 1;
  const Eigen::Matrix3d H = shift * K * P * A;
  cv::Mat Hcv(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) Hcv.at<double>(r, c) = H(r, c);
  }
  cv::Mat undistorted;
  cv::warpPerspective(texture, undistorted, Hcv, cv::Size(kWidth, kHeight), cv::INTER_CUBIC,
                      cv::BORDER_REFLECT);
  if (k == 0.0) return undistorted;
  cv::Mat map_x(kHeight, kWidth, CV_32F), map_y(kHeight, kWidth, CV_32F);
  for (int v = 0; v < kHeight; ++v) {
    for (int u = 0; u < kWidth; ++u) {
      // Distorted COLMAP pixel -> normalised distorted -> undistort by fixed point.
      const double xd = (u + 0.5 - kWidth / 2.0) / kFocal, yd = (v + 0.5 - kHeight / 2.0) / kFocal;
      double x = xd, y = yd;
      for (int i = 0; i < 50; ++i) {
        const double factor = 1.0 + k * (x * x + y * y);
        x = xd / factor, y = yd / factor;
      }
      map_x.at<float>(v, u) = static_cast<float>(kFocal * x + kWidth / 2.0 - 0.5);
      map_y.at<float>(v, u) = static_cast<float>(kFocal * y + kHeight / 2.0 - 0.5);
    }
  }
  cv::Mat distorted;
  cv::remap(undistorted, distorted, map_x, map_y, cv::INTER_CUBIC, cv::BORDER_REFLECT);
  return distorted;
}

Scene MakeScene(double k) {
  Scene scene;
  const cv::Mat texture = MakeTexture(7);
  const std::vector<Eigen::Vector3d> centres = {{0, 0, 0}, {-1.2, 0.2, 0.4}, {1.0, -0.3, 0.2}};
  for (uint32_t i = 0; i < centres.size(); ++i) {
    ModelCamera camera;
    camera.camera_id = i + 1;
    camera.model_id = 2;
    camera.model_name = "SIMPLE_RADIAL";
    camera.width = kWidth, camera.height = kHeight;
    camera.params = {kFocal, kWidth / 2.0, kHeight / 2.0, i == 0 ? 0.0 : k};
    scene.model.cameras[camera.camera_id] = camera;
    ModelImage image;
    image.image_id = i + 1;
    image.camera_id = camera.camera_id;
    image.name = "view" + std::to_string(i) + ".png";
    const Eigen::Matrix3d R = LookAt(centres[i], Eigen::Vector3d(0, 0, kDepth));
    image.q = Eigen::Quaterniond(R);
    image.t = -R * centres[i];
    scene.model.images[image.image_id] = image;
    scene.images[image.image_id] = Render(texture, R, image.t, camera.params[3]);
  }
  uint64_t id = 1;
  for (double Y = -1.2; Y <= 1.2 + 1e-9; Y += 0.2) {
    for (double X = -1.6; X <= 1.6 + 1e-9; X += 0.2) {
      ModelPoint3D point;
      point.id = id++;
      point.xyz = Eigen::Vector3d(X, Y, kDepth);
      for (auto& [image_id, image] : scene.model.images) {
        const Eigen::Vector3d cam = image.R() * point.xyz + image.t;
        image.points2D.push_back(ProjectToPixel(scene.model.cameras.at(image.camera_id), cam));
        image.point3D_ids.push_back(point.id);
        point.track.emplace_back(image_id, static_cast<uint32_t>(image.points2D.size() - 1));
      }
      scene.model.points[point.id] = point;
    }
  }
  scene.truth = scene.model;
  return scene;
}

bool IsFlat(const Eigen::Vector3d& xyz) {
  // Patches of 11 px reach ~0.1 units around the point: keep a margin from the boundary.
  return xyz.x() > kFlatFrom + 0.15;
}

bool IsTextured(const Eigen::Vector3d& xyz) {
  return xyz.x() < kFlatFrom - 0.15;
}

struct Errors {
  double mean_perturbed = 0, max_exact = 0, mean_perturbed_before = 0;
  int perturbed = 0, exact = 0, flat_moved = 0;
};

// Perturbs views 1 and 2 by 0.3-1 px in random directions (every fourth point keeps view 2
// exact), refines, and measures against the exact projections.
Errors PerturbRefineMeasure(double k, const TrackRefinementOptions& options = {},
                            TrackRefinementStats* stats = nullptr) {
  Scene scene = MakeScene(k);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> magnitude(0.3, 1.0), angle(0.0, 2.0 * M_PI);
  std::map<std::pair<uint32_t, uint32_t>, bool> perturbed;
  for (auto& [point_id, point] : scene.model.points) {
    for (const auto& [image_id, idx] : point.track) {
      const bool perturb = image_id != 1 && !(image_id == 3 && point_id % 4 == 0);
      perturbed[{image_id, idx}] = perturb;
      if (!perturb) continue;
      const double m = magnitude(rng), a = angle(rng);
      scene.model.images.at(image_id).points2D.at(idx) +=
          Eigen::Vector2d(m * std::cos(a), m * std::sin(a));
    }
  }
  const TrackRefinementResult result = RefineTracks(scene.model, scene.images, options);
  if (stats != nullptr) *stats = result.stats;
  Errors e;
  for (const auto& [point_id, point] : scene.model.points) {
    for (const auto& [image_id, idx] : point.track) {
      const Eigen::Vector2d truth = scene.truth.images.at(image_id).points2D.at(idx);
      const Eigen::Vector2d before = scene.model.images.at(image_id).points2D.at(idx);
      const Eigen::Vector2d after = result.model.images.at(image_id).points2D.at(idx);
      if (IsFlat(point.xyz)) {
        e.flat_moved += (after - before).norm() > 0.0 ? 1 : 0;
      } else if (IsTextured(point.xyz)) {
        if (perturbed[{image_id, idx}]) {
          e.mean_perturbed += (after - truth).norm();
          e.mean_perturbed_before += (before - truth).norm();
          ++e.perturbed;
        } else {
          e.max_exact = std::max(e.max_exact, (after - truth).norm());
          ++e.exact;
        }
      }
    }
  }
  e.mean_perturbed /= std::max(1, e.perturbed);
  e.mean_perturbed_before /= std::max(1, e.perturbed);
  return e;
}

TEST(TrackRefinement, PerturbedObservationsReturnToTheTrueProjections) {
  TrackRefinementStats stats;
  const Errors e = PerturbRefineMeasure(0.0, {}, &stats);
  ASSERT_GT(e.perturbed, 200);
  ASSERT_GT(e.exact, 50);
  EXPECT_GT(e.mean_perturbed_before, 0.6);
  EXPECT_LT(e.mean_perturbed, 0.03) << DescribeRefinement(stats);  // measured 0.0095
  EXPECT_LT(e.mean_perturbed, e.mean_perturbed_before / 20.0);
  EXPECT_LT(e.max_exact, 0.05);
  EXPECT_EQ(e.flat_moved, 0);
  EXPECT_GT(stats.rejected_low_texture, 0);
  EXPECT_GT(stats.normals_from_neighbours, stats.normals_from_camera);
}

TEST(TrackRefinement, RadialDistortionIsModelledInTheWarp) {
  TrackRefinementStats stats;
  const Errors e = PerturbRefineMeasure(-0.08, {}, &stats);
  ASSERT_GT(e.perturbed, 200);
  // Up to ~20 px of distortion at the corners; the distorted views are resampled twice (render,
  // then remap), which costs some accuracy against the first test.
  EXPECT_LT(e.mean_perturbed, 0.05) << DescribeRefinement(stats);  // measured 0.018
  EXPECT_LT(e.max_exact, 0.1);
  EXPECT_EQ(e.flat_moved, 0);
}

TEST(TrackRefinement, FinerStencilsBeatASingleQuadraticFit) {
  // A quadratic through the +-1 px neighbours of the NCC maximum alone: the asymmetric peak of a
  // finite patch leaves several times the error of the 1/2 and 1/4 px re-centred fits.
  TrackRefinementOptions coarse;
  coarse.subpixel_iterations = 0;
  const Errors single = PerturbRefineMeasure(0.0, coarse);
  const Errors fine = PerturbRefineMeasure(0.0);
  EXPECT_GT(single.mean_perturbed, 2.0 * fine.mean_perturbed)
      << single.mean_perturbed << " vs " << fine.mean_perturbed;
}

TEST(TrackRefinement, ShiftsBeyondTheSearchRadiusAreKept) {
  Scene scene = MakeScene(0.0);
  for (auto& [image_id, image] : scene.model.images) {
    if (image_id == 1) continue;
    for (Eigen::Vector2d& p : image.points2D) p += Eigen::Vector2d(4.0, 0.0);  // > R = 2
  }
  const TrackRefinementResult result = RefineTracks(scene.model, scene.images);
  // The NCC maximum lies outside the search window: nothing may move towards a false peak
  // by more than R.
  for (const ObservationUpdate& u : result.updates) {
    EXPECT_LT((u.after - u.before).cwiseAbs().maxCoeff(), 2.0);
  }
  EXPECT_GT(result.stats.rejected_search_edge + result.stats.rejected_low_ncc,
            result.stats.observations_moved * 5);
}

TEST(TrackRefinement, MissingImagesAndBadOptionsAreRefused) {
  Scene scene = MakeScene(0.0);
  std::map<uint32_t, cv::Mat> images = scene.images;
  images.erase(2);
  EXPECT_THROW(RefineTracks(scene.model, images), std::invalid_argument);
  TrackRefinementOptions options;
  options.patch_size = 10;
  EXPECT_THROW(RefineTracks(scene.model, scene.images, options), std::invalid_argument);
}

class TrackRefinementDatabaseTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("loflat_track_refinement_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = (dir_ / "database.db").string();
    ColmapDatabase db = ColmapDatabase::Open(path_, true);
    CameraRow camera;
    camera.model_id = 0;
    camera.width = 100, camera.height = 80;
    camera.params = {100, 50, 40};
    const camera_t camera_id = db.AddCamera(camera);
    for (uint32_t i = 1; i <= 2; ++i) {
      const image_t id = db.AddImage({0, "im" + std::to_string(i) + ".png", camera_id});
      db.WriteKeypoints(id, {{1.5f, 2.5f}, {10.25f, 20.75f}, {30.5f, 40.5f}});
      ModelImage image;
      image.image_id = id;
      image.camera_id = camera_id;
      image.name = "im" + std::to_string(i) + ".png";
      image.points2D = {{1.5, 2.5}, {10.25, 20.75}, {30.5, 40.5}};
      image.point3D_ids.assign(3, kInvalidPoint3DId);
      model_.images[id] = image;
    }
  }
  void TearDown() override { fs::remove_all(dir_); }

  Keypoints2D Read(image_t id) const {
    return ColmapDatabase::Open(path_, false).ReadKeypoints(id);
  }

  fs::path dir_;
  std::string path_;
  ColmapModel model_;
};

TEST_F(TrackRefinementDatabaseTest, UpdatesRewriteOnlyTheirRowsAndRevert) {
  const std::vector<ObservationUpdate> updates = {{2, 1, {10.25, 20.75}, {10.5, 20.0}, 0.9}};
  EXPECT_EQ(WriteUpdatesToDatabase(path_, model_, updates), 1);
  const Keypoints2D second = Read(2);
  ASSERT_EQ(second.size(), 3u);
  EXPECT_FLOAT_EQ(second[1][0], 10.5f);
  EXPECT_FLOAT_EQ(second[1][1], 20.0f);
  EXPECT_FLOAT_EQ(second[0][0], 1.5f);
  EXPECT_FLOAT_EQ(second[2][1], 40.5f);
  EXPECT_FLOAT_EQ(Read(1)[1][0], 10.25f);
  EXPECT_EQ(WriteUpdatesToDatabase(path_, model_, updates, /*revert=*/true), 1);
  EXPECT_FLOAT_EQ(Read(2)[1][0], 10.25f);
  EXPECT_FLOAT_EQ(Read(2)[1][1], 20.75f);
}

TEST_F(TrackRefinementDatabaseTest, MismatchedRowsWriteNothing) {
  // The first image's update is valid, the second's names a position the row does not hold:
  // the transaction must leave both rows as they were.
  const std::vector<ObservationUpdate> updates = {{1, 0, {1.5, 2.5}, {1.0, 2.0}, 0.9},
                                                  {2, 2, {31.5, 40.5}, {31.0, 40.0}, 0.9}};
  try {
    WriteUpdatesToDatabase(path_, model_, updates);
    FAIL() << "expected a std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("im2.png"), std::string::npos) << e.what();
  }
  EXPECT_FLOAT_EQ(Read(1)[0][0], 1.5f);
  model_.images[1].points2D.pop_back();
  EXPECT_THROW(WriteUpdatesToDatabase(path_, model_, {updates[0]}), std::runtime_error);
  EXPECT_FLOAT_EQ(Read(1)[0][0], 1.5f);
}

}  // namespace
}  // namespace loflat
