// ApplyFocusedFeatureMap against phi_p computed in float64 from its definition.
#include "kernels/focused_feature_map.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "kernels/bf16_bits.h"

namespace loflat {
namespace {

// phi = ||y|| / ||y^p|| * y^p with y = (relu(x) + eps) * inv_scale, in float64 (where no
// intermediate here leaves its range).
std::vector<double> Reference(const std::vector<float>& x, const std::vector<float>& inv_scale,
                              double eps, double p) {
  std::vector<double> y(x.size()), out(x.size());
  double norm2 = 0, pnorm2 = 0;
  for (size_t j = 0; j < x.size(); ++j) {
    y[j] = (std::max<double>(x[j], 0.0) + eps) * inv_scale[j];
    norm2 += y[j] * y[j];
    pnorm2 += std::pow(y[j], 2 * p);
  }
  for (size_t j = 0; j < x.size(); ++j) out[j] = std::sqrt(norm2 / pnorm2) * std::pow(y[j], p);
  return out;
}

void ExpectNear(const std::vector<float>& got, const std::vector<double>& want, double tol) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t j = 0; j < got.size(); ++j) {
    ASSERT_NEAR(got[j], want[j], tol * std::abs(want[j]) + 1e-30) << "channel " << j;
  }
}

std::vector<float> Values(int64_t c, double scale, double shift) {
  const torch::Tensor t = torch::randn({c}, torch::kFloat64) * scale + shift;
  std::vector<float> v(static_cast<size_t>(c));
  for (int64_t j = 0; j < c; ++j) v[static_cast<size_t>(j)] = t[j].item<float>();
  return v;
}

TEST(ApplyFocusedFeatureMapTest, EqualsTheDefinitionForEveryLengthAndPower) {
  torch::manual_seed(5);
  for (const float p : {3.0f, 2.0f, 1.5f, 1.0f}) {
    for (int64_t c = 1; c <= 70; ++c) {
      const std::vector<float> x = Values(c, 1.0, 0.0);
      std::vector<float> inv_scale = Values(c, 0.2, 1.0);
      for (float& s : inv_scale) s = std::abs(s) + 0.1f;
      std::vector<float> out(static_cast<size_t>(c));
      ApplyFocusedFeatureMap(x.data(), inv_scale.data(), c, 1e-6f, p, out.data());
      SCOPED_TRACE(::testing::Message() << "p " << p << ", c " << c);
      ExpectNear(out, Reference(x, inv_scale, 1e-6, p), 2e-5);
    }
  }
}

TEST(ApplyFocusedFeatureMapTest, ReadsBf16BitsAsTheirValues) {
  torch::manual_seed(6);
  const int64_t c = 48;
  std::vector<float> x = Values(c, 2.0, 0.0);
  std::vector<uint16_t> bits(static_cast<size_t>(c));
  for (size_t j = 0; j < bits.size(); ++j) {
    bits[j] = FloatToBf16Bits(x[j]);
    x[j] = Bf16BitsToFloat(bits[j]);  // the values the bf16 row holds
  }
  const std::vector<float> inv_scale(static_cast<size_t>(c), 0.5f);
  std::vector<float> from_bits(static_cast<size_t>(c)), from_floats(static_cast<size_t>(c));
  ApplyFocusedFeatureMap(bits.data(), inv_scale.data(), c, 1e-6f, 3.0f, from_bits.data());
  ApplyFocusedFeatureMap(x.data(), inv_scale.data(), c, 1e-6f, 3.0f, from_floats.data());
  EXPECT_EQ(from_bits, from_floats);
  ExpectNear(from_bits, Reference(x, inv_scale, 1e-6, 3.0), 2e-5);
}

TEST(ApplyFocusedFeatureMapTest, FeaturesWhosePowersLeaveFloatRange) {
  torch::manual_seed(7);
  const int64_t c = 37;
  const std::vector<float> unit(static_cast<size_t>(c), 1.0f);
  // ||y^3||^2 overflows float32 (y ~ 1e7) and underflows it (y ~ 1e-8, relu'd negatives at eps).
  for (const double magnitude : {1e7, 1e-8}) {
    std::vector<float> x = Values(c, 0.3 * magnitude, magnitude);
    x[3] = static_cast<float>(-magnitude);
    std::vector<float> out(static_cast<size_t>(c));
    ApplyFocusedFeatureMap(x.data(), unit.data(), c, 1e-9f, 3.0f, out.data());
    SCOPED_TRACE(::testing::Message() << "magnitude " << magnitude);
    for (const float v : out) ASSERT_TRUE(std::isfinite(v));
    ExpectNear(out, Reference(x, unit, 1e-9, 3.0), 1e-4);
  }
}

}  // namespace
}  // namespace loflat
