#include "kernels/avx512/focused_attention_kernel_avx512.h"

#if defined(__GNUC__) && defined(__x86_64__)

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "kernels/avx512/avx512_target.h"
#include "kernels/focused_feature_map.h"

// GCC 12 reports the intrinsics' undefined pass-through operands as maybe uninitialised once
// inlined.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>

namespace loflat::avx512 {
namespace {

constexpr int64_t kHead = kFocusedAttentionHead;
constexpr int64_t kLanes = 16;
// Tokens mapped into L1 at a time: kBlock / 2 key pairs (2 x 16 KB of pairs for C = 256) per
// load and store of each head's K V; a block of queries shares one depth-wise pass.
constexpr int64_t kBlock = 32;
// Queries whose products share each load of K V (16 accumulators).
constexpr int64_t kQueryGroup = 8;
// Rows are read this many tokens after their cache lines are requested: the q, k and v slices of
// a product's rows (512 of every 2,560 bytes for loflat) arrive too late for the hardware
// prefetcher, whose misses would otherwise dominate the kernel's time.
constexpr int64_t kPrefetchTokens = 8;

// Word indices that interleave the first (half 0) or last (half 1) 16 words of a with those of b:
// (a_i, b_i) pairs, a's in the low half of each 32-bit lane, which is how vdpbf16ps pairs them.
struct PairIndices {
  __m512i half[2];
};

LOFLAT_AVX512_BF16 PairIndices MakePairIndices() {
  alignas(64) uint16_t idx[2][32];
  for (int h = 0; h < 2; ++h) {
    for (int i = 0; i < 16; ++i) {
      idx[h][2 * i] = static_cast<uint16_t>(16 * h + i);
      idx[h][2 * i + 1] = static_cast<uint16_t>(32 + 16 * h + i);
    }
  }
  return {{_mm512_load_si512(idx[0]), _mm512_load_si512(idx[1])}};
}

// 32 channels of two tokens' bf16 words (a: the first token) as 32 pairs.
LOFLAT_AVX512_BF16_INLINE void StorePairs(__m512i a, __m512i b, const PairIndices& p,
                                          uint32_t* out) {
  _mm512_storeu_si512(out, _mm512_permutex2var_epi16(a, p.half[0], b));
  _mm512_storeu_si512(out + kLanes, _mm512_permutex2var_epi16(a, p.half[1], b));
}

// 32 float32 values narrowed to bf16 words (round to nearest even).
LOFLAT_AVX512_BF16_INLINE __m512i Narrow32(const float* x) {
  return reinterpret_cast<__m512i>(
      _mm512_cvtne2ps_pbh(_mm512_loadu_ps(x + 16), _mm512_loadu_ps(x)));
}

LOFLAT_AVX512_BF16_INLINE __m512 Dot(__m512 acc, __m512i a, __m512i b) {
  return _mm512_dpbf16_ps(acc, reinterpret_cast<__m512bh>(a), reinterpret_cast<__m512bh>(b));
}

LOFLAT_AVX512_BF16_INLINE __m512i Broadcast32(const void* p) {
  uint32_t bits;
  std::memcpy(&bits, p, sizeof(bits));
  return _mm512_set1_epi32(static_cast<int>(bits));
}

// Requests the cache lines of c bf16 values from p.
LOFLAT_AVX512_BF16_INLINE void PrefetchRow(const uint16_t* p, int64_t c) {
  for (int64_t j = 0; j < c; j += 32)
    _mm_prefetch(reinterpret_cast<const char*>(p + j), _MM_HINT_T0);
}

// 16 bf16 values widened to float32 (exact).
LOFLAT_AVX512_BF16_INLINE __m512 Widen16(const uint16_t* p) {
  const __m256i bits = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
  return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(bits), 16));
}

// kv [32][32] += sum over `pairs` key pairs of k^T v and ksum [32] += sum of k for one head: kp
// and vp hold each pair's channels as (first, second) token pairs, at a stride of `stride` lanes,
// from the head's first channel. The rows in 4 groups of 8, each group's 16 accumulators in
// registers over all pairs.
LOFLAT_AVX512_BF16 void AccumulateHead(const uint32_t* kp, const uint32_t* vp, int64_t stride,
                                       int64_t pairs, float* kv, float* ksum) {
  for (int64_t g = 0; g < kHead; g += 8) {
    __m512 acc[8][2];
#pragma GCC unroll 8
    for (int r = 0; r < 8; ++r) {
      acc[r][0] = _mm512_loadu_ps(kv + (g + r) * kHead);
      acc[r][1] = _mm512_loadu_ps(kv + (g + r) * kHead + kLanes);
    }
    for (int64_t p = 0; p < pairs; ++p) {
      const uint32_t* kr = kp + p * stride + g;
      const __m512i a0 = _mm512_loadu_si512(vp + p * stride);
      const __m512i a1 = _mm512_loadu_si512(vp + p * stride + kLanes);
#pragma GCC unroll 8
      for (int r = 0; r < 8; ++r) {
        const __m512i kb = _mm512_set1_epi32(static_cast<int>(kr[r]));
        acc[r][0] = Dot(acc[r][0], a0, kb);
        acc[r][1] = Dot(acc[r][1], a1, kb);
      }
    }
#pragma GCC unroll 8
    for (int r = 0; r < 8; ++r) {
      _mm512_storeu_ps(kv + (g + r) * kHead, acc[r][0]);
      _mm512_storeu_ps(kv + (g + r) * kHead + kLanes, acc[r][1]);
    }
  }
  // The key sums of the same rounded values (dot products of each pair with (1, 1)), so that the
  // denominators weigh the keys as the numerators do.
  const __m512i ones = _mm512_set1_epi32(0x3f803f80);
  __m512 sum0 = _mm512_loadu_ps(ksum), sum1 = _mm512_loadu_ps(ksum + kLanes);
  for (int64_t p = 0; p < pairs; ++p) {
    sum0 = Dot(sum0, _mm512_loadu_si512(kp + p * stride), ones);
    sum1 = Dot(sum1, _mm512_loadu_si512(kp + p * stride + kLanes), ones);
  }
  _mm512_storeu_ps(ksum, sum0);
  _mm512_storeu_ps(ksum + kLanes, sum1);
}

// out rows (n <= kQueryGroup queries of one head) = f[r] * q_r KV + add rows: q as bf16 words at
// q_stride, kvp K V's rows in pairs (16 x 32 lanes), add float32 rows at add_stride.
LOFLAT_AVX512_BF16_INLINE void StoreRow32(float* o, __m512 lo, __m512 hi) {
  _mm512_storeu_ps(o, lo);
  _mm512_storeu_ps(o + kLanes, hi);
}
LOFLAT_AVX512_BF16_INLINE void StoreRow32(uint16_t* o, __m512 lo, __m512 hi) {
  _mm512_storeu_si512(o, reinterpret_cast<__m512i>(_mm512_cvtne2ps_pbh(hi, lo)));
}

template <typename Out>
LOFLAT_AVX512_BF16 void ApplyHead(const uint16_t* q, int64_t q_stride, int64_t n,
                                  const uint32_t* kvp, const float* f, const float* add,
                                  int64_t add_stride, Out* out, int64_t out_stride) {
  __m512 acc[kQueryGroup][2];
#pragma GCC unroll 8
  for (int r = 0; r < kQueryGroup; ++r) acc[r][0] = acc[r][1] = _mm512_setzero_ps();
  for (int64_t i = 0; i < kHead / 2; ++i) {
    const __m512i b0 = _mm512_loadu_si512(kvp + i * kHead);
    const __m512i b1 = _mm512_loadu_si512(kvp + i * kHead + kLanes);
    // A short group repeats its last query (computed, not stored).
#pragma GCC unroll 8
    for (int64_t r = 0; r < kQueryGroup; ++r) {
      const __m512i qa = Broadcast32(q + (r < n ? r : n - 1) * q_stride + 2 * i);
      acc[r][0] = Dot(acc[r][0], b0, qa);
      acc[r][1] = Dot(acc[r][1], b1, qa);
    }
  }
  for (int64_t r = 0; r < n; ++r) {
    const __m512 fr = _mm512_set1_ps(f[r]);
    const float* a = add + r * add_stride;
    StoreRow32(out + r * out_stride, _mm512_fmadd_ps(acc[r][0], fr, _mm512_loadu_ps(a)),
               _mm512_fmadd_ps(acc[r][1], fr, _mm512_loadu_ps(a + kLanes)));
  }
}

// The depth-wise branch for `count` consecutive tokens of batch element b from t on, into dw
// (count rows of c floats): bias + sum over the k x k taps of w[tap] * v at the tap's position
// (zero outside the grid and at invalid keys). wt is the filter as [k * k][c].
struct DepthwiseArgs {
  Bf16Rows v;
  const bool* valid;  // [B, S], or null
  int64_t height, width, c, k;
  const float* wt;
  const float* bias;
};

// One token's taps clipped to the grid (and to valid keys where a mask is given), any k, all
// channels: up to 256 channels' accumulators in registers, so that the taps' FMAs are
// independent chains (one 16-channel accumulator over a border token's taps would wait on their
// latency).
LOFLAT_AVX512_BF16 void DepthwiseBorderToken(const DepthwiseArgs& a, int64_t b, int64_t y,
                                             int64_t x, float* dw) {
  constexpr int64_t kChunk = 16 * kLanes;
  const int64_t half = a.k / 2, c = a.c;
  const int64_t dy0 = std::max<int64_t>(0, half - y), dy1 = std::min(a.k, a.height - y + half);
  const int64_t dx0 = std::max<int64_t>(0, half - x), dx1 = std::min(a.k, a.width - x + half);
  const bool* valid = a.valid != nullptr ? a.valid + b * a.height * a.width : nullptr;
  for (int64_t c0 = 0; c0 < c; c0 += kChunk) {
    const int64_t lanes = std::min(kChunk, c - c0);
    __m512 acc[16];
#pragma GCC unroll 16
    for (int64_t i = 0; i < 16; ++i) {
      if (i * kLanes < lanes) acc[i] = _mm512_loadu_ps(a.bias + c0 + i * kLanes);
    }
    for (int64_t dy = dy0; dy < dy1; ++dy) {
      for (int64_t dx = dx0; dx < dx1; ++dx) {
        const int64_t n = (y + dy - half) * a.width + (x + dx - half);
        if (valid != nullptr && !valid[n]) continue;
        const uint16_t* v = a.v.Row(b, n) + c0;
        const float* w = a.wt + (dy * a.k + dx) * c + c0;
#pragma GCC unroll 16
        for (int64_t i = 0; i < 16; ++i) {
          if (i * kLanes < lanes) {
            acc[i] =
                _mm512_fmadd_ps(_mm512_loadu_ps(w + i * kLanes), Widen16(v + i * kLanes), acc[i]);
          }
        }
      }
    }
#pragma GCC unroll 16
    for (int64_t i = 0; i < 16; ++i) {
      if (i * kLanes < lanes) _mm512_storeu_ps(dw + c0 + i * kLanes, acc[i]);
    }
  }
}

// kN consecutive interior tokens of one grid row for the 5 x 5 filters, one 16-channel slice:
// each row of v is loaded once for all the run's taps on it (kN + 4 positions), and the kN
// accumulators are independent chains.
template <int64_t kN>
LOFLAT_AVX512_BF16_INLINE void DepthwiseRun(const uint16_t* first, int64_t row_stride,
                                            int64_t width, const float* wt, int64_t c, __m512 bias,
                                            float* dw, int64_t dw_stride) {
  __m512 acc[kN];
#pragma GCC unroll 8
  for (int64_t i = 0; i < kN; ++i) acc[i] = bias;
#pragma GCC unroll 5
  for (int64_t dy = 0; dy < 5; ++dy) {
    const uint16_t* row = first + ((dy - 2) * width - 2) * row_stride;
    __m512 v[kN + 4];
#pragma GCC unroll 12
    for (int64_t j = 0; j < kN + 4; ++j) v[j] = Widen16(row + j * row_stride);
#pragma GCC unroll 5
    for (int64_t dx = 0; dx < 5; ++dx) {
      const __m512 w = _mm512_loadu_ps(wt + (dy * 5 + dx) * c);
#pragma GCC unroll 8
      for (int64_t i = 0; i < kN; ++i) acc[i] = _mm512_fmadd_ps(w, v[i + dx], acc[i]);
    }
  }
#pragma GCC unroll 8
  for (int64_t i = 0; i < kN; ++i) _mm512_storeu_ps(dw + i * dw_stride, acc[i]);
}

// The longest run (8, 4, 2 or 1 tokens) of interior tokens from (y, x) within `left` tokens of
// the block; 0 at a border token or with a mask or filter size the runs do not take.
int64_t InteriorRun(const DepthwiseArgs& a, int64_t y, int64_t x, int64_t left) {
  if (a.k != 5 || a.valid != nullptr || y < 2 || y + 2 >= a.height || x < 2) return 0;
  for (int64_t n = 8; n >= 1; n /= 2) {
    if (n <= left && x + n + 1 < a.width) return n;
  }
  return 0;
}

LOFLAT_AVX512_BF16 void DepthwiseBlock(const DepthwiseArgs& a, int64_t b, int64_t t, int64_t count,
                                       float* dw) {
  const int64_t width = a.width, c = a.c, tokens = width * a.height;
  // The next block's newest grid row (two below it) is read from memory for the first time.
  for (int64_t n = t + count + 2 * width - 2; n < t + 2 * count + 2 * width + 2; ++n) {
    if (n >= 0 && n < tokens) PrefetchRow(a.v.Row(b, n), c);
  }
  for (int64_t cb = 0; cb < c; cb += kLanes) {
    const __m512 bias = _mm512_loadu_ps(a.bias + cb);
    int64_t y = t / width, x = t % width;
    for (int64_t r = 0; r < count;) {
      const int64_t n = InteriorRun(a, y, x, count - r);
      const uint16_t* first = a.v.Row(b, t + r) + cb;
      float* out = dw + r * c + cb;
      const int64_t rs = a.v.row_stride;
      switch (n) {
        case 8:
          DepthwiseRun<8>(first, rs, width, a.wt + cb, c, bias, out, c);
          break;
        case 4:
          DepthwiseRun<4>(first, rs, width, a.wt + cb, c, bias, out, c);
          break;
        case 2:
          DepthwiseRun<2>(first, rs, width, a.wt + cb, c, bias, out, c);
          break;
        case 1:
          DepthwiseRun<1>(first, rs, width, a.wt + cb, c, bias, out, c);
          break;
        default:
          break;  // a border token: below, all channels at once
      }
      const int64_t step = std::max<int64_t>(n, 1);
      r += step;
      x += step;
      if (x >= width) x -= width, ++y;
    }
  }
  int64_t y = t / width, x = t % width;
  for (int64_t r = 0; r < count; ++r) {
    if (InteriorRun(a, y, x, 1) == 0) DepthwiseBorderToken(a, b, y, x, dw + r * c);
    if (++x == width) x = 0, ++y;
  }
}

// sum_i x[i] y[i] over each head's 32 channels, float32.
LOFLAT_AVX512_BF16_INLINE float HeadDot(const float* x, const float* y) {
  return _mm512_reduce_add_ps(
      _mm512_fmadd_ps(_mm512_loadu_ps(x), _mm512_loadu_ps(y),
                      _mm512_mul_ps(_mm512_loadu_ps(x + kLanes), _mm512_loadu_ps(y + kLanes))));
}

// phi_3 of one token's c channels (a multiple of 16) into out: focused_feature_map.h's map for
// the presets' p = 3 in two sweeps over L1, y^3 with the two squared norms, then the scale, a
// fraction of the general map's cost here. Returns false where ||y^3||^2 leaves float32's normal
// range (out then undefined), for the general map and its rescaled form to take over.
LOFLAT_AVX512_BF16_INLINE bool CubeMap(const uint16_t* x, const float* inv_scale, float kernel_eps,
                                       int64_t c, float* out) {
  const __m512 zero = _mm512_setzero_ps(), eps = _mm512_set1_ps(kernel_eps);
  __m512 norm2 = zero, cube2 = zero;
  for (int64_t j = 0; j < c; j += kLanes) {
    const __m512 y = _mm512_mul_ps(_mm512_add_ps(_mm512_max_ps(Widen16(x + j), zero), eps),
                                   _mm512_loadu_ps(inv_scale + j));
    const __m512 y2 = _mm512_mul_ps(y, y), y3 = _mm512_mul_ps(y2, y);
    norm2 = _mm512_add_ps(norm2, y2);
    cube2 = _mm512_fmadd_ps(y3, y3, cube2);
    _mm512_storeu_ps(out + j, y3);
  }
  const float sum_y2 = _mm512_reduce_add_ps(norm2), sum_p2 = _mm512_reduce_add_ps(cube2);
  if (!(sum_p2 >= std::numeric_limits<float>::min() &&
        sum_p2 <= std::numeric_limits<float>::max())) {
    return false;
  }
  const __m512 f = _mm512_set1_ps(std::sqrt(sum_y2) / std::sqrt(sum_p2));
  for (int64_t j = 0; j < c; j += kLanes) {
    _mm512_storeu_ps(out + j, _mm512_mul_ps(_mm512_loadu_ps(out + j), f));
  }
  return true;
}

// phi_p of token t of batch element b into c floats (zero where invalid).
LOFLAT_AVX512_BF16_INLINE void MapToken(const FocusedAttentionArgs& pr, const Bf16Rows& x,
                                        const bool* valid, int64_t n, int64_t b, int64_t t,
                                        float* out) {
  if (valid != nullptr && !valid[b * n + t]) {
    std::fill(out, out + pr.c, 0.0f);
    return;
  }
  if (pr.p == 3.0f && CubeMap(x.Row(b, t), pr.inv_scale, pr.kernel_eps, pr.c, out)) return;
  ApplyFocusedFeatureMap(x.Row(b, t), pr.inv_scale, pr.c, pr.kernel_eps, pr.p, out);
}

// Chunk `chunk` of `chunks` of the B * S keys: its K V and key sums of every (batch element,
// head), unscaled, added into sums [B][heads][32 * 32 + 32].
LOFLAT_AVX512_BF16 void KeySumsChunk(const FocusedAttentionArgs& pr, int64_t chunk, int64_t chunks,
                                     float* sums) {
  const int64_t c = pr.c, per_head = kHead * kHead + kHead, per_batch = pr.heads * per_head;
  const PairIndices pairs_of = MakePairIndices();
  std::vector<float> phi(static_cast<size_t>(2 * c));
  std::vector<uint32_t> kp(static_cast<size_t>(kBlock / 2 * c));
  std::vector<uint32_t> vp(static_cast<size_t>(kBlock / 2 * c));
  const int64_t first = chunk * pr.batch * pr.s / chunks;
  const int64_t last = (chunk + 1) * pr.batch * pr.s / chunks;
  for (int64_t token = first; token < last;) {
    const int64_t b = token / pr.s, t = token % pr.s;
    const int64_t count = std::min({kBlock, last - token, pr.s - t});
    const int64_t pairs = (count + 1) / 2;
    float* batch_sums = sums + b * per_batch;
    for (int64_t pair = 0; pair < pairs; ++pair) {
      const int64_t t0 = t + 2 * pair;
      const bool second = 2 * pair + 1 < count;
      for (int64_t ahead = t0 + kPrefetchTokens; ahead < t0 + kPrefetchTokens + 2; ++ahead) {
        if (b * pr.s + ahead < last) {
          PrefetchRow(pr.k.Row(b, ahead), c);
          PrefetchRow(pr.v.Row(b, ahead), c);
        }
      }
      MapToken(pr, pr.k, pr.kv_valid, pr.s, b, t0, phi.data());
      if (second) {
        MapToken(pr, pr.k, pr.kv_valid, pr.s, b, t0 + 1, phi.data() + c);
      } else {
        std::fill(phi.begin() + c, phi.end(), 0.0f);
      }
      const uint16_t* v0 = pr.v.Row(b, t0);
      const uint16_t* v1 = second ? pr.v.Row(b, t0 + 1) : nullptr;
      uint32_t* kpp = kp.data() + pair * c;
      uint32_t* vpp = vp.data() + pair * c;
      for (int64_t j = 0; j < c; j += 2 * kLanes) {
        StorePairs(Narrow32(phi.data() + j), Narrow32(phi.data() + c + j), pairs_of, kpp + j);
        const __m512i a = _mm512_loadu_si512(v0 + j);
        const __m512i bv = second ? _mm512_loadu_si512(v1 + j) : _mm512_setzero_si512();
        StorePairs(a, bv, pairs_of, vpp + j);
      }
    }
    for (int64_t h = 0; h < pr.heads; ++h) {
      float* kv = batch_sums + h * per_head;
      AccumulateHead(kp.data() + h * kHead, vp.data() + h * kHead, c, pairs, kv,
                     kv + kHead * kHead);
    }
    token += count;
  }
}

// K V and key sums of every (batch element, head), unscaled: [B][heads][32 * 32 + 32]. Per-chunk
// partial sums (one chunk per thread), then added up.
std::vector<float> KeySums(const FocusedAttentionArgs& pr) {
  const int64_t per_batch = pr.heads * (kHead * kHead + kHead);
  const int64_t chunks = std::max<int64_t>(
      1, std::min<int64_t>(at::get_num_threads(), pr.batch * pr.s / (4 * kBlock)));
  std::vector<float> partial(static_cast<size_t>(chunks * pr.batch * per_batch), 0.0f);
  at::parallel_for(0, chunks, 1, [&](int64_t chunk_begin, int64_t chunk_end) {
    for (int64_t chunk = chunk_begin; chunk < chunk_end; ++chunk) {
      KeySumsChunk(pr, chunk, chunks, partial.data() + chunk * pr.batch * per_batch);
    }
  });
  std::vector<float> totals(static_cast<size_t>(pr.batch * per_batch), 0.0f);
  for (int64_t chunk = 0; chunk < chunks; ++chunk) {
    const float* sums = partial.data() + chunk * pr.batch * per_batch;
    for (size_t i = 0; i < totals.size(); ++i) totals[i] += sums[i];
  }
  return totals;
}

// Each head's K V rows in bf16 pairs (rows 2i and 2i + 1 of every column), [B][heads][16][32].
LOFLAT_AVX512_BF16 std::vector<uint32_t> PairKv(const std::vector<float>& sums, int64_t blocks) {
  const int64_t per_head = kHead * kHead + kHead;
  const PairIndices pairs_of = MakePairIndices();
  std::vector<uint32_t> out(static_cast<size_t>(blocks * kHead * kHead / 2));
  for (int64_t i = 0; i < blocks; ++i) {
    const float* kv = sums.data() + i * per_head;
    uint32_t* o = out.data() + i * kHead * kHead / 2;
    for (int64_t r = 0; r < kHead / 2; ++r) {
      StorePairs(Narrow32(kv + 2 * r * kHead), Narrow32(kv + (2 * r + 1) * kHead), pairs_of,
                 o + r * kHead);
    }
  }
  return out;
}

struct QueryArgs {
  const std::vector<float>* sums;         // KeySums, scaled
  const std::vector<uint32_t>* kv_pairs;  // PairKv
  const DepthwiseArgs* dw;                // null: no depth-wise branch
  float out_scale, eps;
  void* out;  // [B, L, C] float32 or bf16
  bool out_bf16;
};

// Queries [begin, end) of the B * L, a block of kBlock at a time: mapped, their denominators in
// float32 and their rows in bf16, the block's depth-wise branch, then each head's products.
LOFLAT_AVX512_BF16 void QueryRange(const FocusedAttentionArgs& pr, const QueryArgs& qa,
                                   int64_t begin, int64_t end) {
  const int64_t c = pr.c, per_head = kHead * kHead + kHead;
  std::vector<float> phi(static_cast<size_t>(c));
  std::vector<uint16_t> qb(static_cast<size_t>(kBlock * c));
  std::vector<float> f(static_cast<size_t>(pr.heads * kBlock));  // [heads][kBlock]
  std::vector<float> add(static_cast<size_t>(kBlock * c), 0.0f);
  for (int64_t token = begin; token < end;) {
    const int64_t b = token / pr.l, t = token % pr.l;
    const int64_t count = std::min({kBlock, end - token, pr.l - t});
    for (int64_t r = 0; r < count; ++r) {
      if (token + r + kPrefetchTokens < end) PrefetchRow(pr.q.Row(b, t + r + kPrefetchTokens), c);
      MapToken(pr, pr.q, pr.q_valid, pr.l, b, t + r, phi.data());
      for (int64_t h = 0; h < pr.heads; ++h) {
        const float* ks = qa.sums->data() + (b * pr.heads + h) * per_head + kHead * kHead;
        f[h * kBlock + r] = qa.out_scale / (HeadDot(phi.data() + h * kHead, ks) + qa.eps);
      }
      uint16_t* row = qb.data() + r * c;
      for (int64_t j = 0; j < c; j += 2 * kLanes) {
        _mm512_storeu_si512(row + j, Narrow32(phi.data() + j));
      }
    }
    if (qa.dw != nullptr) DepthwiseBlock(*qa.dw, b, t, count, add.data());
    for (int64_t h = 0; h < pr.heads; ++h) {
      const uint32_t* kvp = qa.kv_pairs->data() + (b * pr.heads + h) * kHead * kHead / 2;
      for (int64_t r = 0; r < count; r += kQueryGroup) {
        const int64_t n = std::min(kQueryGroup, count - r), at = (token + r) * c + h * kHead;
        const float* fr = f.data() + h * kBlock + r;
        const float* ar = add.data() + r * c + h * kHead;
        if (qa.out_bf16) {
          ApplyHead(qb.data() + r * c + h * kHead, c, n, kvp, fr, ar, c,
                    static_cast<uint16_t*>(qa.out) + at, c);
        } else {
          ApplyHead(qb.data() + r * c + h * kHead, c, n, kvp, fr, ar, c,
                    static_cast<float*>(qa.out) + at, c);
        }
      }
    }
    token += count;
  }
}

}  // namespace

void FocusedAttentionBf16(const FocusedAttentionArgs& pr) {
  std::vector<float> sums = KeySums(pr);
  const int64_t per_head = kHead * kHead + kHead;
  for (int64_t b = 0; b < pr.batch; ++b) {
    for (int64_t h = 0; h < pr.heads; ++h) {
      float* kv = sums.data() + (b * pr.heads + h) * per_head;
      for (int64_t i = 0; i < kHead * kHead; ++i) kv[i] *= pr.kv_scale[b];
      for (int64_t i = kHead * kHead; i < per_head; ++i) kv[i] *= pr.k_scale[b];
    }
  }
  const std::vector<uint32_t> kv_pairs = PairKv(sums, pr.batch * pr.heads);
  const bool branch = pr.dw_taps != nullptr;
  DepthwiseArgs dw{};
  if (branch)
    dw = {pr.v, pr.kv_valid, pr.height, pr.width, pr.c, pr.dw_size, pr.dw_taps, pr.dw_bias};
  const QueryArgs qa{&sums,  &kv_pairs,  branch ? &dw : nullptr, pr.out_scale, pr.eps,
                     pr.out, pr.out_bf16};
  const int64_t grain = std::max<int64_t>(kBlock, 16384 / pr.c);
  at::parallel_for(0, pr.batch * pr.l, grain,
                   [&](int64_t begin, int64_t end) { QueryRange(pr, qa, begin, end); });
}

}  // namespace loflat::avx512

#endif
