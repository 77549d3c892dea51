// Where tests find ../shared (docs and data): LOFLAT_SHARED_DIR in the environment, else the
// directory configured at build time. Tests that need it GTEST_SKIP() when it is absent.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>

#ifndef LOFLAT_SHARED_DIR_DEFAULT
#define LOFLAT_SHARED_DIR_DEFAULT "../shared"
#endif

namespace loflat::testing {

inline std::filesystem::path SharedDir() {
  const char* env = std::getenv("LOFLAT_SHARED_DIR");
  return env != nullptr ? env : LOFLAT_SHARED_DIR_DEFAULT;
}

// Empty path if the file or folder is not there.
inline std::filesystem::path SharedPath(const std::string& relative) {
  const std::filesystem::path path = SharedDir() / relative;
  return std::filesystem::exists(path) ? path : std::filesystem::path();
}

}  // namespace loflat::testing
