#include "common/statistics.h"

#include <gtest/gtest.h>

#include <cmath>

namespace loflat {
namespace {

TEST(Median, OddEvenAndEmptySamples) {
  EXPECT_DOUBLE_EQ(Median({3.0, 1.0, 2.0}), 2.0);
  EXPECT_DOUBLE_EQ(Median({4.0, 1.0, 3.0, 2.0}), 2.5);
  EXPECT_DOUBLE_EQ(Median({-1.0}), -1.0);
  EXPECT_DOUBLE_EQ(Median({5.0, 5.0, 1.0, 9.0, 5.0, 0.0}), 5.0);
  EXPECT_TRUE(std::isnan(Median({})));
}

}  // namespace
}  // namespace loflat
