// A caching CPU allocator for LibTorch. glibc serves blocks above its mmap threshold (at most
// 32 MB) with a fresh mmap each time, so every large activation and product output costs page
// faults and kernel zeroing: on this machine a [9600, 256] x [256, 1280] float product runs 3x
// slower into a new tensor than into a reused one. Large blocks freed by tensors are kept and
// handed out again; small ones go to the default allocator.
#pragma once

#include <cstddef>
#include <cstdint>

namespace loflat {

struct CachingAllocatorStats {
  int64_t hits = 0;             // large allocations served from the cache
  int64_t misses = 0;           // large allocations that went to the system
  int64_t cached_bytes = 0;     // held in the cache now (not in use)
  int64_t live_bytes = 0;       // large blocks in use now
  int64_t peak_live_bytes = 0;  // the most large-block bytes in use at once
  int64_t peak_held_bytes = 0;  // the most large-block bytes held at once, in use and cached
};

// Installs the caching allocator as LibTorch's CPU allocator (idempotent; later calls only
// change the cap). Blocks of at least `min_block_bytes` are cached, up to `max_cached_bytes`
// in all (negative: DefaultCachedBytesCap()); beyond the cap the largest free blocks go back to
// the system. Tensors allocated before keep their own deleters and stay valid.
void InstallCachingCpuAllocator(int64_t max_cached_bytes = -1,
                                int64_t min_block_bytes = int64_t{1} << 20);

// A quarter of physical memory, within [2, 8] GiB: large enough that a 1600x1200 loflat pair's
// activations stay cached instead of cycling through the system.
int64_t DefaultCachedBytesCap();

// Returns every cached (free) block to the system.
void ReleaseCachedCpuMemory();

CachingAllocatorStats CachingCpuAllocatorStats();

}  // namespace loflat
