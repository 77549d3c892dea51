#include "colmap/database_claim.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <ostream>
#include <stdexcept>

namespace loflat {

namespace {

// Creates an empty database file for this run alone; refuses if one appeared meanwhile.
void CreateEmptyFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw std::runtime_error("cannot create database '" + path + "': " + std::strerror(errno) +
                             (errno == EEXIST ? " (another run created it meanwhile)" : ""));
  }
  ::close(fd);
}

}  // namespace

DatabaseClaim::DatabaseClaim(std::string path, bool wait, int busy_timeout_ms, std::ostream& log)
    : path_(std::move(path)), wait_(wait), busy_timeout_ms_(busy_timeout_ms), log_(log) {
  std::error_code ec;
  const bool file_existed = std::filesystem::exists(path_, ec);
  const bool database_existed = file_existed && !(std::filesystem::is_regular_file(path_, ec) &&
                                                  std::filesystem::file_size(path_, ec) == 0);
  if (file_existed) Lock();
  if (database_existed) {
    database_.emplace(ColmapDatabase::Open(path_, false, busy_timeout_ms_));
  }
}

ColmapDatabase& DatabaseClaim::Create(const ColmapRelease& create_as) {
  if (!database_) {
    if (!lock_) {
      CreateEmptyFile(path_);
      Lock();
    }
    database_.emplace(ColmapDatabase::Open(path_, true, busy_timeout_ms_, create_as));
  }
  return *database_;
}

void DatabaseClaim::Lock() {
  try {
    lock_.emplace(path_, FileLock::Mode::kFailIfHeld);
    return;
  } catch (const FileLockHeld&) {
    if (!wait_) {
      throw std::runtime_error("database '" + path_ +
                               "' is in use: another loflat_colmap_match run holds it (nothing "
                               "was changed; pass --wait to wait for it)");
    }
  }
  log_ << "loflat_colmap_match: waiting for the other run on '" << path_ << "' to finish\n";
  lock_.emplace(path_, FileLock::Mode::kWait);
}

}  // namespace loflat
