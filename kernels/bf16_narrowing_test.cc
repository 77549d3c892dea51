// NarrowRowsToBf16 against FloatToBf16Bits (c10::BFloat16's rounding) value by value.
#include "kernels/bf16_narrowing.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "kernels/bf16_bits.h"
#include "kernels/cpu_features.h"

namespace loflat {
namespace {

TEST(NarrowRowsToBf16Test, RoundsAsFloatToBf16BitsForEveryRowLength) {
  torch::manual_seed(3);
  for (const KernelIsa isa : AvailableKernelIsas()) {
    const ScopedKernelIsa scoped(isa);
    SCOPED_TRACE(ToString(isa));
    for (int64_t c = 1; c <= 70; ++c) {
      const int64_t rows = 3, in_stride = c + 5, out_stride = c + 2;
      std::vector<float> in(static_cast<size_t>(rows * in_stride));
      const torch::Tensor values = torch::randn({rows * in_stride}) * 100;
      for (size_t i = 0; i < in.size(); ++i) in[i] = values[static_cast<int64_t>(i)].item<float>();
      // Ties to even (bit 16 clear and set), infinities, NaN, zeros of both signs.
      const float specials[] = {1.00390625f,
                                1.01171875f,
                                -2.0f,
                                std::numeric_limits<float>::infinity(),
                                -std::numeric_limits<float>::infinity(),
                                std::numeric_limits<float>::quiet_NaN(),
                                0.0f,
                                -0.0f};
      for (size_t i = 0; i < std::size(specials) && i < static_cast<size_t>(c); ++i) {
        in[i] = specials[i];
      }
      std::vector<uint16_t> out(static_cast<size_t>(rows * out_stride), 0xABCD);
      NarrowRowsToBf16(in.data(), in_stride, rows, c, out.data(), out_stride);
      for (int64_t r = 0; r < rows; ++r) {
        for (int64_t j = 0; j < out_stride; ++j) {
          const uint16_t got = out[static_cast<size_t>(r * out_stride + j)];
          if (j >= c) {
            EXPECT_EQ(got, 0xABCD) << "wrote past the row at c " << c;  // the gap stays
            continue;
          }
          const float v = in[static_cast<size_t>(r * in_stride + j)];
          if (std::isnan(v)) {
            EXPECT_TRUE(std::isnan(Bf16BitsToFloat(got)));
          } else {
            ASSERT_EQ(got, FloatToBf16Bits(v)) << "c " << c << " value " << v;
          }
        }
      }
    }
  }
}

}  // namespace
}  // namespace loflat
