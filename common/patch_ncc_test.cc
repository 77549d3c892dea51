#include "common/patch_ncc.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

namespace loflat {
namespace {

// Smooth random texture in [0, 1]: blurred uniform noise, so that cubic interpolation is close
// to the underlying continuous image and an NCC peak is well defined.
cv::Mat Texture(int width, int height, uint64_t seed) {
  cv::Mat noise(height, width, CV_32F);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 2.0);
  cv::normalize(smooth, smooth, 0.0, 1.0, cv::NORM_MINMAX);
  return smooth;
}

std::vector<Eigen::Vector2d> Grid(int half) {
  std::vector<Eigen::Vector2d> offsets;
  for (int dy = -half; dy <= half; ++dy) {
    for (int dx = -half; dx <= half; ++dx) offsets.emplace_back(dx, dy);
  }
  return offsets;
}

TEST(SampleCubic, ReproducesQuadraticsExactly) {
  // Keys' cubic convolution reproduces polynomials up to degree two.
  const auto f = [](double x, double y) {
    return 3.0 + 0.5 * x - 0.25 * y + 0.01 * x * x + 0.02 * x * y - 0.015 * y * y;
  };
  cv::Mat image(20, 24, CV_32F);
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) image.at<float>(y, x) = static_cast<float>(f(x, y));
  }
  for (const auto& [x, y] : {std::pair{5.3, 7.8}, {1.0, 1.0}, {20.99, 16.5}, {10.5, 3.25}}) {
    float value = 0.0f;
    ASSERT_TRUE(SampleCubic(image, x, y, &value)) << x << " " << y;
    EXPECT_NEAR(value, f(x, y), 1e-4) << x << " " << y;
  }
}

TEST(SampleCubic, EightBitImagesAndBounds) {
  cv::Mat image(10, 10, CV_8U);
  for (int y = 0; y < 10; ++y) {
    for (int x = 0; x < 10; ++x) image.at<uint8_t>(y, x) = static_cast<uint8_t>(10 * x + y);
  }
  float value = 0.0f;
  ASSERT_TRUE(SampleCubic(image, 4.5, 3.25, &value));
  EXPECT_NEAR(value, 10 * 4.5 + 3.25, 1e-4);
  EXPECT_FALSE(SampleCubic(image, 0.9, 5.0, &value));  // the support needs column 0 - 1
  EXPECT_FALSE(SampleCubic(image, 5.0, 8.0, &value));  // and row 8 + 2
  EXPECT_TRUE(SampleCubic(image, 7.99, 7.99, &value));
  EXPECT_FALSE(SampleCubic(image, std::numeric_limits<double>::quiet_NaN(), 5.0, &value));
  EXPECT_THROW(SampleCubic(cv::Mat(10, 10, CV_16U), 5.0, 5.0, &value), std::invalid_argument);
}

TEST(NormalizeReference, ZeroMeanUnitNormOrFlat) {
  std::vector<float> samples = {1.0f, 2.0f, 4.0f, 9.0f};
  ASSERT_TRUE(NormalizeReference(samples, 0.1));
  double sum = 0.0, norm2 = 0.0;
  for (const float v : samples) sum += v, norm2 += v * v;
  EXPECT_NEAR(sum, 0.0, 1e-6);
  EXPECT_NEAR(norm2, 1.0, 1e-6);
  EXPECT_GT(samples[3], samples[2]);
  std::vector<float> flat = {5.0f, 5.0f, 5.01f, 5.0f};
  EXPECT_FALSE(NormalizeReference(flat, 0.1));
  std::vector<float> empty;
  EXPECT_FALSE(NormalizeReference(empty, 0.0));
}

TEST(QuadraticPeak, FindsTheMaximumOfAQuadratic) {
  const double px = 0.3, py = -0.45;
  double f[3][3];
  for (int j = -1; j <= 1; ++j) {
    for (int i = -1; i <= 1; ++i) {
      const double x = i - px, y = j - py;
      f[j + 1][i + 1] = 1.0 - x * x - 2.0 * y * y + 0.5 * x * y;
    }
  }
  Eigen::Vector2d peak;
  ASSERT_TRUE(QuadraticPeak(f, &peak));
  EXPECT_NEAR(peak.x(), px, 1e-12);
  EXPECT_NEAR(peak.y(), py, 1e-12);
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < 3; ++i) f[j][i] = (i - 1) * (i - 1) - (j - 1) * (j - 1);  // saddle
  }
  EXPECT_FALSE(QuadraticPeak(f, &peak));
}

TEST(SearchNccPeak, FindsAnAffinelyWarpedPatch) {
  // Image 1 is image 0 under x1 = A x0 + t; the template's offsets are A times the reference
  // grid, so the peak must be at A p0 + t.
  const cv::Mat image0 = Texture(160, 120, 7);
  Eigen::Matrix2d A;
  A << 1.15, 0.12, -0.08, 0.9;
  const Eigen::Vector2d t(6.3, -4.7);
  cv::Mat image1;
  const cv::Matx23d forward(A(0, 0), A(0, 1), t.x(), A(1, 0), A(1, 1), t.y());
  cv::warpAffine(image0, image1, forward, image0.size(), cv::INTER_CUBIC);

  const std::vector<Eigen::Vector2d> grid = Grid(6);
  std::vector<float> scratch;
  for (const Eigen::Vector2d& p0 : {Eigen::Vector2d(60.0, 50.0), Eigen::Vector2d(83.4, 61.7)}) {
    std::vector<float> reference;
    for (const auto& u : grid) {
      float v = 0.0f;
      ASSERT_TRUE(SampleCubic(image0, p0.x() + u.x(), p0.y() + u.y(), &v));
      reference.push_back(v);
    }
    ASSERT_TRUE(NormalizeReference(reference, 1e-3));
    NccTemplate tpl;
    tpl.reference = &reference;
    for (const auto& u : grid) tpl.offsets.push_back(A * u);
    const Eigen::Vector2d p1 = A * p0 + t;
    const NccSearchResult found =
        SearchNccPeak(image1, tpl, p1 + Eigen::Vector2d(1.2, -0.8), {3, 2}, scratch);
    ASSERT_EQ(found.status, NccSearchStatus::kFound);
    EXPECT_LT((found.position - p1).norm(), 0.05) << found.position.transpose();
    EXPECT_GT(found.ncc, 0.99);
  }
}

TEST(SearchNccPeak, OutsideAndSearchEdge) {
  const cv::Mat image = Texture(80, 60, 3);
  const std::vector<Eigen::Vector2d> grid = Grid(4);
  std::vector<float> reference, scratch;
  const Eigen::Vector2d p(40.0, 30.0);
  for (const auto& u : grid) {
    float v = 0.0f;
    SampleCubic(image, p.x() + u.x(), p.y() + u.y(), &v);
    reference.push_back(v);
  }
  ASSERT_TRUE(NormalizeReference(reference, 1e-3));
  const NccTemplate tpl{grid, &reference};
  EXPECT_EQ(SearchNccPeak(image, tpl, Eigen::Vector2d(5.0, 30.0), {2, 2}, scratch).status,
            NccSearchStatus::kOutside);
  // The true position is 3 px away: a radius-2 search ends at its border.
  EXPECT_EQ(SearchNccPeak(image, tpl, p + Eigen::Vector2d(3.0, 0.0), {2, 2}, scratch).status,
            NccSearchStatus::kSearchEdge);
  const NccSearchResult found =
      SearchNccPeak(image, tpl, p + Eigen::Vector2d(0.6, 0.4), {2, 2}, scratch);
  ASSERT_EQ(found.status, NccSearchStatus::kFound);
  EXPECT_LT((found.position - p).norm(), 0.02);
}

}  // namespace
}  // namespace loflat
