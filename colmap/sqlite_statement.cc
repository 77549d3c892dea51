#include "colmap/sqlite_statement.h"

#include <utility>

namespace loflat {

namespace {

std::string Describe(sqlite3* db, int rc, const std::string& sql) {
  const char* message = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  return "SQLite error " + std::to_string(rc) + " (" + sqlite3_errstr(rc) + ") in \"" + sql +
         "\": " + (message != nullptr ? message : "unknown error");
}

}  // namespace

void CheckSqlite(sqlite3* db, int rc, const std::string& sql) {
  if (rc == SQLITE_OK || rc == SQLITE_ROW || rc == SQLITE_DONE) return;
  throw SqliteError(Describe(db, rc, sql), rc & 0xff);
}

void SqliteExec(sqlite3* db, const std::string& sql) {
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  if (rc != SQLITE_OK) {
    std::string message = Describe(db, rc, sql);
    if (error != nullptr) {
      message += " (" + std::string(error) + ")";
      sqlite3_free(error);
    }
    throw SqliteError(message, rc & 0xff);
  }
}

SqliteStatement::SqliteStatement(sqlite3* db, const std::string& sql) : db_(db), sql_(sql) {
  const int rc = sqlite3_prepare_v2(db, sql.c_str(), static_cast<int>(sql.size()), &stmt_, nullptr);
  if (rc != SQLITE_OK) {
    sqlite3_finalize(stmt_);
    stmt_ = nullptr;
    CheckSqlite(db, rc, sql);
  }
  if (stmt_ == nullptr) throw SqliteError("SQLite: empty statement \"" + sql + "\"", SQLITE_MISUSE);
}

SqliteStatement::~SqliteStatement() {
  sqlite3_finalize(stmt_);
}

SqliteStatement::SqliteStatement(SqliteStatement&& other) noexcept
    : db_(other.db_), stmt_(std::exchange(other.stmt_, nullptr)), sql_(std::move(other.sql_)) {}

SqliteStatement& SqliteStatement::operator=(SqliteStatement&& other) noexcept {
  if (this != &other) {
    sqlite3_finalize(stmt_);
    db_ = other.db_;
    stmt_ = std::exchange(other.stmt_, nullptr);
    sql_ = std::move(other.sql_);
  }
  return *this;
}

void SqliteStatement::CheckBind(int rc, int index) {
  if (rc != SQLITE_OK) {
    throw SqliteError(
        Describe(db_, rc, sql_) + " (binding parameter " + std::to_string(index) + ")", rc & 0xff);
  }
}

SqliteStatement& SqliteStatement::BindInt64(int index, int64_t value) {
  CheckBind(sqlite3_bind_int64(stmt_, index, value), index);
  return *this;
}

SqliteStatement& SqliteStatement::BindDouble(int index, double value) {
  CheckBind(sqlite3_bind_double(stmt_, index, value), index);
  return *this;
}

SqliteStatement& SqliteStatement::BindText(int index, const std::string& value) {
  CheckBind(sqlite3_bind_text(stmt_, index, value.data(), static_cast<int>(value.size()),
                              SQLITE_TRANSIENT),
            index);
  return *this;
}

SqliteStatement& SqliteStatement::BindBlob(int index, const void* data, size_t num_bytes) {
  // sqlite3_bind_blob with a null pointer would store NULL; an empty blob is what COLMAP writes.
  const int rc = num_bytes == 0
                     ? sqlite3_bind_zeroblob(stmt_, index, 0)
                     : sqlite3_bind_blob64(stmt_, index, data, num_bytes, SQLITE_TRANSIENT);
  CheckBind(rc, index);
  return *this;
}

SqliteStatement& SqliteStatement::BindNull(int index) {
  CheckBind(sqlite3_bind_null(stmt_, index), index);
  return *this;
}

bool SqliteStatement::Step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  CheckSqlite(db_, rc, sql_);
  return false;
}

void SqliteStatement::Run() {
  while (Step()) {
  }
}

void SqliteStatement::Reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

int SqliteStatement::ColumnCount() const {
  return sqlite3_column_count(stmt_);
}

bool SqliteStatement::ColumnIsNull(int column) const {
  return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
}

int64_t SqliteStatement::ColumnInt64(int column) const {
  return sqlite3_column_int64(stmt_, column);
}

double SqliteStatement::ColumnDouble(int column) const {
  return sqlite3_column_double(stmt_, column);
}

std::string SqliteStatement::ColumnText(int column) const {
  const unsigned char* text = sqlite3_column_text(stmt_, column);
  const int num_bytes = sqlite3_column_bytes(stmt_, column);
  return text != nullptr ? std::string(reinterpret_cast<const char*>(text), num_bytes)
                         : std::string();
}

std::vector<uint8_t> SqliteStatement::ColumnBlob(int column) const {
  const auto* data = static_cast<const uint8_t*>(sqlite3_column_blob(stmt_, column));
  const int num_bytes = sqlite3_column_bytes(stmt_, column);
  return data != nullptr ? std::vector<uint8_t>(data, data + num_bytes) : std::vector<uint8_t>();
}

int SqliteStatement::ColumnBytes(int column) const {
  // sqlite3_column_blob first so that the size is that of the blob, not of a text conversion.
  sqlite3_column_blob(stmt_, column);
  return sqlite3_column_bytes(stmt_, column);
}

std::string SqliteStatement::ColumnName(int column) const {
  const char* name = sqlite3_column_name(stmt_, column);
  return name != nullptr ? name : "";
}

}  // namespace loflat
