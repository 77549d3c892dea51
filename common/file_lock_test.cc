#include "common/file_lock.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>

namespace loflat {
namespace {

std::string LockedFile() {
  const std::string path = testing::TempDir() + "/file_lock_test_" + std::to_string(::getpid());
  std::ofstream(path) << "x";
  return path;
}

TEST(FileLock, SecondHolderIsRefusedUntilTheFirstIsGone) {
  const std::string path = LockedFile();
  {
    const FileLock first(path, FileLock::Mode::kFailIfHeld);
    // Another open file description (as another process would have) cannot take it.
    EXPECT_THROW(FileLock(path, FileLock::Mode::kFailIfHeld), FileLockHeld);
  }
  EXPECT_NO_THROW(FileLock(path, FileLock::Mode::kFailIfHeld));
  std::remove(path.c_str());
}

TEST(FileLock, MissingFileIsNamed) {
  try {
    FileLock lock("/nonexistent/loflat.db", FileLock::Mode::kWait);
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/loflat.db"), std::string::npos);
  }
}

}  // namespace
}  // namespace loflat
