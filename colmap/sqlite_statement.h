// A thin RAII wrapper around sqlite3_stmt: prepare, bind, step and read columns, with errors that
// carry the SQL text and SQLite's own message (and result code, so callers can tell "busy" apart).
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace loflat {

class SqliteError : public std::runtime_error {
 public:
  SqliteError(const std::string& message, int code) : std::runtime_error(message), code_(code) {}
  // The primary SQLite result code (SQLITE_BUSY, SQLITE_CONSTRAINT, ...).
  int code() const { return code_; }
  bool IsBusy() const { return code_ == SQLITE_BUSY || code_ == SQLITE_LOCKED; }

 private:
  int code_;
};

// Throws SqliteError naming `sql` and sqlite3_errmsg(db) when `rc` is not one of the success codes.
void CheckSqlite(sqlite3* db, int rc, const std::string& sql);

// Runs one or more statements that return no rows of interest.
void SqliteExec(sqlite3* db, const std::string& sql);

class SqliteStatement {
 public:
  SqliteStatement(sqlite3* db, const std::string& sql);
  ~SqliteStatement();
  SqliteStatement(SqliteStatement&& other) noexcept;
  SqliteStatement& operator=(SqliteStatement&& other) noexcept;
  SqliteStatement(const SqliteStatement&) = delete;
  SqliteStatement& operator=(const SqliteStatement&) = delete;

  // Parameters are 1-based, as in SQLite. Each returns *this so calls can be chained.
  SqliteStatement& BindInt64(int index, int64_t value);
  SqliteStatement& BindDouble(int index, double value);
  SqliteStatement& BindText(int index, const std::string& value);
  // Copies the bytes (SQLITE_TRANSIENT). A zero-size blob is stored as an empty blob, not NULL.
  SqliteStatement& BindBlob(int index, const void* data, size_t num_bytes);
  SqliteStatement& BindNull(int index);

  // True when a row is available, false when the statement is done. Throws on errors.
  bool Step();
  // Steps a statement expected to return no rows (INSERT/UPDATE/DELETE).
  void Run();
  // Makes the statement reusable; bindings are cleared too.
  void Reset();

  // Columns are 0-based, as in SQLite.
  int ColumnCount() const;
  bool ColumnIsNull(int column) const;
  int64_t ColumnInt64(int column) const;
  double ColumnDouble(int column) const;
  std::string ColumnText(int column) const;
  std::vector<uint8_t> ColumnBlob(int column) const;
  // Size in bytes of a blob or text column (0 for NULL).
  int ColumnBytes(int column) const;
  std::string ColumnName(int column) const;

  const std::string& sql() const { return sql_; }
  sqlite3_stmt* get() const { return stmt_; }

 private:
  void CheckBind(int rc, int index);

  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
  std::string sql_;
};

}  // namespace loflat
