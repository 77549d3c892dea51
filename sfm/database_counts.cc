#include "sfm/database_counts.h"

#include <filesystem>
#include <optional>
#include <stdexcept>

#include "colmap/sqlite_connection.h"
#include "colmap/sqlite_statement.h"

namespace loflat {

namespace {

// One integer from a read-only query; -1 if the query fails (e.g. no such table).
int QueryCount(const std::string& database_path, const std::string& sql) {
  std::optional<SqliteReadOnlyConnection> connection;
  try {
    connection.emplace(database_path);
  } catch (const SqliteError&) {
    throw std::runtime_error("cannot open database '" + database_path + "'");
  }
  try {
    SqliteStatement statement(connection->get(), sql);
    return statement.Step() ? static_cast<int>(statement.ColumnInt64(0)) : -1;
  } catch (const SqliteError&) {
    return -1;
  }
}

}  // namespace

int CountDatabaseImages(const std::string& database_path) {
  if (!std::filesystem::is_regular_file(database_path)) return 0;
  const int count = QueryCount(database_path, "SELECT COUNT(*) FROM images");
  if (count < 0) {
    throw std::runtime_error("database '" + database_path + "' has no readable images table");
  }
  return count;
}

int CountVerifiedPairs(const std::string& database_path) {
  if (!std::filesystem::is_regular_file(database_path)) return 0;
  const int count =
      QueryCount(database_path, "SELECT COUNT(*) FROM two_view_geometries WHERE rows > 0");
  return count < 0 ? 0 : count;
}

}  // namespace loflat
