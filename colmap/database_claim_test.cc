#include "colmap/database_claim.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

namespace loflat {
namespace {

namespace fs = std::filesystem;

class DatabaseClaimTest : public testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fs::temp_directory_path() / ("loflat_claim_" + std::to_string(::getpid()) + "_" +
                                     testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = (dir_ / "db.db").string();
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_;
  std::string path_;
  std::ostringstream log_;
};

TEST_F(DatabaseClaimTest, MissingDatabaseIsCreatedOnlyByCreate) {
  {
    DatabaseClaim claim(path_, false, 1000, log_);
    EXPECT_FALSE(claim.has_database());
    EXPECT_FALSE(fs::exists(path_));  // a refused run leaves nothing behind
  }
  EXPECT_FALSE(fs::exists(path_));
  DatabaseClaim claim(path_, false, 1000, log_);
  ColmapDatabase& db = claim.Create();
  EXPECT_TRUE(claim.has_database());
  EXPECT_EQ(&db, &claim.database());
  EXPECT_EQ(db.CountRows("images"), 0);
  EXPECT_TRUE(fs::is_regular_file(path_));
  // The run holds the lock until the claim ends.
  try {
    DatabaseClaim other(path_, false, 1000, log_);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("' is in use: another loflat_colmap_match run"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(log_.str(), "");
}

TEST_F(DatabaseClaimTest, ExistingDatabaseIsLockedAndOpened) {
  {
    ColmapDatabase db = ColmapDatabase::Open(path_, true);
    CameraRow camera;
    camera.width = 64;
    camera.height = 48;
    camera.params = {50, 32, 24};  // SIMPLE_PINHOLE
    db.AddCamera(camera);
  }
  DatabaseClaim claim(path_, false, 1000, log_);
  ASSERT_TRUE(claim.has_database());
  EXPECT_EQ(claim.database().CountRows("cameras"), 1);
  EXPECT_EQ(&claim.Create(), &claim.database());  // opened once, not recreated
  EXPECT_THROW(DatabaseClaim(path_, false, 1000, log_), std::runtime_error);
}

TEST_F(DatabaseClaimTest, EmptyFileIsLockedThenTreatedAsMissing) {
  std::ofstream(path_).close();
  DatabaseClaim claim(path_, false, 1000, log_);
  EXPECT_FALSE(claim.has_database());
  EXPECT_EQ(fs::file_size(path_), 0u);
  EXPECT_THROW(DatabaseClaim(path_, false, 1000, log_), std::runtime_error);  // locked already
  EXPECT_EQ(claim.Create().CountRows("images"), 0);
}

TEST_F(DatabaseClaimTest, CreateRefusesAFileThatAppearedMeanwhile) {
  DatabaseClaim claim(path_, false, 1000, log_);
  std::ofstream(path_) << "another run";
  try {
    claim.Create();
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("another run created it meanwhile"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(claim.has_database());
}

TEST_F(DatabaseClaimTest, CreateUsesTheGivenReleaseAndAnExistingDatabaseKeepsItsOwn) {
  {
    DatabaseClaim claim(path_, false, 1000, log_);
    EXPECT_EQ(claim.Create({3, 12, -1}).schema().schema, DatabaseSchema::kColmap312);
    EXPECT_EQ(claim.database().CountRows("frames"), 0);
  }
  DatabaseClaim claim(path_, false, 1000, log_);
  ASSERT_TRUE(claim.has_database());
  EXPECT_EQ(claim.Create({3, 8, -1}).schema().schema, DatabaseSchema::kColmap312);
}

// A database out of WAL mode that a run opens, reads and then gives up (a later refusal) stays
// byte for byte as it was: the journal switch waits for the first write.
TEST_F(DatabaseClaimTest, AClaimThatNeverWritesLeavesTheFileAsItWas) {
  {
    ColmapDatabase db = ColmapDatabase::Open(path_, true);
    db.Execute("PRAGMA journal_mode = DELETE");
  }
  std::ifstream in(path_, std::ios::binary);
  const std::string before((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  {
    DatabaseClaim claim(path_, false, 1000, log_);
    claim.database().ReadImages();
    claim.database().CheckRows();
  }
  std::ifstream again(path_, std::ios::binary);
  const std::string after((std::istreambuf_iterator<char>(again)),
                          std::istreambuf_iterator<char>());
  EXPECT_EQ(after, before);
  EXPECT_FALSE(fs::exists(path_ + "-wal"));
}

}  // namespace
}  // namespace loflat
