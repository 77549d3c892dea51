#include "training/photo_split.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

namespace loflat {
namespace {

namespace fs = std::filesystem;

TEST(PhotoSplit, SplitsAreDisjointCompleteSortedAndImagesOnly) {
  const fs::path root = fs::temp_directory_path() / "loflat_photo_split_test";
  fs::remove_all(root);
  fs::create_directories(root / "b" / "deep");
  std::vector<std::string> images;
  for (int i = 0; i < 60; ++i) {
    const std::string rel = (i % 3 == 0   ? "b/deep/"
                             : i % 3 == 1 ? "b/"
                                          : "") +
                            std::to_string(i) + (i % 2 ? ".JPG" : ".png");
    std::ofstream(root / rel) << "x";
    images.push_back((root / rel).string());
  }
  std::ofstream(root / "notes.txt") << "not an image";
  const std::vector<std::string> train = SplitImageFiles(root.string(), DataSplit::kTrain);
  const std::vector<std::string> val = SplitImageFiles(root.string(), DataSplit::kValidation);
  EXPECT_EQ(train.size() + val.size(), images.size());
  EXPECT_FALSE(val.empty());
  EXPECT_TRUE(std::is_sorted(train.begin(), train.end()));
  for (const std::string& v : val) {
    EXPECT_EQ(std::find(train.begin(), train.end(), v), train.end()) << v;
    EXPECT_TRUE(IsValidationFile(fs::relative(v, root).generic_string())) << v;
  }
  EXPECT_THROW(SplitImageFiles((root / "missing").string(), DataSplit::kTrain), std::runtime_error);
  fs::remove_all(root);
}

}  // namespace
}  // namespace loflat
