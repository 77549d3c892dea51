#include "evaluation/bench_matchers.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "synthetic/homography_pair.h"
#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

// A homographic pair written as PNGs, and a benchmark of its one pair.
class BenchMatcherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("loflat_bench_matchers_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    std::mt19937 rng(7);
    HomographySampling sampling;
    sampling.max_rotation_deg = 10.0;
    pair_ = MakeHomographyPair(ProceduralTexture({700, 520}, 5), {640, 480}, sampling, rng);
    cv::Mat square;
    cv::resize(pair_.image1, square, {600, 600});
    for (const auto& [name, image] :
         {std::pair<std::string, cv::Mat>{"a.png", pair_.image0}, {"b.png", square}}) {
      const std::string path = (dir_ / name).string();
      ASSERT_TRUE(cv::imwrite(path, image));
      benchmark_.image_paths.push_back(path);
    }
    benchmark_.pairs = {{0, 1}};
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_;
  HomographyPair pair_;
  PairBenchmark benchmark_;
};

TEST_F(BenchMatcherTest, SiftMatchesAreThoseOfTheSiftMatcher) {
  SiftBenchMatcher bench(benchmark_, 480, 2);
  EXPECT_EQ(bench.name(), "sift");
  EXPECT_NE(bench.description().find("ratio 0.8, mutual check"), std::string::npos);
  const SiftMatcher direct(SiftMatcherOptions{480});
  const std::vector<PointMatch> expected =
      direct.Match(direct.Extract(ReadGreyImage(benchmark_.image_paths[0])),
                   direct.Extract(ReadGreyImage(benchmark_.image_paths[1])));
  ASSERT_GT(expected.size(), 20u);
  for (int round = 0; round < 2; ++round) {  // the second round comes from the cache
    const std::vector<PointMatch> matches = bench.Match(0, 1);
    ASSERT_EQ(matches.size(), expected.size());
    for (size_t k = 0; k < matches.size(); ++k) {
      EXPECT_EQ(matches[k].x0, expected[k].x0);
      EXPECT_EQ(matches[k].y1, expected[k].y1);
    }
  }
}

TEST(BenchCacheLimitsTest, CountsImagesAndEvictsTheLowestIndex) {
  const FeatureCacheLimits limits = BenchCacheLimits(7);
  EXPECT_EQ(limits.max_entries, 7u);
  EXPECT_EQ(limits.eviction, CacheEviction::kLowestIndex);
  EXPECT_EQ(limits.max_bytes, std::numeric_limits<int64_t>::max());
}

// A budget far below any pair refuses it, naming the image with the larger model input (b.png,
// square: 640x640 against a.png's 640x480).
TEST_F(BenchMatcherTest, LoflatRefusesAPairOverTheMemoryBudget) {
  torch::manual_seed(0);
  LoadedModel loaded;
  loaded.model = LoflatModel(ModelConfig::Preset("loflat-s"));
  loaded.model->eval();
  PairMatcherOptions options;
  options.resize_longer_side = 640;
  LoflatBenchMatcher bench(benchmark_, loaded, options, 2, int64_t{1} << 20);
  EXPECT_EQ(bench.name(), "loflat");
  EXPECT_EQ(bench.description(), "LoFLAT 'loflat-s', random weights, NCC-refined ends");
  try {
    bench.Match(0, 1);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("matching image '" + benchmark_.image_paths[1] + "' would need about"),
              std::string::npos)
        << message;
    EXPECT_NE(message.find("over the budget of 1 MiB (--max_memory_mb); "), std::string::npos)
        << message;
    EXPECT_NE(message.find("resize"), std::string::npos) << message;
  }
}

}  // namespace
}  // namespace loflat
