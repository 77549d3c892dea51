// LayerNorm over the channels of token rows, fused with the residual add and the conversion
// to the consumer's dtype, for the transformers of the inference fast path.
//
// With bf16 products every LayerNorm of a layer sat between two conversions (the product's bf16
// output widened to float32, the normalised rows narrowed again for the next product) and
// ATen 1.13's layer_norm plus the residual add made two more passes; here one pass reads the
// product's rows as they are and writes what the next step reads.
#pragma once

#include <torch/torch.h>

#include "kernels/layer_norm_rows.h"

namespace loflat {

// out = residual + (x - mean) / sqrt(var + eps) * weight + bias over the last dimension
// (biased variance, as torch::layer_norm), residual omitted when undefined.
// x [..., C] float32 or bf16 with a unit innermost stride (narrowed views included); weight and
// bias [C]; residual x's shape, float32 or bf16, any row layout with a unit innermost stride.
// Returns a contiguous tensor of `out_type` (float32 or bf16). Throws std::invalid_argument
// for inconsistent shapes or dtypes.
torch::Tensor FusedLayerNorm(const torch::Tensor& x, const torch::Tensor& weight,
                             const torch::Tensor& bias, double eps, torch::ScalarType out_type,
                             const torch::Tensor& residual = {});

// The row loop itself, for kernels that normalise rows they hold (the fused layer output):
// rows [begin, end) of `a` on the calling thread, by the active instruction set's variant;
// buf holds 2 * a.c floats.
void NormaliseLayerNormRows(const LayerNormRows& a, int64_t begin, int64_t end, float* buf);

}  // namespace loflat
