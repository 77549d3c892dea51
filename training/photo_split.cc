#include "training/photo_split.h"

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <stdexcept>

#include "common/image_files.h"

namespace loflat {
namespace {

uint64_t Fnv1a(const std::string& text) {
  uint64_t hash = 1469598103934665603ull;
  for (const unsigned char c : text) {
    hash ^= c;
    hash *= 1099511628211ull;
  }
  return hash;
}

}  // namespace

bool IsValidationFile(const std::string& relative_path) {
  return Fnv1a(relative_path) % 20 == 0;
}

std::vector<std::string> SplitImageFiles(const std::string& root, DataSplit split) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(root, ec)) {
    throw std::runtime_error("training data folder '" + root + "' does not exist");
  }
  std::vector<fs::path> files;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (!entry.is_regular_file() || !IsImageFile(entry.path())) continue;
    const std::string relative = fs::relative(entry.path(), root).generic_string();
    if (IsValidationFile(relative) == (split == DataSplit::kValidation)) {
      files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  std::vector<std::string> paths;
  for (const auto& file : files) paths.push_back(file.string());
  return paths;
}

const char* SplitName(DataSplit split) {
  return split == DataSplit::kTrain ? "training" : "validation";
}

}  // namespace loflat
