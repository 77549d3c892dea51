#include "matcher/dual_softmax_kernel_avx512.h"

#if defined(__GNUC__) && defined(__x86_64__)

// GCC 12's own intrinsics (_mm512_undefined_ps inside the masked and reduction ones) trip
// -Wmaybe-uninitialized.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "matcher/kernel_multiversion.h"

namespace loflat::avx512 {
namespace {

constexpr int64_t kLanes = 16;
// Rows whose column maxima are folded into the column state at once, as in the portable pass.
constexpr int64_t kRowStep = 16;
constexpr float kNegInf = -std::numeric_limits<float>::infinity();

// e^x as 2^(x log2 e): k = round, 2^(f) for |f| <= 1/2 by Cephes' exp2f polynomial (about
// 2 ulp), scaled by 2^k with vscalefps. Inputs below -87 give about e^-87, as the portable
// ExpBody; the callers' arguments are differences to a maximum, at most 0.
LOFLAT_AVX512_INLINE __m512 Exp(__m512 x) {
  const __m512 t = _mm512_max_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                 _mm512_set1_ps(-125.0f));
  const __m512 k = _mm512_roundscale_ps(t, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  const __m512 f = _mm512_sub_ps(t, k);
  __m512 p = _mm512_set1_ps(1.535336188319500e-4f);
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.339887440266574e-3f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(9.618437357674640e-3f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(5.550332471162809e-2f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(2.402264791363012e-1f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(6.931472028550421e-1f));
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f));
  return _mm512_scalef_ps(p, k);
}

// Lanes [j, j + 16) that lie inside n.
LOFLAT_AVX512_INLINE __mmask16 Lanes(int64_t j, int64_t n) {
  return n - j >= kLanes ? __mmask16{0xFFFF} : static_cast<__mmask16>((1u << (n - j)) - 1u);
}

}  // namespace

LOFLAT_AVX512 void AccumulateDualLse(const float* sim, int64_t rows, int64_t cols, float* row_lse,
                                     ColumnLseState columns, float* scratch) {
  float* col_max = columns.max;
  float* col_sum = columns.sum;
  float* step_max = scratch;
  const __m512 neg_inf = _mm512_set1_ps(kNegInf);
  for (int64_t r0 = 0; r0 < rows; r0 += kRowStep) {
    const int64_t r1 = std::min(rows, r0 + kRowStep);
    // One read of the step's rows gives their maxima and the new running column maxima.
    float row_max[kRowStep];
    std::copy(col_max, col_max + cols, step_max);
    for (int64_t r = r0; r < r1; ++r) {
      const float* s = sim + r * cols;
      __m512 m = neg_inf;
      for (int64_t j = 0; j < cols; j += kLanes) {
        const __mmask16 in = Lanes(j, cols);
        const __m512 v = _mm512_mask_loadu_ps(neg_inf, in, s + j);
        _mm512_mask_storeu_ps(step_max + j, in,
                              _mm512_max_ps(_mm512_maskz_loadu_ps(in, step_max + j), v));
        m = _mm512_max_ps(m, v);
      }
      row_max[r - r0] = _mm512_reduce_max_ps(m);
    }
    // The sums so far rescaled to the new maxima (from the initial -inf: e^-87 times 0).
    for (int64_t j = 0; j < cols; j += kLanes) {
      const __mmask16 in = Lanes(j, cols);
      const __m512 old_max = _mm512_maskz_loadu_ps(in, col_max + j);
      const __m512 new_max = _mm512_maskz_loadu_ps(in, step_max + j);
      const __m512 sum = _mm512_maskz_loadu_ps(in, col_sum + j);
      _mm512_mask_storeu_ps(col_sum + j, in,
                            _mm512_mul_ps(sum, Exp(_mm512_sub_ps(old_max, new_max))));
      _mm512_mask_storeu_ps(col_max + j, in, new_max);
    }
    for (int64_t r = r0; r < r1; ++r) {
      const float* s = sim + r * cols;
      const __m512 m = _mm512_set1_ps(row_max[r - r0]);
      __m512 row_sum = _mm512_setzero_ps();
      for (int64_t j = 0; j < cols; j += kLanes) {
        const __mmask16 in = Lanes(j, cols);
        const __m512 v = _mm512_maskz_loadu_ps(in, s + j);
        row_sum = _mm512_mask_add_ps(row_sum, in, row_sum, Exp(_mm512_sub_ps(v, m)));
        const __m512 c = Exp(_mm512_sub_ps(v, _mm512_maskz_loadu_ps(in, col_max + j)));
        _mm512_mask_storeu_ps(col_sum + j, in,
                              _mm512_add_ps(_mm512_maskz_loadu_ps(in, col_sum + j), c));
      }
      row_lse[r] = row_max[r - r0] + std::log(_mm512_reduce_add_ps(row_sum));
    }
  }
}

LOFLAT_AVX512 void RowCandidates(const float* sim, int64_t rows, int64_t cols, const float* row_lse,
                                 float log_floor, int64_t first_row,
                                 std::vector<SimCandidate>& out) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* s = sim + r * cols;
    const __m512 floor = _mm512_set1_ps(row_lse[r] + log_floor);
    for (int64_t j = 0; j < cols; j += kLanes) {
      const __mmask16 in = Lanes(j, cols);
      unsigned above =
          _mm512_mask_cmp_ps_mask(in, _mm512_maskz_loadu_ps(in, s + j), floor, _CMP_GT_OQ);
      while (above != 0) {
        const int64_t col = j + __builtin_ctz(above);
        out.push_back({first_row + r, col, s[col]});
        above &= above - 1;
      }
    }
  }
}

}  // namespace loflat::avx512

#endif
