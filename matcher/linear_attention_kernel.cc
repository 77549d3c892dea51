#include "matcher/linear_attention_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "matcher/bf16_bits.h"
#include "matcher/bf16_conversion.h"
#include "matcher/cpu_features.h"
#include "matcher/dual_softmax_kernel.h"
#include "matcher/focused_feature_map.h"
#include "matcher/kernel_multiversion.h"
#include "matcher/linear_attention_kernel_avx512.h"

namespace loflat {
namespace {

[[noreturn]] void Fail(const std::string& what) {
  throw std::invalid_argument(what);
}

// Float32 with a contiguous channel dimension; a copy only when that does not already hold.
torch::Tensor Float32Rows(const torch::Tensor& x) {
  torch::Tensor y = ToFloat32(x);
  if (y.stride(2) != 1) y = y.contiguous();
  return y;
}

void CheckShapes(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                 int64_t heads, const LinearAttentionScales& scales) {
  const std::string name = "FusedLinearAttention: ";
  if (q.dim() != 3 || k.dim() != 3 || v.dim() != 3) Fail(name + "q, k and v must be [B, N, C]");
  if (k.sizes() != v.sizes()) Fail(name + "k and v differ in shape");
  if (q.size(0) != k.size(0) || q.size(2) != k.size(2))
    Fail(name + "q and k differ in batch or channels");
  if (heads <= 0 || q.size(2) % heads != 0) Fail(name + "channels not divisible by the heads");
  const int64_t b = q.size(0);
  if (scales.kv_scale.numel() != b || scales.k_scale.numel() != b)
    Fail(name + "kv_scale and k_scale need one value per batch element");
}

// The per-head loops are templates on the head size: kDh > 0 fixes it at compile time, 0 reads
// it from the argument. 32-wide heads (the loflat coarse transformer) are specialised: measured
// 1.25x faster forward and 1.7x backward there; 16-wide ones ran 1.5x slower backward fully
// unrolled and keep the general loops. Always inlined into the multiversioned instantiations
// below (kernel_multiversion.h), so that they are compiled for each instruction set.

// Tokens that the specialised forward loops take together: each row of KV is then loaded and
// stored once per block instead of once per token (one load and one store per FMA made the
// per-token loops bound by the store port).
constexpr int64_t kTokenBlock = 4;

// Tokens that FusedFocusedLinearAttention maps into its L1 buffer at a time (32 KB for C = 256),
// so that every head's K V is loaded and stored once per block: against 4-token blocks, the
// loflat attention of a 640x480 pair took 3.6-3.8 vs 3.8-4.2 ms (portable loops) and 3.0-3.2 vs
// 3.4-3.7 ms (AVX-512), 2 threads.
constexpr int64_t kMapBlock = 32;

// kv[i][j] += sum_t k_t[i] v_t[j], ksum[i] += sum_t k_t[i] over s tokens.
template <int64_t kDh>
LOFLAT_INLINE void PortableAccumulateKvBody(const float* k, int64_t k_stride, const float* v,
                                            int64_t v_stride, int64_t s, int64_t dh_arg,
                                            float* __restrict kv, float* __restrict ksum) {
  const int64_t dh = kDh > 0 ? kDh : dh_arg;
  int64_t t = 0;
  if constexpr (kDh > 0) {
    for (; t + kTokenBlock <= s; t += kTokenBlock) {
      const float* __restrict k0 = k + t * k_stride;
      const float* __restrict v0 = v + t * v_stride;
      const float* __restrict v1 = v0 + v_stride;
      const float* __restrict v2 = v1 + v_stride;
      const float* __restrict v3 = v2 + v_stride;
      for (int64_t i = 0; i < kDh; ++i) {
        const float a0 = k0[i], a1 = k0[k_stride + i], a2 = k0[2 * k_stride + i],
                    a3 = k0[3 * k_stride + i];
        ksum[i] += (a0 + a1) + (a2 + a3);
        float* __restrict row = kv + i * kDh;
        for (int64_t j = 0; j < kDh; ++j) {
          row[j] += (a0 * v0[j] + a1 * v1[j]) + (a2 * v2[j] + a3 * v3[j]);
        }
      }
    }
  }
  for (; t < s; ++t) {
    const float* kt = k + t * k_stride;
    const float* vt = v + t * v_stride;
    for (int64_t i = 0; i < dh; ++i) {
      const float ki = kt[i];
      ksum[i] += ki;
      float* row = kv + i * dh;
      for (int64_t j = 0; j < dh; ++j) row[j] += ki * vt[j];
    }
  }
}

// num = q_t KV (dh floats); returns q_t . ksum. Inlined into the multiversioned callers, so it
// is compiled for their instruction sets.
LOFLAT_INLINE float QueryKv(const float* qt, const float* kv, const float* ksum, int64_t dh,
                            float* num) {
  for (int64_t j = 0; j < dh; ++j) num[j] = 0.0f;
  float den = 0.0f;
  for (int64_t i = 0; i < dh; ++i) {
    const float qi = qt[i];
    den += qi * ksum[i];
    const float* row = kv + i * dh;
    for (int64_t j = 0; j < dh; ++j) num[j] += qi * row[j];
  }
  return den;
}

// out_t = out_scale * (q_t kv) / (q_t . ksum + eps) over l tokens; num holds dh floats.
template <int64_t kDh>
LOFLAT_INLINE void PortableApplyKvBody(const float* q, int64_t q_stride, int64_t l, int64_t dh_arg,
                                       const float* kv, const float* ksum, float out_scale,
                                       float eps, float* out, int64_t out_stride, float* num) {
  const int64_t dh = kDh > 0 ? kDh : dh_arg;
  int64_t t = 0;
  if constexpr (kDh > 0) {
    // kTokenBlock rows of num in registers; the denominators as lane-wise partial sums.
    constexpr int64_t kLanes = 16;
    for (; t + kTokenBlock <= l; t += kTokenBlock) {
      const float* __restrict q0 = q + t * q_stride;
      float acc[kTokenBlock][kDh] = {};
      float den[kTokenBlock][kLanes] = {};
      for (int64_t i = 0; i < kDh; ++i) {
        const float* __restrict row = kv + i * kDh;
        for (int64_t b = 0; b < kTokenBlock; ++b) {
          const float qi = q0[b * q_stride + i];
          den[b][i % kLanes] += qi * ksum[i];
          for (int64_t j = 0; j < kDh; ++j) acc[b][j] += qi * row[j];
        }
      }
      for (int64_t b = 0; b < kTokenBlock; ++b) {
        float d = 0.0f;
        for (int64_t u = 0; u < kLanes; ++u) d += den[b][u];
        const float f = out_scale / (d + eps);
        float* __restrict ot = out + (t + b) * out_stride;
        for (int64_t j = 0; j < kDh; ++j) ot[j] = acc[b][j] * f;
      }
    }
  }
  for (; t < l; ++t) {
    const float* qt = q + t * q_stride;
    const float den = QueryKv(qt, kv, ksum, dh, num);
    const float f = out_scale / (den + eps);
    float* ot = out + t * out_stride;
    for (int64_t j = 0; j < dh; ++j) ot[j] = num[j] * f;
  }
}

// r^p for the powers the presets use, spelt out; std::pow otherwise.
LOFLAT_INLINE float Power(float r, float p) {
  if (p == 3.0f) return r * r * r;
  if (p == 2.0f) return r * r;
  return std::pow(r, p);
}

// phi_p of one token (see the header). Mostly two sweeps: y with its squared norm, maximum and
// the squared norm of y^p, then y^p rescaled (phi = ||y|| / ||y^p|| y^p). Where ||y^p||^2 over-
// or underflows float32 (y beyond ~1e6 or all y below ~1e-7 for p = 3) the trainable model's
// form takes over, (y / max y)^p, which cannot. The sums and the maximum run over kLanes
// independent partial results, which the compiler vectorises (a single float accumulator is a
// serial chain of adds without -ffast-math).
template <typename T>
LOFLAT_INLINE void FocusedTokenBody(const T* __restrict x, const float* __restrict inv_scale,
                                    int64_t c, float kernel_eps, float p, float* __restrict out) {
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

// focused_feature_map.h: float32 or bf16 rows (a bf16 product's q and k slices) without a copy.
// (An AVX-512 version of this map ran slower than GCC's vectorisation of it here: 5.0 vs 3.7 ms
// for the loflat attention's q and k at 640x480.)
LOFLAT_MULTIVERSION void FocusedToken(const float* x, const float* inv_scale, int64_t c,
                                      float kernel_eps, float p, float* out) {
  FocusedTokenBody(x, inv_scale, c, kernel_eps, p, out);
}
LOFLAT_MULTIVERSION void FocusedToken(const uint16_t* x, const float* inv_scale, int64_t c,
                                      float kernel_eps, float p, float* out) {
  FocusedTokenBody(x, inv_scale, c, kernel_eps, p, out);
}

namespace {

bool Avx512Kernels() {
#if defined(__GNUC__) && defined(__x86_64__)
  return ActiveKernelIsa() == KernelIsa::kAvx512;
#else
  return false;
#endif
}

// elu(x) + 1 of one token: e^x where x <= 0 (exactly elu + 1 there), x + 1 elsewhere.
template <typename T>
LOFLAT_INLINE void EluTokenBody(const T* __restrict x, int64_t c, float* __restrict out) {
  for (int64_t j = 0; j < c; ++j) out[j] = std::min(LoadAsFloat(x, j), 0.0f);
  ExpInPlace(out, c);
  for (int64_t j = 0; j < c; ++j) {
    const float v = LoadAsFloat(x, j);
    out[j] = v > 0.0f ? v + 1.0f : out[j];
  }
}
LOFLAT_MULTIVERSION void PortableEluToken(const float* x, int64_t c, float* out) {
  EluTokenBody(x, c, out);
}
LOFLAT_MULTIVERSION void PortableEluToken(const uint16_t* x, int64_t c, float* out) {
  EluTokenBody(x, c, out);
}

template <typename T>
void EluToken(const T* x, int64_t c, float* out) {
#if defined(__GNUC__) && defined(__x86_64__)
  if (Avx512Kernels()) return avx512::EluToken(x, c, out);
#endif
  PortableEluToken(x, c, out);
}

// rows x width values at a row stride to / from a dense float32 block (the windowed attention's
// L1 buffers).
template <typename T>
LOFLAT_INLINE void GatherRowsBody(const T* __restrict src, int64_t stride, int64_t rows,
                                  int64_t width, float* __restrict dst) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t j = 0; j < width; ++j) dst[r * width + j] = LoadAsFloat(src + r * stride, j);
  }
}
template <typename T>
LOFLAT_INLINE void ScatterRowsBody(const float* __restrict src, int64_t rows, int64_t width,
                                   T* __restrict dst, int64_t stride) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t j = 0; j < width; ++j) StoreFromFloat(dst + r * stride, j, src[r * width + j]);
  }
}
LOFLAT_MULTIVERSION void GatherRows(const float* src, int64_t stride, int64_t rows, int64_t width,
                                    float* dst) {
  GatherRowsBody(src, stride, rows, width, dst);
}
LOFLAT_MULTIVERSION void GatherRows(const uint16_t* src, int64_t stride, int64_t rows,
                                    int64_t width, float* dst) {
  GatherRowsBody(src, stride, rows, width, dst);
}
LOFLAT_MULTIVERSION void ScatterRows(const float* src, int64_t rows, int64_t width, float* dst,
                                     int64_t stride) {
  ScatterRowsBody(src, rows, width, dst, stride);
}
LOFLAT_MULTIVERSION void ScatterRows(const float* src, int64_t rows, int64_t width, uint16_t* dst,
                                     int64_t stride) {
  ScatterRowsBody(src, rows, width, dst, stride);
}

// x <- elu(x) + 1 over a dense block; scratch holds n floats.
LOFLAT_MULTIVERSION void PortableEluPlusOneInPlace(float* __restrict x, int64_t n,
                                                   float* __restrict scratch) {
  for (int64_t i = 0; i < n; ++i) scratch[i] = std::min(x[i], 0.0f);
  ExpInPlace(scratch, n);
  for (int64_t i = 0; i < n; ++i) x[i] = x[i] > 0.0f ? x[i] + 1.0f : scratch[i];
}

void EluPlusOneInPlace(float* x, int64_t n, float* scratch) {
#if defined(__GNUC__) && defined(__x86_64__)
  // In place: the AVX-512 map reads each vector before writing it.
  if (Avx512Kernels()) return avx512::EluToken(x, n, x);
#endif
  PortableEluPlusOneInPlace(x, n, scratch);
}

// The backward of one (batch element, head): with n_t = q_t KV, d_t = q_t . ksum + eps and
// out_t = os n_t / d_t, for g_t = dL/dout_t:
//   dn_t = os g_t / d_t,  dd_t = -(g_t . out_t) / d_t,  dq_t = KV dn_t + ksum dd_t,
//   dKV = sum_t q_t dn_t^T,  dksum = sum_t q_t dd_t,
//   dk_s = a dKV v_s + c dksum,  dv_s = a dKV^T k_s.
// kv and ksum hold the scaled forward values. Every inner loop is an axpy over a contiguous row
// (products with KV and dKV go through their transposes): GCC does not vectorise float sums
// without -ffast-math, and the dot-product form ran at about 5 GFLOP/s.
struct BackwardScratch {
  float *kvt, *dkv, *dkvt, *dksum, *dn, *num;  // dh^2, dh^2, dh^2, dh, dh, dh floats
};

template <int64_t kDh>
LOFLAT_INLINE void BackwardHeadBody(
    const float* __restrict q, int64_t q_stride, const float* __restrict k, int64_t k_stride,
    const float* __restrict v, int64_t v_stride, const float* __restrict g, int64_t g_stride,
    int64_t l, int64_t s, int64_t dh_arg, const float* __restrict kv, const float* __restrict ksum,
    float a, float c, float out_scale, float eps, float* __restrict dq, float* __restrict dk,
    float* __restrict dv, int64_t d_stride, const BackwardScratch& w) {
  const int64_t dh = kDh > 0 ? kDh : dh_arg;
  float* __restrict kvt = w.kvt;
  float* __restrict dkv = w.dkv;
  float* __restrict dkvt = w.dkvt;
  float* __restrict dksum = w.dksum;
  float* __restrict dn = w.dn;
  float* __restrict num = w.num;
  for (int64_t i = 0; i < dh; ++i) {
    for (int64_t j = 0; j < dh; ++j) kvt[j * dh + i] = kv[i * dh + j];
  }
  for (int64_t i = 0; i < dh * dh; ++i) dkv[i] = 0.0f;
  for (int64_t i = 0; i < dh; ++i) dksum[i] = 0.0f;
  for (int64_t t = 0; t < l; ++t) {
    const float* __restrict qt = q + t * q_stride;
    const float* __restrict gt = g + t * g_stride;
    float den = QueryKv(qt, kv, ksum, dh, num);
    den += eps;
    const float f = out_scale / den;
    float g_dot_out = 0.0f;
    for (int64_t j = 0; j < dh; ++j) {
      dn[j] = gt[j] * f;
      g_dot_out += gt[j] * num[j];
    }
    const float dd = -g_dot_out * f / den;
    float* __restrict dqt = dq + t * d_stride;
    for (int64_t i = 0; i < dh; ++i) dqt[i] = ksum[i] * dd;
    for (int64_t j = 0; j < dh; ++j) {
      const float dnj = dn[j];
      const float* __restrict col = kvt + j * dh;
      for (int64_t i = 0; i < dh; ++i) dqt[i] += dnj * col[i];
    }
    for (int64_t i = 0; i < dh; ++i) dksum[i] += qt[i] * dd;
    for (int64_t i = 0; i < dh; ++i) {
      const float qi = qt[i];
      float* __restrict drow = dkv + i * dh;
      for (int64_t j = 0; j < dh; ++j) drow[j] += qi * dn[j];
    }
  }
  for (int64_t i = 0; i < dh; ++i) {
    for (int64_t j = 0; j < dh; ++j) dkvt[j * dh + i] = dkv[i * dh + j];
  }
  for (int64_t t = 0; t < s; ++t) {
    const float* __restrict kt = k + t * k_stride;
    const float* __restrict vt = v + t * v_stride;
    float* __restrict dkt = dk + t * d_stride;
    float* __restrict dvt = dv + t * d_stride;
    for (int64_t i = 0; i < dh; ++i) dkt[i] = c * dksum[i];
    for (int64_t j = 0; j < dh; ++j) {
      const float avj = a * vt[j];
      const float* __restrict col = dkvt + j * dh;
      for (int64_t i = 0; i < dh; ++i) dkt[i] += avj * col[i];
    }
    for (int64_t j = 0; j < dh; ++j) dvt[j] = 0.0f;
    for (int64_t i = 0; i < dh; ++i) {
      const float aki = a * kt[i];
      const float* __restrict drow = dkv + i * dh;
      for (int64_t j = 0; j < dh; ++j) dvt[j] += aki * drow[j];
    }
  }
}

// Each loop compiled for the head sizes of the presets (coarse 32, fine 16) and for any, each
// multiversioned; a dispatcher on `dh` picks one. 16-wide heads keep the general backward (fully
// unrolled it ran 1.5x slower); their forward gains from the token blocks. ARGS and CALL are
// parenthesised parameter and argument lists.
#define LOFLAT_UNPAREN(...) __VA_ARGS__
#define LOFLAT_HEAD_SIZE_VARIANT(Name, Suffix, kDh, ARGS, CALL) \
  LOFLAT_MULTIVERSION void Name##Suffix(LOFLAT_UNPAREN ARGS) {  \
    Name##Body<kDh>(LOFLAT_UNPAREN CALL);                       \
  }
#define LOFLAT_HEAD_SIZE_CASE(Name, kDh, CALL) \
  if (dh == kDh) return Name##kDh(LOFLAT_UNPAREN CALL);
// Forward loops: 16- and 32-wide heads specialised.
#define LOFLAT_HEAD_SIZE_VARIANTS(Name, ARGS, CALL)  \
  LOFLAT_HEAD_SIZE_VARIANT(Name, 16, 16, ARGS, CALL) \
  LOFLAT_HEAD_SIZE_VARIANT(Name, 32, 32, ARGS, CALL) \
  LOFLAT_HEAD_SIZE_VARIANT(Name, Any, 0, ARGS, CALL) \
  void Name(LOFLAT_UNPAREN ARGS) {                   \
    LOFLAT_HEAD_SIZE_CASE(Name, 16, CALL)            \
    LOFLAT_HEAD_SIZE_CASE(Name, 32, CALL)            \
    Name##Any(LOFLAT_UNPAREN CALL);                  \
  }
// Backward loops: 32-wide heads only.
#define LOFLAT_HEAD_SIZE_VARIANTS_32(Name, ARGS, CALL) \
  LOFLAT_HEAD_SIZE_VARIANT(Name, 32, 32, ARGS, CALL)   \
  LOFLAT_HEAD_SIZE_VARIANT(Name, Any, 0, ARGS, CALL)   \
  void Name(LOFLAT_UNPAREN ARGS) {                     \
    LOFLAT_HEAD_SIZE_CASE(Name, 32, CALL)              \
    Name##Any(LOFLAT_UNPAREN CALL);                    \
  }

LOFLAT_HEAD_SIZE_VARIANTS(PortableAccumulateKv,
                          (const float* k, int64_t k_stride, const float* v, int64_t v_stride,
                           int64_t s, int64_t dh, float* kv, float* ksum),
                          (k, k_stride, v, v_stride, s, dh, kv, ksum))

LOFLAT_HEAD_SIZE_VARIANTS(PortableApplyKv,
                          (const float* q, int64_t q_stride, int64_t l, int64_t dh, const float* kv,
                           const float* ksum, float out_scale, float eps, float* out,
                           int64_t out_stride, float* num),
                          (q, q_stride, l, dh, kv, ksum, out_scale, eps, out, out_stride, num))

// The AVX-512 loops where the CPU has them: for 16-wide heads (the fine stage; loflat-s) both,
// for 32-wide ones the queries only (GCC's 32-wide K V accumulation ran as fast).
void AccumulateKv(const float* k, int64_t k_stride, const float* v, int64_t v_stride, int64_t s,
                  int64_t dh, float* kv, float* ksum) {
#if defined(__GNUC__) && defined(__x86_64__)
  if (dh == 16 && Avx512Kernels()) {
    return avx512::AccumulateKv16(k, k_stride, v, v_stride, s, kv, ksum);
  }
#endif
  PortableAccumulateKv(k, k_stride, v, v_stride, s, dh, kv, ksum);
}

void ApplyKv(const float* q, int64_t q_stride, int64_t l, int64_t dh, const float* kv,
             const float* ksum, float out_scale, float eps, float* out, int64_t out_stride,
             float* num) {
#if defined(__GNUC__) && defined(__x86_64__)
  if ((dh == 16 || dh == 32) && Avx512Kernels()) {
    return avx512::ApplyKv(q, q_stride, l, dh, kv, ksum, out_scale, eps, out, out_stride);
  }
#endif
  PortableApplyKv(q, q_stride, l, dh, kv, ksum, out_scale, eps, out, out_stride, num);
}

#define LOFLAT_BACKWARD_ARGS                                                                   \
  (const float* __restrict q, int64_t q_stride, const float* __restrict k, int64_t k_stride,   \
   const float* __restrict v, int64_t v_stride, const float* __restrict g, int64_t g_stride,   \
   int64_t l, int64_t s, int64_t dh, const float* __restrict kv, const float* __restrict ksum, \
   float a, float c, float out_scale, float eps, float* __restrict dq, float* __restrict dk,   \
   float* __restrict dv, int64_t d_stride, const BackwardScratch& w)
#define LOFLAT_BACKWARD_CALL                                                                     \
  (q, q_stride, k, k_stride, v, v_stride, g, g_stride, l, s, dh, kv, ksum, a, c, out_scale, eps, \
   dq, dk, dv, d_stride, w)
LOFLAT_HEAD_SIZE_VARIANTS_32(BackwardHead, LOFLAT_BACKWARD_ARGS, LOFLAT_BACKWARD_CALL)

// elu(x) + 1 attention of gathered rows (k, v: s rows, q: l rows, each `width` = heads * dh
// wide, dense) into ob (l rows of width); `sums` holds the scratch past the rows (see
// EluWindowScratchFloats). k and q are mapped in place.
void AttendGathered(float* kb, const float* vb, float* qb, int64_t s, int64_t l, int64_t width,
                    int64_t heads, float kv_scale, float k_scale, float out_scale, float eps,
                    float* ob, float* sums) {
  const int64_t dh = width / heads;
  float* const kv = sums;
  float* const ksum = kv + dh * dh;
  float* const num = ksum + dh;
  float* const scratch = num + dh;
  EluPlusOneInPlace(kb, s * width, scratch);
  EluPlusOneInPlace(qb, l * width, scratch);
  for (int64_t h = 0; h < heads; ++h) {
    std::fill(kv, kv + dh * dh, 0.0f);
    std::fill(ksum, ksum + dh, 0.0f);
    AccumulateKv(kb + h * dh, width, vb + h * dh, width, s, dh, kv, ksum);
    for (int64_t i = 0; i < dh * dh; ++i) kv[i] *= kv_scale;
    for (int64_t i = 0; i < dh; ++i) ksum[i] *= k_scale;
    ApplyKv(qb + h * dh, width, l, dh, kv, ksum, out_scale, eps, ob + h * dh, width, num);
  }
}

}  // namespace

torch::Tensor FusedLinearAttention(const torch::Tensor& q_in, const torch::Tensor& k_in,
                                   const torch::Tensor& v_in, int64_t heads,
                                   const LinearAttentionScales& scales) {
  // Named in profiles (the loops below are not ATen operators).
  RECORD_FUNCTION("loflat::FusedLinearAttention", std::vector<c10::IValue>({q_in, k_in}));
  CheckShapes(q_in, k_in, v_in, heads, scales);
  const torch::Tensor q = Float32Rows(q_in), k = Float32Rows(k_in), v = Float32Rows(v_in);
  const torch::Tensor kv_scale = scales.kv_scale.to(torch::kFloat32).contiguous().view({-1});
  const torch::Tensor k_scale = scales.k_scale.to(torch::kFloat32).contiguous().view({-1});
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const int64_t dh = c / heads;
  torch::Tensor out =
      torch::empty({batch, l, c}, q.options().memory_format(at::MemoryFormat::Contiguous));

  const float* qp = q.data_ptr<float>();
  const float* kp = k.data_ptr<float>();
  const float* vp = v.data_ptr<float>();
  const int64_t qb_stride = q.stride(0), qt_stride = q.stride(1);
  const int64_t kb_stride = k.stride(0), kt_stride = k.stride(1);
  const int64_t vb_stride = v.stride(0), vt_stride = v.stride(1);
  const float* kvs = kv_scale.data_ptr<float>();
  const float* kss = k_scale.data_ptr<float>();
  float* op = out.data_ptr<float>();
  const auto out_scale = static_cast<float>(scales.out_scale);
  const auto eps = static_cast<float>(scales.eps);

  // One task per (batch element, head): enough tasks for the cores even with two coarse maps,
  // and each task's K V (head_dim^2 floats) stays in L1.
  const int64_t grain = std::max<int64_t>(1, 4096 / std::max<int64_t>(1, (s + l) * dh * dh));
  at::parallel_for(0, batch * heads, grain, [&](int64_t begin, int64_t end) {
    std::vector<float> kv(static_cast<size_t>(dh * dh)), ksum(static_cast<size_t>(dh)),
        num(static_cast<size_t>(dh));
    for (int64_t task = begin; task < end; ++task) {
      const int64_t b = task / heads, h = task % heads;
      std::fill(kv.begin(), kv.end(), 0.0f);
      std::fill(ksum.begin(), ksum.end(), 0.0f);
      AccumulateKv(kp + b * kb_stride + h * dh, kt_stride, vp + b * vb_stride + h * dh, vt_stride,
                   s, dh, kv.data(), ksum.data());
      const float a = kvs[b], ks = kss[b];
      for (float& x : kv) x *= a;
      for (float& x : ksum) x *= ks;
      ApplyKv(qp + b * qb_stride + h * dh, qt_stride, l, dh, kv.data(), ksum.data(), out_scale, eps,
              op + b * l * c + h * dh, c, num.data());
    }
  });
  return ConvertTo(out, q_in.scalar_type());
}

namespace {

bool Bf16OrFloat(const torch::Tensor& t) {
  return t.scalar_type() == torch::kBFloat16 || t.scalar_type() == torch::kFloat32;
}

// Rows of [B, N, C] with a unit channel stride, in float32 or bf16; anything else converted.
torch::Tensor ReadableRows(const torch::Tensor& x) {
  return Bf16OrFloat(x) && x.stride(2) == 1 ? x : Float32Rows(x);
}

// A [B, N, C] tensor's rows for (batch element b, head h) as typed pointers.
struct RowView {
  const void* data;
  bool bf16;
  int64_t batch_stride, row_stride;
};

RowView ViewRows(const torch::Tensor& x) {
  return {x.data_ptr(), x.scalar_type() == torch::kBFloat16, x.stride(0), x.stride(1)};
}

void Gather(const RowView& x, int64_t b, int64_t offset, int64_t rows, int64_t width, float* dst) {
  const int64_t at = b * x.batch_stride + offset;
  if (x.bf16) {
    GatherRows(static_cast<const uint16_t*>(x.data) + at, x.row_stride, rows, width, dst);
  } else {
    GatherRows(static_cast<const float*>(x.data) + at, x.row_stride, rows, width, dst);
  }
}

}  // namespace

torch::Tensor FusedEluLinearAttention(const torch::Tensor& q_in, const torch::Tensor& k_in,
                                      const torch::Tensor& v_in, int64_t heads,
                                      const LinearAttentionScales& scales,
                                      torch::ScalarType out_type) {
  RECORD_FUNCTION("loflat::FusedEluLinearAttention", std::vector<c10::IValue>({q_in, k_in}));
  CheckShapes(q_in, k_in, v_in, heads, scales);
  if (out_type != torch::kFloat32 && out_type != torch::kBFloat16)
    Fail("FusedEluLinearAttention: the output must be float32 or bf16");
  const torch::Tensor q = ReadableRows(q_in), k = ReadableRows(k_in), v = ReadableRows(v_in);
  const torch::Tensor kv_scale = scales.kv_scale.to(torch::kFloat32).contiguous().view({-1});
  const torch::Tensor k_scale = scales.k_scale.to(torch::kFloat32).contiguous().view({-1});
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const int64_t dh = c / heads;
  torch::Tensor out = torch::empty({batch, l, c}, q_in.options().dtype(out_type));
  if (out.numel() == 0) return out;
  const RowView qv = ViewRows(q), kv_rows = ViewRows(k), vv = ViewRows(v);
  const float* kvs = kv_scale.data_ptr<float>();
  const float* kss = k_scale.data_ptr<float>();
  void* op = out.data_ptr();
  const bool out_bf16 = out_type == torch::kBFloat16;
  const auto out_scale = static_cast<float>(scales.out_scale);
  const auto eps = static_cast<float>(scales.eps);

  // A task is a window with all its heads while windows are small (the fine stage: whole rows
  // are read, where per-head tasks read 32-byte pieces of each row and waited on memory), else
  // one (batch element, head): a long sequence's rows would not stay in cache, and a batch of one
  // or two would leave cores idle (the loftr preset's coarse level ran 1.4x slower per window).
  constexpr int64_t kWholeWindowFloats = 16384;
  const bool whole = (s + l) * c <= kWholeWindowFloats && batch >= at::get_num_threads();
  const int64_t task_heads = whole ? heads : 1, groups = heads / task_heads;
  const int64_t width = task_heads * dh;  // channels of a task
  const int64_t grain = std::max<int64_t>(1, 4096 / std::max<int64_t>(1, (s + l) * width * dh));
  at::parallel_for(0, batch * groups, grain, [&](int64_t begin, int64_t end) {
    std::vector<float> buf(EluWindowScratchFloats(l, s, width, task_heads));
    float* const kb = buf.data();
    float* const vb = kb + s * width;
    float* const qb = vb + s * width;
    float* const ob = qb + l * width;
    float* const sums = ob + l * width;
    for (int64_t task = begin; task < end; ++task) {
      const int64_t b = task / groups, first = task % groups * width;
      Gather(kv_rows, b, first, s, width, kb);
      Gather(vv, b, first, s, width, vb);
      Gather(qv, b, first, l, width, qb);
      AttendGathered(kb, vb, qb, s, l, width, task_heads, kvs[b], kss[b], out_scale, eps, ob, sums);
      const int64_t at = b * l * c + first;
      if (out_bf16) {
        ScatterRows(ob, l, width, static_cast<uint16_t*>(op) + at, c);
      } else {
        ScatterRows(ob, l, width, static_cast<float*>(op) + at, c);
      }
    }
  });
  return out;
}

LinearAttentionGrads FusedLinearAttentionBackward(const torch::Tensor& grad_out,
                                                  const torch::Tensor& q_in,
                                                  const torch::Tensor& k_in,
                                                  const torch::Tensor& v_in, int64_t heads,
                                                  const LinearAttentionScales& scales) {
  RECORD_FUNCTION("loflat::FusedLinearAttentionBackward", std::vector<c10::IValue>({q_in, k_in}));
  CheckShapes(q_in, k_in, v_in, heads, scales);
  if (grad_out.sizes() != q_in.sizes())
    Fail("FusedLinearAttentionBackward: grad_out must have q's shape");
  const torch::Tensor q = Float32Rows(q_in), k = Float32Rows(k_in), v = Float32Rows(v_in);
  const torch::Tensor g = Float32Rows(grad_out);
  const torch::Tensor kv_scale = scales.kv_scale.to(torch::kFloat32).contiguous().view({-1});
  const torch::Tensor k_scale = scales.k_scale.to(torch::kFloat32).contiguous().view({-1});
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const int64_t dh = c / heads;
  const auto options = q.options().memory_format(at::MemoryFormat::Contiguous);
  LinearAttentionGrads grads{torch::empty({batch, l, c}, options),
                             torch::empty({batch, s, c}, options),
                             torch::empty({batch, s, c}, options)};
  const float* qp = q.data_ptr<float>();
  const float* kp = k.data_ptr<float>();
  const float* vp = v.data_ptr<float>();
  const float* gp = g.data_ptr<float>();
  const float* kvs = kv_scale.data_ptr<float>();
  const float* kss = k_scale.data_ptr<float>();
  float* dqp = grads.q.data_ptr<float>();
  float* dkp = grads.k.data_ptr<float>();
  float* dvp = grads.v.data_ptr<float>();
  const auto out_scale = static_cast<float>(scales.out_scale);
  const auto eps = static_cast<float>(scales.eps);
  const int64_t grain = std::max<int64_t>(1, 2048 / std::max<int64_t>(1, (s + l) * dh * dh));
  at::parallel_for(0, batch * heads, grain, [&](int64_t begin, int64_t end) {
    const auto n2 = static_cast<size_t>(dh * dh), n1 = static_cast<size_t>(dh);
    std::vector<float> kv(n2), ksum(n1), scratch(3 * n2 + 3 * n1);
    const BackwardScratch w{
        scratch.data(),          scratch.data() + n2,          scratch.data() + 2 * n2,
        scratch.data() + 3 * n2, scratch.data() + 3 * n2 + n1, scratch.data() + 3 * n2 + 2 * n1};
    for (int64_t task = begin; task < end; ++task) {
      const int64_t b = task / heads, h = task % heads;
      const float* kb = kp + b * k.stride(0) + h * dh;
      const float* vb = vp + b * v.stride(0) + h * dh;
      std::fill(kv.begin(), kv.end(), 0.0f);
      std::fill(ksum.begin(), ksum.end(), 0.0f);
      AccumulateKv(kb, k.stride(1), vb, v.stride(1), s, dh, kv.data(), ksum.data());
      const float a = kvs[b], cs = kss[b];
      for (float& x : kv) x *= a;
      for (float& x : ksum) x *= cs;
      BackwardHead(qp + b * q.stride(0) + h * dh, q.stride(1), kb, k.stride(1), vb, v.stride(1),
                   gp + b * g.stride(0) + h * dh, g.stride(1), l, s, dh, kv.data(), ksum.data(), a,
                   cs, out_scale, eps, dqp + b * l * c + h * dh, dkp + b * s * c + h * dh,
                   dvp + b * s * c + h * dh, c, w);
    }
  });
  return grads;
}

namespace {

class LinearAttentionFunction : public torch::autograd::Function<LinearAttentionFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& q,
                               const torch::Tensor& k, const torch::Tensor& v, int64_t heads,
                               const torch::Tensor& kv_scale, const torch::Tensor& k_scale,
                               double out_scale, double eps) {
    ctx->save_for_backward({q, k, v, kv_scale, k_scale});
    ctx->saved_data["heads"] = heads;
    ctx->saved_data["out_scale"] = out_scale;
    ctx->saved_data["eps"] = eps;
    return FusedLinearAttention(q, k, v, heads, {kv_scale, k_scale, out_scale, eps});
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const LinearAttentionScales scales{saved[3], saved[4], ctx->saved_data["out_scale"].toDouble(),
                                       ctx->saved_data["eps"].toDouble()};
    const LinearAttentionGrads g = FusedLinearAttentionBackward(
        grad_outputs[0], saved[0], saved[1], saved[2], ctx->saved_data["heads"].toInt(), scales);
    return {g.q.to(saved[0].scalar_type()),
            g.k.to(saved[1].scalar_type()),
            g.v.to(saved[2].scalar_type()),
            torch::Tensor(),
            torch::Tensor(),
            torch::Tensor(),
            torch::Tensor(),
            torch::Tensor()};
  }
};

}  // namespace

torch::Tensor LinearAttentionWithGrad(const torch::Tensor& q, const torch::Tensor& k,
                                      const torch::Tensor& v, int64_t heads,
                                      const LinearAttentionScales& scales) {
  CheckShapes(q, k, v, heads, scales);
  return LinearAttentionFunction::apply(q, k, v, heads, scales.kv_scale.detach(),
                                        scales.k_scale.detach(), scales.out_scale, scales.eps);
}

namespace {

// The token loop shared by the feature maps: x [B, N, C] float32 or bf16 with a unit channel
// stride (any other layout or dtype is converted first), mask [B, N] or undefined; map(x_row,
// out_row) writes one valid token's C float32 values, invalid tokens come out zero.
template <typename MapToken>
torch::Tensor MapTokens(const torch::Tensor& x_in, const torch::Tensor& mask_in,
                        const std::string& name, const MapToken& map) {
  if (x_in.dim() != 3) Fail(name + "x must be [B, N, C]");
  const int64_t batch = x_in.size(0), n = x_in.size(1), c = x_in.size(2);
  if (mask_in.defined() && (mask_in.dim() != 2 || mask_in.size(0) != batch || mask_in.size(1) != n))
    Fail(name + "mask must be [B, N]");
  const bool bf16 = x_in.scalar_type() == torch::kBFloat16 && x_in.stride(2) == 1;
  const torch::Tensor x = bf16 ? x_in : Float32Rows(x_in);
  const torch::Tensor mask =
      mask_in.defined() ? mask_in.to(torch::kBool).contiguous() : torch::Tensor();
  torch::Tensor out = torch::empty(
      {batch, n, c},
      x_in.options().dtype(torch::kFloat32).memory_format(at::MemoryFormat::Contiguous));
  const int64_t xb_stride = x.stride(0), xt_stride = x.stride(1);
  const bool* mp = mask.defined() ? mask.data_ptr<bool>() : nullptr;
  float* op = out.data_ptr<float>();
  const int64_t grain = std::max<int64_t>(1, 16384 / std::max<int64_t>(1, c));
  auto run = [&](const auto* xp) {
    at::parallel_for(0, batch * n, grain, [&](int64_t begin, int64_t end) {
      for (int64_t token = begin; token < end; ++token) {
        float* ot = op + token * c;
        if (mp != nullptr && !mp[token]) {
          std::fill(ot, ot + c, 0.0f);
          continue;
        }
        const int64_t b = token / n, t = token % n;
        map(xp + b * xb_stride + t * xt_stride, ot);
      }
    });
  };
  if (bf16) {
    run(static_cast<const uint16_t*>(x.data_ptr()));
  } else {
    run(x.data_ptr<float>());
  }
  return out;
}

}  // namespace

torch::Tensor FusedEluFeatureMap(const torch::Tensor& x_in, const torch::Tensor& mask_in) {
  RECORD_FUNCTION("loflat::FusedEluFeatureMap", std::vector<c10::IValue>({x_in}));
  const int64_t c = x_in.dim() == 3 ? x_in.size(2) : 0;
  return MapTokens(x_in, mask_in,
                   "FusedEluFeatureMap: ", [&](const auto* x, float* out) { EluToken(x, c, out); });
}

namespace {

// A [B, N] bool mask as contiguous bytes (null when undefined), checked against x [B, N, C].
torch::Tensor TokenMask(const torch::Tensor& mask, const torch::Tensor& x,
                        const std::string& what) {
  if (!mask.defined()) return {};
  if (mask.dim() != 2 || mask.size(0) != x.size(0) || mask.size(1) != x.size(1))
    Fail("FusedFocusedLinearAttention: " + what + " must be [B, N] for its [B, N, C] input");
  return mask.to(torch::kBool).contiguous();
}

// phi_p of `count` consecutive tokens of one batch element into dense rows of c floats; tokens
// the mask marks invalid come out zero.
template <typename T>
void MapBlock(const T* x, int64_t row_stride, const bool* valid, int64_t count, int64_t c,
              const float* inv_scale, float kernel_eps, float p, float* out) {
  for (int64_t r = 0; r < count; ++r) {
    float* row = out + r * c;
    if (valid != nullptr && !valid[r]) {
      std::fill(row, row + c, 0.0f);
    } else {
      FocusedToken(x + r * row_stride, inv_scale, c, kernel_eps, p, row);
    }
  }
}

}  // namespace

torch::Tensor FusedFocusedLinearAttention(const torch::Tensor& q_in, const torch::Tensor& k_in,
                                          const torch::Tensor& v_in, int64_t heads,
                                          const FocusedFeatureMap& map,
                                          const torch::Tensor& q_mask_in,
                                          const torch::Tensor& kv_mask_in,
                                          const LinearAttentionScales& scales) {
  RECORD_FUNCTION("loflat::FusedFocusedLinearAttention", std::vector<c10::IValue>({q_in, k_in}));
  CheckShapes(q_in, k_in, v_in, heads, scales);
  const std::string name = "FusedFocusedLinearAttention: ";
  if (map.scale.numel() != q_in.size(2)) Fail(name + "scale needs one value per channel");
  if (map.p < 1.0) Fail(name + "p must be >= 1");
  const torch::Tensor q = ReadableRows(q_in), k = ReadableRows(k_in), v = Float32Rows(v_in);
  const torch::Tensor q_mask = TokenMask(q_mask_in, q, "q_mask");
  const torch::Tensor kv_mask = TokenMask(kv_mask_in, k, "kv_mask");
  const torch::Tensor inv_scale = (1.0 / map.scale.to(torch::kFloat32)).contiguous().view({-1});
  const torch::Tensor kv_scale = scales.kv_scale.to(torch::kFloat32).contiguous().view({-1});
  const torch::Tensor k_scale = scales.k_scale.to(torch::kFloat32).contiguous().view({-1});
  const int64_t batch = q.size(0), l = q.size(1), s = k.size(1), c = q.size(2);
  const int64_t dh = c / heads;
  // Every row is written below (an invalid query's zero features give a zero row).
  torch::Tensor out = torch::empty(
      {batch, l, c},
      q_in.options().dtype(torch::kFloat32).memory_format(at::MemoryFormat::Contiguous));
  if (out.numel() == 0) return out;
  const RowView qv = ViewRows(q), kv_rows = ViewRows(k);
  const float* vp = v.data_ptr<float>();
  const int64_t vb_stride = v.stride(0), vt_stride = v.stride(1);
  const bool* qm = q_mask.defined() ? q_mask.data_ptr<bool>() : nullptr;
  const bool* km = kv_mask.defined() ? kv_mask.data_ptr<bool>() : nullptr;
  const float* is = inv_scale.data_ptr<float>();
  const auto keps = static_cast<float>(map.kernel_eps);
  const auto pf = static_cast<float>(map.p);
  // Runs MapBlock on rows [t, t + count) of batch element b of x, whichever its dtype.
  const auto map_rows = [&](const RowView& x, const bool* mask, int64_t n, int64_t b, int64_t t,
                            int64_t count, float* dst) {
    const bool* valid = mask != nullptr ? mask + b * n + t : nullptr;
    const int64_t at = b * x.batch_stride + t * x.row_stride;
    if (x.bf16) {
      MapBlock(static_cast<const uint16_t*>(x.data) + at, x.row_stride, valid, count, c, is, keps,
               pf, dst);
    } else {
      MapBlock(static_cast<const float*>(x.data) + at, x.row_stride, valid, count, c, is, keps, pf,
               dst);
    }
  };

  // K V and the key sums of every (batch element, head): per-chunk partial sums over the keys
  // (one chunk per thread), then added up. A chunk's sums for all heads (C * (dh + 1) floats per
  // batch element) stay in L1/L2 while the keys stream through once.
  const int64_t per_head = dh * dh + dh, per_batch = heads * per_head;
  const int64_t chunks =
      std::max<int64_t>(1, std::min<int64_t>(at::get_num_threads(), batch * s / (4 * kMapBlock)));
  std::vector<float> partial(static_cast<size_t>(chunks * batch * per_batch), 0.0f);
  at::parallel_for(0, chunks, 1, [&](int64_t chunk_begin, int64_t chunk_end) {
    std::vector<float> phi(static_cast<size_t>(kMapBlock * c));
    for (int64_t chunk = chunk_begin; chunk < chunk_end; ++chunk) {
      float* sums = partial.data() + chunk * batch * per_batch;
      const int64_t first = chunk * batch * s / chunks, last = (chunk + 1) * batch * s / chunks;
      for (int64_t token = first; token < last;) {
        const int64_t b = token / s, t = token % s;
        const int64_t count = std::min({kMapBlock, last - token, s - t});
        map_rows(kv_rows, km, s, b, t, count, phi.data());
        const float* vt = vp + b * vb_stride + t * vt_stride;
        for (int64_t h = 0; h < heads; ++h) {
          float* kv = sums + b * per_batch + h * per_head;
          AccumulateKv(phi.data() + h * dh, c, vt + h * dh, vt_stride, count, dh, kv, kv + dh * dh);
        }
        token += count;
      }
    }
  });
  std::vector<float> totals(static_cast<size_t>(batch * per_batch), 0.0f);
  for (int64_t chunk = 0; chunk < chunks; ++chunk) {
    const float* sums = partial.data() + chunk * batch * per_batch;
    for (size_t i = 0; i < totals.size(); ++i) totals[i] += sums[i];
  }
  const float* kvs = kv_scale.data_ptr<float>();
  const float* kss = k_scale.data_ptr<float>();
  for (int64_t b = 0; b < batch; ++b) {
    for (int64_t h = 0; h < heads; ++h) {
      float* kv = totals.data() + b * per_batch + h * per_head;
      for (int64_t i = 0; i < dh * dh; ++i) kv[i] *= kvs[b];
      for (int64_t i = dh * dh; i < per_head; ++i) kv[i] *= kss[b];
    }
  }

  // The queries, a block of tokens at a time through the map and every head's K V.
  float* op = out.data_ptr<float>();
  const auto out_scale = static_cast<float>(scales.out_scale);
  const auto eps = static_cast<float>(scales.eps);
  const int64_t grain = std::max<int64_t>(kMapBlock, 16384 / std::max<int64_t>(1, c));
  at::parallel_for(0, batch * l, grain, [&](int64_t begin, int64_t end) {
    std::vector<float> phi(static_cast<size_t>(kMapBlock * c)), num(static_cast<size_t>(dh));
    for (int64_t token = begin; token < end;) {
      const int64_t b = token / l, t = token % l;
      const int64_t count = std::min({kMapBlock, end - token, l - t});
      map_rows(qv, qm, l, b, t, count, phi.data());
      for (int64_t h = 0; h < heads; ++h) {
        const float* kv = totals.data() + b * per_batch + h * per_head;
        ApplyKv(phi.data() + h * dh, c, count, dh, kv, kv + dh * dh, out_scale, eps,
                op + token * c + h * dh, c, num.data());
      }
      token += count;
    }
  });
  return out;
}

size_t EluWindowScratchFloats(int64_t l, int64_t s, int64_t c, int64_t heads) {
  const int64_t dh = c / heads;
  // k, v, q and out rows, then K V, the key sum, the numerators and the exponential's scratch.
  return static_cast<size_t>(2 * s * c + 2 * l * c + dh * dh + 2 * dh + std::max(s, l) * c);
}

void EluWindowAttention(const EluWindowRows& rows, int64_t heads, float* scratch) {
  const int64_t c = rows.c, s = rows.s, l = rows.l;
  float* const kb = scratch;
  float* const vb = kb + s * c;
  float* const qb = vb + s * c;
  float* const ob = qb + l * c;
  GatherRows(rows.k, rows.k_stride, s, c, kb);
  GatherRows(rows.v, rows.v_stride, s, c, vb);
  GatherRows(rows.q, rows.q_stride, l, c, qb);
  const auto length = static_cast<float>(s);
  AttendGathered(kb, vb, qb, s, l, c, heads, 1.0f / length, 1.0f, length,
                 static_cast<float>(rows.eps), ob, ob + l * c);
  ScatterRows(ob, l, c, rows.out, rows.out_stride);
}

}  // namespace loflat
