#include "common/image_files.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <vector>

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

// A noisy 320x240 colour image encoded as `ext` (noise keeps the entropy-coded data large).
std::vector<uint8_t> Encoded(const std::string& ext, const std::vector<int>& params = {}) {
  cv::Mat image(240, 320, CV_8UC3);
  cv::randu(image, 0, 255);
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(cv::imencode(ext, image, bytes, params));
  return bytes;
}

std::string Problem(const std::vector<uint8_t>& bytes, size_t keep) {
  return ImageDataProblem(bytes.data(), std::min(keep, bytes.size()));
}

TEST(ImageData, CompleteJpegsPassTruncatedOnesAreNamed) {
  for (const bool progressive : {false, true}) {
    const std::vector<uint8_t> jpeg =
        Encoded(".jpg", {cv::IMWRITE_JPEG_PROGRESSIVE, progressive ? 1 : 0});
    EXPECT_EQ(Problem(jpeg, jpeg.size()), "") << progressive;
    EXPECT_NE(Problem(jpeg, 3072).find("JPEG data is truncated"), std::string::npos);
    EXPECT_NE(Problem(jpeg, jpeg.size() - 2).find("truncated"), std::string::npos);  // no EOI
    EXPECT_NE(Problem(jpeg, 2).find("truncated"), std::string::npos);
    // Bytes after EOI (camera trailers) are not a fault; libjpeg ignores them too.
    std::vector<uint8_t> trailer = jpeg;
    trailer.insert(trailer.end(), {0x00, 0x11, 0x22});
    EXPECT_EQ(Problem(trailer, trailer.size()), "");
  }
}

TEST(ImageData, PngNeedsItsIendChunk) {
  const std::vector<uint8_t> png = Encoded(".png");
  EXPECT_EQ(Problem(png, png.size()), "");
  EXPECT_NE(Problem(png, png.size() - 12).find("no IEND"), std::string::npos);
  EXPECT_NE(Problem(png, png.size() / 2).find("PNG data is truncated"), std::string::npos);
}

TEST(ImageData, BinaryPnmNeedsAllItsPixels) {
  const std::string header = "P5\n# comment\n4 3\n255\n";
  std::vector<uint8_t> pgm(header.begin(), header.end());
  pgm.resize(pgm.size() + 12, 7);
  EXPECT_EQ(Problem(pgm, pgm.size()), "");
  EXPECT_NE(Problem(pgm, pgm.size() - 1).find("11 of 12 pixel bytes"), std::string::npos);
  EXPECT_NE(Problem(pgm, 5).find("header is incomplete"), std::string::npos);
}

TEST(ImageData, OtherDataIsLeftToTheDecoder) {
  const std::string text = "not an image";
  EXPECT_EQ(ImageDataProblem(reinterpret_cast<const uint8_t*>(text.data()), text.size()), "");
  const std::vector<uint8_t> bmp = Encoded(".bmp");
  EXPECT_EQ(Problem(bmp, bmp.size() / 2), "");
}

TEST(ImageData, CheckNamesTheFile) {
  const std::vector<uint8_t> jpeg = Encoded(".jpg");
  const std::string path = testing::TempDir() + "/cut_" + std::to_string(::getpid()) + ".jpg";
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(jpeg.data()), 3072);
  try {
    CheckImageDataComplete(path);
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(jpeg.data()), static_cast<std::streamsize>(jpeg.size()));
  EXPECT_NO_THROW(CheckImageDataComplete(path));
  std::remove(path.c_str());
  try {
    CheckImageDataComplete(path);
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace loflat
