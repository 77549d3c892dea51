#include "kernels/cpu_features.h"

#if defined(__x86_64__)
#include <cpuid.h>
#endif

#include <atomic>
#include <stdexcept>
#include <string>

namespace loflat {
namespace {

// -1: no override, else a KernelIsa.
std::atomic<int> g_override{-1};

}  // namespace

bool CpuHasAvx512() {
#if defined(__x86_64__)
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  if (!__get_cpuid_count(1, 0, &eax, &ebx, &ecx, &edx) || !(ecx & (1u << 27))) return false;
  // The OS must save the AVX-512 state (XCR0: SSE, AVX, opmask, ZMM_Hi256, Hi16_ZMM).
  unsigned xcr0_lo = 0, xcr0_hi = 0;
  __asm__("xgetbv" : "=a"(xcr0_lo), "=d"(xcr0_hi) : "c"(0));
  if ((xcr0_lo & 0xE6u) != 0xE6u) return false;
  if (!__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx)) return false;
  constexpr unsigned kF = 1u << 16, kDq = 1u << 17, kBw = 1u << 30, kVl = 1u << 31;
  return (ebx & (kF | kDq | kBw | kVl)) == (kF | kDq | kBw | kVl);
#else
  return false;
#endif
}

bool CpuHasAvx512Bf16() {
#if defined(__x86_64__)
  if (!CpuHasAvx512()) return false;
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  if (!__get_cpuid_count(7, 1, &eax, &ebx, &ecx, &edx)) return false;
  return (eax & (1u << 5)) != 0;  // AVX512_BF16
#else
  return false;
#endif
}

bool CpuRuns(KernelIsa isa) {
  switch (isa) {
    case KernelIsa::kPortable:
      return true;
    case KernelIsa::kAvx512:
      return CpuHasAvx512();
    case KernelIsa::kAvx512Bf16:
      return CpuHasAvx512Bf16();
  }
  return false;
}

KernelIsa BestKernelIsa() {
  static const KernelIsa isa = CpuHasAvx512Bf16() ? KernelIsa::kAvx512Bf16
                               : CpuHasAvx512()   ? KernelIsa::kAvx512
                                                  : KernelIsa::kPortable;
  return isa;
}

KernelIsa ActiveKernelIsa() {
  const int forced = g_override.load(std::memory_order_relaxed);
  return forced < 0 ? BestKernelIsa() : static_cast<KernelIsa>(forced);
}

ScopedKernelIsa::ScopedKernelIsa(KernelIsa isa) {
  if (!CpuRuns(isa)) {
    throw std::invalid_argument(std::string("ScopedKernelIsa: this CPU does not run ") +
                                ToString(isa));
  }
  previous_ = g_override.exchange(static_cast<int>(isa));
}

ScopedKernelIsa::~ScopedKernelIsa() {
  g_override.store(previous_);
}

std::vector<KernelIsa> AvailableKernelIsas() {
  std::vector<KernelIsa> isas;
  for (int i = 0; i < kKernelIsaCount; ++i) {
    if (CpuRuns(static_cast<KernelIsa>(i))) isas.push_back(static_cast<KernelIsa>(i));
  }
  return isas;
}

const char* ToString(KernelIsa isa) {
  switch (isa) {
    case KernelIsa::kPortable:
      return "portable";
    case KernelIsa::kAvx512:
      return "avx512";
    case KernelIsa::kAvx512Bf16:
      return "avx512bf16";
  }
  return "unknown";
}

}  // namespace loflat
