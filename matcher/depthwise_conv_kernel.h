// The depth-wise branch of focused linear attention (DWConv(V)) for the inference fast path:
// a k x k depth-wise convolution over token rows laid out as a channels-last image, added in
// place to the attention's output.
//
// ATen's conv2d wrote a separate [B, C, H, W] result that a second pass then added to the
// attention output; here each output row is computed in registers, 16 channels at a time, and
// added where it is stored.
#pragma once

#include <torch/torch.h>

namespace loflat {

// out[b, y * W + x, c] += bias[c] + sum_{i,j} weight[c, 0, i, j] * v[b, (y+i-r) * W + (x+j-r), c]
// with r = k / 2 and zeros outside the H x W grid (the padding of conv2d(..., padding=r)).
// out [B, H*W, C] float32, contiguous; v [B, H*W, C] float32 or bf16 with a unit innermost stride
// and rows at one stride (narrowed views of a product's output); weight [C, 1, k, k] and bias [C]
// float32, k odd. Throws std::invalid_argument for inconsistent shapes, dtypes or layouts.
void DepthwiseConvAddInPlace(torch::Tensor& out, const torch::Tensor& v, int64_t height,
                             int64_t width, const torch::Tensor& weight, const torch::Tensor& bias);

}  // namespace loflat
