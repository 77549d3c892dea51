#include "kernels/dual_softmax_kernel.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "kernels/avx512/dual_softmax_kernel_avx512.h"
#include "kernels/dispatch.h"
#include "kernels/kernel_multiversion.h"
#include "kernels/lane_sum.h"

namespace loflat {
namespace {

// Independent partial results per reduction: one float accumulator would be a serial chain
// (GCC does not reorder float sums or maxima without -ffast-math); 16 lanes vectorise.
constexpr int64_t kLanes = 16;

// Rows whose column maxima are folded into the running column state at once: the state is
// rescaled once per step instead of once per row.
constexpr int64_t kRowStep = 16;

constexpr float kNegInf = -std::numeric_limits<float>::infinity();

// Cephes-style e^x: x = k ln2 + r with |r| <= ln2 / 2 (ln2 split in two for the reduction), a
// degree-6 polynomial for e^r, and 2^k assembled in the exponent bits. Branch-free, so that GCC
// vectorises the loop.
LOFLAT_INLINE void ExpBody(float* __restrict v, int64_t n) {
  constexpr float kRound = 12582912.0f;  // 1.5 * 2^23: adding it rounds to an integer
  for (int64_t i = 0; i < n; ++i) {
    const float x = std::min(std::max(v[i], -87.0f), 88.0f);
    const float k = (x * 1.44269504088896341f + kRound) - kRound;
    const float r = (x - k * 0.693359375f) - k * -2.12194440e-4f;
    float p = 1.9875691500e-4f;
    p = p * r + 1.3981999507e-3f;
    p = p * r + 8.3334519073e-3f;
    p = p * r + 4.1665795894e-2f;
    p = p * r + 1.6666665459e-1f;
    p = p * r + 5.0000001201e-1f;
    p = p * (r * r) + r + 1.0f;
    const uint32_t bits = static_cast<uint32_t>(static_cast<int32_t>(k) + 127) << 23;
    float scale;
    std::memcpy(&scale, &bits, sizeof scale);
    v[i] = p * scale;
  }
}

LOFLAT_INLINE float LaneMax(const float* __restrict x, int64_t n) {
  float lanes[kLanes];
  std::fill(lanes, lanes + kLanes, kNegInf);
  const int64_t whole = n - n % kLanes;
  for (int64_t j = 0; j < whole; j += kLanes) {
    for (int64_t u = 0; u < kLanes; ++u) lanes[u] = lanes[u] > x[j + u] ? lanes[u] : x[j + u];
  }
  for (int64_t j = whole; j < n; ++j) lanes[0] = lanes[0] > x[j] ? lanes[0] : x[j];
  return *std::max_element(lanes, lanes + kLanes);
}

void AppendCandidates(const float* s, int64_t cols, float lse, int64_t row,
                      const CandidateSink& sink) {
  const float floor = lse + sink.log_floor;
  for (int64_t j = 0; j < cols; ++j) {
    if (s[j] > floor) sink.out->push_back({sink.first_row + row, j, s[j]});
  }
}

LOFLAT_MULTIVERSION void PortableAccumulateDualLse(const float* sim, int64_t rows, int64_t cols,
                                                   float* row_lse, ColumnLseState columns,
                                                   float* scratch,
                                                   const CandidateSink* candidates) {
  float* __restrict col_max = columns.max;
  float* __restrict col_sum = columns.sum;
  float* __restrict step_max = scratch;
  float* __restrict buf = scratch + cols;
  for (int64_t r0 = 0; r0 < rows; r0 += kRowStep) {
    const int64_t r1 = std::min(rows, r0 + kRowStep);
    // New running column maxima; the sums so far are rescaled to them (e^-inf from the initial
    // state is clamped to e^-87, times a sum of 0).
    std::copy(col_max, col_max + cols, step_max);
    for (int64_t r = r0; r < r1; ++r) {
      const float* __restrict s = sim + r * cols;
      for (int64_t j = 0; j < cols; ++j) step_max[j] = step_max[j] > s[j] ? step_max[j] : s[j];
    }
    for (int64_t j = 0; j < cols; ++j) buf[j] = col_max[j] - step_max[j];
    ExpBody(buf, cols);
    for (int64_t j = 0; j < cols; ++j) {
      col_sum[j] *= buf[j];
      col_max[j] = step_max[j];
    }
    for (int64_t r = r0; r < r1; ++r) {
      const float* __restrict s = sim + r * cols;
      const float m = LaneMax(s, cols);
      for (int64_t j = 0; j < cols; ++j) buf[j] = s[j] - m;
      ExpBody(buf, cols);
      row_lse[r] = m + std::log(LaneSum(buf, cols));
      if (candidates) AppendCandidates(s, cols, row_lse[r], r, *candidates);
      for (int64_t j = 0; j < cols; ++j) buf[j] = s[j] - col_max[j];
      ExpBody(buf, cols);
      for (int64_t j = 0; j < cols; ++j) col_sum[j] += buf[j];
    }
  }
}

constexpr KernelVariants<void(const float*, int64_t, int64_t, float*, ColumnLseState, float*,
                              const CandidateSink*)>
    kAccumulateDualLse{&PortableAccumulateDualLse,
                       LOFLAT_AVX512_VARIANT(avx512::AccumulateDualLse)};

}  // namespace

LOFLAT_MULTIVERSION void ExpInPlace(float* x, int64_t n) {
  ExpBody(x, n);
}

void AccumulateDualLse(const float* sim, int64_t rows, int64_t cols, float* row_lse,
                       ColumnLseState columns, float* scratch, const CandidateSink* candidates) {
  kAccumulateDualLse(sim, rows, cols, row_lse, columns, scratch, candidates);
}

void MergeColumnLse(ColumnLseState from, int64_t cols, ColumnLseState into) {
  for (int64_t j = 0; j < cols; ++j) {
    const float m = std::max(into.max[j], from.max[j]);
    if (m == kNegInf) continue;
    into.sum[j] = into.sum[j] * std::exp(into.max[j] - m) + from.sum[j] * std::exp(from.max[j] - m);
    into.max[j] = m;
  }
}

void FinishColumnLse(ColumnLseState state, int64_t cols, float* out) {
  for (int64_t j = 0; j < cols; ++j) out[j] = state.max[j] + std::log(state.sum[j]);
}

void MergeColumnMax(const float* from, int64_t cols, float* into) {
  for (int64_t j = 0; j < cols; ++j) into[j] = std::max(into[j], from[j]);
}

LOFLAT_MULTIVERSION void LogConfidenceMaxima(const float* sim, int64_t rows, int64_t cols,
                                             const float* row_lse, const float* col_lse,
                                             float* row_max, int64_t* row_argmax, float* col_max,
                                             float* scratch) {
  float* __restrict cmax = col_max;
  float* __restrict buf = scratch;
  for (int64_t r = 0; r < rows; ++r) {
    const float* __restrict s = sim + r * cols;
    const float offset = row_lse[r];
    // 2 sim is exact, so the value is the same whether or not the compiler fuses the first
    // subtraction into a multiply-add: row and column maxima compare equal where they meet.
    for (int64_t j = 0; j < cols; ++j) {
      const float v = (2.0f * s[j] - col_lse[j]) - offset;
      buf[j] = v;
      cmax[j] = cmax[j] > v ? cmax[j] : v;
    }
    const float m = LaneMax(buf, cols);
    int64_t arg = 0;
    while (arg < cols && !(buf[arg] == m)) ++arg;
    row_max[r] = m;
    row_argmax[r] = arg < cols ? arg : -1;  // -1: no finite maximum (NaN input)
  }
}

}  // namespace loflat
