// What this CPU executes, checked at run time (cpuid and the OS's saved register state), for the
// kernels that pick an instruction set themselves.
#pragma once

#include <vector>

namespace loflat {

// AVX-512 F, DQ, BW and VL with the OS saving the ZMM state.
bool CpuHasAvx512();

// CpuHasAvx512 and AVX512_BF16 (the bf16 dot products the bf16 path relies on).
bool CpuHasAvx512Bf16();

// The instruction set of a hand-written kernel with explicit variants.
enum class KernelIsa {
  kPortable,  // C++ loops (multiversioned, kernel_multiversion.h)
  kAvx512,    // AVX-512 intrinsics; only where CpuHasAvx512()
};

// kAvx512 where the CPU has it, else kPortable; evaluated once.
KernelIsa BestKernelIsa();

// The variant the kernels run: BestKernelIsa(), unless a ScopedKernelIsa is alive.
KernelIsa ActiveKernelIsa();

// For tests of both variants: the kernels run `isa` while this lives (process-wide). Throws
// std::invalid_argument for kAvx512 on a CPU without it.
class ScopedKernelIsa {
 public:
  explicit ScopedKernelIsa(KernelIsa isa);
  ~ScopedKernelIsa();
  ScopedKernelIsa(const ScopedKernelIsa&) = delete;
  ScopedKernelIsa& operator=(const ScopedKernelIsa&) = delete;

 private:
  int previous_;
};

// The variants this CPU runs, kPortable first.
std::vector<KernelIsa> AvailableKernelIsas();

// "portable", "avx512"
const char* ToString(KernelIsa isa);

}  // namespace loflat
