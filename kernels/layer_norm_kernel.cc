#include "kernels/layer_norm_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernels/avx512/layer_norm_kernel_avx512.h"
#include "kernels/bf16_bits.h"
#include "kernels/dispatch.h"
#include "kernels/kernel_multiversion.h"
#include "kernels/lane_sum.h"
#include "kernels/layer_norm_rows.h"
#include "kernels/row_layout.h"

namespace loflat {
namespace {

[[noreturn]] void Fail(const std::string& what) {
  throw std::invalid_argument("FusedLayerNorm: " + what);
}

bool Supported(torch::ScalarType t) {
  return t == torch::kFloat32 || t == torch::kBFloat16;
}

torch::Tensor Rows(const torch::Tensor& t) {
  return UniformRows(t) ? t : t.contiguous();
}

template <typename T>
LOFLAT_INLINE void Load(const T* __restrict in, int64_t c, float* __restrict out) {
  for (int64_t j = 0; j < c; ++j) out[j] = LoadAsFloat(in, j);
}

template <typename T>
LOFLAT_INLINE void Store(const float* __restrict in, int64_t c, T* __restrict out) {
  for (int64_t j = 0; j < c; ++j) StoreFromFloat(out, j, in[j]);
}

// Partial results as in LaneSum (lane_sum.h), which GCC vectorises.
constexpr int64_t kLanes = 16;

LOFLAT_INLINE float SquaredDeviations(const float* __restrict x, int64_t c, float mean) {
  float lanes[kLanes] = {};
  const int64_t whole = c - c % kLanes;
  for (int64_t j = 0; j < whole; j += kLanes) {
    for (int64_t u = 0; u < kLanes; ++u) {
      const float d = x[j + u] - mean;
      lanes[u] += d * d;
    }
  }
  for (int64_t j = whole; j < c; ++j) {
    const float d = x[j] - mean;
    lanes[0] += d * d;
  }
  float s = 0.0f;
  for (int64_t u = 0; u < kLanes; ++u) s += lanes[u];
  return s;
}

// Rows [begin, end): two passes over a float row buffer (mean, then the squared deviations,
// which is exact where E[x^2] - mean^2 cancels).
template <typename In, typename Res, typename Out>
LOFLAT_INLINE void NormaliseRowsBody(const LayerNormRows& a, int64_t begin, int64_t end, float* buf,
                                     float* res) {
  const int64_t c = a.c;
  const float inv_c = 1.0f / static_cast<float>(c);
  for (int64_t r = begin; r < end; ++r) {
    Load(static_cast<const In*>(a.x) + r * a.x_stride, c, buf);
    const float mean = LaneSum(buf, c) * inv_c;
    const float inv_std = 1.0f / std::sqrt(SquaredDeviations(buf, c, mean) * inv_c + a.eps);
    for (int64_t j = 0; j < c; ++j) buf[j] = (buf[j] - mean) * inv_std * a.weight[j] + a.bias[j];
    if (a.residual != nullptr) {
      Load(static_cast<const Res*>(a.residual) + r * a.residual_stride, c, res);
      for (int64_t j = 0; j < c; ++j) buf[j] += res[j];
    }
    Store(buf, c, static_cast<Out*>(a.out) + r * c);
  }
}

#define LOFLAT_LAYER_NORM_VARIANT(Name, In, Res, Out)                                           \
  LOFLAT_MULTIVERSION void Name(const LayerNormRows& a, int64_t begin, int64_t end, float* buf, \
                                float* res) {                                                   \
    NormaliseRowsBody<In, Res, Out>(a, begin, end, buf, res);                                   \
  }
LOFLAT_LAYER_NORM_DTYPES(LOFLAT_LAYER_NORM_VARIANT)

using RowsFunction = void (*)(const LayerNormRows&, int64_t, int64_t, float*, float*);

// The portable row loop of a.x's, the residual's and the output's dtypes; buf holds 2 * a.c
// floats.
void PortableNormaliseRows(const LayerNormRows& a, int64_t begin, int64_t end, float* buf) {
  static constexpr RowsFunction kTable[8] = LOFLAT_LAYER_NORM_TABLE;
  kTable[LayerNormVariant(a)](a, begin, end, buf, buf + a.c);
}

constexpr KernelVariants<void(const LayerNormRows&, int64_t, int64_t, float*)> kNormaliseRows{
    &PortableNormaliseRows, LOFLAT_AVX512_VARIANT(avx512::NormaliseRows)};

}  // namespace

void NormaliseLayerNormRows(const LayerNormRows& a, int64_t begin, int64_t end, float* buf) {
  kNormaliseRows(a, begin, end, buf);
}

torch::Tensor FusedLayerNorm(const torch::Tensor& x_in, const torch::Tensor& weight_in,
                             const torch::Tensor& bias_in, double eps, torch::ScalarType out_type,
                             const torch::Tensor& residual_in) {
  RECORD_FUNCTION("loflat::FusedLayerNorm", std::vector<c10::IValue>({x_in}));
  if (x_in.dim() < 1 || x_in.size(-1) == 0) Fail("x must be [..., C] with C > 0");
  if (!x_in.device().is_cpu()) Fail("x must be on the CPU");
  if (!Supported(x_in.scalar_type()) || !Supported(out_type))
    Fail("x and the output must be float32 or bf16");
  const int64_t c = x_in.size(-1);
  if (weight_in.numel() != c || bias_in.numel() != c) Fail("weight and bias need C values");
  if (!(eps >= 0.0)) Fail("eps must be >= 0");
  if (residual_in.defined()) {
    if (residual_in.sizes() != x_in.sizes()) Fail("residual must have x's shape");
    if (!Supported(residual_in.scalar_type())) Fail("residual must be float32 or bf16");
  }
  const torch::Tensor x = Rows(x_in);
  const torch::Tensor residual = residual_in.defined() ? Rows(residual_in) : torch::Tensor();
  const torch::Tensor weight = weight_in.to(torch::kFloat32).contiguous().view({-1});
  const torch::Tensor bias = bias_in.to(torch::kFloat32).contiguous().view({-1});
  torch::Tensor out = torch::empty(x_in.sizes(), x_in.options().dtype(out_type));
  const int64_t rows = x.numel() / c;
  if (rows == 0) return out;

  const LayerNormRows args{x.data_ptr(),
                           RowStride(x),
                           residual.defined() ? residual.data_ptr() : nullptr,
                           residual.defined() ? RowStride(residual) : 0,
                           weight.data_ptr<float>(),
                           bias.data_ptr<float>(),
                           static_cast<float>(eps),
                           out.data_ptr(),
                           c,
                           x.scalar_type() == torch::kBFloat16,
                           residual.defined() && residual.scalar_type() == torch::kBFloat16,
                           out_type == torch::kBFloat16};
  const int64_t grain = std::max<int64_t>(1, 16384 / c);
  at::parallel_for(0, rows, grain, [&](int64_t begin, int64_t end) {
    std::vector<float> buf(static_cast<size_t>(2 * c));
    NormaliseLayerNormRows(args, begin, end, buf.data());
  });
  return out;
}

}  // namespace loflat
