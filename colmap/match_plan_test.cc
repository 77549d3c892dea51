#include "colmap/match_plan.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <numeric>
#include <set>

namespace loflat {
namespace {

namespace fs = std::filesystem;

// The images the pairs of each shard need, by brute force.
std::vector<std::set<uint32_t>> ImagesPerShard(const std::vector<ImagePair>& pairs,
                                               const std::vector<int>& shard_of, int shards) {
  std::vector<std::set<uint32_t>> images(shards);
  for (size_t i = 0; i < pairs.size(); ++i) {
    images.at(shard_of[i]).insert(pairs[i].a);
    images.at(shard_of[i]).insert(pairs[i].b);
  }
  return images;
}

TEST(AssignShards, BalancesPairCountsWithinOne) {
  const std::vector<ImagePair> pairs = ExhaustivePairs(23);  // 253 pairs
  for (const int shards : {1, 2, 3, 7, 300}) {
    const std::vector<int> shard_of = AssignShards(pairs, 23, shards);
    ASSERT_EQ(shard_of.size(), pairs.size());
    std::vector<int> counts(shards, 0);
    for (const int k : shard_of) {
      ASSERT_GE(k, 0);
      ASSERT_LT(k, shards);
      ++counts[k];
    }
    const auto [low, high] = std::minmax_element(counts.begin(), counts.end());
    EXPECT_LE(*high - *low, 1) << shards << " shards";
    EXPECT_EQ(std::accumulate(counts.begin(), counts.end(), 0), 253);
  }
}

// Contiguous runs of the given order, for comparison.
std::vector<int> Runs(size_t num_pairs, int shards) {
  std::vector<int> runs(num_pairs);
  for (size_t i = 0; i < num_pairs; ++i) runs[i] = static_cast<int>(i * shards / num_pairs);
  return runs;
}

size_t Total(const std::vector<std::set<uint32_t>>& images) {
  size_t total = 0;
  for (const auto& set : images) total += set.size();
  return total;
}

TEST(AssignShards, ShardsOfExhaustivePairsNeedFewerImagesThanContiguousRuns) {
  const int n = 100, shards = 8;
  const std::vector<ImagePair> pairs = ExhaustivePairs(n);
  const auto assigned = ImagesPerShard(pairs, AssignShards(pairs, n, shards), shards);
  // Contiguous runs of the (a, b) order: the first shard's pairs (0, *) need every image.
  const auto contiguous = ImagesPerShard(pairs, Runs(pairs.size(), shards), shards);
  EXPECT_EQ(contiguous[0].size(), size_t{n});
  for (int k = 0; k < shards; ++k) EXPECT_LT(assigned[k].size(), size_t{n}) << "shard " << k;
  EXPECT_LT(Total(assigned), Total(contiguous) * 3 / 4);
}

TEST(AssignShards, ShardsOfSequentialPairsNeedAboutTheirShareOfImages) {
  const int n = 200, shards = 5;
  const std::vector<ImagePair> pairs = SequentialPairs(n, 5, false);
  const auto images = ImagesPerShard(pairs, AssignShards(pairs, n, shards), shards);
  for (int k = 0; k < shards; ++k) {
    EXPECT_LE(images[k].size(), size_t{n / shards + 2 * 5}) << "shard " << k;
  }
  EXPECT_LE(Total(images), Total(ImagesPerShard(pairs, Runs(pairs.size(), shards), shards)));
}

TEST(AssignShards, RefusesBadInput) {
  EXPECT_THROW(AssignShards(ExhaustivePairs(3), 3, 0), std::invalid_argument);
  EXPECT_THROW(AssignShards({{0, 3}}, 3, 1), std::invalid_argument);
  EXPECT_THROW(AssignShards({{2, 1}}, 3, 1), std::invalid_argument);
  EXPECT_TRUE(AssignShards({}, 0, 3).empty());
}

MatchPlan SmallPlan() {
  MatchPlan plan;
  plan.database_path = "/data/my db.db";
  plan.image_path = "/data/images";
  plan.fingerprint = "loflat config=loflat-s weights=/w.safetensors resize=320";
  plan.weights_digest = "0123456789abcdef";
  plan.options = {{"resize", "320"}, {"weights", ""}, {"pairs", "file:/a b.txt"}};
  plan.images = {
      {1, 1, 640, 480, "a/one image.jpg"}, {2, 1, 640, 480, "b.jpg"}, {5, 2, 320, 200, "c.png"}};
  plan.num_shards = 2;
  plan.pairs = {{0, 1}, {0, 2}, {1, 2}};
  plan.shard_of_pair = {0, MatchPlan::kDone, 1};
  plan.shard_memory_bytes = {1000, 2000};
  return plan;
}

void ExpectSamePlan(const MatchPlan& a, const MatchPlan& b) {
  EXPECT_EQ(a.database_path, b.database_path);
  EXPECT_EQ(a.image_path, b.image_path);
  EXPECT_EQ(a.fingerprint, b.fingerprint);
  EXPECT_EQ(a.weights_digest, b.weights_digest);
  EXPECT_EQ(a.options, b.options);
  ASSERT_EQ(a.images.size(), b.images.size());
  for (size_t i = 0; i < a.images.size(); ++i) {
    EXPECT_EQ(a.images[i].image_id, b.images[i].image_id);
    EXPECT_EQ(a.images[i].camera_id, b.images[i].camera_id);
    EXPECT_EQ(a.images[i].width, b.images[i].width);
    EXPECT_EQ(a.images[i].height, b.images[i].height);
    EXPECT_EQ(a.images[i].name, b.images[i].name);
  }
  EXPECT_EQ(a.pairs, b.pairs);
  EXPECT_EQ(a.shard_of_pair, b.shard_of_pair);
  EXPECT_EQ(a.num_shards, b.num_shards);
  EXPECT_EQ(a.shard_memory_bytes, b.shard_memory_bytes);
}

TEST(MatchPlan, TextRoundTripsNamesWithSpacesAndEmptyOptions) {
  const MatchPlan plan = SmallPlan();
  const MatchPlan parsed = ParsePlan(SerializePlan(plan), "test");
  ExpectSamePlan(plan, parsed);
  EXPECT_EQ(PlanId(parsed), PlanId(plan));
  EXPECT_EQ(PairsOfShard(plan, 0), (std::vector<ImagePair>{{0, 1}}));
  EXPECT_EQ(ImagesOfShard(plan, 1), (std::vector<uint32_t>{1, 2}));
}

TEST(MatchPlan, IdChangesWithAnyField) {
  const uint64_t id = PlanId(SmallPlan());
  MatchPlan other = SmallPlan();
  other.shard_of_pair[0] = 1;
  EXPECT_NE(PlanId(other), id);
  other = SmallPlan();
  other.options["resize"] = "640";
  EXPECT_NE(PlanId(other), id);
  other = SmallPlan();
  other.fingerprint += " refine";
  EXPECT_NE(PlanId(other), id);
}

TEST(MatchPlan, DamagedOrTruncatedTextIsRefusedNamingTheLine) {
  const std::string text = SerializePlan(SmallPlan());
  std::string damaged = text;
  damaged[damaged.find("pair 1 2 1")] = 'q';  // 'pair' -> 'qair'
  EXPECT_THROW(ParsePlan(damaged, "p"), std::runtime_error);
  damaged = text;
  damaged.replace(damaged.find("pair 0 1 0"), 10, "pair 0 1 1");
  try {
    ParsePlan(damaged, "p");
    FAIL() << "a changed shard went unnoticed";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("digest"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ParsePlan(text.substr(0, text.size() / 2), "p"), std::runtime_error);
  damaged = text;
  damaged.replace(damaged.find("pair 1 2 1"), 10, "pair 1 3 1");
  EXPECT_THROW(ParsePlan(damaged, "p"), std::runtime_error);
}

TEST(MatchPlan, RefusesTextThatSpansLines) {
  MatchPlan plan = SmallPlan();
  plan.images[0].name = "bad\nname.jpg";
  EXPECT_THROW(SerializePlan(plan), std::invalid_argument);
}

TEST(MatchPlan, WriteKeepsTheSamePlanAndRefusesAnother) {
  const fs::path dir = fs::temp_directory_path() / "loflat_match_plan_write";
  fs::remove_all(dir);
  WritePlan(SmallPlan(), dir.string());
  ExpectSamePlan(ReadPlan(dir.string()), SmallPlan());
  EXPECT_NO_THROW(WritePlan(SmallPlan(), dir.string()));
  MatchPlan other = SmallPlan();
  other.num_shards = 3;
  other.shard_memory_bytes.push_back(0);
  EXPECT_THROW(WritePlan(other, dir.string()), std::runtime_error);
  ExpectSamePlan(ReadPlan(dir.string()), SmallPlan());
  EXPECT_FALSE(fs::exists(PlanPath(dir.string()) + ".tmp"));
  fs::remove_all(dir);
  EXPECT_THROW(ReadPlan(dir.string()), std::runtime_error);
}

}  // namespace
}  // namespace loflat
