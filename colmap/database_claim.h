// The database file of one loflat_colmap_match run, held under the run's exclusive lock
// (common/file_lock.h) from the first look at it to the end of the run.
#pragma once

#include <iosfwd>
#include <optional>
#include <string>

#include "colmap/colmap_database.h"
#include "common/file_lock.h"

namespace loflat {

// An existing database is locked and opened at once; a missing one is made only by Create, after
// every check of the run has passed, so a refused run creates nothing. A 0-byte file (what
// `touch` or a run killed right after creating it leaves) is a new database that another run may
// be about to fill: it is locked, then treated as missing.
class DatabaseClaim {
 public:
  // Locks `path` if a file is there, at once or, with `wait`, after the run that holds it (saying
  // so on `log`); throws std::runtime_error naming the database if it is held and not `wait`.
  // Opens a non-empty file with ColmapDatabase::Open (never creating one), which changes nothing
  // in it before the run's first write.
  DatabaseClaim(std::string path, bool wait, int busy_timeout_ms, std::ostream& log);

  // Whether a database was opened (by the constructor or Create).
  bool has_database() const { return database_.has_value(); }
  // The open database; has_database() must hold.
  ColmapDatabase& database() { return *database_; }

  // Opens the database, creating it with the schema of COLMAP release `create_as` if needed: a
  // file that did not exist is created for this run alone (refused, naming it, if another run
  // created it meanwhile) and locked first. Returns the open database (also if the constructor
  // opened it, whatever its schema).
  ColmapDatabase& Create(const ColmapRelease& create_as = kOldestSupportedRelease);

 private:
  void Lock();

  std::string path_;
  bool wait_ = false;
  int busy_timeout_ms_ = 0;
  std::ostream& log_;
  // Declared before the database: the lock outlives the connection (see FileLock).
  std::optional<FileLock> lock_;
  std::optional<ColmapDatabase> database_;
};

}  // namespace loflat
