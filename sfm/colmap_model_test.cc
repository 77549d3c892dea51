#include "sfm/colmap_model.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>

#include "tests/shared_data.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

bool HaveColmap() {
  return std::system("command -v colmap > /dev/null 2>&1") == 0;
}

// Runs a shell command, returning its exit status and (through `output`) stdout + stderr.
int RunShell(const std::string& command, std::string* output = nullptr) {
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return -1;
  std::string text;
  char buffer[4096];
  for (size_t n; (n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0;) text.append(buffer, n);
  const int status = ::pclose(pipe);
  if (output != nullptr) *output = text;
  return status;
}

// A small model with every camera model COLMAP knows of the projectable kind, random poses,
// points seen by 2-4 images and some 2D points without a 3D point.
ColmapModel SyntheticModel(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  ColmapModel model;
  const std::vector<std::pair<int, std::vector<double>>> cameras = {
      {0, {500.5, 320.25, 240.125}},
      {1, {510.0, 505.0, 319.5, 239.5}},
      {2, {600.0, 400.0, 300.0, -0.05}},
      {3, {600.0, 400.0, 300.0, 0.02, -0.003}},
      {4, {700.0, 690.0, 401.0, 299.0, -0.1, 0.02, 0.001, -0.002}},
  };
  for (size_t c = 0; c < cameras.size(); ++c) {
    ModelCamera camera;
    camera.camera_id = static_cast<uint32_t>(c + 1);
    camera.model_id = cameras[c].first;
    camera.model_name = CameraModelName(camera.model_id);
    camera.width = 640 + 10 * c;
    camera.height = 480 + 5 * c;
    camera.params = cameras[c].second;
    model.cameras.emplace(camera.camera_id, camera);
  }
  const int num_images = 6;
  for (int i = 0; i < num_images; ++i) {
    ModelImage image;
    image.image_id = static_cast<uint32_t>(3 * i + 2);  // ids need not be contiguous
    image.q =
        Eigen::Quaterniond(uniform(rng), uniform(rng), uniform(rng), uniform(rng)).normalized();
    image.t = Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng)) * 3.0;
    image.camera_id = static_cast<uint32_t>(i % cameras.size() + 1);
    image.name = "folder/image_" + std::to_string(i) + ".jpg";
    model.images.emplace(image.image_id, image);
  }
  std::vector<uint32_t> image_ids;
  for (const auto& [id, image] : model.images) image_ids.push_back(id);
  for (uint64_t p = 0; p < 25; ++p) {
    ModelPoint3D point;
    point.id = 7 * p + 1;
    point.xyz = Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng)) * 5.0;
    point.rgb = {static_cast<uint8_t>(p * 10), static_cast<uint8_t>(255 - p), 7};
    point.error = p % 5 == 0 ? -1.0 : 0.1 + 0.01 * p;
    const int length = 2 + static_cast<int>(p % 3);
    for (int k = 0; k < length; ++k) {
      ModelImage& image = model.images.at(image_ids[(p + 2 * k) % image_ids.size()]);
      point.track.emplace_back(image.image_id, static_cast<uint32_t>(image.points2D.size()));
      image.points2D.emplace_back(100.0 + 400.0 * (uniform(rng) + 1.0) / 2.0,
                                  50.0 + 300.0 * (uniform(rng) + 1.0) / 2.0);
      image.point3D_ids.push_back(point.id);
    }
    model.points.emplace(point.id, point);
  }
  // Unmatched keypoints in every image, and one image with no 2D points at all.
  for (auto& [id, image] : model.images) {
    if (id == image_ids.back()) continue;
    image.points2D.emplace_back(1.25, 2.5);
    image.point3D_ids.push_back(kInvalidPoint3DId);
  }
  ModelImage empty;
  empty.image_id = 100;
  empty.q = Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5);
  empty.t = Eigen::Vector3d(1, 2, 3);
  empty.camera_id = 1;
  empty.name = "empty.png";
  model.images.emplace(empty.image_id, empty);
  return model;
}

void ExpectModelsEqual(const ColmapModel& a, const ColmapModel& b, double tol) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (const auto& [id, ca] : a.cameras) {
    ASSERT_EQ(b.cameras.count(id), 1u) << "camera " << id;
    const ModelCamera& cb = b.cameras.at(id);
    EXPECT_EQ(ca.camera_id, cb.camera_id);
    EXPECT_EQ(ca.model_id, cb.model_id);
    EXPECT_EQ(ca.model_name, cb.model_name);
    EXPECT_EQ(ca.width, cb.width);
    EXPECT_EQ(ca.height, cb.height);
    ASSERT_EQ(ca.params.size(), cb.params.size());
    for (size_t k = 0; k < ca.params.size(); ++k) EXPECT_NEAR(ca.params[k], cb.params[k], tol);
  }
  ASSERT_EQ(a.images.size(), b.images.size());
  for (const auto& [id, ia] : a.images) {
    ASSERT_EQ(b.images.count(id), 1u) << "image " << id;
    const ModelImage& ib = b.images.at(id);
    EXPECT_EQ(ia.name, ib.name);
    EXPECT_EQ(ia.camera_id, ib.camera_id);
    // The writers normalise q, which may move its last bits.
    const double q_tol = std::max(tol, 1e-15);
    EXPECT_NEAR(ia.q.w(), ib.q.w(), q_tol);
    EXPECT_NEAR(ia.q.x(), ib.q.x(), q_tol);
    EXPECT_NEAR(ia.q.y(), ib.q.y(), q_tol);
    EXPECT_NEAR(ia.q.z(), ib.q.z(), q_tol);
    EXPECT_LE((ia.t - ib.t).norm(), tol);
    ASSERT_EQ(ia.points2D.size(), ib.points2D.size());
    ASSERT_EQ(ia.point3D_ids.size(), ib.point3D_ids.size());
    for (size_t k = 0; k < ia.points2D.size(); ++k) {
      EXPECT_LE((ia.points2D[k] - ib.points2D[k]).norm(), tol);
      EXPECT_EQ(ia.point3D_ids[k], ib.point3D_ids[k]);
    }
  }
  ASSERT_EQ(a.points.size(), b.points.size());
  for (const auto& [id, pa] : a.points) {
    ASSERT_EQ(b.points.count(id), 1u) << "point " << id;
    const ModelPoint3D& pb = b.points.at(id);
    EXPECT_LE((pa.xyz - pb.xyz).norm(), tol);
    EXPECT_EQ(pa.rgb, pb.rgb);
    EXPECT_NEAR(pa.error, pb.error, tol);
    EXPECT_EQ(pa.track, pb.track);
  }
}

class ColmapModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("loflat_colmap_model_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Path(const std::string& relative) const { return (dir_ / relative).string(); }

  fs::path dir_;
};

TEST(CameraModels, IdsNamesAndParameterCounts) {
  EXPECT_EQ(CameraModelName(0), "SIMPLE_PINHOLE");
  EXPECT_EQ(CameraModelName(4), "OPENCV");
  EXPECT_EQ(CameraModelName(10), "THIN_PRISM_FISHEYE");
  EXPECT_EQ(CameraModelId("RADIAL"), 3);
  EXPECT_EQ(CameraModelId("FULL_OPENCV"), 6);
  EXPECT_EQ(CameraModelNumParams(2), 4);
  EXPECT_EQ(CameraModelNumParams(6), 12);
  EXPECT_THROW(CameraModelName(11), std::invalid_argument);
  EXPECT_THROW(CameraModelId("PINHOLE2"), std::invalid_argument);
}

TEST(CameraModels, CentreIsMinusRTransposeT) {
  ModelImage image;
  // 90 degrees about z: R maps x to y.
  image.q = Eigen::Quaterniond(std::sqrt(0.5), 0, 0, std::sqrt(0.5));
  image.t = Eigen::Vector3d(1, 2, 3);
  // R^T t = (2, -1, 3).
  EXPECT_LT((image.Centre() - Eigen::Vector3d(-2, 1, -3)).norm(), 1e-12);
}

TEST_F(ColmapModelTest, TextAndBinaryRoundTripsAreExact) {
  const ColmapModel model = SyntheticModel(1);
  WriteColmapModelText(model, Path("text"));
  WriteColmapModelBinary(model, Path("binary"));
  ASSERT_TRUE(fs::exists(Path("text/points3D.txt")));
  ASSERT_TRUE(fs::exists(Path("binary/points3D.bin")));
  ExpectModelsEqual(model, ReadColmapModel(Path("text")), 1e-15);
  ExpectModelsEqual(model, ReadColmapModel(Path("binary")), 0.0);
}

TEST_F(ColmapModelTest, BinaryLayoutMatchesTheFormatByteForByte) {
  // One SIMPLE_PINHOLE camera, one image with one 2D point, one point: the layout of section 4.
  ColmapModel model;
  model.cameras[3] = ModelCamera{3, 0, "SIMPLE_PINHOLE", 640, 480, {500, 320, 240}};
  ModelImage image;
  image.image_id = 9;
  image.camera_id = 3;
  image.name = "a.png";
  image.points2D = {Eigen::Vector2d(1.5, 2.5)};
  image.point3D_ids = {42};
  model.images[9] = image;
  ModelPoint3D point;
  point.id = 42;
  point.xyz = Eigen::Vector3d(1, 2, 3);
  point.rgb = {1, 2, 3};
  point.error = 0.25;
  point.track = {{9, 0}};
  model.points[42] = point;
  WriteColmapModelBinary(model, Path("b"));
  EXPECT_EQ(fs::file_size(Path("b/cameras.bin")), 8u + 4 + 4 + 8 + 8 + 3 * 8);
  EXPECT_EQ(fs::file_size(Path("b/images.bin")), 8u + 4 + 7 * 8 + 4 + 6 + 8 + (8 + 8 + 8));
  EXPECT_EQ(fs::file_size(Path("b/points3D.bin")), 8u + 8 + 3 * 8 + 3 + 8 + 8 + (4 + 4));
  std::ifstream in(Path("b/images.bin"), std::ios::binary);
  uint64_t count = 0;
  uint32_t id = 0;
  double qw = 0;
  in.read(reinterpret_cast<char*>(&count), 8);
  in.read(reinterpret_cast<char*>(&id), 4);
  in.read(reinterpret_cast<char*>(&qw), 8);
  EXPECT_EQ(count, 1u);
  EXPECT_EQ(id, 9u);
  EXPECT_EQ(qw, 1.0);
}

TEST_F(ColmapModelTest, ColmapConvertsOurTextToBinaryWeRead) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap is not on PATH";
  const ColmapModel model = SyntheticModel(2);
  WriteColmapModelText(model, Path("text"));
  fs::create_directories(Path("bin"));
  std::string output;
  ASSERT_EQ(RunShell("colmap model_converter --input_path " + Path("text") + " --output_path " +
                         Path("bin") + " --output_type BIN",
                     &output),
            0)
      << output;
  ASSERT_TRUE(fs::exists(Path("bin/cameras.bin"))) << output;
  ExpectModelsEqual(model, ReadColmapModel(Path("bin")), 1e-12);
}

TEST_F(ColmapModelTest, ColmapConvertsOurBinaryToTextWeRead) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap is not on PATH";
  const ColmapModel model = SyntheticModel(3);
  WriteColmapModelBinary(model, Path("bin"));
  fs::create_directories(Path("text"));
  std::string output;
  ASSERT_EQ(RunShell("colmap model_converter --input_path " + Path("bin") + " --output_path " +
                         Path("text") + " --output_type TXT",
                     &output),
            0)
      << output;
  ASSERT_TRUE(fs::exists(Path("text/images.txt"))) << output;
  ASSERT_FALSE(fs::exists(Path("text/cameras.bin")));
  // COLMAP's text output is printed to 17 significant digits at most.
  ExpectModelsEqual(model, ReadColmapModel(Path("text")), 1e-9);
}

TEST_F(ColmapModelTest, ReportsTruncatedFilesBadCountsAndUnknownModels) {
  const ColmapModel model = SyntheticModel(4);
  WriteColmapModelBinary(model, Path("m"));
  const auto expect_error = [&](const std::string& needle1, const std::string& needle2) {
    try {
      ReadColmapModel(Path("m"));
      ADD_FAILURE() << "no error for " << needle1;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle1), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle2), std::string::npos) << e.what();
    }
  };
  // Truncated images.bin.
  const std::string images = Path("m/images.bin");
  fs::resize_file(images, fs::file_size(images) - 5);
  expect_error("images.bin", "truncated");

  // A huge point count.
  WriteColmapModelBinary(model, Path("m"));
  {
    std::fstream f(Path("m/points3D.bin"), std::ios::in | std::ios::out | std::ios::binary);
    const uint64_t huge = uint64_t{1} << 40;
    f.write(reinterpret_cast<const char*>(&huge), 8);
  }
  expect_error("points3D.bin", "bad count");

  // Unknown camera model id in the first camera (after the count and the camera id).
  WriteColmapModelBinary(model, Path("m"));
  {
    std::fstream f(Path("m/cameras.bin"), std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(12);
    const int32_t bad = 42;
    f.write(reinterpret_cast<const char*>(&bad), 4);
  }
  expect_error("cameras.bin", "unknown camera model id 42");

  // Trailing garbage.
  WriteColmapModelBinary(model, Path("m"));
  std::ofstream(Path("m/cameras.bin"), std::ios::app | std::ios::binary) << "xy";
  expect_error("cameras.bin", "unexpected bytes");

  // A track that refers to a missing image.
  ColmapModel broken = model;
  broken.points.begin()->second.track.emplace_back(9999, 0);
  WriteColmapModelBinary(broken, Path("m"));
  expect_error("points3D.bin", "image 9999");
}

TEST_F(ColmapModelTest, ReportsTextErrorsWithLineNumbers) {
  const ColmapModel model = SyntheticModel(5);
  WriteColmapModelText(model, Path("t"));
  const auto expect_error = [&](const std::string& needle) {
    try {
      ReadColmapModel(Path("t"));
      ADD_FAILURE() << "no error for " << needle;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  std::ofstream(Path("t/cameras.txt")) << "# comment\n1 PINHOLE 640 480 500 500 320\n";
  expect_error("cameras.txt:2: PINHOLE needs 4 parameters, got 3");
  std::ofstream(Path("t/cameras.txt")) << "1 NOT_A_MODEL 640 480 500\n";
  expect_error("cameras.txt:1: unknown camera model 'NOT_A_MODEL'");
  WriteColmapModelText(model, Path("t"));
  std::ofstream(Path("t/images.txt")) << "1 1 0 0 0 0 0 0 1 a.png\n";
  expect_error("images.txt:1: truncated");
  std::ofstream(Path("t/images.txt")) << "1 1 0 0 x 0 0 0 1 a.png\n\n";
  expect_error("images.txt:1: expected QZ, got 'x'");
  fs::remove(Path("t/points3D.txt"));
  expect_error("points3D.txt' does not exist");
  EXPECT_THROW(ReadColmapModel(Path("nowhere")), std::runtime_error);
}

TEST_F(ColmapModelTest, ListModelsKeepsNumberedModelFoldersInNumericOrder) {
  ColmapModel model = SyntheticModel(6);
  WriteColmapModelBinary(model, Path("sparse/10"));
  WriteColmapModelText(model, Path("sparse/2"));
  WriteColmapModelBinary(model, Path("sparse/0"));
  WriteColmapModelBinary(model, Path("sparse/abc"));
  fs::create_directories(Path("sparse/3"));  // no model inside
  const std::vector<std::string> models = ListModels(Path("sparse"));
  ASSERT_EQ(models.size(), 3u);
  EXPECT_EQ(models[0], Path("sparse/0"));
  EXPECT_EQ(models[1], Path("sparse/2"));
  EXPECT_EQ(models[2], Path("sparse/10"));
  EXPECT_TRUE(ListModels(Path("sparse/3")).empty());
  EXPECT_THROW(ListModels(Path("nowhere")), std::runtime_error);
}

TEST(SceneCameraConversion, PinholeCamerasRoundTripWithHalfPixelShift) {
  SceneCamera camera;
  camera.name = "0003.jpg";
  camera.K << 1000, 0, 300, 0, 990, 200, 0, 0, 1;
  camera.R = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  camera.t = Eigen::Vector3d(0.5, -1, 2);
  camera.width = 640;
  camera.height = 400;
  const ColmapModel model = ModelFromSceneCameras({camera});
  ASSERT_EQ(model.cameras.size(), 1u);
  const ModelCamera& c = model.cameras.at(1);
  EXPECT_EQ(c.model_name, "PINHOLE");
  EXPECT_EQ(c.params, (std::vector<double>{1000, 990, 300.5, 200.5}));
  // The model's camera projects a world point where K [R t] does, plus half a pixel.
  const Eigen::Vector3d X(0.2, 0.1, 5.0);
  const Eigen::Vector3d x_cam = camera.R * X + camera.t;
  const Eigen::Vector3d h = camera.K * x_cam;
  const ModelImage& image = model.images.at(1);
  const Eigen::Vector2d pixel = ProjectToPixel(c, image.R() * X + image.t);
  EXPECT_NEAR(pixel.x(), h.x() / h.z() + 0.5, 1e-9);
  EXPECT_NEAR(pixel.y(), h.y() / h.z() + 0.5, 1e-9);
  const std::vector<SceneCamera> back = SceneCamerasFromModel(model);
  ASSERT_EQ(back.size(), 1u);
  EXPECT_EQ(back[0].name, camera.name);
  EXPECT_LT((back[0].K - camera.K).norm(), 1e-12);
  EXPECT_LT((back[0].R - camera.R).norm(), 1e-12);
  EXPECT_LT((back[0].t - camera.t).norm(), 1e-12);
  camera.width = 0;
  EXPECT_THROW(ModelFromSceneCameras({camera}), std::invalid_argument);
}

TEST_F(ColmapModelTest, StrechaGroundTruthSurvivesColmap) {
  const fs::path scene = testing::SharedPath("data/scenes/fountain-P11");
  if (scene.empty()) GTEST_SKIP() << "shared fountain-P11 is absent";
  if (!HaveColmap()) GTEST_SKIP() << "colmap is not on PATH";
  const std::vector<SceneCamera> gt =
      ReadStrechaCameras((scene / "images").string(), (scene / "gt_dense_cameras").string());
  WriteColmapModelBinary(ModelFromSceneCameras(gt), Path("bin"));
  fs::create_directories(Path("text"));
  std::string output;
  ASSERT_EQ(RunShell("colmap model_converter --input_path " + Path("bin") + " --output_path " +
                         Path("text") + " --output_type TXT",
                     &output),
            0)
      << output;
  const std::vector<SceneCamera> back = SceneCamerasFromModel(ReadColmapModel(Path("text")));
  ASSERT_EQ(back.size(), gt.size());
  for (size_t i = 0; i < gt.size(); ++i) {
    EXPECT_EQ(back[i].name, gt[i].name);
    EXPECT_LT((back[i].K - gt[i].K).norm(), 1e-6);
    // The files' rotations are orthonormal to about 6 digits; the quaternion makes them exact
    // and t follows so that the centre stays put.
    EXPECT_LT((back[i].R - gt[i].R).norm(), 1e-5);
    const Eigen::Vector3d centre_back = -back[i].R.transpose() * back[i].t;
    const Eigen::Vector3d centre_gt = -gt[i].R.inverse() * gt[i].t;
    EXPECT_LT((centre_back - centre_gt).norm(), 1e-9);
    EXPECT_EQ(back[i].width, gt[i].width);
  }
}

}  // namespace
}  // namespace loflat
