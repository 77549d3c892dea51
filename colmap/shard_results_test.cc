#include "colmap/shard_results.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

namespace loflat {
namespace {

namespace fs = std::filesystem;

class ShardResultsTest : public testing::Test {
 protected:
  void SetUp() override {
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / (std::string("loflat_shard_results_") + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = ShardResultsPath(dir_.string(), 3);
  }
  void TearDown() override { fs::remove_all(dir_); }

  static std::vector<PointMatch> Matches(int n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1.0f, 2000.0f), c(0.0f, 1.0f);
    std::vector<PointMatch> matches;
    for (int i = 0; i < n; ++i) matches.push_back({u(rng), u(rng), u(rng), u(rng), c(rng)});
    return matches;
  }

  void WriteThree() {
    ShardResultsWriter writer(path_, 42, 3, 3);
    writer.AddPair({0, 5}, Matches(100, 1));
    writer.AddPair({2, 3}, {});
    writer.AddPair({1, 4}, Matches(7, 2));
    writer.SetPixelScale(5, 1.5);
    writer.SetPixelScale(0, 2.0 / 3.0);
    writer.Commit(1.25, 2.5);
  }

  std::string Bytes() const {
    std::ifstream in(path_, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }
  void SetBytes(const std::string& bytes) const {
    std::ofstream(path_, std::ios::binary | std::ios::trunc) << bytes;
  }

  fs::path dir_;
  std::string path_;
};

void ExpectBitEqual(const std::vector<PointMatch>& a, const std::vector<PointMatch>& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(PointMatch)), 0);
}

TEST_F(ShardResultsTest, ReadsBackEveryPairBitForBitInAnyOrder) {
  WriteThree();
  ShardResults results(path_, 42, 3);
  ExpectBitEqual(results.Read({1, 4}), Matches(7, 2));
  ExpectBitEqual(results.Read({0, 5}), Matches(100, 1));
  EXPECT_TRUE(results.Read({2, 3}).empty());
  EXPECT_FALSE(results.Has({0, 1}));
  EXPECT_THROW(results.Read({0, 1}), std::out_of_range);
  EXPECT_EQ(results.pairs(), (std::vector<ImagePair>{{0, 5}, {2, 3}, {1, 4}}));
  EXPECT_EQ(results.pixel_scales().at(0), 2.0 / 3.0);
  EXPECT_EQ(results.pixel_scales().at(5), 1.5);
  EXPECT_EQ(results.image_seconds(), 1.25);
  EXPECT_EQ(results.pair_seconds(), 2.5);
  // 4 + 4 + 4 + 8 + 8 header, 3 pair heads of 16, 107 matches of 20, 8 + 2 * 12 scales, 8 + 8
  // times, 8 digest, 4 end.
  EXPECT_EQ(fs::file_size(path_), 28u + 48u + 2140u + 32u + 16u + 12u);
}

TEST_F(ShardResultsTest, AnUncommittedWriterLeavesNothing) {
  {
    ShardResultsWriter writer(path_, 42, 3, 2);
    writer.AddPair({0, 1}, Matches(10, 3));
    EXPECT_TRUE(fs::exists(path_ + ".tmp"));
    EXPECT_FALSE(fs::exists(path_));
  }
  EXPECT_FALSE(fs::exists(path_));
  EXPECT_FALSE(fs::exists(path_ + ".tmp"));
  ShardResultsWriter short_writer(path_, 42, 3, 2);
  short_writer.AddPair({0, 1}, {});
  EXPECT_THROW(short_writer.Commit(0, 0), std::logic_error);
}

TEST_F(ShardResultsTest, RefusesMissingDamagedTruncatedAndForeignFiles) {
  try {
    ShardResults missing(path_, 42, 3);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--shard 3"), std::string::npos) << e.what();
  }
  WriteThree();
  const std::string good = Bytes();
  EXPECT_THROW(ShardResults(path_, 43, 3), std::runtime_error);  // another plan
  EXPECT_THROW(ShardResults(path_, 42, 4), std::runtime_error);  // another shard
  std::string flipped = good;
  flipped[200] ^= 0x01;
  SetBytes(flipped);
  try {
    ShardResults damaged(path_, 42, 3);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("damaged"), std::string::npos) << e.what();
  }
  SetBytes(good.substr(0, good.size() - 9));
  EXPECT_THROW(ShardResults(path_, 42, 3), std::runtime_error);
  SetBytes(good + "x");
  EXPECT_THROW(ShardResults(path_, 42, 3), std::runtime_error);
  SetBytes(good);
  EXPECT_NO_THROW(ShardResults(path_, 42, 3));
}

}  // namespace
}  // namespace loflat
