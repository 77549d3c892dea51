#include "inference/measured_peaks.h"

#include <gtest/gtest.h>

#include <stdexcept>

namespace loflat {
namespace {

Peaks PlantedPeaks(double conv, double matmul) {
  Peaks peaks;
  peaks.conv[torch::kFloat32] = conv;
  peaks.matmul[torch::kFloat32] = matmul;
  return peaks;
}

TEST(MeasuredPeaksTest, LargestChangeIsRelativeToTheFirstMeasurement) {
  // conv 100 -> 110 is 10%, matmul 200 -> 190 is 5%.
  EXPECT_NEAR(LargestChange(PlantedPeaks(100, 200), PlantedPeaks(110, 190)), 0.10, 1e-12);
  // 110 -> 100 is 10/110 of the first.
  EXPECT_NEAR(LargestChange(PlantedPeaks(110, 200), PlantedPeaks(100, 200)), 10.0 / 110, 1e-12);
  EXPECT_EQ(LargestChange(PlantedPeaks(3, 4), PlantedPeaks(3, 4)), 0.0);
  Peaks bf16 = PlantedPeaks(100, 200), later = PlantedPeaks(100, 200);
  bf16.matmul[torch::kBFloat16] = 400;
  later.matmul[torch::kBFloat16] = 300;  // 25% down
  EXPECT_NEAR(LargestChange(bf16, later), 0.25, 1e-12);
  EXPECT_THROW(LargestChange(bf16, PlantedPeaks(100, 200)), std::out_of_range);
}

TEST(MeasuredPeaksTest, FormatPeaksListsEachDtype) {
  Peaks peaks = PlantedPeaks(123.44, 56.06);
  EXPECT_EQ(FormatPeaks("\nmeasured peaks", 2, peaks, false),
            "\nmeasured peaks, 2 threads (GFLOP/s): conv fp32 123.4, matmul fp32 56.1\n");
  EXPECT_THROW(FormatPeaks("x", 2, peaks, true), std::out_of_range);
  peaks.conv[torch::kBFloat16] = 300;
  peaks.matmul[torch::kBFloat16] = 812.26;
  EXPECT_EQ(FormatPeaks("peaks", 16, peaks, true),
            "peaks, 16 threads (GFLOP/s): conv fp32 123.4, matmul fp32 56.1, conv bf16 300.0, "
            "matmul bf16 812.3\n");
}

}  // namespace
}  // namespace loflat
