#include "colmap/match_side_tables.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "colmap/sqlite_statement.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

class MatchSideTablesTest : public testing::Test {
 protected:
  void SetUp() override {
    path_ = fs::temp_directory_path() /
            ("loflat_side_tables_" + std::to_string(::getpid()) + "_" +
             testing::UnitTest::GetInstance()->current_test_info()->name() + ".db");
    fs::remove(path_);
  }
  void TearDown() override {
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(path_.string() + suffix);
  }
  fs::path path_;
};

TEST_F(MatchSideTablesTest, MissingTablesReadAsEmpty) {
  ColmapDatabase db = ColmapDatabase::Open(path_.string(), true);
  EXPECT_TRUE(ReadSettings(db).empty());
  EXPECT_TRUE(ReadDonePairs(db).empty());
  EXPECT_TRUE(ImagesWithMergerState(db).empty());
}

TEST_F(MatchSideTablesTest, SettingsAndPairRecordsRoundTrip) {
  ColmapDatabase db = ColmapDatabase::Open(path_.string(), true);
  CreateSideTables(db);
  CreateSideTables(db);  // idempotent
  WriteSetting(db, "fingerprint", "a");
  WriteSetting(db, "fingerprint", "b");
  WriteSetting(db, "other", "c");
  const auto settings = ReadSettings(db);
  ASSERT_EQ(settings.size(), 2u);
  EXPECT_EQ(settings.at("fingerprint"), "b");
  EXPECT_EQ(settings.at("other"), "c");

  WritePairRecord(db, 3, 1, 10, 4);
  WritePairRecord(db, 1, 2, 5, 0);
  EXPECT_EQ(ReadDonePairs(db), (std::set<uint64_t>{PairId(1, 3), PairId(1, 2)}));
  PairRecordTotals totals = ReadPairRecordTotals(db);
  EXPECT_EQ(totals.pairs, 2);
  EXPECT_EQ(totals.matches, 15);
  WritePairRecord(db, 1, 3, 20, 7);  // the same pair in the other order replaces its record
  totals = ReadPairRecordTotals(db);
  EXPECT_EQ(totals.pairs, 2);
  EXPECT_EQ(totals.matches, 25);
  SqliteStatement inliers(db.handle(), "SELECT inliers FROM loflat_pairs WHERE pair_id = ?");
  inliers.BindInt64(1, static_cast<int64_t>(PairId(1, 3)));
  ASSERT_TRUE(inliers.Step());
  EXPECT_EQ(inliers.ColumnInt64(0), 7);
}

TEST_F(MatchSideTablesTest, MergerStateRestoresTheSameKeypoints) {
  ColmapDatabase db = ColmapDatabase::Open(path_.string(), true);
  CreateSideTables(db);
  KeypointMerger merger;
  merger.SetCellSize(1, 2.0);
  merger.SetCellSize(2, 3.0);
  merger.AddPair(1, 2, {{10.2f, 4.0f, 30.0f, 31.0f, 0.9f}, {50.0f, 60.0f, 5.0f, 6.0f, 0.4f}});
  WriteMergerState(db, merger, 1);
  WriteMergerState(db, merger, 2);
  EXPECT_EQ(ImagesWithMergerState(db), (std::set<image_t>{1, 2}));

  KeypointMerger restored;
  RestoreMerger(db, restored);
  EXPECT_EQ(restored.CellSize(1), 2.0);
  EXPECT_EQ(restored.CellSize(2), 3.0);
  ASSERT_EQ(restored.NumKeypoints(1), 2u);
  EXPECT_EQ(restored.Keypoints(1), merger.Keypoints(1));
  EXPECT_EQ(restored.Keypoints(2), merger.Keypoints(2));
  // COLMAP's convention: the merger's mean position + 0.5.
  EXPECT_FLOAT_EQ(restored.Keypoints(1)[0][0], 10.7f);
  EXPECT_FLOAT_EQ(restored.Keypoints(2)[1][1], 6.5f);

  db.Execute("INSERT INTO loflat_keypoint_cells (image_id, data) VALUES (7, x'00112233')");
  KeypointMerger damaged;
  try {
    RestoreMerger(db, damaged);
    FAIL() << "no exception";
  } catch (const DatabaseError& e) {
    EXPECT_NE(std::string(e.what()).find("keypoint state of image 7 is corrupt"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find(path_.string()), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace loflat
