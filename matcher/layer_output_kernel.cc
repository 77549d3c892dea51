#include "matcher/layer_output_kernel.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "matcher/bf16_bits.h"
#include "matcher/bf16_narrowing.h"
#include "matcher/kernel_multiversion.h"
#include "matcher/layer_norm_kernel.h"
#include "matcher/matrix_product.h"
#include "matcher/row_layout.h"

namespace loflat {
namespace {

[[noreturn]] void Fail(const std::string& what) {
  throw std::invalid_argument("FusedLayerOutput: " + what);
}

// acc = max(acc + hx, 0), rows of c.
LOFLAT_MULTIVERSION void AddReluRows(float* acc, const uint16_t* hx, int64_t hx_stride,
                                     int64_t rows, int64_t c) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t j = 0; j < c; ++j) {
      acc[r * c + j] = std::max(acc[r * c + j] + Bf16BitsToFloat(hx[r * hx_stride + j]), 0.0f);
    }
  }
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

torch::Tensor FusedLayerOutput(const torch::Tensor& attended, const torch::Tensor& hx,
                               const torch::Tensor& x, const LayerOutputWeights& w) {
  RECORD_FUNCTION("loflat::FusedLayerOutput", std::vector<c10::IValue>({x}));
  for (const torch::Tensor* filter : {&w.merge, &w.mlp_m, &w.mlp2}) {
    if (filter->scalar_type() != torch::kBFloat16 || !filter->is_contiguous() ||
        filter->dim() < 2) {
      Fail("the product filters must be contiguous bf16 [out, in, ...]");
    }
  }
  const int64_t c = w.merge.size(0), hidden = w.mlp_m.size(0);
  if (w.merge.size(1) != c || w.mlp_m.size(1) != c || w.mlp2.size(0) != c ||
      w.mlp2.size(1) != hidden) {
    Fail("merge [C, C], mlp_m [H, C] and mlp2 [C, H] do not fit together");
  }
  for (const torch::Tensor* p : {&w.norm1_weight, &w.norm1_bias, &w.norm2_weight, &w.norm2_bias}) {
    if (p->numel() != c) Fail("the LayerNorms need C values");
  }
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
  const auto params = [](const torch::Tensor& t) {
    return t.to(torch::kFloat32).contiguous().view({-1});
  };
  const torch::Tensor n1w = params(w.norm1_weight), n1b = params(w.norm1_bias),
                      n2w = params(w.norm2_weight), n2b = params(w.norm2_bias);
  torch::Tensor out = torch::empty(x.sizes(), x.options());
  const int64_t rows = x.numel() / c;
  if (rows == 0) return out;

  const bool attended_bf16 = attended.scalar_type() == torch::kBFloat16;
  const int64_t a_stride = RowStride(attended), hx_stride = RowStride(hx), x_stride = RowStride(x);
  // LN over a block's float32 product rows (c wide), into out_rows.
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
  const int64_t block = BalancedBlockRows(rows);
  const int64_t blocks = (rows + block - 1) / block;
  at::parallel_for(0, blocks, 1, [&](int64_t first, int64_t last) {
    std::vector<float> acc(static_cast<size_t>(block * std::max(c, hidden)));
    std::vector<float> norm_buf(static_cast<size_t>(2 * c));
    std::vector<uint16_t> a16(attended_bf16 ? 0 : static_cast<size_t>(block * c));
    std::vector<uint16_t> message(static_cast<size_t>(block * c));
    std::vector<uint16_t> hidden16(static_cast<size_t>(block * hidden));
    for (int64_t k = first; k < last; ++k) {
      const int64_t begin = k * block, n = std::min(rows, begin + block) - begin;
      // The epilogues' rows from memory (hx, the residual) are requested now so that they
      // arrive while the products run: their loads stalled the add + ReLU and LN2 (2-5% of this
      // kernel's time at C 256 and 128).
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
      GemmNTBf16(a, Bits(w.merge), n, c, c, acc.data(), lda);
      const LayerNormRows norm1 =
          norm_rows(acc.data(), nullptr, 0, n1w, n1b, w.norm1_eps, message.data(), true);
      NormaliseLayerNormRows(norm1, 0, n, norm_buf.data());
      GemmNTBf16(message.data(), Bits(w.mlp_m), n, hidden, c, acc.data());
      AddReluRows(acc.data(), Bits(hx) + begin * hx_stride, hx_stride, n, hidden);
      NarrowRowsToBf16(acc.data(), hidden, n, hidden, hidden16.data(), hidden);
      GemmNTBf16(hidden16.data(), Bits(w.mlp2), n, c, hidden, acc.data());
      const LayerNormRows norm2 =
          norm_rows(acc.data(), x.data_ptr<float>() + begin * x_stride, x_stride, n2w, n2b,
                    w.norm2_eps, out.data_ptr<float>() + begin * c, false);
      NormaliseLayerNormRows(norm2, 0, n, norm_buf.data());
    }
  });
  return out;
}

}  // namespace loflat
