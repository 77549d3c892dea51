// x = max(x + y, 0) in place over token rows, for the transformers' MLPs on the fast path,
// whose first product's output meets the precomputed half of the same product (the layer
// input's share, sliced from a wider product) and then the ReLU.
//
// ATen made two passes (add_, then relu_) and read the bf16 slice through its strided
// iterator; this is one pass over rows.
#pragma once

#include <torch/torch.h>

namespace loflat {

// x [..., C] float32 or bf16, contiguous; y x's shape and dtype with a unit innermost stride and
// rows at one stride (a narrowed view of a product's output). The sum is rounded to x's dtype
// before the ReLU, as add_ then relu_ do. Throws std::invalid_argument for inconsistent input.
void AddReluInPlace(torch::Tensor& x, const torch::Tensor& y);

}  // namespace loflat
