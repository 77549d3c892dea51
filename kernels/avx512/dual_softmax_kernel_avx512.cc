#include "kernels/avx512/dual_softmax_kernel_avx512.h"

#if defined(__GNUC__) && defined(__x86_64__)

#include <algorithm>
#include <cmath>
#include <limits>

#include "kernels/avx512/avx512_math.h"

namespace loflat::avx512 {
namespace {

// Rows whose column maxima are folded into the column state at once, as in the portable pass.
constexpr int64_t kRowStep = 16;
constexpr float kNegInf = -std::numeric_limits<float>::infinity();

// One exponential per entry instead of two: with the step's largest row maximum T,
// e^(s - M_j) = e^(s - m_r) e^(m_r - T) e^(T - M_j), so each entry's row term e^(s - m_r), weighted
// by its row's e^(m_r - T), sums into the step's column totals z_j, which take e^(T - M_j) once
// per column. Used while every column maximum M_j is within kSharedExpRange of T: then
// e^(T - M_j) cannot overflow, and a row whose e^(m_r - T) underflows (m_r < T - 87) adds at
// most e^(m_r - M_j) < e^-47 of a column's sum. z holds cols floats.
constexpr float kSharedExpRange = 40.0f;

// Appends row r's entries above its log-sum-exp + sink.log_floor (CandidateSink).
LOFLAT_AVX512_INLINE void AppendCandidates(const float* s, int64_t cols, float lse, int64_t row,
                                           const CandidateSink& sink) {
  const __m512 floor = _mm512_set1_ps(lse + sink.log_floor);
  for (int64_t j = 0; j < cols; j += kLanes) {
    const __mmask16 in = Lanes(j, cols);
    unsigned above = _mm512_mask_cmp_ps_mask(in, Load(s + j, in), floor, _CMP_GT_OQ);
    while (above != 0) {
      const int64_t col = j + __builtin_ctz(above);
      sink.out->push_back({sink.first_row + row, col, s[col]});
      above &= above - 1;
    }
  }
}

LOFLAT_AVX512 void SharedExpStep(const float* sim, int64_t first, int64_t rows, int64_t cols,
                                 const float* row_max, float top, float* row_lse,
                                 ColumnLseState columns, float* z, const CandidateSink* sink) {
  std::fill(z, z + cols, 0.0f);
  for (int64_t r = 0; r < rows; ++r) {
    const float* s = sim + r * cols;
    const __m512 m = _mm512_set1_ps(row_max[r]);
    const __m512 weight = _mm512_set1_ps(std::exp(row_max[r] - top));
    __m512 row_sum = _mm512_setzero_ps();
    for (int64_t j = 0; j < cols; j += kLanes) {
      const __mmask16 in = Lanes(j, cols);
      const __m512 e = Exp(_mm512_sub_ps(Load(s + j, in), m));
      row_sum = _mm512_mask_add_ps(row_sum, in, row_sum, e);
      Store(z + j, in, _mm512_fmadd_ps(e, weight, Load(z + j, in)));
    }
    row_lse[r] = row_max[r] + std::log(_mm512_reduce_add_ps(row_sum));
    if (sink) AppendCandidates(s, cols, row_lse[r], first + r, *sink);
  }
  const __m512 t = _mm512_set1_ps(top);
  for (int64_t j = 0; j < cols; j += kLanes) {
    const __mmask16 in = Lanes(j, cols);
    const __m512 scale = Exp(_mm512_sub_ps(t, Load(columns.max + j, in)));
    Store(columns.sum + j, in, _mm512_fmadd_ps(Load(z + j, in), scale, Load(columns.sum + j, in)));
  }
}

}  // namespace

LOFLAT_AVX512 void AccumulateDualLse(const float* sim, int64_t rows, int64_t cols, float* row_lse,
                                     ColumnLseState columns, float* scratch,
                                     const CandidateSink* candidates) {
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
        Store(step_max + j, in, _mm512_max_ps(Load(step_max + j, in), v));
        m = _mm512_max_ps(m, v);
      }
      row_max[r - r0] = _mm512_reduce_max_ps(m);
    }
    // The sums so far rescaled to the new maxima (from the initial -inf: e^-87 times 0).
    __m512 lowest = _mm512_set1_ps(std::numeric_limits<float>::infinity());
    for (int64_t j = 0; j < cols; j += kLanes) {
      const __mmask16 in = Lanes(j, cols);
      const __m512 old_max = Load(col_max + j, in);
      const __m512 new_max = Load(step_max + j, in);
      const __m512 sum = Load(col_sum + j, in);
      Store(col_sum + j, in, _mm512_mul_ps(sum, Exp(_mm512_sub_ps(old_max, new_max))));
      Store(col_max + j, in, new_max);
      lowest = _mm512_mask_min_ps(lowest, in, lowest, new_max);
    }
    const float top = *std::max_element(row_max, row_max + (r1 - r0));
    if (top - _mm512_reduce_min_ps(lowest) <= kSharedExpRange) {
      SharedExpStep(sim + r0 * cols, r0, r1 - r0, cols, row_max, top, row_lse + r0, columns,
                    scratch + cols, candidates);
      continue;
    }
    for (int64_t r = r0; r < r1; ++r) {
      const float* s = sim + r * cols;
      const __m512 m = _mm512_set1_ps(row_max[r - r0]);
      __m512 row_sum = _mm512_setzero_ps();
      for (int64_t j = 0; j < cols; j += kLanes) {
        const __mmask16 in = Lanes(j, cols);
        const __m512 v = Load(s + j, in);
        row_sum = _mm512_mask_add_ps(row_sum, in, row_sum, Exp(_mm512_sub_ps(v, m)));
        const __m512 c = Exp(_mm512_sub_ps(v, Load(col_max + j, in)));
        Store(col_sum + j, in, _mm512_add_ps(Load(col_sum + j, in), c));
      }
      row_lse[r] = row_max[r - r0] + std::log(_mm512_reduce_add_ps(row_sum));
      if (candidates) AppendCandidates(s, cols, row_lse[r], r, *candidates);
    }
  }
}

}  // namespace loflat::avx512

#endif
