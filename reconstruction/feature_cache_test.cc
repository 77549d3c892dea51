#include "reconstruction/feature_cache.h"

#include <gtest/gtest.h>

#include <vector>

namespace loflat {
namespace {

// Visits all pairs i < j as loflat_eval_pairs does; returns how often features were computed.
size_t ComputationsForAllPairs(int images, size_t capacity, size_t* max_held) {
  std::vector<int> computed(images, 0);
  FeatureCache<int> cache(capacity, [&computed](int index) {
    ++computed[index];
    return 100 + index;
  });
  *max_held = 0;
  for (int i = 0; i < images; ++i) {
    for (int j = i + 1; j < images; ++j) {
      const int& a = cache.Get(i, j);
      const int& b = cache.Get(j, i);
      EXPECT_EQ(a, 100 + i);  // `a` survives the second Get
      EXPECT_EQ(b, 100 + j);
      *max_held = std::max(*max_held, cache.size());
    }
  }
  return cache.computed();
}

TEST(FeatureCacheTest, ComputesEachImageOnceWhenAllFit) {
  size_t held = 0;
  EXPECT_EQ(ComputationsForAllPairs(11, 50, &held), 11u);
  EXPECT_EQ(held, 11u);
}

TEST(FeatureCacheTest, StaysWithinCapacity) {
  size_t held = 0;
  const size_t computed = ComputationsForAllPairs(11, 4, &held);
  EXPECT_LE(held, 4u);
  EXPECT_GT(computed, 11u);
  EXPECT_LT(computed, 55u * 2);
  ComputationsForAllPairs(5, 0, &held);  // capacity is at least one pair
  EXPECT_LE(held, 2u);
}

}  // namespace
}  // namespace loflat
