#include "inference/cpu_allocator.h"

#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>
#include <c10/core/impl/alloc_cpu.h>
#include <unistd.h>

#include <algorithm>
#include <map>
#include <mutex>

namespace loflat {
namespace {

class CachingCpuAllocator final : public c10::Allocator {
 public:
  c10::DataPtr allocate(size_t n) const override {
    // Small blocks: c10's allocation as the default allocator's, but freed through Release so
    // that raw_deleter (used by raw_allocate/raw_deallocate callers) fits every block.
    if (static_cast<int64_t>(n) < min_block_bytes_) {
      void* small = c10::alloc_cpu(n);
      return {small, small, &Release, c10::Device(c10::DeviceType::CPU)};
    }
    const size_t size = RoundUp(n);
    void* ptr = nullptr;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      // A free block of this size, or one at most an eighth larger.
      const auto it = free_.lower_bound(size);
      if (it != free_.end() && it->first <= size + size / 8) {
        ptr = it->second;
        live_[ptr] = it->first;
        stats_.cached_bytes -= static_cast<int64_t>(it->first);
        stats_.live_bytes += static_cast<int64_t>(it->first);
        ++stats_.hits;
        free_.erase(it);
        NotePeaksLocked();
      }
    }
    if (ptr == nullptr) {
      ptr = c10::alloc_cpu(size);
      std::lock_guard<std::mutex> lock(mutex_);
      live_[ptr] = size;
      stats_.live_bytes += static_cast<int64_t>(size);
      ++stats_.misses;
      NotePeaksLocked();
    }
    return {ptr, ptr, &Release, c10::Device(c10::DeviceType::CPU)};
  }

  c10::DeleterFnPtr raw_deleter() const override { return &Release; }

  void Configure(int64_t max_cached, int64_t min_block) {
    std::lock_guard<std::mutex> lock(mutex_);
    max_cached_bytes_ = max_cached;
    min_block_bytes_ = min_block;
    TrimLocked();
  }

  void ReleaseAll() {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [size, ptr] : free_) c10::free_cpu(ptr);
    free_.clear();
    stats_.cached_bytes = 0;
  }

  CachingAllocatorStats Stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stats_;
  }

  static CachingCpuAllocator* instance;

 private:
  static size_t RoundUp(size_t n) {
    constexpr size_t kGranule = size_t{64} << 10;
    return (n + kGranule - 1) / kGranule * kGranule;
  }

  static void Release(void* ptr) { instance->Free(ptr); }

  void Free(void* ptr) const {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = live_.find(ptr);
    if (it == live_.end()) {  // a small block
      c10::free_cpu(ptr);
      return;
    }
    const size_t size = it->second;
    live_.erase(it);
    stats_.live_bytes -= static_cast<int64_t>(size);
    free_.emplace(size, ptr);
    stats_.cached_bytes += static_cast<int64_t>(size);
    TrimLocked();
  }

  void NotePeaksLocked() const {
    stats_.peak_live_bytes = std::max(stats_.peak_live_bytes, stats_.live_bytes);
    stats_.peak_held_bytes =
        std::max(stats_.peak_held_bytes, stats_.live_bytes + stats_.cached_bytes);
  }

  void TrimLocked() const {
    while (stats_.cached_bytes > max_cached_bytes_ && !free_.empty()) {
      const auto largest = std::prev(free_.end());
      c10::free_cpu(largest->second);
      stats_.cached_bytes -= static_cast<int64_t>(largest->first);
      free_.erase(largest);
    }
  }

  int64_t max_cached_bytes_ = 0;
  int64_t min_block_bytes_ = int64_t{1} << 20;
  mutable std::mutex mutex_;
  mutable std::multimap<size_t, void*> free_;
  mutable std::map<void*, size_t> live_;
  mutable CachingAllocatorStats stats_;
};

CachingCpuAllocator* CachingCpuAllocator::instance = nullptr;

}  // namespace

int64_t DefaultCachedBytesCap() {
  const long pages = sysconf(_SC_PHYS_PAGES), page_size = sysconf(_SC_PAGESIZE);
  const int64_t physical = pages > 0 && page_size > 0 ? int64_t{pages} * page_size : 0;
  return std::clamp<int64_t>(physical / 4, int64_t{2} << 30, int64_t{8} << 30);
}

void InstallCachingCpuAllocator(int64_t max_cached_bytes, int64_t min_block_bytes) {
  if (max_cached_bytes < 0) max_cached_bytes = DefaultCachedBytesCap();
  static std::once_flag installed;
  std::call_once(installed, [] {
    // Never destroyed: tensors may outlive static destruction.
    CachingCpuAllocator::instance = new CachingCpuAllocator();
    c10::SetCPUAllocator(CachingCpuAllocator::instance, /*priority=*/1);
  });
  CachingCpuAllocator::instance->Configure(max_cached_bytes, min_block_bytes);
}

void ReleaseCachedCpuMemory() {
  if (CachingCpuAllocator::instance) CachingCpuAllocator::instance->ReleaseAll();
}

CachingAllocatorStats CachingCpuAllocatorStats() {
  return CachingCpuAllocator::instance ? CachingCpuAllocator::instance->Stats()
                                       : CachingAllocatorStats{};
}

}  // namespace loflat
