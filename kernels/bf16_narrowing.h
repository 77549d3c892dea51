// Float32 rows narrowed to bf16 bits inside the kernels that hold them in cache (the blocked bf16
// products and the fused layer output), on the calling thread; with an AVX512-BF16 variant
// (kernels/dispatch.h) for the CPUs that run the bf16 path, where the generic rounding is a
// noticeable share of a bf16 product's time.
#pragma once

#include <cstdint>

namespace loflat {

// out[r * out_stride + j] = bf16(in[r * in_stride + j]) for r < rows, j < c: round to nearest
// even, NaN stays NaN. The AVX512-BF16 variant reads float32 subnormals (|x| < 2^-126) as zero,
// as that instruction does; FloatToBf16Bits keeps them.
void NarrowRowsToBf16(const float* in, int64_t in_stride, int64_t rows, int64_t c, uint16_t* out,
                      int64_t out_stride);

}  // namespace loflat
