// The input checks and row views that the linear attention kernels (linear_attention_kernel.h)
// share: their entry points read q, k and v rows in place where the layout allows.
#pragma once

#include <torch/torch.h>

#include <string>

#include "kernels/linear_attention_kernel.h"

namespace loflat::linear_attention {

[[noreturn]] void Fail(const std::string& what);  // std::invalid_argument

// q [B, L, C], k and v [B, S, C], C divisible by the heads, one scale per batch element.
void CheckShapes(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                 int64_t heads, const LinearAttentionScales& scales);

// Float32 with a contiguous channel dimension; a copy only when that does not already hold.
torch::Tensor Float32Rows(const torch::Tensor& x);

// Rows of [B, N, C] with a unit channel stride, in float32 or bf16; anything else converted.
torch::Tensor ReadableRows(const torch::Tensor& x);

// A per-batch-element scale as a contiguous float32 vector.
torch::Tensor ScaleVector(const torch::Tensor& scale);

// A [B, N, C] tensor's rows as float32 or bf16 bits (ReadableRows).
struct RowView {
  const void* data;
  bool bf16;
  int64_t batch_stride, row_stride;
};
RowView ViewRows(const torch::Tensor& x);

}  // namespace loflat::linear_attention
