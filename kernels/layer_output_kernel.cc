#include "kernels/layer_output_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernels/bf16_bits.h"
#include "kernels/bf16_narrowing.h"
#include "kernels/kernel_multiversion.h"
#include "kernels/layer_norm_kernel.h"
#include "kernels/matrix_product.h"
#include "kernels/row_layout.h"

namespace loflat {
namespace {

[[noreturn]] void Fail(const std::string& what) {
  throw std::invalid_argument("FusedLayerOutput: " + what);
}

// acc = max(acc + hx, 0), rows of c; hx float32 or bf16 bits.
inline float HxValue(float v) {
  return v;
}
inline float HxValue(uint16_t v) {
  return Bf16BitsToFloat(v);
}
template <typename Hx>
LOFLAT_INLINE void AddReluRowsBody(float* __restrict acc, const Hx* __restrict hx,
                                   int64_t hx_stride, int64_t rows, int64_t c) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t j = 0; j < c; ++j) {
      acc[r * c + j] = std::max(acc[r * c + j] + HxValue(hx[r * hx_stride + j]), 0.0f);
    }
  }
}
LOFLAT_MULTIVERSION void AddReluRows(float* acc, const uint16_t* hx, int64_t hx_stride,
                                     int64_t rows, int64_t c) {
  AddReluRowsBody(acc, hx, hx_stride, rows, c);
}
LOFLAT_MULTIVERSION void AddReluRows(float* acc, const float* hx, int64_t hx_stride, int64_t rows,
                                     int64_t c) {
  AddReluRowsBody(acc, hx, hx_stride, rows, c);
}

const uint16_t* Bits(const torch::Tensor& t) {
  return static_cast<const uint16_t*>(t.data_ptr());
}

void PrefetchRows(const void* data, int64_t stride_bytes, int64_t row_bytes, int64_t rows) {
  const char* p = static_cast<const char*>(data);
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t b = 0; b < row_bytes; b += 64) __builtin_prefetch(p + r * stride_bytes + b, 0, 3);
  }
}

void CheckRows(const torch::Tensor& t, const char* name, int64_t channels) {
  if (t.dim() < 1 || t.size(-1) != channels) {
    Fail(std::string(name) + " must be [..., " + std::to_string(channels) + "]");
  }
  if (!UniformRows(t)) {
    Fail(std::string(name) + "'s channels must be contiguous and its rows at one stride");
  }
}

}  // namespace

LayerOutputBlock::LayerOutputBlock(const LayerOutputWeights& w) : w_(w) {
  for (const torch::Tensor* filter : {&w.merge, &w.mlp_m, &w.mlp2}) {
    if (!filter->defined() || filter->scalar_type() != torch::kBFloat16 ||
        !filter->is_contiguous() || filter->dim() < 2) {
      Fail("the product filters must be contiguous bf16 [out, in, ...]");
    }
  }
  c_ = w.merge.size(0);
  hidden_ = w.mlp_m.size(0);
  if (w.merge.size(1) != c_ || w.mlp_m.size(1) != c_ || w.mlp2.size(0) != c_ ||
      w.mlp2.size(1) != hidden_) {
    Fail("merge [C, C], mlp_m [H, C] and mlp2 [C, H] do not fit together");
  }
  for (const torch::Tensor* p : {&w.norm1_weight, &w.norm1_bias, &w.norm2_weight, &w.norm2_bias}) {
    if (!p->defined() || p->numel() != c_) Fail("the LayerNorms need C values");
  }
  const auto params = [](const torch::Tensor& t) {
    return t.to(torch::kFloat32).contiguous().view({-1});
  };
  n1w_ = params(w.norm1_weight);
  n1b_ = params(w.norm1_bias);
  n2w_ = params(w.norm2_weight);
  n2b_ = params(w.norm2_bias);
}

LayerOutputBlock::Scratch::Scratch(const LayerOutputBlock& block, int64_t rows)
    : rows_(rows),
      acc_(static_cast<size_t>(rows * std::max(block.c_, block.hidden_))),
      norm_(static_cast<size_t>(2 * block.c_)),
      message_(static_cast<size_t>(rows * block.c_)),
      hidden_(static_cast<size_t>(rows * block.hidden_)) {}

void LayerOutputBlock::Run(const uint16_t* a, int64_t lda, const float* hx, int64_t hx_stride,
                           const float* x, int64_t x_stride, int64_t n, float* out,
                           Scratch& scratch) const {
  RunRows(a, lda, hx, hx_stride, x, x_stride, n, out, scratch);
}

void LayerOutputBlock::Run(const uint16_t* a, int64_t lda, const uint16_t* hx, int64_t hx_stride,
                           const float* x, int64_t x_stride, int64_t n, float* out,
                           Scratch& scratch) const {
  RunRows(a, lda, hx, hx_stride, x, x_stride, n, out, scratch);
}

template <typename Hx>
void LayerOutputBlock::RunRows(const uint16_t* a, int64_t lda, const Hx* hx, int64_t hx_stride,
                               const float* x, int64_t x_stride, int64_t n, float* out,
                               Scratch& scratch) const {
  if (n > scratch.rows_) Fail("a block has more rows than its scratch");
  const int64_t c = c_, hidden = hidden_;
  // LN over the block's float32 product rows (c wide), into out_rows.
  const auto norm_rows = [c](const float* in, const float* residual, int64_t residual_stride,
                             const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                             void* out_rows, bool out_bf16) {
    return LayerNormRows{in,
                         c,
                         residual,
                         residual_stride,
                         weight.data_ptr<float>(),
                         bias.data_ptr<float>(),
                         static_cast<float>(eps),
                         out_rows,
                         c,
                         false,
                         false,
                         out_bf16};
  };
  float* const acc = scratch.acc_.data();
  GemmNTBf16(a, Bits(w_.merge), n, c, c, acc, lda);
  NormaliseLayerNormRows(
      norm_rows(acc, nullptr, 0, n1w_, n1b_, w_.norm1_eps, scratch.message_.data(), true), 0, n,
      scratch.norm_.data());
  GemmNTBf16(scratch.message_.data(), Bits(w_.mlp_m), n, hidden, c, acc);
  AddReluRows(acc, hx, hx_stride, n, hidden);
  NarrowRowsToBf16(acc, hidden, n, hidden, scratch.hidden_.data(), hidden);
  GemmNTBf16(scratch.hidden_.data(), Bits(w_.mlp2), n, c, hidden, acc);
  NormaliseLayerNormRows(norm_rows(acc, x, x_stride, n2w_, n2b_, w_.norm2_eps, out, false), 0, n,
                         scratch.norm_.data());
}

torch::Tensor FusedLayerOutput(const torch::Tensor& attended, const torch::Tensor& hx,
                               const torch::Tensor& x, const LayerOutputWeights& w,
                               const torch::Tensor& out_in) {
  RECORD_FUNCTION("loflat::FusedLayerOutput", std::vector<c10::IValue>({x}));
  const LayerOutputBlock layer(w);
  const int64_t c = layer.channels(), hidden = layer.hidden();
  CheckRows(attended, "attended", c);
  CheckRows(hx, "hx", hidden);
  CheckRows(x, "x", c);
  if (attended.scalar_type() != torch::kFloat32 && attended.scalar_type() != torch::kBFloat16) {
    Fail("attended must be float32 or bf16");
  }
  if (hx.scalar_type() != torch::kBFloat16) Fail("hx must be bf16");
  if (x.scalar_type() != torch::kFloat32) Fail("x must be float32");
  if (attended.sizes().slice(0, attended.dim() - 1) != x.sizes().slice(0, x.dim() - 1) ||
      hx.sizes().slice(0, hx.dim() - 1) != x.sizes().slice(0, x.dim() - 1)) {
    Fail("attended, hx and x must have the same leading sizes");
  }
  if (out_in.defined() && (out_in.sizes() != x.sizes() || out_in.scalar_type() != torch::kFloat32 ||
                           !out_in.is_contiguous())) {
    Fail("out must be contiguous float32 of x's shape");
  }
  torch::Tensor out = out_in.defined() ? out_in : torch::empty(x.sizes(), x.options());
  const int64_t rows = x.numel() / c;
  if (rows == 0) return out;

  const bool attended_bf16 = attended.scalar_type() == torch::kBFloat16;
  const int64_t a_stride = RowStride(attended), hx_stride = RowStride(hx), x_stride = RowStride(x);
  const int64_t block = BalancedBlockRows(rows);
  const int64_t blocks = (rows + block - 1) / block;
  at::parallel_for(0, blocks, 1, [&](int64_t first, int64_t last) {
    LayerOutputBlock::Scratch scratch(layer, block);
    std::vector<uint16_t> a16(attended_bf16 ? 0 : static_cast<size_t>(block * c));
    for (int64_t k = first; k < last; ++k) {
      const int64_t begin = k * block, n = std::min(rows, begin + block) - begin;
      // The epilogues' rows from memory (hx, the residual) are requested now so that they
      // arrive while the products run instead of stalling the add + ReLU and LN2.
      PrefetchRows(Bits(hx) + begin * hx_stride, hx_stride * 2, hidden * 2, n);
      PrefetchRows(x.data_ptr<float>() + begin * x_stride, x_stride * 4, c * 4, n);
      const uint16_t* a = a16.data();
      int64_t lda = c;
      if (attended_bf16) {
        a = Bits(attended) + begin * a_stride;
        lda = a_stride;
      } else {
        NarrowRowsToBf16(attended.data_ptr<float>() + begin * a_stride, a_stride, n, c, a16.data(),
                         c);
      }
      layer.Run(a, lda, Bits(hx) + begin * hx_stride, hx_stride,
                x.data_ptr<float>() + begin * x_stride, x_stride, n,
                out.data_ptr<float>() + begin * c, scratch);
    }
  });
  return out;
}

}  // namespace loflat
