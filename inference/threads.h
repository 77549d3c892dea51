// Intra-op thread count for LibTorch, which starts with one thread on this platform (and for
// OpenCV's parallel loops, which the match refinement runs).
#pragma once

#include <cstdint>

namespace loflat {

// Sets LibTorch's intra-op threads (and OpenCV's) to `requested`, or to the cores this process
// may run on when `requested` <= 0. Returns LibTorch's count in effect.
int ConfigureTorchThreads(int requested);

// Sets OpenBLAS's own thread pool to `threads` and returns true, or returns false when the
// process's BLAS is not OpenBLAS. OpenBLAS's pthreads spin for a while after each product and
// LibTorch's OpenMP threads after each parallel op; on few cores each stalls the other. One BLAS
// thread avoids that where the float products are small, at the price of the large ones.
bool ConfigureBlasThreads(int threads);

// Distinct threads that run the chunks of an at::parallel_for over `items` items, compiled with
// the flags of this library (and of its fused kernels). ATen's parallel_for is inline OpenMP
// code: built without OpenMP it is a serial loop whatever the intra-op thread count.
int ParallelForThreads(int64_t items);

// Cores available to this process (CPU affinity), at least 1.
int AvailableCores();

}  // namespace loflat
