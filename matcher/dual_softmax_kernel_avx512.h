// AVX-512 variants of dual_softmax_kernel.h's exponential pass, with the same contracts; the
// dispatch there calls them only where CpuHasAvx512().
#pragma once

#include <cstdint>
#include <vector>

#include "matcher/dual_softmax_kernel.h"

namespace loflat::avx512 {

void AccumulateDualLse(const float* sim, int64_t rows, int64_t cols, float* row_lse,
                       ColumnLseState columns, float* scratch, const CandidateSink* candidates);

}  // namespace loflat::avx512
