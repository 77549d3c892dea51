// bfloat16 <-> float32 on the raw 16-bit patterns, for the hand-written kernels that read and
// write bf16 rows themselves (always inlined, so compiled for each multiversioned caller).
#pragma once

#include <cstdint>
#include <cstring>

#include "kernels/kernel_multiversion.h"

namespace loflat {

LOFLAT_INLINE float Bf16BitsToFloat(uint16_t b) {
  const uint32_t bits = static_cast<uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

// Round to nearest even, as c10::BFloat16 does; NaN stays (a quiet) NaN.
LOFLAT_INLINE uint16_t FloatToBf16Bits(float f) {
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  const uint32_t rounded = (bits + 0x7FFFu + ((bits >> 16) & 1u)) >> 16;
  return static_cast<uint16_t>((bits & 0x7FFFFFFFu) > 0x7F800000u ? 0x7FC0u : rounded);
}

// A row of float32 or bf16 (uint16_t) values from / to float32.
template <typename T>
LOFLAT_INLINE float LoadAsFloat(const T* p, int64_t i) {
  if constexpr (sizeof(T) == 2) {
    return Bf16BitsToFloat(p[i]);
  } else {
    return p[i];
  }
}

template <typename T>
LOFLAT_INLINE void StoreFromFloat(T* p, int64_t i, float v) {
  if constexpr (sizeof(T) == 2) {
    p[i] = FloatToBf16Bits(v);
  } else {
    p[i] = v;
  }
}

}  // namespace loflat
