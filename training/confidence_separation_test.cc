// RocAuc against the pairwise count it stands for.
#include "training/confidence_separation.h"

#include <gtest/gtest.h>

#include <random>

namespace loflat {
namespace {

double PairwiseAuc(const std::vector<std::pair<double, bool>>& s) {
  double wins = 0;
  int64_t pairs = 0;
  for (const auto& a : s) {
    for (const auto& b : s) {
      if (!a.second || b.second) continue;
      ++pairs;
      wins += a.first > b.first ? 1.0 : a.first == b.first ? 0.5 : 0.0;
    }
  }
  return pairs > 0 ? wins / pairs : 0.0;
}

TEST(ConfidenceSeparation, RocAucEqualsThePairwiseCount) {
  std::mt19937 rng(5);
  std::vector<std::pair<double, bool>> s;
  for (int i = 0; i < 300; ++i) {
    const bool right = rng() % 3 != 0;
    // Coarse levels make ties; right matches lean higher.
    const double c = static_cast<double>(rng() % 20 + (right ? 4 : 0)) / 24.0;
    s.emplace_back(c, right);
  }
  EXPECT_NEAR(RocAuc(s), PairwiseAuc(s), 1e-12);
  EXPECT_GT(RocAuc(s), 0.6);
  EXPECT_DOUBLE_EQ(RocAuc({{0.9, true}, {0.1, false}}), 1.0);
  EXPECT_DOUBLE_EQ(RocAuc({{0.1, true}, {0.9, false}}), 0.0);
  EXPECT_DOUBLE_EQ(RocAuc({{0.5, true}, {0.5, false}}), 0.5);
  EXPECT_DOUBLE_EQ(RocAuc({{0.5, true}}), 0.0);
}

}  // namespace
}  // namespace loflat
