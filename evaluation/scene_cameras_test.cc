#include "evaluation/scene_cameras.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "tests/shared_data.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

class SceneCamerasTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("loflat_scene_cameras_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "gt");
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Write(const std::string& relative, const std::string& text) {
    const fs::path path = dir_ / relative;
    std::ofstream(path) << text;
    return path.string();
  }

  fs::path dir_;
};

// Strecha layout: K, distortion, R camera-to-world, C, w h.
constexpr char kStrechaCamera[] =
    "2759.48 0 1520.69\n0 2764.16 1006.81\n0 0 1\n0 0 0\n"
    "0 -1 0\n1 0 0\n0 0 1\n"
    "1 2 3\n3072 2048\n";

TEST_F(SceneCamerasTest, ReadsStrechaCameraAsWorldToCamera) {
  Write("gt/0001.jpg.camera", kStrechaCamera);
  Write("gt/0000.jpg.camera", kStrechaCamera);
  Write("gt/notes.txt", "not a camera");
  const std::vector<SceneCamera> cameras =
      ReadStrechaCameras((dir_ / "images").string(), (dir_ / "gt").string());
  ASSERT_EQ(cameras.size(), 2u);
  EXPECT_EQ(cameras[0].name, "0000.jpg");
  EXPECT_EQ(cameras[1].name, "0001.jpg");
  EXPECT_EQ(cameras[0].image_path, (dir_ / "images" / "0000.jpg").string());
  const SceneCamera& c = cameras[0];
  EXPECT_DOUBLE_EQ(c.K(0, 0), 2759.48);
  EXPECT_DOUBLE_EQ(c.K(1, 2), 1006.81);
  EXPECT_EQ(c.width, 3072);
  EXPECT_EQ(c.height, 2048);
  Eigen::Matrix3d R_c2w;
  R_c2w << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_LT((c.R - R_c2w.transpose()).norm(), 1e-12);
  // The camera centre maps to the camera origin.
  EXPECT_LT((c.R * Eigen::Vector3d(1, 2, 3) + c.t).norm(), 1e-12);
}

TEST_F(SceneCamerasTest, StrechaErrorsNameFileAndLine) {
  std::string bad = kStrechaCamera;
  bad.replace(bad.find("1 2 3"), 5, "1 x 3");
  const std::string path = Write("gt/0000.jpg.camera", bad);
  try {
    ReadStrechaCamera(path, "img");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":8: expected a number, got 'x'"),
              std::string::npos)
        << e.what();
  }
  const std::string short_path = Write("gt/short.camera", "1 2 3\n");
  EXPECT_THROW(
      {
        try {
          ReadStrechaCamera(short_path, "img");
        } catch (const std::runtime_error& e) {
          EXPECT_NE(std::string(e.what()).find("short.camera: expected 26 numbers"),
                    std::string::npos)
              << e.what();
          throw;
        }
      },
      std::runtime_error);
  std::string not_rotation = kStrechaCamera;
  not_rotation.replace(not_rotation.find("0 -1 0"), 6, "0 -2 0");
  EXPECT_THROW(ReadStrechaCamera(Write("gt/r.camera", not_rotation), "img"), std::runtime_error);
  EXPECT_THROW(ReadStrechaCameras("images", (dir_ / "missing").string()), std::runtime_error);
  EXPECT_THROW(ReadStrechaCameras("images", (dir_ / "gt").string()), std::runtime_error);  // empty
}

constexpr char kParFile[] =
    "2\n"
    "a.png 1520.4 0 302.32 0 1525.9 246.87 0 0 1 1 0 0 0 1 0 0 0 1 0.1 0.2 0.3\n"
    "\n"
    "b.png 1520.4 0 302.32 0 1525.9 246.87 0 0 1 0 -1 0 1 0 0 0 0 1 -0.1 0 0.5\n";

TEST_F(SceneCamerasTest, ReadsMiddleburyParFile) {
  const std::vector<SceneCamera> cameras = ReadMiddleburyCameras(Write("par.txt", kParFile));
  ASSERT_EQ(cameras.size(), 2u);
  EXPECT_EQ(cameras[1].name, "b.png");
  EXPECT_EQ(cameras[1].image_path, (dir_ / "b.png").string());
  EXPECT_DOUBLE_EQ(cameras[1].K(0, 2), 302.32);
  EXPECT_DOUBLE_EQ(cameras[1].R(0, 1), -1.0);
  EXPECT_DOUBLE_EQ(cameras[1].t(2), 0.5);
  EXPECT_EQ(cameras[1].width, 0);  // not recorded by the format
}

TEST_F(SceneCamerasTest, MiddleburyErrorsNameFileAndLine) {
  std::string wrong_count = kParFile;
  wrong_count[0] = '3';
  const std::string count_path = Write("count.txt", wrong_count);
  try {
    ReadMiddleburyCameras(count_path);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("announces 3 cameras, the file lists 2"),
              std::string::npos)
        << e.what();
  }
  std::string missing_field = kParFile;
  missing_field.erase(missing_field.rfind(" 0.5"));
  missing_field += "\n";
  const std::string field_path = Write("fields.txt", missing_field);
  try {
    ReadMiddleburyCameras(field_path);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(field_path + ":4: expected"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(ReadMiddleburyCameras((dir_ / "none.txt").string()), std::runtime_error);
}

// The shared scenes: counts, sizes, and K.txt agreeing with the camera files.
TEST_F(SceneCamerasTest, CamerasWithImageFilesKeepsThoseWhoseImageExists) {
  std::vector<SceneCamera> cameras(3);
  cameras[0].name = "a.png";
  cameras[1].name = "b.png";
  cameras[2].name = "c.png";
  Write("gt/a.png", "x");
  Write("gt/c.png", "x");
  fs::create_directories(dir_ / "gt" / "b.png");  // a folder is not an image file
  const std::vector<SceneCamera> rebased = WithImageDir(cameras, (dir_ / "gt").string());
  EXPECT_EQ(rebased[1].image_path, (dir_ / "gt" / "b.png").string());
  const std::vector<SceneCamera> kept = CamerasWithImageFiles(rebased);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].name, "a.png");
  EXPECT_EQ(kept[1].name, "c.png");
  EXPECT_TRUE(CamerasWithImageFiles(cameras).empty());  // empty paths name no file
}

TEST(SharedScenesTest, StrechaScenesRead) {
  for (const auto& [scene, count] : {std::pair<std::string, size_t>{"fountain-P11", 11},
                                     std::pair<std::string, size_t>{"Herz-Jesus-P8", 8}}) {
    const fs::path root = testing::SharedPath("data/scenes/" + scene);
    if (root.empty()) GTEST_SKIP() << "no shared data for " << scene;
    const std::vector<SceneCamera> cameras =
        ReadStrechaCameras((root / "images").string(), (root / "gt_dense_cameras").string());
    ASSERT_EQ(cameras.size(), count) << scene;
    for (const SceneCamera& c : cameras) {
      EXPECT_EQ(c.width, 3072);
      EXPECT_EQ(c.height, 2048);
      EXPECT_TRUE(fs::exists(c.image_path)) << c.image_path;
      EXPECT_NEAR(c.K(0, 0), 2759.48, 1.0) << c.name;
    }
  }
}

TEST(SharedScenesTest, TempleRingParFileReads) {
  const fs::path par = testing::SharedPath("data/scenes/templeRing/templeR_par.txt");
  if (par.empty()) GTEST_SKIP() << "no shared templeRing";
  const std::vector<SceneCamera> cameras = ReadMiddleburyCameras(par.string());
  ASSERT_EQ(cameras.size(), 47u);
  EXPECT_EQ(cameras[0].name, "templeR0001.png");
  EXPECT_NEAR(cameras[0].K(0, 0), 1520.4, 1e-9);
  // The object (bounding box centre in README.txt) lies in front of every camera.
  const Eigen::Vector3d centre(0.0277, 0.0418, -0.0547);
  for (const SceneCamera& c : cameras) EXPECT_GT((c.R * centre + c.t).z(), 0.2) << c.name;
}

TEST(DistortionTest, DistortsByBundlersFormulaAndUndistortsBack) {
  SceneCamera camera;
  camera.K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  camera.k1 = 0.1;
  camera.k2 = 0.01;
  // n = (0.5, 0): 1 + 0.1 * 0.25 + 0.01 * 0.0625 = 1.025625.
  const Eigen::Vector2d d = DistortPixel(camera, {570, 240});
  EXPECT_NEAR(d.x(), 320 + 500 * 0.5 * 1.025625, 1e-9);
  EXPECT_NEAR(d.y(), 240, 1e-12);
  // Non-square K and kermit-like coefficients: round trips over the whole image.
  camera.K << 700, 0, 319.5, 0, 690, 239.5, 0, 0, 1;
  camera.k1 = -0.043;
  camera.k2 = 0.065;
  for (int y = 0; y < 480; y += 37) {
    for (int x = 0; x < 640; x += 41) {
      const Eigen::Vector2d pinhole(x, y);
      const Eigen::Vector2d distorted = DistortPixel(camera, pinhole);
      EXPECT_LT((UndistortPixel(camera, distorted) - pinhole).norm(), 1e-8) << x << " " << y;
      EXPECT_LT((DistortPixel(camera, UndistortPixel(camera, pinhole)) - pinhole).norm(), 1e-8);
    }
  }
  SceneCamera plain;
  plain.K = camera.K;
  EXPECT_EQ(UndistortPixel(plain, {12.5, 7.25}), Eigen::Vector2d(12.5, 7.25));
  // A strongly negative k1 folds the image: no inverse beyond the fold.
  camera.k1 = -1.0;
  camera.k2 = 0.0;
  EXPECT_THROW(UndistortPixel(camera, {319.5 + 700 * 0.5, 239.5}), std::runtime_error);
}

// Bundler's own projection (its documentation): P = R X + t, p = -P.xy / P.z,
// p' = f (1 + k1 |p|^2 + k2 |p|^4) p in image coordinates centred on the image with y up.
Eigen::Vector2d BundlerPixel(const Eigen::Matrix3d& R, const Eigen::Vector3d& t, double f,
                             double k1, double k2, const Eigen::Vector3d& X, int width,
                             int height) {
  const Eigen::Vector3d P = R * X + t;
  const Eigen::Vector2d p = -P.head<2>() / P.z();
  const double r2 = p.squaredNorm();
  const Eigen::Vector2d centred = f * (1 + k1 * r2 + k2 * r2 * r2) * p;
  return {(width - 1) / 2.0 + centred.x(), (height - 1) / 2.0 - centred.y()};
}

std::string BundlerCamera(double f, double k1, double k2, const Eigen::Matrix3d& R,
                          const Eigen::Vector3d& t) {
  std::ostringstream out;
  out << std::setprecision(17) << f << " " << k1 << " " << k2 << "\n";
  for (int r = 0; r < 3; ++r) out << R(r, 0) << " " << R(r, 1) << " " << R(r, 2) << "\n";
  out << t.x() << " " << t.y() << " " << t.z() << "\n";
  return out.str();
}

TEST_F(SceneCamerasTest, BundlerCamerasReprojectLikeBundler) {
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1.0, 0.1).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.1, -0.2, -5.0);
  const std::string text =
      "# Bundle file v0.3\n3 1\n" +
      BundlerCamera(0, 0, 0, Eigen::Matrix3d::Zero(), Eigen::Vector3d::Zero()) +
      BundlerCamera(650.0, 0, 0, R, t) + BundlerCamera(700.0, -0.04, 0.06, R.transpose(), t) +
      "0.2 0.3 0.5\n255 0 0\n0\n";
  const std::string path = Write("bundle.out", text);
  const std::vector<BundlerImage> images = {
      {"a.jpg", 640, 480}, {"b.jpg", 640, 480}, {"c.jpg", 800, 600}};
  const BundlerCameras bundler = ReadBundlerCameras(path, images);
  ASSERT_EQ(bundler.cameras.size(), 2u);
  ASSERT_EQ(bundler.unreconstructed, std::vector<std::string>{"a.jpg"});
  EXPECT_EQ(bundler.cameras[0].name, "b.jpg");
  EXPECT_DOUBLE_EQ(bundler.cameras[0].K(0, 2), 319.5);
  EXPECT_DOUBLE_EQ(bundler.cameras[1].K(1, 2), 299.5);
  EXPECT_DOUBLE_EQ(bundler.cameras[1].k1, -0.04);
  const Eigen::Vector3d X(0.2, 0.3, 0.5);
  for (size_t k = 0; k < 2; ++k) {
    const SceneCamera& c = bundler.cameras[k];
    const Eigen::Vector3d x_cam = c.R * X + c.t;
    ASSERT_GT(x_cam.z(), 0) << "in front of the camera in OpenCV's convention";
    const Eigen::Vector3d p = c.K * x_cam;
    const Eigen::Vector2d pixel = DistortPixel(c, p.head<2>() / p.z());
    const Eigen::Vector2d expected =
        k == 0 ? BundlerPixel(R, t, 650, 0, 0, X, 640, 480)
               : BundlerPixel(R.transpose(), t, 700, -0.04, 0.06, X, 800, 600);
    EXPECT_LT((pixel - expected).norm(), 1e-9)
        << k << ": " << pixel.transpose() << " vs " << expected.transpose();
  }
}

TEST_F(SceneCamerasTest, BundlerErrorsNameFileAndLine) {
  const std::string camera = BundlerCamera(650.0, 0, 0, Eigen::Matrix3d::Identity(), {0, 0, -1});
  const std::vector<BundlerImage> two = {{"a.jpg", 64, 48}, {"b.jpg", 64, 48}};
  const auto expect_error = [&](const std::string& name, const std::string& text,
                                const std::string& message) {
    const std::string path = Write(name, text);
    try {
      ReadBundlerCameras(path, two);
      ADD_FAILURE() << name << ": no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(path + message), std::string::npos) << e.what();
    }
  };
  expect_error("header.out", "2 0\n" + camera + camera, ":1: expected the header");
  expect_error("count.out", "# Bundle file v0.3\n3 0\n" + camera + camera,
               ":2: the file has 3 cameras but there are 2 images");
  expect_error("short.out", "# Bundle file v0.3\n2 0\n" + camera,
               ": the file ends inside camera 1");
  std::string bad_number = "# Bundle file v0.3\n2 0\n" + camera + camera;
  bad_number.replace(bad_number.rfind("-1"), 2, "z");
  expect_error("number.out", bad_number, ":12: expected a number, got 'z'");
  std::string short_row = "# Bundle file v0.3\n2 0\n" + camera + camera;
  short_row.replace(short_row.find("650 0 0"), 7, "650 0");
  expect_error("row.out", short_row, ":3: expected 'f k1 k2' (3 numbers), found 2 fields");
  std::string not_rotation = "# Bundle file v0.3\n2 0\n" + camera + camera;
  not_rotation.replace(not_rotation.find("\n1 0 0\n"), 7, "\n2 0 0\n");
  expect_error("rotation.out", not_rotation, ":3: R is not a rotation");
}

TEST_F(SceneCamerasTest, RgbdPosesAreCameraToWorldQuaternions) {
  // q from an axis and angle by hand; R by Rodrigues' formula.
  const double angle = 0.5;
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();
  const Eigen::Vector3d centre(1.5, -0.25, 2.0);
  std::ostringstream pose;
  pose << std::setprecision(17) << "0 0 0 0 0 0 1\n"
       << centre.x() << " " << centre.y() << " " << centre.z() << " "
       << std::sin(angle / 2) * axis.x() << " " << std::sin(angle / 2) * axis.y() << " "
       << std::sin(angle / 2) * axis.z() << " " << std::cos(angle / 2) << "\n";
  Write("pose.txt", pose.str());
  const std::vector<SceneCamera> cameras = ReadRgbdCameras(dir_.string(), {518, 519, 325.5, 253.5});
  ASSERT_EQ(cameras.size(), 2u);
  EXPECT_EQ(cameras[1].name, "2.png");
  EXPECT_EQ(cameras[1].image_path, (dir_ / "color" / "2.png").string());
  EXPECT_EQ(cameras[1].depth_path, (dir_ / "depth" / "2.pgm").string());
  EXPECT_DOUBLE_EQ(cameras[1].depth_scale, 1e-3);
  EXPECT_LT((cameras[0].R - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  Eigen::Matrix3d cross;
  cross << 0, -axis.z(), axis.y(), axis.z(), 0, -axis.x(), -axis.y(), axis.x(), 0;
  const Eigen::Matrix3d R_camera_to_world =
      Eigen::Matrix3d::Identity() + std::sin(angle) * cross + (1 - std::cos(angle)) * cross * cross;
  const SceneCamera& c = cameras[1];
  EXPECT_LT((c.R - R_camera_to_world.transpose()).norm(), 1e-12);
  EXPECT_LT((c.R * centre + c.t).norm(), 1e-12);
  // A point 2 m ahead, 0.2 right and 0.1 up of the optical axis lands where fx != fy says.
  const Eigen::Vector3d X = centre + R_camera_to_world * Eigen::Vector3d(0.2, -0.1, 2.0);
  const Eigen::Vector3d p = c.K * (c.R * X + c.t);
  EXPECT_NEAR(p.x() / p.z(), 325.5 + 518 * 0.1, 1e-9);
  EXPECT_NEAR(p.y() / p.z(), 253.5 - 519 * 0.05, 1e-9);
}

TEST_F(SceneCamerasTest, RgbdErrorsNameFileAndLine) {
  const std::string path = Write("pose.txt", "0 0 0 0 0 0 1\n1 2 3 0 0 0\n");
  try {
    ReadRgbdCameras(dir_.string(), {518, 519, 325.5, 253.5});
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":2: expected 'tx ty tz qx qy qz qw' (7 numbers)"),
              std::string::npos)
        << e.what();
  }
  Write("pose.txt", "0 0 0 0 0 0 1\n1 2 3 0 0 0.1 1\n");
  try {
    ReadRgbdCameras(dir_.string(), {518, 519, 325.5, 253.5});
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":2: quaternion norm"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(ReadRgbdCameras(dir_.string(), {0, 519, 325.5, 253.5}), std::runtime_error);
  EXPECT_THROW(ReadRgbdCameras((dir_ / "none").string(), {518, 519, 325.5, 253.5}),
               std::runtime_error);
}

constexpr char kMegaDepthCameras[] =
    "# name K T\n"
    "a.jpg 1000 0 597 0 1001 800 0 0 1 0 -1 0 0.5 1 0 0 -0.25 0 0 1 2 0 0 0 1\n"
    "\n"
    "b.jpg 900 0 621 0 900 413.5 0 0 1 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n";

TEST_F(SceneCamerasTest, ReadsMegaDepthCameras) {
  const std::vector<SceneCamera> cameras =
      ReadMegaDepthCameras(Write("cameras.txt", kMegaDepthCameras));
  ASSERT_EQ(cameras.size(), 2u);
  const SceneCamera& a = cameras[0];
  EXPECT_EQ(a.name, "a.jpg");
  EXPECT_EQ(a.image_path, (dir_ / "a.jpg").string());
  EXPECT_EQ(a.depth_path, (dir_ / "a.h5").string());
  EXPECT_DOUBLE_EQ(a.depth_scale, 1.0);
  EXPECT_DOUBLE_EQ(a.K(1, 1), 1001);
  EXPECT_DOUBLE_EQ(a.K(1, 2), 800);
  Eigen::Matrix3d R;
  R << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_EQ(a.R, R);
  EXPECT_EQ(a.t, Eigen::Vector3d(0.5, -0.25, 2));
}

TEST_F(SceneCamerasTest, MegaDepthErrorsNameFileAndLine) {
  std::string last_row = kMegaDepthCameras;
  last_row.replace(last_row.rfind("0 0 0 1"), 7, "0 0 1 1");
  const std::string path = Write("cameras.txt", last_row);
  try {
    ReadMegaDepthCameras(path);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":4: the last row of T must be 0 0 0 1"),
              std::string::npos)
        << e.what();
  }
  std::string fields = kMegaDepthCameras;
  fields.replace(fields.find(" 0.5 "), 5, " ");
  const std::string fields_path = Write("fields.txt", fields);
  try {
    ReadMegaDepthCameras(fields_path);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(fields_path + ":2: expected 'name K(9) T(16)'"),
              std::string::npos)
        << e.what();
  }
}

// kermit's bundle.out also lists its 3D points with the keypoints they were seen at: the
// converted cameras, with their distortion, must reproject them there.
TEST(SharedScenesTest, KermitBundlerCamerasReprojectTheirPoints) {
  const fs::path root = testing::SharedPath("data/scenes/kermit");
  if (root.empty()) GTEST_SKIP() << "no shared kermit";
  std::vector<BundlerImage> images;
  for (int k = 0; k < 11; ++k) {
    std::ostringstream name;
    name << "kermit" << std::setw(3) << std::setfill('0') << k << ".jpg";
    images.push_back({(root / "images" / name.str()).string(), 640, 480});
  }
  const std::string bundle = (root / "bundle.out").string();
  const BundlerCameras bundler = ReadBundlerCameras(bundle, images);
  ASSERT_EQ(bundler.cameras.size(), 9u);
  ASSERT_EQ(bundler.unreconstructed.size(), 2u);
  std::vector<int> index_of(11, -1);  // file camera -> reconstructed camera
  for (size_t c = 0; c < bundler.cameras.size(); ++c) {
    const auto it = std::find_if(images.begin(), images.end(), [&](const BundlerImage& image) {
      return image.path == bundler.cameras[c].image_path;
    });
    index_of[it - images.begin()] = static_cast<int>(c);
  }
  std::ifstream in(bundle);
  std::string line;
  std::getline(in, line);
  int num_cameras = 0, num_points = 0;
  in >> num_cameras >> num_points;
  for (int k = 0; k < 15 * num_cameras; ++k) {
    double skip;
    in >> skip;
  }
  std::vector<double> errors, pinhole_errors;
  for (int point = 0; point < num_points; ++point) {
    Eigen::Vector3d X, colour;
    int views = 0;
    ASSERT_TRUE(in >> X.x() >> X.y() >> X.z() >> colour.x() >> colour.y() >> colour.z() >> views);
    for (int v = 0; v < views; ++v) {
      int camera = 0, key = 0;
      double x = 0, y = 0;
      ASSERT_TRUE(in >> camera >> key >> x >> y);
      ASSERT_GE(index_of[camera], 0) << "a point seen by an unreconstructed camera";
      const SceneCamera& c = bundler.cameras[index_of[camera]];
      const Eigen::Vector3d x_cam = c.R * X + c.t;
      ASSERT_GT(x_cam.z(), 0);
      const Eigen::Vector3d p = c.K * x_cam;
      const Eigen::Vector2d pinhole = p.head<2>() / p.z();
      const Eigen::Vector2d measured(c.K(0, 2) + x, c.K(1, 2) - y);  // centred, y up
      errors.push_back((DistortPixel(c, pinhole) - measured).norm());
      pinhole_errors.push_back((pinhole - measured).norm());
    }
  }
  ASSERT_GT(errors.size(), 1000u);
  const auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  EXPECT_LT(median(errors), 1.0);
  EXPECT_LT(median(errors), median(pinhole_errors));  // the distortion is real
  std::cout << "kermit: " << errors.size() << " observations, median reprojection error "
            << median(errors) << " px (" << median(pinhole_errors) << " px without distortion)\n";
}

}  // namespace
}  // namespace loflat
