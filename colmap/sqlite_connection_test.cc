#include "colmap/sqlite_connection.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "colmap/sqlite_statement.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

TEST(SqliteReadOnlyConnection, ReadsButNeverWrites) {
  const fs::path path =
      fs::temp_directory_path() / ("loflat_read_only_" + std::to_string(::getpid()) + ".db");
  fs::remove(path);
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    SqliteExec(db, "CREATE TABLE t (x INTEGER); INSERT INTO t VALUES (4), (5)");
    sqlite3_close(db);
  }
  {
    const SqliteReadOnlyConnection connection(path.string());
    SqliteStatement sum(connection.get(), "SELECT sum(x) FROM t");
    ASSERT_TRUE(sum.Step());
    EXPECT_EQ(sum.ColumnInt64(0), 9);
    try {
      SqliteExec(connection.get(), "INSERT INTO t VALUES (6)");
      FAIL() << "no exception";
    } catch (const SqliteError& e) {
      EXPECT_EQ(e.code(), SQLITE_READONLY) << e.what();
    }
  }
  fs::remove(path);
  try {
    SqliteReadOnlyConnection missing(path.string());
    FAIL() << "no exception";
  } catch (const SqliteError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot open database '" + path.string() + "'"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(path));  // read-only never creates the file
}

}  // namespace
}  // namespace loflat
