#include "reconstruction/pair_benchmark.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "tests/shared_data.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

TEST(ParseSceneSpecTest, SplitsKindAndPaths) {
  const SceneSpec strecha = ParseSceneSpec("strecha:/a/images:/a/gt");
  EXPECT_EQ(strecha.kind, "strecha");
  EXPECT_EQ(strecha.images_dir, "/a/images");
  EXPECT_EQ(strecha.gt_path, "/a/gt");
  const SceneSpec middlebury = ParseSceneSpec("middlebury:/t/templeR_par.txt");
  EXPECT_EQ(middlebury.kind, "middlebury");
  EXPECT_EQ(middlebury.gt_path, "/t/templeR_par.txt");
  EXPECT_THROW(ParseSceneSpec("strecha:/only/one"), std::invalid_argument);
  EXPECT_THROW(ParseSceneSpec("middlebury:"), std::invalid_argument);
  EXPECT_THROW(ParseSceneSpec("colmap:/m"), std::invalid_argument);
}

class HomographyBenchmarkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("loflat_pair_benchmark_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const cv::Mat image(40, 48, CV_8UC1, cv::Scalar(7));
    for (int k = 1; k <= 3; ++k) {
      cv::imwrite((dir_ / ("img" + std::to_string(k) + ".png")).string(), image);
    }
    std::ofstream(dir_ / "H1to2p") << "1 0 5\n0 1 -2\n0 0 1\n";
    std::ofstream(dir_ / "H1to3p") << "2 0 0 0 2 0 0 0 1";
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(HomographyBenchmarkTest, ReadsSequence) {
  const PairBenchmark b = LoadHomographyBenchmark(dir_.string() + "/");
  EXPECT_TRUE(b.homography);
  EXPECT_EQ(b.name, dir_.filename().string());
  ASSERT_EQ(b.image_paths.size(), 3u);
  ASSERT_EQ(b.pairs.size(), 2u);
  EXPECT_EQ(b.pairs[1], std::make_pair(0, 2));
  EXPECT_DOUBLE_EQ(b.H_gt[0](0, 2), 5.0);
  EXPECT_DOUBLE_EQ(b.H_gt[1](1, 1), 2.0);
  EXPECT_EQ(b.first_image_size, cv::Size(48, 40));
  EXPECT_EQ(b.thresholds, (std::vector<double>{3, 5, 10}));
}

TEST_F(HomographyBenchmarkTest, BadHomographyFileIsNamed) {
  std::ofstream(dir_ / "H1to3p") << "2 0 0 0 2 0 0 zero 1";
  try {
    LoadHomographyBenchmark(dir_.string());
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("H1to3p': expected 9 numbers"), std::string::npos)
        << e.what();
  }
  fs::remove(dir_ / "H1to2p");
  EXPECT_THROW(LoadHomographyBenchmark(dir_.string()), std::runtime_error);
}

TEST(SceneBenchmarkTest, SharedScenesGiveAllPairsOfPresentImages) {
  const fs::path fountain = testing::SharedPath("data/scenes/fountain-P11");
  const fs::path temple = testing::SharedPath("data/scenes/templeRing/templeR_par.txt");
  if (fountain.empty() || temple.empty()) GTEST_SKIP() << "no shared scenes";
  const PairBenchmark f =
      LoadSceneBenchmark(ParseSceneSpec("strecha:" + (fountain / "images").string() + ":" +
                                        (fountain / "gt_dense_cameras").string()));
  EXPECT_EQ(f.name, "fountain-P11");
  EXPECT_EQ(f.pairs.size(), 55u);
  EXPECT_EQ(f.cameras_without_image, 0);
  const PairBenchmark t = LoadSceneBenchmark(ParseSceneSpec("middlebury:" + temple.string()));
  EXPECT_EQ(t.name, "templeRing");
  EXPECT_EQ(t.cameras.size() + t.cameras_without_image, 47u);
  EXPECT_EQ(t.pairs.size(), t.cameras.size() * (t.cameras.size() - 1) / 2);
}

}  // namespace
}  // namespace loflat
