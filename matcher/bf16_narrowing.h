// Float32 rows narrowed to bf16 bits inside the kernels that hold them in cache (the blocked bf16
// products and the fused layer output), on the calling thread.
//
// On CPUs with AVX512-BF16 (those that run the bf16 path) by vcvtne2ps2bf16, 32 values per
// instruction: the generic rounding (FloatToBf16Bits, which GCC vectorises into about ten
// instructions per 16 values) cost 2.2 of a 11 ms bf16 product of 9600 x 256 x 1280 here.
#pragma once

#include <cstdint>

namespace loflat {

// out[r * out_stride + j] = bf16(in[r * in_stride + j]) for r < rows, j < c: round to nearest
// even, NaN stays NaN. The AVX512-BF16 variant reads float32 subnormals (|x| < 2^-126) as zero,
// as that instruction does; FloatToBf16Bits keeps them.
void NarrowRowsToBf16(const float* in, int64_t in_stride, int64_t rows, int64_t c, uint16_t* out,
                      int64_t out_stride);

}  // namespace loflat
