// An RAII read-only SQLite connection, for reading a database this process must not change (a
// COLMAP database that COLMAP owns: no journal switch, no schema, no writes).
#pragma once

#include <sqlite3.h>

#include <string>

namespace loflat {

class SqliteReadOnlyConnection {
 public:
  // Opens `path` read-only (SQLITE_OPEN_READONLY; the file must exist). Throws SqliteError naming
  // the path if it cannot be opened. A file that is not a database fails at its first statement.
  explicit SqliteReadOnlyConnection(const std::string& path);
  ~SqliteReadOnlyConnection();
  SqliteReadOnlyConnection(const SqliteReadOnlyConnection&) = delete;
  SqliteReadOnlyConnection& operator=(const SqliteReadOnlyConnection&) = delete;

  sqlite3* get() const { return db_; }

 private:
  sqlite3* db_ = nullptr;
};

}  // namespace loflat
