// Training losses of LoFTR's outdoor recipe (LOFLAT_SPEC section 3.3).
#pragma once

#include <torch/torch.h>

namespace loflat {

struct FocalLossOptions {
  double alpha = 0.25;
  double gamma = 2.0;
  double pos_weight = 1.0;
  double neg_weight = 1.0;
};

// Dense focal loss on the dual-softmax confidence conf [B, L, S] against conf_gt (0/1):
//   pos_w * mean_{gt=1}(-alpha (1-P)^gamma log P w) + neg_w * mean_{gt=0}(-alpha P^gamma log(1-P)
//   w)
// with element weights w = mask0 x mask1 (masks [B, L] / [B, S] or undefined), P clamped to
// [1e-6, 1 - 1e-6]. A class with no element contributes 0.
torch::Tensor CoarseFocalLoss(const torch::Tensor& conf, const torch::Tensor& conf_gt,
                              const torch::Tensor& mask0, const torch::Tensor& mask1,
                              const FocalLossOptions& options = {});

// L2 between the predicted expectation expec_f [M, 3] = (mu_x, mu_y, std) and target [M, 2]
// (window frame), over targets inside the window (max(|t|) < 1, not NaN), each weighted by
// 1/std normalised by the mean 1/std over all M (weights detached). 0 if none is inside.
torch::Tensor FineLoss(const torch::Tensor& expec_f, const torch::Tensor& target);

// Which targets the fine loss uses.
torch::Tensor FineTargetInsideWindow(const torch::Tensor& target);

}  // namespace loflat
