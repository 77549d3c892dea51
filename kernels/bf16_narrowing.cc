#include "kernels/bf16_narrowing.h"

#include "kernels/avx512/bf16_narrowing_avx512.h"
#include "kernels/bf16_bits.h"
#include "kernels/dispatch.h"
#include "kernels/kernel_multiversion.h"

namespace loflat {
namespace {

LOFLAT_MULTIVERSION void PortableNarrowRows(const float* in, int64_t in_stride, int64_t rows,
                                            int64_t c, uint16_t* out, int64_t out_stride) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t j = 0; j < c; ++j)
      out[r * out_stride + j] = FloatToBf16Bits(in[r * in_stride + j]);
  }
}

constexpr KernelVariants<void(const float*, int64_t, int64_t, int64_t, uint16_t*, int64_t)>
    kNarrowRows{&PortableNarrowRows, nullptr, LOFLAT_AVX512_VARIANT(avx512::NarrowRowsToBf16)};

}  // namespace

void NarrowRowsToBf16(const float* in, int64_t in_stride, int64_t rows, int64_t c, uint16_t* out,
                      int64_t out_stride) {
  kNarrowRows(in, in_stride, rows, c, out, out_stride);
}

}  // namespace loflat
