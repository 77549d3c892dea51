// Vectorised passes of the dual-softmax coarse matching over a block of the similarity matrix
// (`rows` x `cols` floats, row-major). Each call is single-threaded: callers split the rows among
// threads, give each thread its own column state and merge those at the end. The pass that takes
// nearly all the time (AccumulateDualLse, exponentials of every entry) has an AVX-512 variant
// (kernels/dispatch.h), several times faster than GCC's vectorisation of the portable loops.
#pragma once

#include <cstdint>
#include <vector>

namespace loflat {

// e^x in place, to about 2 ulp for x in [-87, 88]; inputs below -87 give e^-87 (1.6e-38) and
// above 88 give e^88, which the callers (sums of e^(x - max)) never reach.
void ExpInPlace(float* x, int64_t n);

// Column log-sum-exps kept online: lse_j = max_j + log(sum_j), with sum_j of e^(sim - max_j).
// Start from max -inf and sum 0.
struct ColumnLseState {
  float* max;
  float* sum;
};

// An entry of the similarity, by row and column of the whole matrix.
struct SimCandidate {
  int64_t row, col;
  float sim;
};

// Where AccumulateDualLse puts the entries with sim > row_lse_i + log_floor (row softmax above
// e^log_floor), in row-major order, rows numbered from first_row.
struct CandidateSink {
  float log_floor;
  int64_t first_row;
  std::vector<SimCandidate>* out;  // appended to
};

// Adds the block to the column state and writes each row's log-sum-exp to row_lse; with
// `candidates`, also appends each row's candidates as soon as its log-sum-exp is known, while
// the row is still in L1, instead of reading the slab once more. scratch holds 2 * cols floats.
void AccumulateDualLse(const float* sim, int64_t rows, int64_t cols, float* row_lse,
                       ColumnLseState columns, float* scratch,
                       const CandidateSink* candidates = nullptr);

// into = into + from (as log-sum-exps), column by column.
void MergeColumnLse(ColumnLseState from, int64_t cols, ColumnLseState into);

// lse_j = max_j + log(sum_j): the state's log-sum-exps, written to out.
void FinishColumnLse(ColumnLseState state, int64_t cols, float* out);

// into_j = max(into_j, from_j): merges the column maxima of LogConfidenceMaxima.
void MergeColumnMax(const float* from, int64_t cols, float* into);

// With log P = 2 sim - row_lse_i - col_lse_j: each row's maximum and the first column holding it,
// and the column maxima merged into col_max (start from -inf). scratch holds cols floats.
void LogConfidenceMaxima(const float* sim, int64_t rows, int64_t cols, const float* row_lse,
                         const float* col_lse, float* row_max, int64_t* row_argmax, float* col_max,
                         float* scratch);

}  // namespace loflat
