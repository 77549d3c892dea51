// AVX-512 variant of dual_softmax_kernel.h's exponential pass, with the same contract.
#pragma once

#include <cstdint>
#include <vector>

#include "kernels/dual_softmax_kernel.h"

namespace loflat::avx512 {

void AccumulateDualLse(const float* sim, int64_t rows, int64_t cols, float* row_lse,
                       ColumnLseState columns, float* scratch, const CandidateSink* candidates);

}  // namespace loflat::avx512
