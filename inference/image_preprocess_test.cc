#include "inference/image_preprocess.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace loflat {
namespace {

TEST(ModelInputSize, ResizeLongerSideThenFloorToMultiplesOf8) {
  EXPECT_EQ(ModelInputSize({1000, 750}, 640), cv::Size(640, 480));
  EXPECT_EQ(ModelInputSize({3072, 2048}, 840), cv::Size(840, 560));
  EXPECT_EQ(ModelInputSize({500, 333}, 0), cv::Size(496, 328));    // no resize: floor only
  EXPECT_EQ(ModelInputSize({333, 500}, 500), cv::Size(328, 496));  // portrait
  EXPECT_THROW(ModelInputSize({100, 20}, 0), std::invalid_argument);
  EXPECT_THROW(ModelInputSize({0, 20}, 0), std::invalid_argument);
}

TEST(ImageTransform, RoundTripsAndUsesPixelCentres) {
  const ImageTransform t{{1001, 700}, {496, 344}};
  for (const cv::Point2d p : {cv::Point2d(0, 0), {123.25, 77.5}, {1000, 699}}) {
    const cv::Point2d back = t.ToOriginal(t.ToModel(p));
    EXPECT_NEAR(back.x, p.x, 1e-9);
    EXPECT_NEAR(back.y, p.y, 1e-9);
  }
  // The outer edges of the images coincide: model -0.5 <-> original -0.5.
  EXPECT_NEAR(t.ToOriginal({-0.5, -0.5}).x, -0.5, 1e-12);
  EXPECT_NEAR(t.ToOriginal({495.5, 343.5}).y, 699.5, 1e-12);
  const torch::Tensor pts = torch::tensor({{10.0, 20.0}, {300.0, 100.0}}, torch::kFloat64);
  const torch::Tensor mapped = t.ToOriginal(pts);
  EXPECT_NEAR(mapped[1][0].item<double>(), t.ToOriginal({300.0, 100.0}).x, 1e-12);
  EXPECT_NEAR(mapped[1][1].item<double>(), t.ToOriginal({300.0, 100.0}).y, 1e-12);
}

// A Gaussian blob placed at a known sub-pixel position in the original image is found, after
// PrepareImage's resize, at the position ToModel predicts.
TEST(PrepareImage, CoordinatesFollowTheResize) {
  const cv::Point2d centre(412.3, 287.6);
  cv::Mat original(700, 1000, CV_8U);
  for (int y = 0; y < original.rows; ++y) {
    for (int x = 0; x < original.cols; ++x) {
      const double r2 = std::pow(x - centre.x, 2) + std::pow(y - centre.y, 2);
      original.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(250.0 * std::exp(-r2 / (2 * 36.0)));
    }
  }
  const PreparedImage prepared = PrepareImage(original, 500);
  ASSERT_EQ(prepared.image.sizes(), (std::vector<int64_t>{1, 1, 344, 496}));
  const torch::Tensor img = prepared.image[0][0].to(torch::kFloat64);
  const torch::Tensor xs = torch::arange(496, torch::kFloat64).view({1, -1});
  const torch::Tensor ys = torch::arange(344, torch::kFloat64).view({-1, 1});
  const double mass = img.sum().item<double>();
  const cv::Point2d found((img * xs).sum().item<double>() / mass,
                          (img * ys).sum().item<double>() / mass);
  const cv::Point2d predicted = prepared.transform.ToModel(centre);
  EXPECT_NEAR(found.x, predicted.x, 0.05);
  EXPECT_NEAR(found.y, predicted.y, 0.05);
  // And back: the naive x * scale mapping would be off by about half a pixel here.
  const cv::Point2d back = prepared.transform.ToOriginal(found);
  EXPECT_NEAR(back.x, centre.x, 0.1);
  EXPECT_NEAR(back.y, centre.y, 0.1);
}

// Without a resize each model pixel of a turned input is the original pixel ToOriginal names,
// and the tensor conversion agrees with the point one.
TEST(PrepareImage, TurnedInputsMapBackPixelForPixel) {
  cv::Mat original(48, 64, CV_8U);
  cv::randu(original, 0, 256);
  for (int turns = 0; turns < 4; ++turns) {
    const PreparedImage prepared = PrepareImage(original, 0, "turned", turns);
    const cv::Size expected = turns % 2 == 0 ? cv::Size(64, 48) : cv::Size(48, 64);
    ASSERT_EQ(prepared.transform.model, expected) << turns;
    ASSERT_EQ(prepared.image.size(3), expected.width);
    const auto img = prepared.image.accessor<float, 4>();
    std::vector<double> points;
    for (int y = 0; y < expected.height; ++y) {
      for (int x = 0; x < expected.width; ++x) {
        const cv::Point2d o = prepared.transform.ToOriginal(cv::Point2d(x, y));
        const int ox = static_cast<int>(std::lround(o.x)), oy = static_cast<int>(std::lround(o.y));
        ASSERT_NEAR(o.x, ox, 1e-9);
        ASSERT_NEAR(o.y, oy, 1e-9);
        ASSERT_EQ(std::lround(img[0][0][y][x] * 255), original.at<uint8_t>(oy, ox))
            << "turns " << turns << " at " << x << "," << y;
        const cv::Point2d m = prepared.transform.ToModel(o);
        ASSERT_NEAR(m.x, x, 1e-9);
        ASSERT_NEAR(m.y, y, 1e-9);
        points.push_back(x);
        points.push_back(y);
      }
    }
    const torch::Tensor pts = torch::from_blob(
        points.data(), {static_cast<int64_t>(points.size() / 2), 2}, torch::kFloat64);
    const torch::Tensor mapped = prepared.transform.ToOriginal(pts);
    const cv::Point2d last =
        prepared.transform.ToOriginal(cv::Point2d(expected.width - 1, expected.height - 1));
    EXPECT_NEAR(mapped[-1][0].item<double>(), last.x, 1e-12);
    EXPECT_NEAR(mapped[-1][1].item<double>(), last.y, 1e-12);
    EXPECT_NEAR(mapped[7][0].item<double>(), prepared.transform.ToOriginal({7.0, 0.0}).x, 1e-12);
  }
  EXPECT_THROW(PrepareImage(original, 0, "turned", 4), std::invalid_argument);
}

// With a resize too, a blob's centroid in the turned input maps back to where it was drawn.
TEST(PrepareImage, TurnedAndResizedInputsKeepSubPixelPositions) {
  const cv::Point2d centre(412.3, 287.6);
  cv::Mat original(700, 1000, CV_8U);
  for (int y = 0; y < original.rows; ++y) {
    for (int x = 0; x < original.cols; ++x) {
      const double r2 = std::pow(x - centre.x, 2) + std::pow(y - centre.y, 2);
      original.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(250.0 * std::exp(-r2 / (2 * 36.0)));
    }
  }
  for (int turns = 1; turns < 4; ++turns) {
    const PreparedImage prepared = PrepareImage(original, 500, "blob", turns);
    const torch::Tensor img = prepared.image[0][0].to(torch::kFloat64);
    const torch::Tensor xs = torch::arange(img.size(1), torch::kFloat64).view({1, -1});
    const torch::Tensor ys = torch::arange(img.size(0), torch::kFloat64).view({-1, 1});
    const double mass = img.sum().item<double>();
    const cv::Point2d found((img * xs).sum().item<double>() / mass,
                            (img * ys).sum().item<double>() / mass);
    const cv::Point2d back = prepared.transform.ToOriginal(found);
    EXPECT_NEAR(back.x, centre.x, 0.1) << turns;
    EXPECT_NEAR(back.y, centre.y, 0.1) << turns;
  }
}

TEST(PrepareImage, AcceptsColourSixteenBitAndFloat) {
  cv::Mat colour(64, 80, CV_8UC3, cv::Scalar(10, 200, 30));
  const PreparedImage a = PrepareImage(colour, 0);
  EXPECT_EQ(a.image.sizes(), (std::vector<int64_t>{1, 1, 64, 80}));
  EXPECT_NEAR(a.image.mean().item<float>(), (0.114 * 10 + 0.587 * 200 + 0.299 * 30) / 255.0,
              2.0 / 255);
  cv::Mat deep(48, 48, CV_16U, cv::Scalar(65535));
  EXPECT_NEAR(PrepareImage(deep, 0).image.mean().item<float>(), 1.0f, 1e-6);
  cv::Mat real(48, 48, CV_32F, cv::Scalar(0.5));
  EXPECT_NEAR(PrepareImage(real, 0).image.mean().item<float>(), 128.0f / 255, 1e-3);
  EXPECT_THROW(PrepareImage(cv::Mat(), 0, "empty one"), std::invalid_argument);
  try {
    PrepareImage(cv::Mat(16, 16, CV_8U), 0, "tiny.png");
    FAIL() << "a 16x16 image must be refused";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("tiny.png"), std::string::npos);
  }
}

TEST(ReadGreyImage, ErrorsNameTheFile) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "loflat_read_test";
  std::filesystem::create_directories(dir);
  const std::string missing = (dir / "missing.png").string();
  const std::string empty = (dir / "empty.png").string();
  const std::string garbage = (dir / "garbage.jpg").string();
  const std::string good = (dir / "good.png").string();
  std::ofstream(empty).close();
  std::ofstream(garbage) << "this is not an image";
  cv::imwrite(good, cv::Mat(40, 48, CV_8UC3, cv::Scalar(1, 2, 3)));
  // The first half of a JPEG: decoders return an image and only warn.
  const std::string cut = (dir / "cut.jpg").string();
  cv::Mat noise(64, 64, CV_8UC1);
  cv::randu(noise, 0, 255);
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", noise, jpeg);
  std::ofstream(cut, std::ios::binary)
      .write(reinterpret_cast<const char*>(jpeg.data()),
             static_cast<std::streamsize>(jpeg.size() / 2));
  for (const auto& [path, words] : {std::pair{missing, "does not exist"},
                                    {empty, "empty"},
                                    {garbage, "cannot be decoded"},
                                    {cut, "truncated"}}) {
    try {
      ReadGreyImage(path);
      FAIL() << path << " must be refused";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    }
  }
  const cv::Mat image = ReadGreyImage(good);
  EXPECT_EQ(image.type(), CV_8U);
  EXPECT_EQ(image.size(), cv::Size(48, 40));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace loflat
