// The sum of n floats for the hand-written kernels, over 16 independent partial results, which
// GCC vectorises (one float accumulator is a serial chain of adds without -ffast-math). Always
// inlined, so compiled for each multiversioned caller.
#pragma once

#include <cstdint>

#include "kernels/kernel_multiversion.h"

namespace loflat {

LOFLAT_INLINE float LaneSum(const float* __restrict x, int64_t n) {
  constexpr int64_t kLanes = 16;
  float lanes[kLanes] = {};
  const int64_t whole = n - n % kLanes;
  for (int64_t j = 0; j < whole; j += kLanes) {
    for (int64_t u = 0; u < kLanes; ++u) lanes[u] += x[j + u];
  }
  for (int64_t j = whole; j < n; ++j) lanes[0] += x[j];
  float sum = 0.0f;
  for (int64_t u = 0; u < kLanes; ++u) sum += lanes[u];
  return sum;
}

}  // namespace loflat
