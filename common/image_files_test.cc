#include "common/image_files.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

TEST(ImageFiles, KnowsExtensionsInAnyCase) {
  EXPECT_TRUE(IsImageFile("a/b/IMG_0001.JPG"));
  EXPECT_TRUE(IsImageFile("scan.tiff"));
  EXPECT_TRUE(IsImageFile("x.Png"));
  EXPECT_TRUE(IsImageFile("frame.webp"));
}

TEST(ImageFiles, RejectsOtherFiles) {
  EXPECT_FALSE(IsImageFile("cameras.txt"));
  EXPECT_FALSE(IsImageFile("database.db"));
  EXPECT_FALSE(IsImageFile("jpg"));  // a name, not an extension
  EXPECT_FALSE(IsImageFile("photo.jpg.bak"));
  EXPECT_FALSE(IsImageFile("folder/"));
}

}  // namespace
}  // namespace loflat
