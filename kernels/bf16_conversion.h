// Float32 <-> bfloat16 conversions at memory speed, for the mixed-precision inference path, ahead
// of and after every bf16 product: ATen 1.13 converts element by element, far below it.
#pragma once

#include <torch/torch.h>

namespace loflat {

// x in float32 (x itself when it already is). Dense tensors keep their strides (channels-last
// included); rows with a unit innermost stride (narrowed views) come out contiguous; anything
// else goes through ATen.
torch::Tensor ToFloat32(const torch::Tensor& x);

// x in bfloat16, rounded to nearest even as c10::BFloat16 does (NaN stays NaN); same layouts.
torch::Tensor ToBFloat16(const torch::Tensor& x);

// ToFloat32 or ToBFloat16 by `type`; other types go through ATen.
torch::Tensor ConvertTo(const torch::Tensor& x, torch::ScalarType type);

}  // namespace loflat
