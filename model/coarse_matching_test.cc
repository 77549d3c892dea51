#include "model/coarse_matching.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

using torch::indexing::Slice;

int64_t Cell(GridSize g, int64_t x, int64_t y) {
  return y * g.width + x;
}

std::set<std::tuple<int64_t, int64_t, int64_t>> MatchSet(const CoarseMatches& m) {
  std::set<std::tuple<int64_t, int64_t, int64_t>> s;
  for (int64_t k = 0; k < m.size(); ++k) {
    s.insert({m.b_ids[k].item<int64_t>(), m.i_ids[k].item<int64_t>(), m.j_ids[k].item<int64_t>()});
  }
  return s;
}

TEST(DualSoftmax, MatchesExplicitComputation) {
  torch::manual_seed(3);
  const torch::Tensor f0 = torch::randn({2, 6, 4}, torch::kFloat64);
  const torch::Tensor f1 = torch::randn({2, 5, 4}, torch::kFloat64);
  const torch::Tensor conf = DualSoftmaxConfidence(f0, f1, {}, {}, 0.1);
  for (int64_t b = 0; b < 2; ++b) {
    const torch::Tensor sim = torch::matmul(f0[b] / 2.0, (f1[b] / 2.0).t()) / 0.1;  // 1/sqrt(4)
    const torch::Tensor expected =
        sim.exp() / sim.exp().sum(0, true) * sim.exp() / sim.exp().sum(1, true);
    EXPECT_TRUE(torch::allclose(conf[b], expected, 1e-12, 1e-12));
  }
}

TEST(DualSoftmax, PaddedTokensGetNoConfidenceAndChangeNothing) {
  torch::manual_seed(4);
  const torch::Tensor f0 = torch::randn({1, 6, 4}, torch::kFloat64);
  const torch::Tensor f1 = torch::randn({1, 5, 4}, torch::kFloat64);
  const torch::Tensor m0 = torch::tensor({{true, true, true, true, false, false}});
  const torch::Tensor m1 = torch::tensor({{true, true, true, false, false}});
  const torch::Tensor conf = DualSoftmaxConfidence(f0, f1, m0, m1, 0.1);
  const torch::Tensor plain =
      DualSoftmaxConfidence(f0.slice(1, 0, 4), f1.slice(1, 0, 3), {}, {}, 0.1);
  EXPECT_TRUE(torch::allclose(conf.index({Slice(), Slice(0, 4), Slice(0, 3)}), plain));
  EXPECT_LT(conf.index({Slice(), Slice(), Slice(3)}).max().item<double>(), 1e-12);
}

class PlantedConfidence : public ::testing::Test {
 protected:
  const GridSize g{6, 7};
  torch::Tensor conf = torch::zeros({1, 42, 42}, torch::kFloat64);
  void Plant(int64_t i, int64_t j, double value) { conf[0][i][j] = value; }
};

TEST_F(PlantedConfidence, ThresholdBorderAndMutualCheck) {
  const int64_t a = Cell(g, 3, 2), b = Cell(g, 4, 3);
  Plant(a, b, 0.9);                           // kept
  Plant(Cell(g, 2, 3), Cell(g, 2, 2), 0.15);  // below the threshold
  Plant(Cell(g, 0, 3), Cell(g, 3, 3), 0.8);   // image-0 cell on the left border
  Plant(Cell(g, 3, 3), Cell(g, 6, 3), 0.8);   // image-1 cell on the right border
  // Not mutual: row c's best column is d, but column d's best row is e.
  const int64_t c = Cell(g, 2, 2), d = Cell(g, 3, 2), e = Cell(g, 4, 2);
  Plant(c, d, 0.5);
  Plant(e, d, 0.7);  // e -> d is itself mutual, so it is kept
  const auto kept = MatchSet(ExtractCoarseMatches(conf, g, g, {}, {}, 0.2, 1));
  const std::set<std::tuple<int64_t, int64_t, int64_t>> expected = {{0, a, b}, {0, e, d}};
  EXPECT_EQ(kept, expected);
  // Without border removal the two border entries come back.
  EXPECT_EQ(MatchSet(ExtractCoarseMatches(conf, g, g, {}, {}, 0.2, 0)).size(), 4u);
  // A lower threshold brings back the weak one.
  EXPECT_EQ(MatchSet(ExtractCoarseMatches(conf, g, g, {}, {}, 0.1, 1)).size(), 3u);
}

TEST_F(PlantedConfidence, BorderIsRelativeToTheValidExtentWithMasks) {
  // Valid region of both grids: 4 rows x 5 columns (padding right and bottom).
  torch::Tensor mask = torch::zeros({1, 6, 7}, torch::kBool);
  mask.index_put_({Slice(), Slice(0, 4), Slice(0, 5)}, true);
  mask = mask.reshape({1, 42});
  Plant(Cell(g, 1, 1), Cell(g, 3, 2), 0.9);  // x = 3 = w_valid - 1 - 1: allowed with bd 1
  Plant(Cell(g, 2, 2), Cell(g, 4, 1), 0.9);  // x = 4 = w_valid - 1: border of the valid region
  Plant(Cell(g, 3, 1), Cell(g, 2, 3), 0.9);  // y = 3 = h_valid - 1: border
  Plant(Cell(g, 2, 1), Cell(g, 5, 5), 0.9);  // padded cell
  const auto kept = MatchSet(ExtractCoarseMatches(conf, g, g, mask, mask, 0.2, 1));
  const std::set<std::tuple<int64_t, int64_t, int64_t>> expected = {
      {0, Cell(g, 1, 1), Cell(g, 3, 2)}};
  EXPECT_EQ(kept, expected);
}

TEST(BorderAllowedCells, UsesLongestValidRowAndColumn) {
  const GridSize g{5, 5};
  // An L-shaped valid region: full first row, first column of height 4.
  torch::Tensor mask = torch::zeros({1, 5, 5}, torch::kBool);
  mask.index_put_({0, 0, Slice()}, true);
  mask.index_put_({0, Slice(0, 4), 0}, true);
  const torch::Tensor allowed = BorderAllowedCells(mask.reshape({1, 25}), g, 1, 1).view({5, 5});
  // h_valid = 4, w_valid = 5: rows 1..2 and columns 1..3 allowed.
  EXPECT_EQ(allowed.sum().item<int64_t>(), 2 * 3);
  EXPECT_TRUE(allowed[2][3].item<bool>());
  EXPECT_FALSE(allowed[3][3].item<bool>());
}

TEST(CellToPixel, TopLeftCornerTimesStride) {
  const torch::Tensor px = CellToPixel(torch::tensor({0L, 8L, 13L}), GridSize{3, 5}, 8);
  EXPECT_TRUE(torch::equal(px, torch::tensor({{0.0f, 0.0f}, {24.0f, 8.0f}, {24.0f, 16.0f}})));
}

}  // namespace
}  // namespace loflat
