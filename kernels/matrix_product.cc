#include "kernels/matrix_product.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernels/bf16_conversion.h"
#include "kernels/bf16_narrowing.h"
#include "kernels/row_layout.h"

// Exported by libdnnl2 (DNNL_API, oneDNN 2.x: row-major C := alpha op(A) op(B) + beta C; the
// bf16 arguments are dnnl's bfloat16_t, a 16-bit value) but not declared by its 2.6 headers.
extern "C" int dnnl_gemm_bf16bf16f32(char transa, char transb, int64_t m, int64_t n, int64_t k,
                                     float alpha, const uint16_t* a, int64_t lda, const uint16_t* b,
                                     int64_t ldb, float beta, float* c, int64_t ldc);
// Declared by oneDNN's dnnl.h, which Debian's libdnnl2 does not ship (no -dev headers needed).
extern "C" int dnnl_sgemm(char transa, char transb, int64_t m, int64_t n, int64_t k, float alpha,
                          const float* a, int64_t lda, const float* b, int64_t ldb, float beta,
                          float* c, int64_t ldc);

namespace loflat {

torch::Tensor ProductWeight(const torch::Tensor& w, torch::ScalarType dtype) {
  return w.contiguous().view({w.size(0), w.size(1), 1, 1}).to(dtype);
}

torch::Tensor ProductInWeightType(const torch::Tensor& x, const torch::Tensor& w) {
  const int64_t in = x.size(-1), out = w.size(0);
  std::vector<int64_t> sizes = x.sizes().vec();
  sizes.back() = out;
  if (w.scalar_type() == torch::kBFloat16) {
    return ProductBf16Rows(x.reshape({-1, in}), w).view(sizes);
  }
  const torch::Tensor rows = ConvertTo(x.reshape({-1, in}), w.scalar_type());
  const int64_t n = rows.size(0);
  if (n == 0) return torch::empty(sizes, x.options().dtype(w.scalar_type()));
  if (w.scalar_type() != torch::kFloat32) {
    return torch::mm(rows, w.view({out, in}).t()).view(sizes);
  }
  // Rows of x are a channels-last [1, in, N, 1] image: no copy.
  const torch::Tensor image = rows.view({1, n, 1, in}).permute({0, 3, 1, 2});
  const torch::Tensor y = torch::conv2d(image, w).permute({0, 2, 3, 1});  // [1, N, 1, out]
  return y.reshape({n, out}).view(sizes);
}

torch::Tensor Product(const torch::Tensor& x, const torch::Tensor& w) {
  return ToFloat32(ProductInWeightType(x, w));
}

namespace {

void CheckGemm(int status, const char* name) {
  if (status != 0) {
    throw std::runtime_error(std::string("oneDNN ") + name + " failed (status " +
                             std::to_string(status) + ")");
  }
}

}  // namespace

void GemmNT(const float* a, const float* b, int64_t m, int64_t n, int64_t k, float* c,
            float alpha) {
  CheckGemm(dnnl_sgemm('N', 'T', m, n, k, alpha, a, k, b, k, 0.0f, c, n), "sgemm");
}

void GemmNTBf16(const uint16_t* a, const uint16_t* b, int64_t m, int64_t n, int64_t k, float* c,
                int64_t lda, float alpha) {
  CheckGemm(dnnl_gemm_bf16bf16f32('N', 'T', m, n, k, alpha, a, lda > 0 ? lda : k, b, k, 0.0f, c, n),
            "gemm_bf16bf16f32");
}

int64_t BalancedBlockRows(int64_t rows, int64_t most) {
  const int64_t threads = std::max<int64_t>(1, at::get_num_threads());
  most = std::max<int64_t>(1, most);
  const int64_t rounds = std::max<int64_t>(1, (rows + threads * most - 1) / (threads * most));
  return std::max<int64_t>(1, (rows + threads * rounds - 1) / (threads * rounds));
}

torch::Tensor ProductBf16Rows(const torch::Tensor& x_in, const torch::Tensor& w) {
  RECORD_FUNCTION("loflat::ProductBf16Rows", std::vector<c10::IValue>({x_in}));
  if (x_in.dim() != 2 || w.scalar_type() != torch::kBFloat16 || w.size(1) != x_in.size(1)) {
    throw std::invalid_argument("ProductBf16Rows: x [N, in] and a bf16 filter [out, in, ...]");
  }
  const bool x_bf16 = x_in.scalar_type() == torch::kBFloat16;
  const torch::Tensor x = UniformRows(x_in) && (x_bf16 || x_in.scalar_type() == torch::kFloat32)
                              ? x_in
                              : ToFloat32(x_in);
  const torch::Tensor wc = w.contiguous();
  const int64_t n = x.size(0), in = x.size(1), out = wc.size(0);
  torch::Tensor y = torch::empty({n, out}, x.options().dtype(torch::kBFloat16));
  if (n == 0) return y;
  const int64_t block = BalancedBlockRows(n), x_stride = RowStride(x);
  const auto* wp = static_cast<const uint16_t*>(wc.data_ptr());
  auto* yp = static_cast<uint16_t*>(y.data_ptr());
  const int64_t blocks = (n + block - 1) / block;
  // Each thread multiplies its own row blocks (oneDNN's gemm runs on the calling thread inside
  // a parallel region) into float32 in cache and narrows them there, float32 inputs on the way
  // in: no bf16 result tensor makes a pass over memory.
  at::parallel_for(0, blocks, 1, [&](int64_t first, int64_t last) {
    std::vector<float> acc(static_cast<size_t>(block * out));
    std::vector<uint16_t> narrowed(x_bf16 ? 0 : static_cast<size_t>(block * in));
    for (int64_t k = first; k < last; ++k) {
      const int64_t begin = k * block, rows = std::min(n, begin + block) - begin;
      const uint16_t* a = nullptr;
      int64_t lda = in;
      if (x_bf16) {
        a = static_cast<const uint16_t*>(x.data_ptr()) + begin * x_stride;
        lda = x_stride;
      } else {
        NarrowRowsToBf16(x.data_ptr<float>() + begin * x_stride, x_stride, rows, in,
                         narrowed.data(), in);
        a = narrowed.data();
      }
      GemmNTBf16(a, wp, rows, out, in, acc.data(), lda);
      NarrowRowsToBf16(acc.data(), out, rows, out, yp + begin * out, out);
    }
  });
  return y;
}

}  // namespace loflat
