#include "training/losses.h"

namespace loflat {

torch::Tensor CoarseFocalLoss(const torch::Tensor& conf, const torch::Tensor& conf_gt,
                              const torch::Tensor& mask0, const torch::Tensor& mask1,
                              const FocalLossOptions& o) {
  // Dense sums over indicator weights: selecting the elements of each class by a boolean index
  // would run nonzero, a gather and a scatter on all B*L*S entries, forward and backward, which
  // cost more than the rest of the coarse level in a training step.
  const torch::Tensor p = conf.clamp(1e-6, 1 - 1e-6);
  const torch::Tensor pos = (conf_gt > 0.5).to(p.dtype());
  const torch::Tensor neg = 1 - pos;
  const double n_pos = pos.sum().item<double>();
  const double n_neg = static_cast<double>(pos.numel()) - n_pos;
  torch::Tensor pos_w = pos, neg_w = neg;
  if (mask0.defined() && mask1.defined()) {
    const torch::Tensor valid = (mask0.unsqueeze(2) & mask1.unsqueeze(1)).to(p.dtype());
    pos_w = pos * valid;
    neg_w = neg * valid;
  }
  torch::Tensor loss = torch::zeros({}, p.options());
  if (n_pos > 0) {
    const torch::Tensor term = -o.alpha * torch::pow(1 - p, o.gamma) * torch::log(p);
    loss = loss + o.pos_weight * (term * pos_w).sum() / n_pos;
  }
  if (n_neg > 0) {
    const torch::Tensor term = -o.alpha * torch::pow(p, o.gamma) * torch::log(1 - p);
    loss = loss + o.neg_weight * (term * neg_w).sum() / n_neg;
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
