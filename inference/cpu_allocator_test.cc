#include "inference/cpu_allocator.h"

#include <gtest/gtest.h>
#include <torch/torch.h>
#include <unistd.h>

#include <algorithm>

namespace loflat {
namespace {

TEST(CachingCpuAllocator, ReusesLargeBlocksAndKeepsValues) {
  InstallCachingCpuAllocator(int64_t{256} << 20);
  const torch::Tensor before = torch::arange(1000);       // allocated before: still valid
  { const torch::Tensor big = torch::empty({4 << 20}); }  // 16 MB, freed into the cache
  const CachingAllocatorStats s0 = CachingCpuAllocatorStats();
  EXPECT_GE(s0.cached_bytes, int64_t{16} << 20);
  const torch::Tensor again = torch::full({4 << 20}, 3.0f);
  const CachingAllocatorStats s1 = CachingCpuAllocatorStats();
  EXPECT_EQ(s1.hits, s0.hits + 1);
  EXPECT_EQ(again.sum().item<double>(), 3.0 * (4 << 20));
  EXPECT_GE(s1.peak_live_bytes, s1.live_bytes);
  EXPECT_GE(s1.peak_held_bytes, s1.live_bytes + s1.cached_bytes);
  EXPECT_GE(s1.peak_held_bytes, s1.peak_live_bytes);
  EXPECT_EQ(before.sum().item<int64_t>(), 999 * 1000 / 2);
  // Products into cached blocks compute the same as ever.
  const torch::Tensor a = torch::randn({600, 700}), b = torch::randn({700, 800});
  EXPECT_TRUE(torch::allclose(
      torch::mm(a, b), torch::mm(a.to(torch::kFloat64), b.to(torch::kFloat64)).to(torch::kFloat32),
      1e-4, 1e-3));
  ReleaseCachedCpuMemory();
  EXPECT_EQ(CachingCpuAllocatorStats().cached_bytes, 0);
}

TEST(CachingCpuAllocator, RespectsTheCap) {
  InstallCachingCpuAllocator(int64_t{8} << 20);
  { const torch::Tensor big = torch::empty({8 << 20}); }  // 32 MB: above the cap, released
  EXPECT_LE(CachingCpuAllocatorStats().cached_bytes, int64_t{8} << 20);
  InstallCachingCpuAllocator();  // back to the default cap for the other tests
}

TEST(CachingCpuAllocator, DefaultCapIsAQuarterOfMemoryWithinBounds) {
  const double physical = static_cast<double>(sysconf(_SC_PHYS_PAGES)) * sysconf(_SC_PAGESIZE);
  const double expected = std::min(std::max(physical / 4, 2.0 * (1 << 30)), 8.0 * (1 << 30));
  EXPECT_NEAR(static_cast<double>(DefaultCachedBytesCap()), expected, 1.0);
}

}  // namespace
}  // namespace loflat
