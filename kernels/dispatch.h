// How a kernel picks among its hand-written instruction-set variants (kernels/README.md): one
// KernelVariants table per kernel, defined beside its portable code, naming the function for each
// KernelIsa that has one; a call runs the most capable variant that ActiveKernelIsa() allows.
#pragma once

#include <utility>

#include "kernels/cpu_features.h"

// Whether this build compiles the intrinsics of kernels/avx512/ (GCC or Clang for x86-64);
// LOFLAT_AVX512_VARIANT(fn) names such a variant in a table: &fn there, nullptr elsewhere.
#if defined(__GNUC__) && defined(__x86_64__)
#define LOFLAT_HAS_AVX512_KERNELS 1
#define LOFLAT_AVX512_VARIANT(fn) (&fn)
#else
#define LOFLAT_HAS_AVX512_KERNELS 0
#define LOFLAT_AVX512_VARIANT(fn) nullptr
#endif

namespace loflat {

// The variants of one kernel of type Fn (a function type), null where there is none; a constant
// table, so that it is ready before any static initialiser runs.
template <typename Fn>
struct KernelVariants {
  Fn* portable = nullptr;     // KernelIsa::kPortable; null for a kernel that only exists in SIMD
  Fn* avx512 = nullptr;       // KernelIsa::kAvx512
  Fn* avx512_bf16 = nullptr;  // KernelIsa::kAvx512Bf16

  // The variant for `isa`, else that of the nearest less capable instruction set; null where
  // none up to `isa` has one.
  constexpr Fn* For(KernelIsa isa) const {
    Fn* const table[kKernelIsaCount] = {portable, avx512, avx512_bf16};
    for (int i = static_cast<int>(isa); i >= 0; --i) {
      if (table[i] != nullptr) return table[i];
    }
    return nullptr;
  }

  // For(ActiveKernelIsa()): what a call runs now.
  Fn* Active() const { return For(ActiveKernelIsa()); }

  // Calls Active(); a kernel without a portable variant must check Active() first.
  template <typename... Args>
  decltype(auto) operator()(Args&&... args) const {
    return Active()(std::forward<Args>(args)...);
  }
};

}  // namespace loflat
