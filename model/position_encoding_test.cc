#include "model/position_encoding.h"

#include <gtest/gtest.h>

#include <cmath>

namespace loflat {
namespace {

// Hand-computed frequencies: fixed w_k = 10000^(-2k/(d/2)), legacy w_k = exp(-2k).
double Frequency(PositionEncodingVariant variant, int k, int d_model) {
  return variant == PositionEncodingVariant::kFixed ? std::pow(10000.0, -2.0 * k / (d_model / 2.0))
                                                    : std::exp(-2.0 * k);
}

void ExpectValuesAt(PositionEncodingVariant variant) {
  constexpr int kD = 256, kH = 20, kW = 30;
  const torch::Tensor pe = SinePositionEncoding(kD, kH, kW, variant);
  ASSERT_EQ(pe.sizes(), (std::vector<int64_t>{kD, kH, kW}));
  const auto a = pe.accessor<float, 3>();
  for (const auto& [x, y] : {std::pair{0, 0}, {5, 3}, {29, 17}, {12, 19}}) {
    for (const int k : {0, 1, 2, 7, 63}) {
      const double w = Frequency(variant, k, kD);
      EXPECT_NEAR(a[4 * k + 0][y][x], std::sin((x + 1) * w), 1e-6) << "k=" << k;
      EXPECT_NEAR(a[4 * k + 1][y][x], std::cos((x + 1) * w), 1e-6);
      EXPECT_NEAR(a[4 * k + 2][y][x], std::sin((y + 1) * w), 1e-6);
      EXPECT_NEAR(a[4 * k + 3][y][x], std::cos((y + 1) * w), 1e-6);
    }
  }
}

TEST(SinePositionEncoding, FixedVariantValues) {
  ExpectValuesAt(PositionEncodingVariant::kFixed);
}

TEST(SinePositionEncoding, LegacyVariantValues) {
  ExpectValuesAt(PositionEncodingVariant::kLegacy);
  // The legacy frequencies collapse: channel 4*10 (w = e^-20) is ~0 everywhere, its cos ~1.
  const torch::Tensor pe = SinePositionEncoding(256, 8, 8, PositionEncodingVariant::kLegacy);
  EXPECT_LT(pe[40].abs().max().item<float>(), 1e-6);
  EXPECT_NEAR(pe[41].min().item<float>(), 1.0f, 1e-6);
}

TEST(SinePositionEncoding, VariantsDifferBeyondTheFirstFrequency) {
  const torch::Tensor fixed = SinePositionEncoding(128, 6, 6, PositionEncodingVariant::kFixed);
  const torch::Tensor legacy = SinePositionEncoding(128, 6, 6, PositionEncodingVariant::kLegacy);
  EXPECT_TRUE(torch::allclose(fixed.slice(0, 0, 4), legacy.slice(0, 0, 4)));
  EXPECT_FALSE(torch::allclose(fixed.slice(0, 4, 8), legacy.slice(0, 4, 8)));
}

TEST(SinePositionEncoding, GridsBeyondTheReferenceBuffer) {
  // The reference precomputes 256x256 cells; computing on demand has no such limit.
  const torch::Tensor pe = SinePositionEncoding(16, 300, 2, PositionEncodingVariant::kFixed);
  EXPECT_NEAR(pe[2][299][0].item<float>(), std::sin(300.0), 1e-5);
  EXPECT_THROW(SinePositionEncoding(18, 4, 4, PositionEncodingVariant::kFixed),
               std::invalid_argument);
}

TEST(SinePositionEncoding, AddedToFeatures) {
  const torch::Tensor features = torch::ones({2, 8, 3, 5});
  const torch::Tensor out = AddPositionEncoding(features, PositionEncodingVariant::kFixed);
  EXPECT_TRUE(
      torch::allclose(out[1] - 1, SinePositionEncoding(8, 3, 5, PositionEncodingVariant::kFixed)));
}

TEST(PositionEncodingRows, TheEncodingAsTokenRowsBuiltOncePerGridAndDtype) {
  const PositionEncodingRows cache(PositionEncodingVariant::kLegacy);
  const torch::Tensor rows = cache.Get(8, 3, 5, torch::kFloat32);
  ASSERT_EQ(rows.sizes(), (std::vector<int64_t>{1, 15, 8}));
  const torch::Tensor pe = SinePositionEncoding(8, 3, 5, PositionEncodingVariant::kLegacy);
  // Token 5 x + y holds the channels at (y, x).
  EXPECT_TRUE(torch::equal(rows[0][5 * 2 + 3], pe.select(1, 2).select(1, 3)));
  EXPECT_EQ(cache.Get(8, 3, 5, torch::kFloat32).data_ptr(), rows.data_ptr());  // the same rows
  const torch::Tensor narrow = cache.Get(8, 3, 5, torch::kBFloat16);
  EXPECT_TRUE(torch::equal(narrow, rows.to(torch::kBFloat16)));
  EXPECT_EQ(cache.Get(8, 5, 3, torch::kFloat32).size(1), 15);
  EXPECT_FALSE(torch::equal(cache.Get(8, 5, 3, torch::kFloat32), rows));
}

}  // namespace
}  // namespace loflat
