// AVX512-BF16 variant of NarrowRowsToBf16 (bf16_narrowing.h), same contract: vcvtne2ps2bf16
// narrows 32 values per instruction, where the portable rounding takes about ten per 16 values.
#pragma once

#include <cstdint>

namespace loflat::avx512 {

void NarrowRowsToBf16(const float* in, int64_t in_stride, int64_t rows, int64_t c, uint16_t* out,
                      int64_t out_stride);

}  // namespace loflat::avx512
