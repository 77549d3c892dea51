// Fine windows (against a full unfold) and the sub-pixel expectation (on planted heatmaps).
#include <gtest/gtest.h>

#include <cmath>

#include "model/fine_matching.h"
#include "model/fine_preprocess.h"

namespace loflat {
namespace {

namespace F = torch::nn::functional;

TEST(GatherWindows, EqualsTheReferenceUnfold) {
  torch::manual_seed(5);
  const GridSize coarse{4, 6};
  const torch::Tensor fine = torch::randn({2, 3, 16, 24});  // Hf = 4 Hc
  const torch::Tensor b = torch::tensor({0L, 1L, 1L, 0L});
  const torch::Tensor ids = torch::tensor({0L, 5L, 14L, 23L});
  const torch::Tensor windows = GatherWindows(fine, b, ids, coarse, 5, 4);
  // Reference: unfold kernel 5, stride 4, padding 2 -> [B, C*25, L] -> [B, L, 25, C].
  const torch::Tensor unfolded = F::unfold(fine, F::UnfoldFuncOptions({5, 5}).stride(4).padding(2))
                                     .view({2, 3, 25, coarse.tokens()})
                                     .permute({0, 3, 2, 1});
  for (int64_t m = 0; m < 4; ++m) {
    EXPECT_TRUE(torch::equal(windows[m], unfolded[b[m].item<int64_t>()][ids[m].item<int64_t>()]))
        << "match " << m;
  }
}

// Features whose heatmap is exactly `weights` (row-major window, summing to 1).
std::pair<torch::Tensor, torch::Tensor> PlantHeatmap(const torch::Tensor& weights) {
  const int64_t tokens = weights.numel(), channels = 4;
  torch::Tensor f0 = torch::zeros({1, tokens, channels}, torch::kFloat64);
  torch::Tensor f1 = torch::zeros({1, tokens, channels}, torch::kFloat64);
  f0[0][tokens / 2][0] = std::sqrt(static_cast<double>(channels));  // cancels the 1/sqrt(C)
  f1.select(2, 0).copy_(torch::log(weights.reshape({1, tokens}).clamp_min(1e-300)));
  return {f0, f1};
}

TEST(FineExpectation, RecoversPlantedSubPixelPeak) {
  // Bilinear weights around (mu_x, mu_y) = (0.3, -0.2) in the [-1, 1] frame of a 5x5 window
  // (grid step 0.5): the expectation is exactly that point.
  const double mu_x = 0.3, mu_y = -0.2;
  torch::Tensor weights = torch::zeros({5, 5}, torch::kFloat64);
  const double gx = (mu_x + 1) / 0.5, gy = (mu_y + 1) / 0.5;  // 2.6, 1.6 in grid units
  const int x0 = static_cast<int>(gx), y0 = static_cast<int>(gy);
  const double ax = gx - x0, ay = gy - y0;
  weights[y0][x0] = (1 - ax) * (1 - ay);
  weights[y0][x0 + 1] = ax * (1 - ay);
  weights[y0 + 1][x0] = (1 - ax) * ay;
  weights[y0 + 1][x0 + 1] = ax * ay;
  const auto [f0, f1] = PlantHeatmap(weights);
  const torch::Tensor e = FineExpectation(f0, f1);
  EXPECT_NEAR(e[0][0].item<double>(), mu_x, 1e-9);
  EXPECT_NEAR(e[0][1].item<double>(), mu_y, 1e-9);
  // std = sqrt(var_x) + sqrt(var_y) of the planted distribution, on the 0.5 grid.
  const double var_x = ax * (1 - ax) * 0.25, var_y = ay * (1 - ay) * 0.25;
  EXPECT_NEAR(e[0][2].item<double>(), std::sqrt(var_x) + std::sqrt(var_y), 1e-9);
}

TEST(FineExpectation, CentredPeakAndEmptyInput) {
  torch::Tensor weights = torch::zeros({5, 5}, torch::kFloat64);
  weights[2][2] = 1.0;
  const auto [f0, f1] = PlantHeatmap(weights);
  const torch::Tensor e = FineExpectation(f0, f1);
  EXPECT_NEAR(e[0][0].item<double>(), 0.0, 1e-12);
  EXPECT_NEAR(e[0][1].item<double>(), 0.0, 1e-12);
  EXPECT_NEAR(e[0][2].item<double>(), 2e-5, 1e-9);  // the 1e-10 variance floor, twice
  EXPECT_EQ(FineExpectation(torch::zeros({0, 25, 8}), torch::zeros({0, 25, 8})).size(0), 0);
}

}  // namespace
}  // namespace loflat
