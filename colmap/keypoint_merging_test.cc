#include "colmap/keypoint_merging.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <stdexcept>
#include <utility>

namespace loflat {
namespace {

// Union-find over (image, keypoint) nodes, to read tracks out of pairwise correspondences the way
// COLMAP's correspondence graph does.
class Tracks {
 public:
  void Link(uint32_t ia, uint32_t ka, uint32_t ib, uint32_t kb) {
    const uint64_t a = Node(ia, ka), b = Node(ib, kb);
    parent_[Find(a)] = Find(b);
  }
  std::map<uint64_t, std::vector<uint64_t>> Components() {
    std::map<uint64_t, std::vector<uint64_t>> out;
    std::vector<uint64_t> nodes;
    for (const auto& [node, parent] : parent_) nodes.push_back(node);
    for (const uint64_t node : nodes) out[Find(node)].push_back(node);
    return out;
  }
  static uint32_t ImageOf(uint64_t node) { return static_cast<uint32_t>(node >> 32); }

 private:
  static uint64_t Node(uint32_t image, uint32_t kp) { return (uint64_t{image} << 32) | kp; }
  uint64_t Find(uint64_t x) {
    if (parent_.emplace(x, x).second) return x;
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  std::map<uint64_t, uint64_t> parent_;
};

// Planted scene: kPoints "3D points" seen in kImages images. In each image a point sits at a
// distinct cell (random permutation of a grid) with a fixed sub-pixel offset from the cell
// centre; each pair measures it again with its own noise and confidence. Offsets + noise stay
// inside the cell, so the expected tracks are known exactly.
constexpr int kImages = 4;
constexpr int kPoints = 300;
constexpr double kCell = 4.0;

struct Observation {
  double x, y;  // true position, pixel-centre convention
};

struct PlantedScene {
  std::vector<std::vector<Observation>> truth;  // [image][point]
  std::vector<std::pair<int, int>> pairs;
  std::vector<std::vector<PointMatch>> matches;  // per pair, rows = points in shuffled order
  std::vector<std::vector<int>> point_of_row;    // per pair
};

PlantedScene MakeScene(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> offset(-1.2, 1.2), noise(-0.4, 0.4), conf(0.2, 1.0);
  PlantedScene scene;
  scene.truth.resize(kImages);
  for (int k = 0; k < kImages; ++k) {
    // 40 x 40 grid of cells from (-20, -20): includes negative coordinates.
    std::vector<int> cells(1600);
    std::iota(cells.begin(), cells.end(), 0);
    std::shuffle(cells.begin(), cells.end(), rng);
    for (int p = 0; p < kPoints; ++p) {
      const int cx = cells[p] % 40 - 20, cy = cells[p] / 40 - 20;
      scene.truth[k].push_back(
          {(cx + 0.5) * kCell + offset(rng), (cy + 0.5) * kCell + offset(rng)});
    }
  }
  for (int a = 0; a < kImages; ++a) {
    for (int b = a + 1; b < kImages; ++b) {
      scene.pairs.emplace_back(a, b);
      std::vector<int> order(kPoints);
      std::iota(order.begin(), order.end(), 0);
      std::shuffle(order.begin(), order.end(), rng);
      std::vector<PointMatch> m;
      for (const int p : order) {
        m.push_back({static_cast<float>(scene.truth[a][p].x + noise(rng)),
                     static_cast<float>(scene.truth[a][p].y + noise(rng)),
                     static_cast<float>(scene.truth[b][p].x + noise(rng)),
                     static_cast<float>(scene.truth[b][p].y + noise(rng)),
                     static_cast<float>(conf(rng))});
      }
      scene.matches.push_back(std::move(m));
      scene.point_of_row.push_back(order);
    }
  }
  return scene;
}

TEST(KeypointMerger, PlantedTracksSpanAllImagesAtWeightedMeanPositions) {
  const PlantedScene scene = MakeScene(7);
  KeypointMerger merger;
  for (int k = 0; k < kImages; ++k) merger.SetCellSize(100 + k, kCell);

  // keypoint index of each point in each image, as seen by each pair (must agree).
  std::vector<std::vector<int64_t>> index_of(kImages, std::vector<int64_t>(kPoints, -1));
  Tracks tracks;
  for (size_t pi = 0; pi < scene.pairs.size(); ++pi) {
    const auto [a, b] = scene.pairs[pi];
    std::vector<uint32_t> rows;
    const IndexPairs idx = merger.AddPair(100 + a, 100 + b, scene.matches[pi], &rows);
    ASSERT_EQ(idx.size(), static_cast<size_t>(kPoints));  // all distinct cells: all kept
    ASSERT_EQ(rows.size(), idx.size());
    for (size_t r = 0; r < idx.size(); ++r) {
      const int p = scene.point_of_row[pi][rows[r]];
      for (const auto& [image, kp] : {std::pair<int, uint32_t>{a, idx[r][0]}, {b, idx[r][1]}}) {
        if (index_of[image][p] < 0) index_of[image][p] = kp;
        EXPECT_EQ(index_of[image][p], static_cast<int64_t>(kp))
            << "image " << image << " point " << p;
      }
      tracks.Link(100 + a, idx[r][0], 100 + b, idx[r][1]);
    }
  }
  EXPECT_EQ(merger.Images(), (std::vector<uint32_t>{100, 101, 102, 103}));
  for (int k = 0; k < kImages; ++k) EXPECT_EQ(merger.NumKeypoints(100 + k), size_t{kPoints});

  const auto components = tracks.Components();
  ASSERT_EQ(components.size(), static_cast<size_t>(kPoints));
  for (const auto& [root, nodes] : components) {
    ASSERT_EQ(nodes.size(), size_t{kImages});
    std::set<uint32_t> images;
    for (const uint64_t node : nodes) images.insert(Tracks::ImageOf(node));
    EXPECT_EQ(images.size(), size_t{kImages});
  }

  // Direct computation of the confidence-weighted mean of every point's measurements.
  for (int k = 0; k < kImages; ++k) {
    const Keypoints2D kps = merger.Keypoints(100 + k);
    ASSERT_EQ(kps.size(), size_t{kPoints});
    std::vector<double> w(kPoints, 0), wx(kPoints, 0), wy(kPoints, 0);
    for (size_t pi = 0; pi < scene.pairs.size(); ++pi) {
      const auto [a, b] = scene.pairs[pi];
      if (a != k && b != k) continue;
      for (size_t r = 0; r < scene.matches[pi].size(); ++r) {
        const PointMatch& m = scene.matches[pi][r];
        const int p = scene.point_of_row[pi][r];
        w[p] += m.confidence;
        wx[p] += m.confidence * (a == k ? m.x0 : m.x1);
        wy[p] += m.confidence * (a == k ? m.y0 : m.y1);
      }
    }
    double max_err_truth = 0;
    for (int p = 0; p < kPoints; ++p) {
      const auto& kp = kps[index_of[k][p]];
      EXPECT_NEAR(kp[0], wx[p] / w[p] + 0.5, 1e-4);
      EXPECT_NEAR(kp[1], wy[p] / w[p] + 0.5, 1e-4);
      max_err_truth = std::max(max_err_truth, std::abs(kp[0] - 0.5 - scene.truth[k][p].x));
    }
    EXPECT_LT(max_err_truth, 0.4);  // a mean of noise in [-0.4, 0.4], not the cell centre
  }
}

TEST(KeypointMerger, OneToOneByConfidenceOnBothSides) {
  KeypointMerger merger;
  merger.SetCellSize(1, 1.0);
  merger.SetCellSize(2, 1.0);
  const std::vector<PointMatch> matches = {
      {0.2f, 0.2f, 5.5f, 5.5f, 0.5f},   // a cell (0,0) -> b (5,5)
      {0.7f, 0.1f, 6.2f, 6.3f, 0.9f},   // a (0,0), best in it, but loses b (6,6) to the next
      {1.3f, 1.4f, 6.8f, 6.1f, 0.95f},  // a (1,1) -> b (6,6): best on both sides
      {2.5f, 2.5f, 7.5f, 7.5f, 0.3f},   // unique
      {2.6f, 2.4f, 8.5f, 8.5f, 0.3f},   // ties (2,2) with the previous: the earlier one wins
  };
  std::vector<uint32_t> rows;
  const IndexPairs idx = merger.AddPair(1, 2, matches, &rows);
  EXPECT_EQ(rows, (std::vector<uint32_t>{2, 3}));
  ASSERT_EQ(idx.size(), 2u);
  EXPECT_EQ(idx[0], (std::array<uint32_t, 2>{0, 0}));
  EXPECT_EQ(idx[1], (std::array<uint32_t, 2>{1, 1}));
  // Only kept matches create keypoints and contribute to positions.
  ASSERT_EQ(merger.NumKeypoints(1), 2u);
  ASSERT_EQ(merger.NumKeypoints(2), 2u);
  const Keypoints2D ka = merger.Keypoints(1), kb = merger.Keypoints(2);
  EXPECT_FLOAT_EQ(ka[0][0], 1.8f);
  EXPECT_FLOAT_EQ(ka[0][1], 1.9f);
  EXPECT_FLOAT_EQ(kb[0][0], 7.3f);
  EXPECT_FLOAT_EQ(kb[0][1], 6.6f);
  EXPECT_FLOAT_EQ(ka[1][0], 3.0f);

  // The same pair in the other order: a's and b's roles swap, the keypoints are reused.
  const std::vector<PointMatch> swapped = {{6.9f, 6.9f, 1.1f, 1.1f, 1.0f}};
  const IndexPairs back = merger.AddPair(2, 1, swapped);
  ASSERT_EQ(back.size(), 1u);
  EXPECT_EQ(back[0], (std::array<uint32_t, 2>{0, 0}));
  EXPECT_FLOAT_EQ(merger.Keypoints(1)[0][0], static_cast<float>((0.95 * 1.3 + 1.1) / 1.95 + 0.5));
}

TEST(KeypointMerger, CellsOnNegativeCoordinatesUseFloor) {
  KeypointMerger merger;
  merger.SetCellSize(1, 2.0);
  merger.SetCellSize(2, 2.0);
  // x: -0.1 and -1.9 share cell -1; 0.1 is cell 0; -2.01 is cell -2. Ends in b all distinct.
  const std::vector<PointMatch> matches = {{-0.1f, 0.5f, 0.5f, 0.5f, 1.0f},
                                           {-1.9f, 0.5f, 10.5f, 0.5f, 0.5f},
                                           {0.1f, 0.5f, 20.5f, 0.5f, 1.0f},
                                           {-2.01f, -0.01f, 30.5f, 0.5f, 1.0f}};
  std::vector<uint32_t> rows;
  const IndexPairs idx = merger.AddPair(1, 2, matches, &rows);
  EXPECT_EQ(rows, (std::vector<uint32_t>{0, 2, 3}));
  EXPECT_EQ(merger.NumKeypoints(1), 3u);
  const Keypoints2D kps = merger.Keypoints(1);
  EXPECT_FLOAT_EQ(kps[0][0], 0.4f);
  EXPECT_FLOAT_EQ(kps[1][0], 0.6f);
  EXPECT_FLOAT_EQ(kps[2][0], -1.51f);
  EXPECT_FLOAT_EQ(kps[2][1], 0.49f);
}

TEST(KeypointMerger, RejectsMisuse) {
  KeypointMerger merger;
  EXPECT_THROW(merger.SetCellSize(1, 0.0), std::invalid_argument);
  EXPECT_THROW(merger.SetCellSize(1, -1.0), std::invalid_argument);
  EXPECT_THROW(merger.SetCellSize(1, std::nan("")), std::invalid_argument);
  merger.SetCellSize(1, 1.0);
  const std::vector<PointMatch> one = {{1, 1, 2, 2, 1}};
  EXPECT_THROW(merger.AddPair(1, 2, one), std::logic_error);  // no cell size for 2
  EXPECT_THROW(merger.AddPair(1, 1, one), std::invalid_argument);
  merger.SetCellSize(2, 1.0);
  const std::vector<PointMatch> bad = {{1, 1, 2, 2, 1}, {std::nanf(""), 1, 2, 2, 1}};
  EXPECT_THROW(merger.AddPair(1, 2, bad), std::invalid_argument);
  EXPECT_EQ(merger.NumKeypoints(1), 0u);  // the bad pair left no trace
  const std::vector<PointMatch> far = {{1e10f, 1, 2, 2, 1}};
  EXPECT_THROW(merger.AddPair(1, 2, far), std::invalid_argument);
  merger.AddPair(1, 2, one);
  merger.SetCellSize(1, 1.0);                                  // same size: fine
  EXPECT_THROW(merger.SetCellSize(1, 2.0), std::logic_error);  // cells already exist
}

std::vector<PointMatch> RandomMatches(std::mt19937* rng, int n) {
  std::uniform_real_distribution<float> pos(-5.f, 60.f), conf(0.f, 1.f);
  std::vector<PointMatch> m;
  for (int i = 0; i < n; ++i) m.push_back({pos(*rng), pos(*rng), pos(*rng), pos(*rng), conf(*rng)});
  return m;
}

TEST(KeypointMerger, RestoreContinuesBitIdentically) {
  // Dense random matches on a small canvas: many merges, collisions and one-to-one conflicts.
  std::mt19937 rng(11);
  const std::vector<uint32_t> images = {3, 5, 8, 13, 21};
  const std::vector<double> cells = {1.0, 1.5, 2.0, 0.75, 3.0};
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  std::vector<std::vector<PointMatch>> matches;
  for (size_t i = 0; i < images.size(); ++i) {
    for (size_t j = 0; j < images.size(); ++j) {
      if (i == j) continue;
      pairs.emplace_back(images[i], images[j]);
      matches.push_back(RandomMatches(&rng, 800));
    }
  }
  auto fresh = [&]() {
    KeypointMerger m;
    for (size_t i = 0; i < images.size(); ++i) m.SetCellSize(images[i], cells[i]);
    return m;
  };

  KeypointMerger straight = fresh();
  std::vector<IndexPairs> straight_idx;
  for (size_t p = 0; p < pairs.size(); ++p) {
    straight_idx.push_back(straight.AddPair(pairs[p].first, pairs[p].second, matches[p]));
  }

  const size_t k = pairs.size() / 2;
  KeypointMerger first = fresh();
  std::vector<IndexPairs> resumed_idx;
  for (size_t p = 0; p < k; ++p) {
    resumed_idx.push_back(first.AddPair(pairs[p].first, pairs[p].second, matches[p]));
  }
  std::map<uint32_t, std::vector<uint8_t>> saved;
  for (const uint32_t image : images) saved[image] = first.SerializeImage(image);
  KeypointMerger second;  // no cell sizes set: they come from the blobs
  for (const auto& [image, blob] : saved) second.RestoreImage(image, blob);
  for (size_t p = k; p < pairs.size(); ++p) {
    resumed_idx.push_back(second.AddPair(pairs[p].first, pairs[p].second, matches[p]));
  }

  EXPECT_EQ(resumed_idx, straight_idx);
  for (size_t i = 0; i < images.size(); ++i) {
    const Keypoints2D a = straight.Keypoints(images[i]), b = second.Keypoints(images[i]);
    ASSERT_EQ(a.size(), b.size());
    ASSERT_GT(a.size(), 100u);
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(a[0])), 0);
    EXPECT_EQ(straight.SerializeImage(images[i]), second.SerializeImage(images[i]));
    EXPECT_EQ(second.CellSize(images[i]), cells[i]);
  }
}

TEST(KeypointMerger, RejectsCorruptBlobs) {
  KeypointMerger merger;
  merger.SetCellSize(1, 1.0);
  merger.SetCellSize(2, 1.0);
  std::mt19937 rng(3);
  merger.AddPair(1, 2, RandomMatches(&rng, 50));
  const std::vector<uint8_t> blob = merger.SerializeImage(1);
  ASSERT_EQ(blob.size(), 28 + 32 * merger.NumKeypoints(1));

  KeypointMerger target;
  target.RestoreImage(1, blob);
  EXPECT_EQ(target.Keypoints(1), merger.Keypoints(1));

  auto expect_rejected = [&](std::vector<uint8_t> b, uint32_t image = 1) {
    EXPECT_THROW(target.RestoreImage(image, b), std::runtime_error);
  };
  expect_rejected({});
  expect_rejected(std::vector<uint8_t>(blob.begin(), blob.end() - 1));  // short
  std::vector<uint8_t> longer = blob;
  longer.push_back(0);
  expect_rejected(longer);
  std::vector<uint8_t> magic = blob;
  magic[0] = 'X';
  expect_rejected(magic);
  std::vector<uint8_t> version = blob;
  version[4] = 2;
  expect_rejected(version);
  expect_rejected(blob, 2);  // another image's blob
  std::vector<uint8_t> count = blob;
  count[27] = 0xff;  // huge keypoint count
  expect_rejected(count);
  std::vector<uint8_t> duplicate = blob;  // second keypoint given the first one's cell
  std::copy(blob.begin() + 28, blob.begin() + 36, duplicate.begin() + 60);
  expect_rejected(duplicate);
  std::vector<uint8_t> weight = blob;  // weight sum of keypoint 0 set to 0.0
  std::fill(weight.begin() + 36, weight.begin() + 44, 0);
  expect_rejected(weight);
  // A failed restore leaves the previous state alone.
  EXPECT_EQ(target.Keypoints(1), merger.Keypoints(1));
}

TEST(KeypointMerger, UnionBidirectionalConcatenates) {
  const std::vector<PointMatch> ab = {{1, 1, 2, 2, 0.5f}};
  const std::vector<PointMatch> ba = {{1.2f, 1.1f, 2.1f, 2.3f, 0.9f}, {9, 9, 9, 9, 1}};
  const auto all = UnionBidirectional(ab, ba);
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0].confidence, 0.5f);
  EXPECT_EQ(all[2].x0, 9.f);
  KeypointMerger merger;
  merger.SetCellSize(1, 1.0);
  merger.SetCellSize(2, 1.0);
  std::vector<uint32_t> rows;
  merger.AddPair(1, 2, all, &rows);
  EXPECT_EQ(rows, (std::vector<uint32_t>{1, 2}));  // the duplicate resolved by confidence
}

}  // namespace
}  // namespace loflat
