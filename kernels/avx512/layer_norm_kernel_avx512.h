// AVX-512 variant of FusedLayerNorm's row loop (NormaliseLayerNormRows, layer_norm_kernel.h),
// same contract: GCC's vectorisation of the portable loop runs far below the memory's copy rate.
#pragma once

#include <cstdint>

#include "kernels/layer_norm_rows.h"

namespace loflat::avx512 {

// Rows [begin, end); buf holds c floats.
void NormaliseRows(const LayerNormRows& a, int64_t begin, int64_t end, float* buf);

}  // namespace loflat::avx512
