#include "kernels/linear_attention_inputs.h"

#include <stdexcept>

#include "kernels/bf16_conversion.h"

namespace loflat::linear_attention {

void Fail(const std::string& what) {
  throw std::invalid_argument(what);
}

void CheckShapes(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                 int64_t heads, const LinearAttentionScales& scales) {
  const std::string name = "FusedLinearAttention: ";
  if (q.dim() != 3 || k.dim() != 3 || v.dim() != 3) Fail(name + "q, k and v must be [B, N, C]");
  if (k.sizes() != v.sizes()) Fail(name + "k and v differ in shape");
  if (q.size(0) != k.size(0) || q.size(2) != k.size(2))
    Fail(name + "q and k differ in batch or channels");
  if (heads <= 0 || q.size(2) % heads != 0) Fail(name + "channels not divisible by the heads");
  const int64_t b = q.size(0);
  if (scales.kv_scale.numel() != b || scales.k_scale.numel() != b)
    Fail(name + "kv_scale and k_scale need one value per batch element");
}

torch::Tensor Float32Rows(const torch::Tensor& x) {
  torch::Tensor y = ToFloat32(x);
  if (y.stride(2) != 1) y = y.contiguous();
  return y;
}

torch::Tensor ReadableRows(const torch::Tensor& x) {
  const bool readable = x.scalar_type() == torch::kBFloat16 || x.scalar_type() == torch::kFloat32;
  return readable && x.stride(2) == 1 ? x : Float32Rows(x);
}

torch::Tensor ScaleVector(const torch::Tensor& scale) {
  return scale.to(torch::kFloat32).contiguous().view({-1});
}

RowView ViewRows(const torch::Tensor& x) {
  return {x.data_ptr(), x.scalar_type() == torch::kBFloat16, x.stride(0), x.stride(1)};
}

}  // namespace loflat::linear_attention
