// Sharded matching end to end with planted matches: plan, shards finishing in any order, merge;
// the merged database must equal an unsharded run's row for row, and the merge must resume and
// refuse what does not belong to its plan.
#include "colmap/shard_merge.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <sstream>

#include "colmap/shard_results.h"
#include "colmap/sharded_match_run.h"
#include "colmap/sqlite_statement.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

constexpr int kWidth = 320, kHeight = 240, kViews = 6;

// A textured plane seen by cameras translating sideways: image b sees image a's point (x, y) at
// (x - 9 (b - a), y + (b - a)), with sub-pixel noise, random confidences and 3% outliers; the
// points of image a lie on a 4-px grid, so an image's pairs share keypoints.
class PlantedPlaneSource : public PairMatchSource {
 public:
  std::vector<PointMatch> Match(int a, int b) override {
    ++calls;
    std::mt19937 rng(static_cast<uint32_t>(7919 * a + b));
    std::normal_distribution<float> noise(0.0f, 0.25f);
    std::uniform_real_distribution<float> conf(0.2f, 1.0f), ux(0, kWidth - 1), uy(0, kHeight - 1);
    const float dx = -9.0f * (b - a), dy = 1.0f * (b - a);
    std::vector<PointMatch> matches;
    for (int y = 2; y < kHeight; y += 4) {
      for (int x = 2; x < kWidth; x += 4) {
        const float xb = x + dx + noise(rng), yb = y + dy + noise(rng);
        if (xb < 0 || yb < 0 || xb > kWidth - 1 || yb > kHeight - 1) continue;
        matches.push_back({static_cast<float>(x) + noise(rng), static_cast<float>(y) + noise(rng),
                           xb, yb, conf(rng)});
      }
    }
    for (size_t i = 0, n = matches.size() / 33; i < n; ++i) {
      matches.push_back({ux(rng), uy(rng), ux(rng), uy(rng), conf(rng)});
    }
    return matches;
  }
  double PixelScale(int index) override { return 1.0 + 0.25 * (index % 2); }
  std::vector<float> GlobalDescriptor(int) override { return {}; }
  std::string Fingerprint() const override { return "planted plane v1"; }
  double ImageSeconds() const override { return 0; }
  double PairSeconds() const override { return 0; }

  int calls = 0;
};

class PlantedBackend : public MatchingBackend {
 public:
  PairMatchSource& source() override { return source_; }
  cv::Size ModelSize(const cv::Size& original) const override { return original; }
  cv::Size ModelSizeAt(const cv::Size& original, int) const override { return original; }
  PairMemoryModel MemoryModel() const override { return {}; }
  void DeclareImageSizes(const std::vector<cv::Size>&) override {}
  void SetImagePaths(std::vector<std::string>) override {}
  int calls() const { return source_.calls; }

 private:
  PlantedPlaneSource source_;
};

// Every row of the tables a run writes, as text.
std::string DumpDatabase(const std::string& path) {
  ColmapDatabase db = ColmapDatabase::Open(path, false);
  std::ostringstream dump;
  for (const std::string table :
       {"cameras", "images", "keypoints", "matches", "two_view_geometries", "loflat_pairs",
        "loflat_keypoint_cells", "loflat_settings"}) {
    SqliteStatement exists(
        db.handle(),
        "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = '" + table + "'");
    exists.Step();
    if (exists.ColumnInt64(0) == 0) {
      dump << table << " absent\n";
      continue;
    }
    SqliteStatement rows(db.handle(), "SELECT * FROM " + table + " ORDER BY 1");
    int count = 0;
    while (rows.Step()) {
      ++count;
      dump << table << ":";
      for (int c = 0; c < rows.ColumnCount(); ++c) {
        const std::vector<uint8_t> bytes = rows.ColumnBlob(c);
        dump << " " << std::hash<std::string>{}(std::string(bytes.begin(), bytes.end()));
      }
      dump << "\n";
    }
    dump << table << " rows " << count << "\n";
  }
  return dump.str();
}

class ShardMergeTest : public testing::Test {
 protected:
  void SetUp() override {
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / (std::string("loflat_shard_merge_") + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "images");
    cv::Mat texture(kHeight, kWidth, CV_8UC1);
    cv::randu(texture, 0, 255);
    for (int i = 0; i < kViews; ++i) {
      cv::imwrite((dir_ / "images" / ("view_" + std::to_string(i) + ".png")).string(), texture);
    }
  }
  void TearDown() override { fs::remove_all(dir_); }

  ColmapMatchRequest Request(const std::string& database) const {
    ColmapMatchRequest request;
    request.database_path = (dir_ / database).string();
    request.image_path = (dir_ / "images").string();
    request.cameras.model = "SIMPLE_PINHOLE";
    request.cameras.mode = CameraOptions::Mode::kSingle;
    request.matching.pairs = "exhaustive";
    request.matching.batch_pairs = 3;
    request.matching.image_path = request.image_path;
    request.memory_budget_bytes = int64_t{1} << 40;
    return request;
  }

  static std::unique_ptr<MatchingBackend> MakeBackend() {
    return std::make_unique<PlantedBackend>();
  }

  std::string Unsharded() {
    RunColmapMatch(Request("unsharded.db"), MakeBackend, log_);
    return DumpDatabase((dir_ / "unsharded.db").string());
  }

  MatchPlan Plan(const std::string& database, const std::string& shard_dir, int shards) {
    ShardPlanRequest request{Request(database), {}, (dir_ / shard_dir).string(), shards};
    RunMatchPlan(
        request, MakeBackend, [] { return std::string("none"); }, log_);
    return ReadPlan((dir_ / shard_dir).string());
  }

  void RunShards(const MatchPlan& plan, const std::string& shard_dir,
                 const std::vector<int>& order) {
    for (const int k : order) {
      PlantedBackend backend;
      RunMatchShard(plan, (dir_ / shard_dir).string(), k, (dir_ / "images").string(), backend,
                    "none", log_);
    }
  }

  ColmapMatchSummary Merge(const MatchPlan& plan, const std::string& shard_dir,
                           ColmapMatchOptions options) {
    return RunShardMerge(plan, (dir_ / shard_dir).string(), plan.database_path, false, 1000,
                         options, log_);
  }

  fs::path dir_;
  std::ostringstream log_;
};

TEST_F(ShardMergeTest, MergedDatabaseEqualsUnshardedWhateverShardsAndOrder) {
  const std::string expected = Unsharded();
  ASSERT_NE(expected.find("two_view_geometries rows 15"), std::string::npos) << expected;
  struct Case {
    int shards;
    std::vector<int> order;
  };
  for (const Case& c : {Case{1, {0}}, Case{2, {1, 0}}, Case{3, {2, 0, 1}}, Case{3, {1, 2, 0}}}) {
    const std::string tag = std::to_string(c.shards) + "_" + std::to_string(c.order[0]);
    const MatchPlan plan = Plan("sharded_" + tag + ".db", "shards_" + tag, c.shards);
    RunShards(plan, "shards_" + tag, c.order);
    Merge(plan, "shards_" + tag, Request("x").matching);
    EXPECT_EQ(DumpDatabase(plan.database_path), expected) << c.shards << " shards";
  }
}

TEST_F(ShardMergeTest, EveryPairIsInExactlyOneShard) {
  const MatchPlan plan = Plan("sharded.db", "shards", 4);
  EXPECT_EQ(plan.pairs.size(), size_t{kViews * (kViews - 1) / 2});
  size_t total = 0;
  for (int k = 0; k < 4; ++k) total += PairsOfShard(plan, k).size();
  EXPECT_EQ(total, plan.pairs.size());
  // The plan keeps the unsharded order: exhaustive pairs by (a, b).
  EXPECT_TRUE(std::is_sorted(plan.pairs.begin(), plan.pairs.end(), [](auto x, auto y) {
    return std::make_pair(x.a, x.b) < std::make_pair(y.a, y.b);
  }));
}

TEST_F(ShardMergeTest, PlanningAgainKeepsThePlanAndAnotherPlanIsRefusedBeforeRegistering) {
  const MatchPlan plan = Plan("sharded.db", "shards", 2);
  EXPECT_EQ(PlanId(Plan("sharded.db", "shards", 2)), PlanId(plan));
  EXPECT_THROW(Plan("other.db", "shards", 2), std::runtime_error);
  EXPECT_THROW(Plan("sharded.db", "shards", 3), std::runtime_error);
  EXPECT_FALSE(fs::exists(dir_ / "other.db"));
  EXPECT_EQ(PlanId(ReadPlan((dir_ / "shards").string())), PlanId(plan));
}

TEST_F(ShardMergeTest, InterruptedMergeResumesToTheSameDatabase) {
  const std::string expected = Unsharded();
  const MatchPlan plan = Plan("sharded.db", "shards", 2);
  RunShards(plan, "shards", {0, 1});
  ColmapMatchOptions options = Request("x").matching;
  options.after_batch = [](int64_t batches) {
    if (batches == 2) throw std::runtime_error("simulated kill");
  };
  EXPECT_THROW(Merge(plan, "shards", options), std::runtime_error);
  EXPECT_NE(DumpDatabase(plan.database_path), expected);
  options.after_batch = nullptr;
  const ColmapMatchSummary resumed = Merge(plan, "shards", options);
  EXPECT_EQ(resumed.pairs_from_earlier_run, 6);
  EXPECT_EQ(DumpDatabase(plan.database_path), expected);
}

TEST_F(ShardMergeTest, MergeRefusesMissingShardsAndChangesNothing) {
  const MatchPlan plan = Plan("sharded.db", "shards", 3);
  RunShards(plan, "shards", {0, 2});
  const std::string before = DumpDatabase(plan.database_path);
  try {
    Merge(plan, "shards", Request("x").matching);
    FAIL() << "merged without shard 1";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("(1)"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--shard"), std::string::npos) << e.what();
  }
  EXPECT_EQ(MissingShards(plan, (dir_ / "shards").string()), std::vector<int>{1});
  EXPECT_EQ(DumpDatabase(plan.database_path), before);
}

TEST_F(ShardMergeTest, ShardRerunKeepsItsResultsAndRedoesOnlyMissingOnes) {
  const MatchPlan plan = Plan("sharded.db", "shards", 2);
  const std::string shard_dir = (dir_ / "shards").string();
  PlantedBackend first;
  const ShardRunSummary made =
      RunMatchShard(plan, shard_dir, 0, (dir_ / "images").string(), first, "none", log_);
  EXPECT_FALSE(made.already_done);
  EXPECT_EQ(first.calls(), made.pairs);
  PlantedBackend again;
  const ShardRunSummary kept =
      RunMatchShard(plan, shard_dir, 0, (dir_ / "images").string(), again, "none", log_);
  EXPECT_TRUE(kept.already_done);
  EXPECT_EQ(again.calls(), 0);
  // A shard killed mid-write leaves only its temporary file, which is no result.
  { std::ofstream(ShardResultsPath(shard_dir, 1) + ".tmp") << "LFSR partial"; }
  EXPECT_EQ(MissingShards(plan, shard_dir), std::vector<int>{1});
}

TEST_F(ShardMergeTest, ShardRefusesOtherWeightsAndShardsOutOfRange) {
  const MatchPlan plan = Plan("sharded.db", "shards", 2);
  const std::string shard_dir = (dir_ / "shards").string();
  PlantedBackend backend;
  EXPECT_THROW(RunMatchShard(plan, shard_dir, 0, "", backend, "0123456789abcdef", log_),
               std::runtime_error);
  EXPECT_THROW(RunMatchShard(plan, shard_dir, 2, "", backend, "none", log_), std::invalid_argument);
  EXPECT_EQ(MissingShards(plan, shard_dir), (std::vector<int>{0, 1}));
}

TEST_F(ShardMergeTest, MergeRefusesADatabaseWithOtherImages) {
  const MatchPlan plan = Plan("sharded.db", "shards", 1);
  RunShards(plan, "shards", {0});
  fs::remove(dir_ / "images" / "view_5.png");
  RunColmapMatch(Request("other.db"), MakeBackend, log_);
  EXPECT_THROW(RunShardMerge(plan, (dir_ / "shards").string(), (dir_ / "other.db").string(), false,
                             1000, Request("x").matching, log_),
               DatabaseError);
}

}  // namespace
}  // namespace loflat
