#include "training/losses.h"

#include <gtest/gtest.h>

#include <cmath>

namespace loflat {
namespace {

TEST(CoarseFocalLoss, EqualsHandComputation) {
  const torch::Tensor conf = torch::tensor({{{0.9, 0.05}, {0.2, 0.6}}}, torch::kFloat64);
  const torch::Tensor gt = torch::tensor({{{1.0, 0.0}, {0.0, 1.0}}}, torch::kFloat64);
  const double a = 0.25;
  const double pos =
      (-a * std::pow(0.1, 2) * std::log(0.9) - a * std::pow(0.4, 2) * std::log(0.6)) / 2;
  const double neg =
      (-a * std::pow(0.05, 2) * std::log(0.95) - a * std::pow(0.2, 2) * std::log(0.8)) / 2;
  EXPECT_NEAR(CoarseFocalLoss(conf, gt, {}, {}).item<double>(), pos + neg, 1e-12);
  // Masking the second image-0 token keeps it in the count with weight 0.
  const torch::Tensor m0 = torch::tensor({{true, false}}), m1 = torch::tensor({{true, true}});
  const double pos_masked = (-a * std::pow(0.1, 2) * std::log(0.9)) / 2;
  const double neg_masked = (-a * std::pow(0.05, 2) * std::log(0.95)) / 2;
  EXPECT_NEAR(CoarseFocalLoss(conf, gt, m0, m1).item<double>(), pos_masked + neg_masked, 1e-12);
  // No positive at all: only the negative term.
  EXPECT_NEAR(CoarseFocalLoss(conf, torch::zeros_like(gt), {}, {}).item<double>(),
              (-a * std::pow(0.9, 2) * std::log(0.1) - a * std::pow(0.05, 2) * std::log(0.95) -
               a * std::pow(0.2, 2) * std::log(0.8) - a * std::pow(0.6, 2) * std::log(0.4)) /
                  4,
              1e-12);
}

// The class means by boolean selection, as the spec writes them, against the dense form.
TEST(CoarseFocalLoss, ValueAndGradientEqualBooleanSelection) {
  torch::manual_seed(3);
  const torch::Tensor conf = torch::rand({2, 30, 40}, torch::kFloat64).requires_grad_();
  const torch::Tensor gt = (torch::rand({2, 30, 40}) > 0.97).to(torch::kFloat64);
  const torch::Tensor m0 = torch::rand({2, 30}) > 0.2, m1 = torch::rand({2, 40}) > 0.2;
  const torch::Tensor loss = CoarseFocalLoss(conf, gt, m0, m1);
  const torch::Tensor grad = torch::autograd::grad({loss}, {conf})[0];

  const torch::Tensor p = conf.clamp(1e-6, 1 - 1e-6);
  const torch::Tensor w = (m0.unsqueeze(2) & m1.unsqueeze(1)).to(torch::kFloat64);
  const torch::Tensor pos = gt > 0.5, neg = pos.logical_not();
  const torch::Tensor pp = p.index({pos}), pn = p.index({neg});
  const torch::Tensor reference = (-0.25 * (1 - pp).pow(2) * pp.log() * w.index({pos})).mean() +
                                  (-0.25 * pn.pow(2) * (1 - pn).log() * w.index({neg})).mean();
  const torch::Tensor reference_grad = torch::autograd::grad({reference}, {conf})[0];
  EXPECT_NEAR(loss.item<double>(), reference.item<double>(), 1e-12);
  EXPECT_LT((grad - reference_grad).abs().max().item<double>(), 1e-12);
  EXPECT_GT(grad.abs().max().item<double>(), 0.0);
}

TEST(FineLoss, InverseStdWeightedL2OverTargetsInsideTheWindow) {
  const torch::Tensor expec =
      torch::tensor({{0.1, 0.2, 0.5}, {0.0, 0.0, 1.0}, {0.3, 0.3, 0.25}}, torch::kFloat64);
  const torch::Tensor target = torch::tensor({{0.2, 0.0}, {1.5, 0.0}, {0.3, 0.1}}, torch::kFloat64);
  // Weights 1/std normalised by their mean over all three: (2, 1, 4) / (7/3).
  const double mean_inv = 7.0 / 3.0;
  const double e0 = 0.01 + 0.04, e2 = 0.04;
  const double expected = (2 / mean_inv * e0 + 4 / mean_inv * e2) / 2;  // row 1 is outside
  EXPECT_NEAR(FineLoss(expec, target).item<double>(), expected, 1e-12);
  const torch::Tensor nan_target = torch::full({3, 2}, std::nan(""), torch::kFloat64);
  EXPECT_EQ(FineLoss(expec, nan_target).item<double>(), 0.0);
}

TEST(FineLoss, GradientDoesNotFlowThroughTheWeights) {
  const torch::Tensor expec = torch::tensor({{0.1, 0.2, 0.5}}, torch::kFloat64).requires_grad_();
  FineLoss(expec, torch::tensor({{0.2, 0.0}}, torch::kFloat64)).backward();
  EXPECT_EQ(expec.grad()[0][2].item<double>(), 0.0);
  EXPECT_NEAR(expec.grad()[0][0].item<double>(), 2 * (0.1 - 0.2), 1e-12);
}

}  // namespace
}  // namespace loflat
