#include "sfm/database_counts.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include "sfm/pipeline_test_fixture.h"

namespace loflat {
namespace {

TEST_F(PipelineTest, CountsDatabaseImagesReadOnly) {
  EXPECT_EQ(CountDatabaseImages((dir_ / "none.db").string()), 0);
  const std::string path = (dir_ / "db.db").string();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "CREATE TABLE images (image_id INTEGER PRIMARY KEY, name TEXT);"
                         "INSERT INTO images(name) VALUES ('a'), ('b'), ('c');",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  EXPECT_EQ(CountDatabaseImages(path), 3);
  EXPECT_EQ(CountVerifiedPairs(path), 0);  // no two_view_geometries table
  db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "CREATE TABLE two_view_geometries (pair_id INTEGER, rows INTEGER);"
                         "INSERT INTO two_view_geometries VALUES (1, 40), (2, 0), (3, 15);",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  EXPECT_EQ(CountVerifiedPairs(path), 2);
  Write("bad.db", "");
  EXPECT_THROW(CountDatabaseImages((dir_ / "bad.db").string()), std::runtime_error);
}

}  // namespace
}  // namespace loflat
