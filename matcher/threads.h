// Intra-op thread count for LibTorch, which starts with one thread on this platform.
#pragma once

namespace loflat {

// Sets LibTorch's intra-op threads to `requested`, or to the cores this process may run on when
// `requested` <= 0. Returns the count in effect.
int ConfigureTorchThreads(int requested);

// Cores available to this process (CPU affinity), at least 1.
int AvailableCores();

}  // namespace loflat
