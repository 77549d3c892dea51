#include "matcher/training/losses.h"

namespace loflat {

torch::Tensor CoarseFocalLoss(const torch::Tensor& conf, const torch::Tensor& conf_gt,
                              const torch::Tensor& mask0, const torch::Tensor& mask1,
                              const FocalLossOptions& o) {
  const torch::Tensor p = conf.clamp(1e-6, 1 - 1e-6);
  torch::Tensor weight = torch::ones_like(p);
  if (mask0.defined() && mask1.defined()) {
    weight = (mask0.unsqueeze(2) & mask1.unsqueeze(1)).to(p.dtype());
  }
  const torch::Tensor pos = conf_gt > 0.5;
  const torch::Tensor neg = pos.logical_not();
  torch::Tensor loss = torch::zeros({}, p.options());
  if (pos.any().item<bool>()) {
    const torch::Tensor pp = p.index({pos});
    const torch::Tensor term = -o.alpha * torch::pow(1 - pp, o.gamma) * torch::log(pp);
    loss = loss + o.pos_weight * (term * weight.index({pos})).mean();
  }
  if (neg.any().item<bool>()) {
    const torch::Tensor pn = p.index({neg});
    const torch::Tensor term = -o.alpha * torch::pow(pn, o.gamma) * torch::log(1 - pn);
    loss = loss + o.neg_weight * (term * weight.index({neg})).mean();
  }
  return loss;
}

torch::Tensor FineTargetInsideWindow(const torch::Tensor& target) {
  return std::get<0>(target.abs().max(1)) < 1.0;  // NaN compares false
}

torch::Tensor FineLoss(const torch::Tensor& expec_f, const torch::Tensor& target) {
  if (expec_f.size(0) == 0) return torch::zeros({}, expec_f.options());
  const torch::Tensor inside = FineTargetInsideWindow(target);
  if (!inside.any().item<bool>()) return expec_f.sum() * 0.0;  // keeps the graph, adds nothing
  const torch::Tensor inverse_std = 1.0 / expec_f.select(1, 2).detach().clamp_min(1e-10);
  const torch::Tensor weight = inverse_std / inverse_std.mean();
  const torch::Tensor error =
      (target.index({inside}).to(expec_f.dtype()) - expec_f.index({inside}).slice(1, 0, 2))
          .pow(2)
          .sum(1);
  return (weight.index({inside}) * error).mean();
}

}  // namespace loflat
