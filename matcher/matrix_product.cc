#include "matcher/matrix_product.h"

#include <stdexcept>
#include <string>
#include <vector>

#include "matcher/bf16_conversion.h"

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

void GemmNT(const float* a, const float* b, int64_t m, int64_t n, int64_t k, float* c) {
  CheckGemm(dnnl_sgemm('N', 'T', m, n, k, 1.0f, a, k, b, k, 0.0f, c, n), "sgemm");
}

void GemmNTBf16(const uint16_t* a, const uint16_t* b, int64_t m, int64_t n, int64_t k, float* c) {
  CheckGemm(dnnl_gemm_bf16bf16f32('N', 'T', m, n, k, 1.0f, a, k, b, k, 0.0f, c, n),
            "gemm_bf16bf16f32");
}

}  // namespace loflat
