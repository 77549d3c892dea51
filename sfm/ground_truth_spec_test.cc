#include "sfm/ground_truth_spec.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <filesystem>
#include <sstream>

#include "sfm/pipeline_test_fixture.h"
#include "tests/shared_data.h"

namespace loflat {
namespace {

TEST(GroundTruthSpec, ParsesTheFourKindsAndRejectsOthers) {
  const GroundTruthSpec strecha = ParseGroundTruthSpec("strecha:/a/b:c");
  EXPECT_EQ(strecha.kind, "strecha");
  EXPECT_EQ(strecha.path, "/a/b:c");
  EXPECT_EQ(ParseGroundTruthSpec("middlebury:p.txt").kind, "middlebury");
  EXPECT_EQ(ParseGroundTruthSpec("colmap:m").path, "m");
  EXPECT_EQ(ParseGroundTruthSpec("bundler:b.out").kind, "bundler");
  for (const char* bad : {"strecha", "strecha:", "bogus:x", ":x", ""}) {
    EXPECT_THROW(ParseGroundTruthSpec(bad), std::invalid_argument) << bad;
  }
}

TEST_F(PipelineTest, StrechaGroundTruthRotationsAreOrthonormalisedKeepingCentres) {
  // A rotation written to 6 digits, as Strecha's files are: off by ~1e-6.
  const Eigen::Matrix3d R_exact =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  std::ostringstream text;
  text.precision(6);
  text << "1000 0 320\n0 1000 240\n0 0 1\n0 0 0\n";
  for (int r = 0; r < 3; ++r)
    text << R_exact(r, 0) << " " << R_exact(r, 1) << " " << R_exact(r, 2) << "\n";
  text << "1.5 -2 3\n640 480\n";
  Write("gt/a.png.camera", text.str());
  const auto cameras = LoadGroundTruth(ParseGroundTruthSpec("strecha:" + (dir_ / "gt").string()),
                                       (dir_ / "images").string());
  ASSERT_EQ(cameras.size(), 1u);
  const SceneCamera& c = cameras[0];
  EXPECT_EQ(c.name, "a.png");
  EXPECT_EQ(c.image_path, (dir_ / "images" / "a.png").string());
  EXPECT_LT((c.R * c.R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_NEAR(c.R.determinant(), 1.0, 1e-14);
  EXPECT_LT((c.R - R_exact.transpose()).cwiseAbs().maxCoeff(), 2e-6);
  EXPECT_LT((-(c.R.transpose() * c.t) - Eigen::Vector3d(1.5, -2, 3)).norm(), 1e-12);
}

// kermit's bundle.out: the cameras of its reconstructed images, in the folder's name order.
TEST(GroundTruthSpec, BundlerCamerasFollowTheImageFolder) {
  const std::filesystem::path kermit = testing::SharedPath("data/scenes/kermit");
  if (kermit.empty()) GTEST_SKIP() << "../shared/data/scenes/kermit is not there";
  const std::vector<SceneCamera> cameras =
      LoadGroundTruth(ParseGroundTruthSpec("bundler:" + (kermit / "bundle.out").string()),
                      (kermit / "images").string());
  ASSERT_EQ(cameras.size(), 9u);
  for (const SceneCamera& c : cameras) {
    EXPECT_EQ(c.width, 640) << c.name;
    EXPECT_NEAR(c.R.determinant(), 1.0, 1e-6) << c.name;
    EXPECT_EQ(std::filesystem::path(c.image_path).parent_path(), kermit / "images");
  }
  EXPECT_TRUE(
      std::is_sorted(cameras.begin(), cameras.end(),
                     [](const SceneCamera& a, const SceneCamera& b) { return a.name < b.name; }));
}

TEST_F(PipelineTest, GroundTruthErrorsNameTheSource) {
  try {
    LoadGroundTruth({"strecha", (dir_ / "missing").string()}, "img");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("missing' does not exist"), std::string::npos);
  }
  try {
    LoadGroundTruth({"colmap", (dir_ / "nomodel").string()}, "img");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nomodel"), std::string::npos);
  }
}

TEST_F(PipelineTest, GroundTruthWithoutItsImageIsLeftOut) {
  Write("images/a.png", "x");
  Write("images/c.png", "x");
  std::vector<SceneCamera> cameras(3);
  cameras[0].name = "a.png";
  cameras[1].name = "b.png";
  cameras[2].name = "c.png";
  const auto kept = CamerasWithImages(cameras, (dir_ / "images").string());
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].name, "a.png");
  EXPECT_EQ(kept[1].name, "c.png");
  try {
    CamerasWithImages(cameras, (dir_ / "nowhere").string());
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("none of the 3 ground-truth cameras"), std::string::npos);
  }
}

}  // namespace
}  // namespace loflat
