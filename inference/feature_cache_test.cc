#include "inference/feature_cache.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace loflat {
namespace {

FeatureCacheLimits CountLimit(size_t capacity) {
  FeatureCacheLimits limits;
  limits.max_entries = capacity;
  limits.eviction = CacheEviction::kLowestIndex;
  return limits;
}

FeatureCacheLimits ByteLimit(int64_t bytes) {
  FeatureCacheLimits limits;
  limits.max_bytes = bytes;
  return limits;
}

// Visits all pairs i < j as loflat_eval_pairs does; returns how often features were computed.
size_t ComputationsForAllPairs(int images, size_t capacity, size_t* max_held) {
  std::vector<int> computed(images, 0);
  FeatureCache<int> cache(CountLimit(capacity), [&computed](int index) {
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
  size_t sum = 0;
  for (const int c : computed) sum += c;
  EXPECT_EQ(static_cast<int64_t>(sum), cache.computed());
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

// Five images, at most 3 held, lowest index first, traced by hand: (0,1) and (0,2) compute
// 0, 1, 2; (0,3) drops 1 (0 is kept) for 3; (0,4) drops 2 for 4; (1,2) drops 0 for 1, then 3
// (1 is kept) for 2; (1,3) drops 2 for 3; (1,4) hits; (2,3) drops 1 for 2; the rest hit.
TEST(FeatureCacheTest, LowestIndexEvictionFollowsTheHandTrace) {
  std::vector<int> order;
  FeatureCache<int> cache(CountLimit(3), [&order](int index) {
    order.push_back(index);
    return index;
  });
  for (int i = 0; i < 5; ++i) {
    for (int j = i + 1; j < 5; ++j) {
      cache.Get(i, j);
      cache.Get(j, i);
    }
  }
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 3, 4, 1, 2, 3, 2}));
  EXPECT_EQ(cache.computed(), 9);
  EXPECT_EQ(cache.size(), 3u);
  EXPECT_TRUE(cache.contains(2) && cache.contains(3) && cache.contains(4));
}

// Entries of 10 bytes under a 25-byte budget: two fit; a third evicts the least recently used.
TEST(FeatureCacheTest, ByteBoundEvictsTheLeastRecentlyUsed) {
  FeatureCache<std::string> cache(
      ByteLimit(25), [](int index) { return std::string(10, static_cast<char>('a' + index)); },
      [](const std::string& s) { return static_cast<int64_t>(s.size()); });
  cache.Get(0);
  cache.Get(1);
  EXPECT_EQ(cache.bytes(), 20);
  cache.Get(0);  // 1 is now the least recently used
  cache.Get(2);
  EXPECT_TRUE(cache.contains(0));
  EXPECT_FALSE(cache.contains(1));
  EXPECT_TRUE(cache.contains(2));
  EXPECT_EQ(cache.bytes(), 20);
  EXPECT_EQ(cache.computed(), 3);
  EXPECT_EQ(cache.Get(2), std::string(10, 'c'));  // a hit: nothing computed
  EXPECT_EQ(cache.computed(), 3);
}

// A budget below one entry still holds the two images of a pair, and never drops `keep`.
TEST(FeatureCacheTest, ByteBoundKeepsThePairWhateverTheBudget) {
  FeatureCache<int> cache(
      ByteLimit(1), [](int index) { return index; }, [](const int&) { return int64_t{100}; });
  const int& b = cache.Get(7);
  const int& a = cache.Get(3, 7);
  EXPECT_EQ(cache.size(), 2u);
  EXPECT_EQ(cache.bytes(), 200);
  EXPECT_EQ(a, 3);
  EXPECT_EQ(b, 7);  // still valid
  cache.Get(7);     // 3 becomes the least recently used ...
  cache.Get(5, 3);  // ... but is kept: 7 goes
  EXPECT_TRUE(cache.contains(3));
  EXPECT_TRUE(cache.contains(5));
  EXPECT_FALSE(cache.contains(7));
  EXPECT_EQ(cache.bytes(), 200);
}

TEST(FeatureCacheTest, ClearForgetsEverything) {
  FeatureCache<int> cache(
      ByteLimit(1000), [](int index) { return index; }, [](const int&) { return int64_t{8}; });
  cache.Get(0);
  cache.Get(1);
  cache.Clear();
  EXPECT_EQ(cache.size(), 0u);
  EXPECT_EQ(cache.bytes(), 0);
  cache.Get(0);
  EXPECT_EQ(cache.computed(), 3);
}

}  // namespace
}  // namespace loflat
