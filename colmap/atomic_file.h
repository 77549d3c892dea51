// A file that appears under its name complete or not at all: bytes go to NAME.tmp, and Commit
// flushes them to the disk (fsync), renames the temporary file over NAME and syncs the folder. A
// writer destroyed without Commit (an exception) removes its temporary file; a killed process
// leaves at most NAME.tmp, which the next writer of NAME truncates. Two writers of one name must
// be kept apart by the caller (a lock).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace loflat {

class AtomicFileWriter {
 public:
  // Creates (or truncates) `path`.tmp; throws std::runtime_error naming it on failure.
  explicit AtomicFileWriter(std::string path);
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;
  ~AtomicFileWriter();

  void Write(const void* data, size_t size);
  void Write(const std::string& text) { Write(text.data(), text.size()); }
  // Makes the file durable under its name; throws std::runtime_error naming it on failure.
  void Commit();

  const std::string& path() const { return path_; }
  std::string temporary_path() const { return path_ + ".tmp"; }

 private:
  void Flush();

  std::string path_;
  int fd_ = -1;
  std::vector<char> buffer_;
  bool committed_ = false;
};

}  // namespace loflat
