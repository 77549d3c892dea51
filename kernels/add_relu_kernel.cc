#include "kernels/add_relu_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernels/bf16_bits.h"
#include "kernels/kernel_multiversion.h"
#include "kernels/row_layout.h"

namespace loflat {
namespace {

[[noreturn]] void Fail(const std::string& what) {
  throw std::invalid_argument("AddReluInPlace: " + what);
}

LOFLAT_MULTIVERSION void AddReluRows(float* x, const float* y, int64_t y_stride, int64_t c,
                                     int64_t begin, int64_t end) {
  for (int64_t r = begin; r < end; ++r) {
    float* xr = x + r * c;
    const float* yr = y + r * y_stride;
    for (int64_t j = 0; j < c; ++j) xr[j] = std::max(xr[j] + yr[j], 0.0f);
  }
}

LOFLAT_MULTIVERSION void AddReluRows(uint16_t* x, const uint16_t* y, int64_t y_stride, int64_t c,
                                     int64_t begin, int64_t end) {
  for (int64_t r = begin; r < end; ++r) {
    uint16_t* xr = x + r * c;
    const uint16_t* yr = y + r * y_stride;
    for (int64_t j = 0; j < c; ++j) {
      // Rounded first, then clamped, as add_ followed by relu_ (rounding keeps the sign);
      // negative sums and -0 become +0.
      const uint16_t sum = FloatToBf16Bits(Bf16BitsToFloat(xr[j]) + Bf16BitsToFloat(yr[j]));
      xr[j] = (sum & 0x8000u) ? uint16_t{0} : sum;
    }
  }
}

}  // namespace

void AddReluInPlace(torch::Tensor& x, const torch::Tensor& y) {
  RECORD_FUNCTION("loflat::AddReluInPlace", std::vector<c10::IValue>());
  if (x.dim() < 1 || !x.is_contiguous()) Fail("x must be contiguous");
  if (x.scalar_type() != torch::kFloat32 && x.scalar_type() != torch::kBFloat16) {
    Fail("x must be float32 or bf16");
  }
  if (y.sizes() != x.sizes() || y.scalar_type() != x.scalar_type()) {
    Fail("y must have x's shape and dtype");
  }
  if (!UniformRows(y)) Fail("y's channels must be contiguous and its rows at one stride");
  const int64_t c = x.size(-1), rows = c > 0 ? x.numel() / c : 0;
  const int64_t y_stride = RowStride(y);
  at::parallel_for(0, rows, 64, [&](int64_t begin, int64_t end) {
    if (x.scalar_type() == torch::kBFloat16) {
      AddReluRows(static_cast<uint16_t*>(x.data_ptr()), static_cast<const uint16_t*>(y.data_ptr()),
                  y_stride, c, begin, end);
    } else {
      AddReluRows(x.data_ptr<float>(), y.data_ptr<float>(), y_stride, c, begin, end);
    }
  });
}

}  // namespace loflat
