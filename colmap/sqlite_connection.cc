#include "colmap/sqlite_connection.h"

#include "colmap/sqlite_statement.h"

namespace loflat {

SqliteReadOnlyConnection::SqliteReadOnlyConnection(const std::string& path) {
  const int rc = sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READONLY, nullptr);
  if (rc != SQLITE_OK) {
    const std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    sqlite3_close(db_);  // a handle is returned even on failure (closing nullptr is a no-op)
    db_ = nullptr;
    throw SqliteError("cannot open database '" + path + "' read-only: " + message, rc & 0xff);
  }
}

SqliteReadOnlyConnection::~SqliteReadOnlyConnection() {
  sqlite3_close(db_);
}

}  // namespace loflat
