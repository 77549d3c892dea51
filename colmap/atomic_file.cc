#include "colmap/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace loflat {

namespace {

constexpr size_t kBufferBytes = size_t{1} << 20;

[[noreturn]] void Fail(const std::string& what, const std::string& path) {
  throw std::runtime_error("cannot " + what + " '" + path + "': " + std::strerror(errno));
}

// Makes a rename inside `folder` durable.
void SyncFolder(const std::string& folder) {
  const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) Fail("open folder", folder);
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) Fail("sync folder", folder);
}

}  // namespace

AtomicFileWriter::AtomicFileWriter(std::string path) : path_(std::move(path)) {
  const std::string tmp = temporary_path();
  fd_ = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) Fail("create", tmp);
  buffer_.reserve(kBufferBytes);
}

AtomicFileWriter::~AtomicFileWriter() {
  if (fd_ >= 0) ::close(fd_);
  if (!committed_) ::unlink(temporary_path().c_str());
}

void AtomicFileWriter::Write(const void* data, size_t size) {
  if (committed_) throw std::logic_error("AtomicFileWriter: write after commit");
  const char* bytes = static_cast<const char*>(data);
  buffer_.insert(buffer_.end(), bytes, bytes + size);
  if (buffer_.size() >= kBufferBytes) Flush();
}

void AtomicFileWriter::Flush() {
  size_t done = 0;
  while (done < buffer_.size()) {
    const ssize_t n = ::write(fd_, buffer_.data() + done, buffer_.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) Fail("write", temporary_path());
    done += static_cast<size_t>(n);
  }
  buffer_.clear();
}

void AtomicFileWriter::Commit() {
  if (committed_) return;
  Flush();
  if (::fsync(fd_) != 0) Fail("sync", temporary_path());
  if (::close(fd_) != 0) {
    fd_ = -1;
    Fail("close", temporary_path());
  }
  fd_ = -1;
  if (std::rename(temporary_path().c_str(), path_.c_str()) != 0) Fail("rename onto", path_);
  committed_ = true;
  const std::filesystem::path parent = std::filesystem::path(path_).parent_path();
  SyncFolder(parent.empty() ? "." : parent.string());
}

}  // namespace loflat
