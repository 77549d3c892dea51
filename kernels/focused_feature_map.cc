#include "kernels/focused_feature_map.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "kernels/bf16_bits.h"
#include "kernels/kernel_multiversion.h"

namespace loflat {
namespace {

// r^p for the powers the presets use, spelt out; std::pow otherwise.
LOFLAT_INLINE float Power(float r, float p) {
  if (p == 3.0f) return r * r * r;
  if (p == 2.0f) return r * r;
  return std::pow(r, p);
}

// phi_p of one token. Mostly two sweeps: y with its squared norm, maximum and
// the squared norm of y^p, then y^p rescaled (phi = ||y|| / ||y^p|| y^p). Where ||y^p||^2 over-
// or underflows float32 (y beyond ~1e6 or all y below ~1e-7 for p = 3) the trainable model's
// form takes over, (y / max y)^p, which cannot. The sums and the maximum run over kLanes
// independent partial results, which the compiler vectorises (a single float accumulator is a
// serial chain of adds without -ffast-math).
template <typename T>
LOFLAT_INLINE void FocusedFeatureMapBody(const T* __restrict x, const float* __restrict inv_scale,
                                         int64_t c, float kernel_eps, float p,
                                         float* __restrict out) {
  constexpr int64_t kLanes = 16;
  float norm2[kLanes] = {}, peak[kLanes] = {}, pnorm2[kLanes] = {};
  const int64_t whole = c - c % kLanes;
  for (int64_t j = 0; j < whole; j += kLanes) {
    for (int64_t u = 0; u < kLanes; ++u) {
      const float y = (std::max(LoadAsFloat(x, j + u), 0.0f) + kernel_eps) * inv_scale[j + u];
      const float r = Power(y, p);
      out[j + u] = y;
      norm2[u] += y * y;
      pnorm2[u] += r * r;
      peak[u] = peak[u] > y ? peak[u] : y;
    }
  }
  for (int64_t j = whole; j < c; ++j) {
    const float y = (std::max(LoadAsFloat(x, j), 0.0f) + kernel_eps) * inv_scale[j];
    const float r = Power(y, p);
    out[j] = y;
    norm2[0] += y * y;
    pnorm2[0] += r * r;
    peak[0] = std::max(peak[0], y);
  }
  float max_y = 0.0f, sum_y2 = 0.0f, sum_p2 = 0.0f;
  for (int64_t u = 0; u < kLanes; ++u) {
    max_y = std::max(max_y, peak[u]);
    sum_y2 += norm2[u];
    sum_p2 += pnorm2[u];
  }
  if (sum_p2 >= std::numeric_limits<float>::min() && sum_p2 <= std::numeric_limits<float>::max()) {
    const float f = std::sqrt(sum_y2) / std::sqrt(sum_p2);
    for (int64_t j = 0; j < c; ++j) out[j] = Power(out[j], p) * f;
    return;
  }
  const float inv_peak = 1.0f / max_y;
  float scaled_p2 = 0.0f;
  for (int64_t j = 0; j < c; ++j) {
    const float r = Power(out[j] * inv_peak, p);
    out[j] = r;
    scaled_p2 += r * r;
  }
  const float f = std::sqrt(sum_y2) / std::sqrt(scaled_p2);
  for (int64_t j = 0; j < c; ++j) out[j] *= f;
}

}  // namespace

// Portable loops only: GCC's vectorisation of this map ran faster than hand-written AVX-512.
LOFLAT_MULTIVERSION void ApplyFocusedFeatureMap(const float* x, const float* inv_scale, int64_t c,
                                                float kernel_eps, float p, float* out) {
  FocusedFeatureMapBody(x, inv_scale, c, kernel_eps, p, out);
}
LOFLAT_MULTIVERSION void ApplyFocusedFeatureMap(const uint16_t* x, const float* inv_scale,
                                                int64_t c, float kernel_eps, float p, float* out) {
  FocusedFeatureMapBody(x, inv_scale, c, kernel_eps, p, out);
}

}  // namespace loflat
