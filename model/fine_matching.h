// Sub-pixel refinement: heatmap of the image-0 window centre against the image-1 window, and its
// spatial expectation and spread.
#pragma once

#include <torch/torch.h>

namespace loflat {

// feat0, feat1 [M, window^2, C]. Returns [M, 3] = (mu_x, mu_y, std) with mu in the normalised
// window frame [-1, 1] (x = column) and std = sqrt(var_x) + sqrt(var_y), the spread the fine loss
// weights by.
torch::Tensor FineExpectation(const torch::Tensor& feat0, const torch::Tensor& feat1);

}  // namespace loflat
