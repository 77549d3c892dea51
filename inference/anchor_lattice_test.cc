#include "inference/anchor_lattice.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

struct Cell {
  int x, y;
};

// Matches whose image-0 ends are the corners of coarse cells of the model input, mapped to the
// original image as the matcher maps them (float), with the cell in the confidence for checking.
std::vector<PointMatch> CornerMatches(const ImageTransform& t, std::vector<Cell>* cells) {
  std::vector<PointMatch> matches;
  for (int y = 0; y < t.model.height / 8; ++y) {
    for (int x = 0; x < t.model.width / 8; ++x) {
      const cv::Point2d p = t.ToOriginal(cv::Point2d(8.0 * x, 8.0 * y));
      matches.push_back({static_cast<float>(p.x), static_cast<float>(p.y), 1.0f, 2.0f,
                         static_cast<float>(cells->size())});
      cells->push_back({x, y});
    }
  }
  return matches;
}

void ExpectLattice(const ImageTransform& t, int stride) {
  std::vector<Cell> cells;
  const std::vector<PointMatch> all = CornerMatches(t, &cells);
  const std::vector<PointMatch> kept = KeepAnchoredOnLattice(all, t, stride);
  const int columns = (t.model.width / 8 + stride - 1) / stride;
  const int rows = (t.model.height / 8 + stride - 1) / stride;
  ASSERT_EQ(kept.size(), static_cast<size_t>(columns * rows));
  float previous = -1.0f;
  for (const PointMatch& m : kept) {
    const Cell& c = cells[static_cast<size_t>(m.confidence)];
    EXPECT_EQ(c.x % stride, 0) << c.x << "," << c.y;
    EXPECT_EQ(c.y % stride, 0) << c.x << "," << c.y;
    EXPECT_GT(m.confidence, previous);  // input order kept
    previous = m.confidence;
  }
}

TEST(KeepAnchoredOnLattice, KeepsEveryStrideThCellOfAResizedImage) {
  const ImageTransform t{{3072, 2048}, {840, 560}};
  ExpectLattice(t, 2);
  ExpectLattice(t, 3);
}

TEST(KeepAnchoredOnLattice, CountsCellsInTheTurnedModelFrame) {
  // Turned by a quarter: the model input is portrait and the lattice is that of the turned grid.
  const ImageTransform t{{1001, 700}, {344, 496}, 1};
  ExpectLattice(t, 2);
}

TEST(KeepAnchoredOnLattice, StrideOneKeepsEverythingAndEndsRoundToTheNearestCorner) {
  const ImageTransform t{{640, 480}, {640, 480}};
  std::vector<Cell> cells;
  const std::vector<PointMatch> all = CornerMatches(t, &cells);
  EXPECT_EQ(KeepAnchoredOnLattice(all, t, 1).size(), all.size());
  // Ends between corners are rounded to the nearest: 11.5 -> cell 1 (odd), 12.5 -> cell 2.
  const std::vector<PointMatch> near = {{11.5f, 0.0f, 0, 0, 0}, {12.5f, 0.0f, 0, 0, 1}};
  const std::vector<PointMatch> kept = KeepAnchoredOnLattice(near, t, 2);
  ASSERT_EQ(kept.size(), 1u);
  EXPECT_EQ(kept[0].confidence, 1.0f);
}

}  // namespace
}  // namespace loflat
