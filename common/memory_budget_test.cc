#include "common/memory_budget.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

// loflat-s: stem 64, stages 64/96/128.
PairMemoryModel SmallModel() {
  PairMemoryModel model;
  model.initial_dim = 64;
  model.fine_dim = 64;
  model.mid_dim = 96;
  model.coarse_dim = 128;
  model.weight_bytes = 10 << 20;
  model.threads = 2;
  return model;
}

// A turn search may swap a grid's sides: the estimate is that of the square grid.
TEST(MemoryBudget, AnyQuarterTurnEstimatesTheSquareGrid) {
  PairMemoryModel model;
  model.threads = 2;
  const int64_t upright = EstimatePairPeakBytes(model, 60, 80);
  model.any_quarter_turn = true;
  EXPECT_EQ(EstimatePairPeakBytes(model, 60, 80), EstimatePairPeakBytes(model, 80, 80));
  EXPECT_GT(EstimatePairPeakBytes(model, 60, 80), upright);
}

TEST(MemoryBudget, MatchesAHandComputation) {
  const PairMemoryModel model = SmallModel();
  // 80x60 cells (640x480): 4800 cells x (16*64 + 4*96 + 128 = 1536 floats) x 4 bytes x 4.5 maps,
  // for each of the two images; 256 MiB fixed, four copies of 10 MiB of weights; streamed slabs
  // of max(2^20, 64 x 4800) elements, two float32 buffers for each of 2 threads.
  const int64_t per_image = static_cast<int64_t>(4.5 * 4800 * 1536 * 4);
  const int64_t expected =
      (int64_t{256} << 20) + 4 * (10 << 20) + 2 * per_image + 2 * 2 * (int64_t{1} << 20) * 4;
  EXPECT_EQ(EstimatePairPeakBytes(model, 60, 80), expected);
}

TEST(MemoryBudget, GrowsWithEitherSideAndTheUnstreamedMatrix) {
  PairMemoryModel model = SmallModel();
  int64_t previous = 0;
  for (int side = 4; side <= 400; side += 12) {
    const int64_t tall = EstimatePairPeakBytes(model, side + 1, side);
    const int64_t square = EstimatePairPeakBytes(model, side, side);
    EXPECT_GT(square, previous) << side;
    EXPECT_GT(tall, square) << side;
    previous = square;
  }
  const int64_t streamed = EstimatePairPeakBytes(model, 150, 200);
  model.streamed_matching = false;
  // 30000 x 30000 float32 four times: 14.4 GB on top.
  EXPECT_GE(EstimatePairPeakBytes(model, 150, 200) - streamed,
            int64_t{4} * 30000 * 30000 * 4 - (int64_t{64} << 20));
}

TEST(MemoryBudget, StaysAboveMeasuredPeaks) {
  // /usr/bin/time -v of loflat_match (loflat-s, 2 threads) on two 640x480 photos.
  const PairMemoryModel model = SmallModel();
  EXPECT_GT(EstimatePairPeakBytes(model, 30, 40), int64_t{270216} << 10);     // --resize 320
  EXPECT_GT(EstimatePairPeakBytes(model, 60, 80), int64_t{438556} << 10);     // --resize 640
  EXPECT_GT(EstimatePairPeakBytes(model, 96, 128), int64_t{771916} << 10);    // --resize 1024
  EXPECT_GT(EstimatePairPeakBytes(model, 150, 200), int64_t{1551648} << 10);  // --resize 1600
}

TEST(MemoryBudget, LargestFittingResizeSearchesDown) {
  const auto bytes_at = [](int resize) { return int64_t{resize} * resize; };
  EXPECT_EQ(LargestFittingResize(bytes_at, 1000, 640 * 640), 640);
  EXPECT_EQ(LargestFittingResize(bytes_at, 1000, 645 * 645), 640);  // multiples of 8
  EXPECT_EQ(LargestFittingResize(bytes_at, 500, 640 * 640), 496);
  EXPECT_EQ(LargestFittingResize(bytes_at, 1000, 10), 0);
}

TEST(MemoryBudget, DefaultIsAShareOfPhysicalMemory) {
  const int64_t physical = PhysicalMemoryBytes();
  ASSERT_GT(physical, 0);  // Linux: /proc/meminfo
  EXPECT_EQ(DefaultMemoryBudgetBytes(), physical / 4 * 3);
  EXPECT_EQ(FormatBytes(int64_t{3} << 29), "1.5 GiB");
  EXPECT_EQ(FormatBytes(int64_t{300} << 20), "300 MiB");
}

}  // namespace
}  // namespace loflat
