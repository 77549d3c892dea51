#include "kernels/bf16_conversion.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <vector>

#include "kernels/bf16_bits.h"
#include "kernels/kernel_multiversion.h"

namespace loflat {
namespace {

// Elements per parallel task: big enough to amortise the task, small enough for both cores.
constexpr int64_t kGrain = int64_t{1} << 15;

LOFLAT_MULTIVERSION void Bf16ToFloat(const uint16_t* __restrict in, int64_t n,
                                     float* __restrict out) {
  for (int64_t i = 0; i < n; ++i) out[i] = Bf16BitsToFloat(in[i]);
}

LOFLAT_MULTIVERSION void FloatToBf16(const float* __restrict in, int64_t n,
                                     uint16_t* __restrict out) {
  for (int64_t i = 0; i < n; ++i) out[i] = FloatToBf16Bits(in[i]);
}

template <typename In, typename Out>
void ConvertRun(const In* in, int64_t n, Out* out) {
  if constexpr (std::is_same_v<In, uint16_t>) {
    Bf16ToFloat(in, n, out);
  } else {
    FloatToBf16(in, n, out);
  }
}

// Converts x into a new tensor of `type`; In/Out are the storage types (uint16_t for bf16).
template <typename In, typename Out>
torch::Tensor Convert(const torch::Tensor& x, torch::ScalarType type) {
  if (x.is_non_overlapping_and_dense()) {
    // One run over the storage; empty_like keeps the strides.
    torch::Tensor out = torch::empty_like(x, x.options().dtype(type), at::MemoryFormat::Preserve);
    const auto* in = static_cast<const In*>(x.data_ptr());
    auto* o = static_cast<Out*>(out.data_ptr());
    at::parallel_for(0, x.numel(), kGrain, [&](int64_t begin, int64_t end) {
      ConvertRun(in + begin, end - begin, o + begin);
    });
    return out;
  }
  if (x.dim() == 0 || x.stride(-1) != 1 || x.dim() > 4) return x.to(type);
  // Rows of the innermost dimension, at offsets from the leading strides.
  const int64_t width = x.size(-1), rows = x.numel() / std::max<int64_t>(width, 1);
  torch::Tensor out = torch::empty(x.sizes(), x.options().dtype(type));
  if (rows == 0 || width == 0) return out;
  std::vector<int64_t> sizes(x.sizes().begin(), x.sizes().end() - 1);
  std::vector<int64_t> strides(x.strides().begin(), x.strides().end() - 1);
  const auto* in = static_cast<const In*>(x.data_ptr());
  auto* o = static_cast<Out*>(out.data_ptr());
  const int64_t grain_rows = std::max<int64_t>(1, kGrain / width);
  at::parallel_for(0, rows, grain_rows, [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      int64_t offset = 0, rest = r;
      for (int64_t d = static_cast<int64_t>(sizes.size()) - 1; d >= 0; --d) {
        offset += (rest % sizes[d]) * strides[d];
        rest /= sizes[d];
      }
      ConvertRun(in + offset, width, o + r * width);
    }
  });
  return out;
}

}  // namespace

torch::Tensor ToFloat32(const torch::Tensor& x) {
  if (x.scalar_type() == torch::kFloat32) return x;
  if (x.scalar_type() != torch::kBFloat16 || !x.device().is_cpu()) return x.to(torch::kFloat32);
  return Convert<uint16_t, float>(x, torch::kFloat32);
}

torch::Tensor ToBFloat16(const torch::Tensor& x) {
  if (x.scalar_type() == torch::kBFloat16) return x;
  if (x.scalar_type() != torch::kFloat32 || !x.device().is_cpu()) return x.to(torch::kBFloat16);
  return Convert<float, uint16_t>(x, torch::kBFloat16);
}

torch::Tensor ConvertTo(const torch::Tensor& x, torch::ScalarType type) {
  if (type == torch::kFloat32) return ToFloat32(x);
  if (type == torch::kBFloat16) return ToBFloat16(x);
  return x.to(type);
}

}  // namespace loflat
