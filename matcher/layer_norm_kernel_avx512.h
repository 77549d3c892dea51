// AVX-512 variant of FusedLayerNorm's row loop (layer_norm_kernel.cc), same contract; called
// only where ActiveKernelIsa() is kAvx512. GCC's vectorisation of the portable loop ran at about
// 18 GB/s on rows that sit in L3, a seventh of this machine's copy rate there.
#pragma once

#include <cstdint>

#include "matcher/layer_norm_rows.h"

namespace loflat::avx512 {

// Rows [begin, end); buf holds c floats.
void NormaliseRows(const LayerNormRows& a, int64_t begin, int64_t end, float* buf);

}  // namespace loflat::avx512
