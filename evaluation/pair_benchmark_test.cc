#include "evaluation/pair_benchmark.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>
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

TEST(ParseSceneSpecTest, BundlerRgbdAndMegaDepthPair) {
  const SceneSpec bundler = ParseSceneSpec("bundler:/k/images:/k/bundle.out");
  EXPECT_EQ(bundler.kind, "bundler");
  EXPECT_EQ(bundler.images_dir, "/k/images");
  EXPECT_EQ(bundler.gt_path, "/k/bundle.out");
  const SceneSpec rgbd = ParseSceneSpec("rgbd:/r/room:518,519.5,325.5,253.5");
  EXPECT_EQ(rgbd.kind, "rgbd");
  EXPECT_EQ(rgbd.gt_path, "/r/room");
  EXPECT_DOUBLE_EQ(rgbd.intrinsics.fx, 518);
  EXPECT_DOUBLE_EQ(rgbd.intrinsics.fy, 519.5);
  EXPECT_DOUBLE_EQ(rgbd.intrinsics.cx, 325.5);
  EXPECT_DOUBLE_EQ(rgbd.intrinsics.cy, 253.5);
  const SceneSpec megadepth = ParseSceneSpec("megadepth_pair:/m/pair");
  EXPECT_EQ(megadepth.kind, "megadepth_pair");
  EXPECT_EQ(megadepth.gt_path, "/m/pair");
  EXPECT_THROW(ParseSceneSpec("bundler:/k/bundle.out"), std::invalid_argument);
  EXPECT_THROW(ParseSceneSpec("megadepth_pair:"), std::invalid_argument);
  for (const char* bad : {"rgbd:/r", "rgbd:/r:518,519,325.5", "rgbd:/r:518,519,325.5,x",
                          "rgbd:/r:0,519,325.5,253.5", "rgbd:/r:518,519,325.5,253.5,1"}) {
    try {
      ParseSceneSpec(bad);
      ADD_FAILURE() << bad << ": no exception";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("rgbd:DIR:FX,FY,CX,CY"), std::string::npos) << e.what();
    }
  }
}

TEST(SceneBenchmarkTest, UndistortedMatchesInvertTheCamerasDistortion) {
  SceneCamera c0, c1;
  c0.K << 700, 0, 319.5, 0, 700, 239.5, 0, 0, 1;
  c1.K = c0.K;
  c0.k1 = -0.04;
  c0.k2 = 0.06;
  const Eigen::Vector2d a(40, 30), b(600, 400);  // pinhole pixels
  const Eigen::Vector2d a_distorted = DistortPixel(c0, a);
  ASSERT_GT((a_distorted - a).norm(), 1.0);
  const std::vector<PointMatch> matches = {
      {static_cast<float>(a_distorted.x()), static_cast<float>(a_distorted.y()),
       static_cast<float>(b.x()), static_cast<float>(b.y()), 0.5f}};
  const std::vector<PointMatch> undistorted = UndistortedMatches(matches, c0, c1);
  ASSERT_EQ(undistorted.size(), 1u);
  EXPECT_NEAR(undistorted[0].x0, a.x(), 1e-3);
  EXPECT_NEAR(undistorted[0].y0, a.y(), 1e-3);
  EXPECT_EQ(undistorted[0].x1, matches[0].x1);  // camera 1 has no distortion
  EXPECT_EQ(undistorted[0].confidence, 0.5f);
}

TEST(SceneBenchmarkTest, BundlerSceneTakesImagesByNameAndSkipsUnreconstructed) {
  const fs::path dir =
      fs::temp_directory_path() / ("loflat_bundler_benchmark_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "images");
  for (const char* name : {"b.png", "a.jpg", "c.PNG"}) {
    cv::imwrite((dir / "images" / name).string(), cv::Mat(30, 40, CV_8UC1, cv::Scalar(9)));
  }
  std::ofstream(dir / "images" / "notes.txt") << "not an image";
  const std::string camera = "500 0 0\n1 0 0\n0 1 0\n0 0 1\n0 0 -2\n";
  std::ofstream(dir / "bundle.out") << "# Bundle file v0.3\n3 0\n"
                                    << camera << "0 0 0\n0 0 0\n0 0 0\n0 0 0\n0 0 0\n"
                                    << camera;
  const PairBenchmark benchmark = LoadSceneBenchmark(
      ParseSceneSpec("bundler:" + (dir / "images").string() + ":" + (dir / "bundle.out").string()));
  ASSERT_EQ(benchmark.cameras.size(), 2u);
  EXPECT_EQ(benchmark.cameras[0].name, "a.jpg");
  EXPECT_EQ(benchmark.cameras[1].name, "c.PNG");  // b.png is camera 1, not reconstructed
  EXPECT_EQ(benchmark.cameras_without_image, 1);
  EXPECT_EQ(benchmark.pairs.size(), 1u);
  EXPECT_DOUBLE_EQ(benchmark.cameras[1].K(0, 2), 19.5);
  EXPECT_DOUBLE_EQ(benchmark.cameras[1].K(1, 2), 14.5);
  EXPECT_FALSE(HasDepth(benchmark));
  fs::remove_all(dir);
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

// Every pixel of image 0 with depth, projected into image 1 with the ground-truth pose: with the
// right pose conventions few of them disagree with depth 1 (occluded); swapped rotations for
// contrast.
DepthCheck GridDepthCheck(const PairBenchmark& benchmark, size_t pair, bool swap_rotations) {
  PairBenchmark b = benchmark;
  if (swap_rotations)
    std::swap(b.cameras[b.pairs[pair].first].R, b.cameras[b.pairs[pair].second].R);
  const SceneCamera& c0 = b.cameras[b.pairs[pair].first];
  std::vector<PointMatch> grid;
  for (int y = 4; y < c0.height; y += 8) {
    for (int x = 4; x < c0.width; x += 8) {
      grid.push_back({static_cast<float>(x), static_cast<float>(y), static_cast<float>(x),
                      static_cast<float>(y), 1.0f});
    }
  }
  return CheckPairWithDepth(b, pair, grid);
}

TEST(SceneBenchmarkTest, SharedRgbdAndMegaDepthPosesAgreeWithTheirDepthMaps) {
  const fs::path rgbd = testing::SharedPath("data/scenes/rgbd_room");
  const fs::path megadepth = testing::SharedPath("data/scenes/megadepth_pair");
  if (rgbd.empty() || megadepth.empty()) GTEST_SKIP() << "no shared rgbd_room or megadepth_pair";
  const PairBenchmark room =
      LoadSceneBenchmark(ParseSceneSpec("rgbd:" + rgbd.string() + ":518,519,325.5,253.5"));
  EXPECT_EQ(room.name, "rgbd_room");
  ASSERT_EQ(room.cameras.size(), 5u);
  EXPECT_EQ(room.pairs.size(), 10u);
  EXPECT_EQ(room.cameras[0].width, 640);
  EXPECT_DOUBLE_EQ(room.cameras[0].K(1, 1), 519.0);
  const PairBenchmark pair =
      LoadSceneBenchmark(ParseSceneSpec("megadepth_pair:" + megadepth.string()));
  EXPECT_EQ(pair.name, "megadepth_pair");
  ASSERT_EQ(pair.cameras.size(), 2u);
  EXPECT_EQ(pair.cameras[0].width, 1194);
  EXPECT_EQ(pair.cameras[0].height, 1600);
  EXPECT_EQ(pair.cameras[1].width, 1242);
  for (const PairBenchmark* benchmark : {&room, &pair}) {
    ASSERT_TRUE(HasDepth(*benchmark));
    for (size_t p = 0; p < benchmark->pairs.size(); ++p) {
      const DepthCheck right = GridDepthCheck(*benchmark, p, false);
      const DepthCheck inverted = GridDepthCheck(*benchmark, p, true);
      const double consistent = right.checked - right.unverified;
      const double occluded_share = right.occluded / (consistent + right.occluded);
      const double inverted_share =
          inverted.occluded / (inverted.checked - inverted.unverified + inverted.occluded + 1e-9);
      std::cout << benchmark->name << " pair " << p << ": " << right.matches << " grid points, "
                << right.no_depth << " without depth, " << consistent << " depth-consistent, "
                << right.occluded << " occluded (" << 100 * occluded_share
                << "%; pose rotations swapped: " << 100 * inverted_share << "%)\n";
      EXPECT_GT(consistent, 0.1 * right.matches) << benchmark->name << " pair " << p;
      EXPECT_LT(occluded_share, 0.1) << benchmark->name << " pair " << p;
    }
  }
}

TEST(SceneBenchmarkTest, SharedKermitHasNineReconstructedCameras) {
  const fs::path kermit = testing::SharedPath("data/scenes/kermit");
  if (kermit.empty()) GTEST_SKIP() << "no shared kermit";
  const PairBenchmark benchmark = LoadSceneBenchmark(ParseSceneSpec(
      "bundler:" + (kermit / "images").string() + ":" + (kermit / "bundle.out").string()));
  EXPECT_EQ(benchmark.name, "kermit");
  EXPECT_EQ(benchmark.cameras.size(), 9u);
  EXPECT_EQ(benchmark.cameras_without_image, 2);
  EXPECT_EQ(benchmark.pairs.size(), 36u);
  EXPECT_EQ(benchmark.cameras[0].name, "kermit000.jpg");
  EXPECT_DOUBLE_EQ(benchmark.cameras[0].K(0, 2), 319.5);
}

}  // namespace
}  // namespace loflat
