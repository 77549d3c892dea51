#include "matcher/depthwise_conv_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "matcher/bf16_bits.h"
#include "matcher/kernel_multiversion.h"

namespace loflat {
namespace {

[[noreturn]] void Fail(const std::string& what) {
  throw std::invalid_argument("DepthwiseConvAddInPlace: " + what);
}

// Channels per register block: one AVX-512 vector of floats.
constexpr int64_t kBlock = 16;

struct Problem {
  const void* v;
  int64_t v_batch_stride, v_row_stride;
  float* out;
  const float* taps;  // [k * k, C]: the weights of one tap for all channels, contiguous
  const float* bias;
  int64_t height, width, channels, k;
};

// Channels [c0, c0 + n) of output pixel (y, x) of batch element b, n <= kBlock.
template <typename T, int64_t N>
LOFLAT_INLINE void Pixel(const Problem& p, int64_t b, int64_t y, int64_t x, int64_t c0) {
  const int64_t r = p.k / 2;
  const auto* v = static_cast<const T*>(p.v) + b * p.v_batch_stride + c0;
  float acc[N];
  for (int64_t u = 0; u < N; ++u) acc[u] = p.bias[c0 + u];
  const int64_t i0 = std::max<int64_t>(0, r - y), i1 = std::min(p.k, p.height + r - y);
  const int64_t j0 = std::max<int64_t>(0, r - x), j1 = std::min(p.k, p.width + r - x);
  for (int64_t i = i0; i < i1; ++i) {
    const int64_t row = (y + i - r) * p.width;
    for (int64_t j = j0; j < j1; ++j) {
      const T* src = v + (row + x + j - r) * p.v_row_stride;
      const float* w = p.taps + (i * p.k + j) * p.channels + c0;
      for (int64_t u = 0; u < N; ++u) acc[u] += w[u] * LoadAsFloat(src, u);
    }
  }
  float* o = p.out + ((b * p.height + y) * p.width + x) * p.channels + c0;
  for (int64_t u = 0; u < N; ++u) o[u] += acc[u];
}

// One image row of output pixels; the block of 16 channels stays in registers over the taps.
template <typename T>
LOFLAT_INLINE void Row(const Problem& p, int64_t b, int64_t y) {
  const int64_t whole = p.channels - p.channels % kBlock;
  for (int64_t x = 0; x < p.width; ++x) {
    for (int64_t c0 = 0; c0 < whole; c0 += kBlock) Pixel<T, kBlock>(p, b, y, x, c0);
    for (int64_t c0 = whole; c0 < p.channels; ++c0) Pixel<T, 1>(p, b, y, x, c0);
  }
}

// Overloads rather than a template: target_clones applies to plain functions.
LOFLAT_MULTIVERSION void ImageRow(const float* /*tag*/, const Problem& p, int64_t b, int64_t y) {
  Row<float>(p, b, y);
}
LOFLAT_MULTIVERSION void ImageRow(const uint16_t* /*tag*/, const Problem& p, int64_t b, int64_t y) {
  Row<uint16_t>(p, b, y);
}

}  // namespace

void DepthwiseConvAddInPlace(torch::Tensor& out, const torch::Tensor& v, int64_t height,
                             int64_t width, const torch::Tensor& weight,
                             const torch::Tensor& bias) {
  RECORD_FUNCTION("loflat::DepthwiseConvAddInPlace", std::vector<c10::IValue>());
  if (out.dim() != 3 || out.scalar_type() != torch::kFloat32 || !out.is_contiguous()) {
    Fail("out must be a contiguous float32 [B, H*W, C] tensor");
  }
  const int64_t batch = out.size(0), channels = out.size(2);
  if (height <= 0 || width <= 0 || out.size(1) != height * width) {
    Fail("out has " + std::to_string(out.size(1)) + " rows, not " + std::to_string(height) + " x " +
         std::to_string(width));
  }
  if (v.dim() != 3 || v.sizes() != out.sizes()) Fail("v must have out's shape [B, H*W, C]");
  if (v.scalar_type() != torch::kFloat32 && v.scalar_type() != torch::kBFloat16) {
    Fail("v must be float32 or bf16");
  }
  if (v.stride(2) != 1) Fail("v's channels must be contiguous");
  if (weight.dim() != 4 || weight.size(0) != channels || weight.size(1) != 1 ||
      weight.size(2) != weight.size(3) || weight.size(2) % 2 != 1 ||
      weight.scalar_type() != torch::kFloat32) {
    Fail("weight must be float32 [C, 1, k, k] with k odd");
  }
  if (bias.dim() != 1 || bias.size(0) != channels || bias.scalar_type() != torch::kFloat32) {
    Fail("bias must be float32 [C]");
  }
  const int64_t k = weight.size(2);
  // [k * k, C]: one tap's weights for consecutive channels, as the register blocks read them.
  const torch::Tensor taps = weight.view({channels, k * k}).t().contiguous();
  const torch::Tensor b_c = bias.contiguous();
  const Problem p{v.data_ptr(),
                  v.stride(0),
                  v.stride(1),
                  out.data_ptr<float>(),
                  taps.data_ptr<float>(),
                  b_c.data_ptr<float>(),
                  height,
                  width,
                  channels,
                  k};
  const bool bf16 = v.scalar_type() == torch::kBFloat16;
  at::parallel_for(0, batch * height, 1, [&](int64_t begin, int64_t end) {
    for (int64_t row = begin; row < end; ++row) {
      if (bf16) {
        ImageRow(static_cast<const uint16_t*>(nullptr), p, row / height, row % height);
      } else {
        ImageRow(static_cast<const float*>(nullptr), p, row / height, row % height);
      }
    }
  });
}

}  // namespace loflat
