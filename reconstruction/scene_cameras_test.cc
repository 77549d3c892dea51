#include "reconstruction/scene_cameras.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>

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

}  // namespace
}  // namespace loflat
