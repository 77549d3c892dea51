// Token rows as the hand-written kernels read them: [..., C] tensors whose channels are
// contiguous and whose rows sit at multiples of one stride (contiguous tensors, and narrowed
// views of a wider product's output), so that row r starts at data + r * RowStride.
#pragma once

#include <torch/torch.h>

namespace loflat {

inline int64_t RowStride(const torch::Tensor& rows) {
  return rows.dim() >= 2 ? rows.stride(-2) : rows.size(-1);
}

inline bool UniformRows(const torch::Tensor& t) {
  if (t.stride(-1) != 1) return false;
  int64_t expected = RowStride(t);
  for (int64_t d = t.dim() - 3; d >= 0; --d) {
    expected *= t.size(d + 1);
    if (t.size(d) > 1 && t.stride(d) != expected) return false;
  }
  return true;
}

}  // namespace loflat
