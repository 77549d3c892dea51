#include "kernels/elu_feature_map.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <string>
#include <vector>

#include "kernels/avx512/elu_feature_map_avx512.h"
#include "kernels/bf16_bits.h"
#include "kernels/dispatch.h"
#include "kernels/dual_softmax_kernel.h"
#include "kernels/kernel_multiversion.h"
#include "kernels/linear_attention_inputs.h"
#include "kernels/linear_attention_kernel.h"

namespace loflat {
namespace {

template <typename T>
LOFLAT_INLINE void EluPlusOneBody(const T* __restrict x, int64_t c, float* __restrict out) {
  for (int64_t j = 0; j < c; ++j) out[j] = std::min(LoadAsFloat(x, j), 0.0f);
  ExpInPlace(out, c);
  for (int64_t j = 0; j < c; ++j) {
    const float v = LoadAsFloat(x, j);
    out[j] = v > 0.0f ? v + 1.0f : out[j];
  }
}
LOFLAT_MULTIVERSION void PortableEluPlusOneToken(const float* x, int64_t c, float* out) {
  EluPlusOneBody(x, c, out);
}
LOFLAT_MULTIVERSION void PortableEluPlusOneToken(const uint16_t* x, int64_t c, float* out) {
  EluPlusOneBody(x, c, out);
}

LOFLAT_MULTIVERSION void PortableEluPlusOneInPlace(float* __restrict x, int64_t n,
                                                   float* __restrict scratch) {
  for (int64_t i = 0; i < n; ++i) scratch[i] = std::min(x[i], 0.0f);
  ExpInPlace(scratch, n);
  for (int64_t i = 0; i < n; ++i) x[i] = x[i] > 0.0f ? x[i] + 1.0f : scratch[i];
}

constexpr KernelVariants<void(const float*, int64_t, float*)> kEluPlusOneFloat{
    &PortableEluPlusOneToken, LOFLAT_AVX512_VARIANT(avx512::EluPlusOneToken)};
constexpr KernelVariants<void(const uint16_t*, int64_t, float*)> kEluPlusOneBf16{
    &PortableEluPlusOneToken, LOFLAT_AVX512_VARIANT(avx512::EluPlusOneToken)};
constexpr KernelVariants<void(float*, int64_t, float*)> kEluPlusOneInPlace{
    &PortableEluPlusOneInPlace, LOFLAT_AVX512_VARIANT(avx512::EluPlusOneInPlace)};

// The token loop of a feature map: x [B, N, C] float32 or bf16 with a unit channel stride (any
// other layout or dtype is converted first), mask [B, N] or undefined; map(x_row, out_row) writes
// one valid token's C float32 values, invalid tokens come out zero.
template <typename MapToken>
torch::Tensor MapTokens(const torch::Tensor& x_in, const torch::Tensor& mask_in,
                        const std::string& name, const MapToken& map) {
  using linear_attention::Fail;
  if (x_in.dim() != 3) Fail(name + "x must be [B, N, C]");
  const int64_t batch = x_in.size(0), n = x_in.size(1), c = x_in.size(2);
  if (mask_in.defined() && (mask_in.dim() != 2 || mask_in.size(0) != batch || mask_in.size(1) != n))
    Fail(name + "mask must be [B, N]");
  const bool bf16 = x_in.scalar_type() == torch::kBFloat16 && x_in.stride(2) == 1;
  const torch::Tensor x = bf16 ? x_in : linear_attention::Float32Rows(x_in);
  const torch::Tensor mask =
      mask_in.defined() ? mask_in.to(torch::kBool).contiguous() : torch::Tensor();
  torch::Tensor out = torch::empty(
      {batch, n, c},
      x_in.options().dtype(torch::kFloat32).memory_format(at::MemoryFormat::Contiguous));
  const int64_t xb_stride = x.stride(0), xt_stride = x.stride(1);
  const bool* mp = mask.defined() ? mask.data_ptr<bool>() : nullptr;
  float* op = out.data_ptr<float>();
  const int64_t grain = std::max<int64_t>(1, 16384 / std::max<int64_t>(1, c));
  auto run = [&](const auto* xp) {
    at::parallel_for(0, batch * n, grain, [&](int64_t begin, int64_t end) {
      for (int64_t token = begin; token < end; ++token) {
        float* ot = op + token * c;
        if (mp != nullptr && !mp[token]) {
          std::fill(ot, ot + c, 0.0f);
          continue;
        }
        const int64_t b = token / n, t = token % n;
        map(xp + b * xb_stride + t * xt_stride, ot);
      }
    });
  };
  if (bf16) {
    run(static_cast<const uint16_t*>(x.data_ptr()));
  } else {
    run(x.data_ptr<float>());
  }
  return out;
}

}  // namespace

void EluPlusOneToken(const float* x, int64_t c, float* out) {
  kEluPlusOneFloat(x, c, out);
}

void EluPlusOneToken(const uint16_t* x, int64_t c, float* out) {
  kEluPlusOneBf16(x, c, out);
}

void EluPlusOneInPlace(float* x, int64_t n, float* scratch) {
  kEluPlusOneInPlace(x, n, scratch);
}

torch::Tensor FusedEluFeatureMap(const torch::Tensor& x_in, const torch::Tensor& mask_in) {
  RECORD_FUNCTION("loflat::FusedEluFeatureMap", std::vector<c10::IValue>({x_in}));
  const int64_t c = x_in.dim() == 3 ? x_in.size(2) : 0;
  return MapTokens(x_in, mask_in, "FusedEluFeatureMap: ", [&](const auto* x, float* out) {
    EluPlusOneToken(x, c, out);
  });
}

}  // namespace loflat
