#include "common/file_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace loflat {

namespace {

// Opens `path` for locking only, never inherited by child processes.
int OpenForLock(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    throw std::runtime_error("cannot open '" + path + "' to lock it: " + std::strerror(errno));
  }
  return fd;
}

}  // namespace

FileLock::FileLock(const std::string& path, Mode mode) : path_(path), fd_(OpenForLock(path)) {
  const int operation = LOCK_EX | (mode == Mode::kFailIfHeld ? LOCK_NB : 0);
  while (::flock(fd_, operation) != 0) {
    const int error = errno;
    if (error == EINTR) continue;
    ::close(fd_);
    fd_ = -1;
    if (error == EWOULDBLOCK) throw FileLockHeld("'" + path + "' is locked by another process");
    throw std::runtime_error("cannot lock '" + path + "': " + std::strerror(error));
  }
}

FileLock::FileLock(FileLock&& other) noexcept : path_(std::move(other.path_)), fd_(other.fd_) {
  other.fd_ = -1;
}

FileLock::~FileLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the last descriptor releases the lock
}

}  // namespace loflat
