// An exclusive advisory lock (flock) on a file, held for the lifetime of the object: one
// writer per database at a time, across processes.
#pragma once

#include <stdexcept>
#include <string>

namespace loflat {

class FileLock {
 public:
  enum class Mode { kFailIfHeld, kWait };

  // Locks `path`, which must exist (it is opened read-only, never created or written). On an
  // SQLite file, destroy the lock only after every connection to it is closed: closing a
  // descriptor drops the process's POSIX locks on the file, which SQLite's own are. kFailIfHeld
  // throws FileLockHeld at once when another open file description holds the lock; kWait blocks
  // until it is released. Throws std::runtime_error naming the file if it cannot be opened or
  // locked.
  FileLock(const std::string& path, Mode mode);
  FileLock(FileLock&& other) noexcept;
  FileLock& operator=(FileLock&&) = delete;
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  ~FileLock();

  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

// The lock is held by someone else (kFailIfHeld).
class FileLockHeld : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace loflat
