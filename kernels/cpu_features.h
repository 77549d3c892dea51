// What this CPU executes, checked at run time (cpuid and the OS's saved register state), and the
// instruction set whose hand-written kernel variants run (kernels/dispatch.h).
#pragma once

#include <vector>

namespace loflat {

// AVX-512 F, DQ, BW and VL with the OS saving the ZMM state.
bool CpuHasAvx512();

// CpuHasAvx512 and AVX512_BF16 (the bf16 dot products the bf16 path relies on).
bool CpuHasAvx512Bf16();

// The instruction set of a hand-written kernel variant, each level including the ones before it.
enum class KernelIsa {
  kPortable,    // C++ loops (multiversioned, kernel_multiversion.h)
  kAvx512,      // AVX-512 intrinsics (kernels/avx512/); only where CpuHasAvx512()
  kAvx512Bf16,  // and AVX512_BF16's instructions; only where CpuHasAvx512Bf16()
};
constexpr int kKernelIsaCount = 3;

// Whether this CPU executes `isa`.
bool CpuRuns(KernelIsa isa);

// The most capable KernelIsa this CPU runs; evaluated once.
KernelIsa BestKernelIsa();

// The variant the kernels run: BestKernelIsa(), unless a ScopedKernelIsa is alive.
KernelIsa ActiveKernelIsa();

// For tests of every variant: the kernels run `isa` while this lives (process-wide). Throws
// std::invalid_argument for an instruction set this CPU lacks.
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

// "portable", "avx512", "avx512bf16"
const char* ToString(KernelIsa isa);

}  // namespace loflat
