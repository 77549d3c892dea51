// The streamed dual-softmax matching against the full confidence matrix of coarse_matching.h.
#include "inference/coarse_matching_streamed.h"

#include <gtest/gtest.h>

#include <set>
#include <tuple>

namespace loflat {
namespace {

using MatchKey = std::tuple<int64_t, int64_t, int64_t>;

std::map<MatchKey, float> MatchMap(const CoarseMatches& m) {
  std::map<MatchKey, float> out;
  for (int64_t k = 0; k < m.size(); ++k) {
    out[{m.b_ids[k].item<int64_t>(), m.i_ids[k].item<int64_t>(), m.j_ids[k].item<int64_t>()}] =
        m.mconf[k].item<float>();
  }
  return out;
}

CoarseMatches FullMatches(const torch::Tensor& f0, const torch::Tensor& f1, const torch::Tensor& m0,
                          const torch::Tensor& m1, GridSize g0, GridSize g1,
                          const CoarseMatchingConfig& c) {
  const torch::Tensor conf = DualSoftmaxConfidence(f0, f1, m0, m1, c.temperature);
  return ExtractCoarseMatches(conf, g0, g1, m0, m1, c.threshold, c.border_rm);
}

// Streamed == full for several slab sizes; same order, same mconf.
void ExpectSameMatches(const torch::Tensor& f0, const torch::Tensor& f1, const torch::Tensor& m0,
                       const torch::Tensor& m1, GridSize g0, GridSize g1,
                       const CoarseMatchingConfig& c, int64_t min_matches,
                       bool bf16_similarity = false) {
  const CoarseMatches full = FullMatches(f0, f1, m0, m1, g0, g1, c);
  ASSERT_GE(full.size(), min_matches);
  const auto expected = MatchMap(full);
  for (const int64_t block_rows : {1, 3, 7, 1000}) {
    StreamedMatchingOptions options;
    options.block_elements = block_rows * f1.size(1);
    options.min_slab_rows = 1;
    options.bf16_similarity = bf16_similarity;
    const CoarseMatches streamed = StreamedCoarseMatches(f0, f1, m0, m1, g0, g1, c, options);
    ASSERT_EQ(streamed.size(), full.size()) << "block rows " << block_rows;
    EXPECT_TRUE(torch::equal(streamed.b_ids, full.b_ids));
    EXPECT_TRUE(torch::equal(streamed.i_ids, full.i_ids));
    EXPECT_TRUE(torch::equal(streamed.j_ids, full.j_ids));
    EXPECT_TRUE(torch::allclose(streamed.mconf, full.mconf.to(torch::kFloat32), 1e-4, 1e-6));
    EXPECT_EQ(MatchMap(streamed).size(), expected.size());
  }
}

TEST(StreamedCoarseMatching, RandomFeaturesGiveTheFullMatrixMatches) {
  torch::manual_seed(11);
  const GridSize g0{6, 9}, g1{7, 8};
  const torch::Tensor f0 = torch::randn({2, g0.tokens(), 16}) * 4;
  const torch::Tensor f1 = torch::randn({2, g1.tokens(), 16}) * 4;
  CoarseMatchingConfig c;
  // Threshold 0: the second pass over the slabs; 0.05: the candidates.
  for (const double threshold : {0.0, 0.05}) {
    c.threshold = threshold;
    c.border_rm = 1;
    ExpectSameMatches(f0, f1, {}, {}, g0, g1, c, 5);
    c.border_rm = 0;
    ExpectSameMatches(f0, f1, {}, {}, g0, g1, c, 5);
  }
}

// The bf16 similarity on features that bf16 holds exactly, with a power-of-two scale
// 1 / (C * temperature): its float32 products are then those of the float32 path, up to the
// order of the sums, and so are the matches.
TEST(StreamedCoarseMatching, Bf16SimilarityOfBf16FeaturesGivesTheFullMatrixMatches) {
  torch::manual_seed(14);
  const GridSize g0{6, 9}, g1{7, 8};
  const torch::Tensor f0 = (torch::randn({2, g0.tokens(), 16}) * 4).to(torch::kBFloat16);
  const torch::Tensor f1 = (torch::randn({2, g1.tokens(), 16}) * 4).to(torch::kBFloat16);
  CoarseMatchingConfig c;
  c.threshold = 0.0;
  c.border_rm = 1;
  c.temperature = 0.125;  // scale 1 / (16 * 0.125) = 1/2
  for (const double threshold : {0.0, 0.05}) {
    c.threshold = threshold;
    ExpectSameMatches(f0.to(torch::kFloat32), f1.to(torch::kFloat32), {}, {}, g0, g1, c, 5,
                      /*bf16_similarity=*/true);
  }
}

// Image 1 holds a shifted, noisy copy of image 0: many confident planted matches; the default
// threshold and border apply, and padded rows and columns must neither match nor count.
TEST(StreamedCoarseMatching, PlantedMatchesWithPaddingMasks) {
  torch::manual_seed(12);
  const GridSize g{10, 12};
  const torch::Tensor f0 = torch::randn({1, g.tokens(), 32}) * 6;
  const torch::Tensor f1 = torch::roll(f0, {1}, {1}) + 0.1 * torch::randn({1, g.tokens(), 32});
  torch::Tensor m0 = torch::ones({1, g.height, g.width}, torch::kBool);
  torch::Tensor m1 = m0.clone();
  m0.slice(1, 8).fill_(false);   // last two rows padded
  m1.slice(2, 10).fill_(false);  // last two columns padded
  m0 = m0.view({1, -1});
  m1 = m1.view({1, -1});
  const CoarseMatchingConfig c;  // threshold 0.2, border 2
  ExpectSameMatches(f0, f1, m0, m1, g, g, c, 20);
  ExpectSameMatches(f0, f1, {}, {}, g, g, c, 20);
}

TEST(StreamedCoarseMatching, AWeakPairFarBelowTheStrongSimilaritiesStillMatches) {
  // Tokens 1.. are strongly aligned (similarities about 105), the pair (0, 0) only weakly
  // (12.5) and anti-aligned with all the others (-16): every entry of column 0 lies more than 87
  // below the strongest entries, which the one-exponential column sums cannot resolve; the
  // exact recomputation of that column must keep the pair's confidence (about 1).
  const GridSize g{4, 4};
  torch::Tensor f0 = torch::zeros({1, g.tokens(), 4}), f1 = torch::zeros({1, g.tokens(), 4});
  for (int64_t t = 1; t < g.tokens(); ++t) {
    f0[0][t][0] = 6.5 + 0.01 * t;
    f1[0][t][0] = 6.5 + 0.013 * t;
  }
  for (auto* f : {&f0, &f1}) {
    (*f)[0][0][0] = -1.0;
    (*f)[0][0][1] = 2.0;
  }
  CoarseMatchingConfig c;
  c.temperature = 0.1;
  c.threshold = 0.5;
  c.border_rm = 0;
  ExpectSameMatches(f0, f1, {}, {}, g, g, c, 1);
  const auto matches = MatchMap(StreamedCoarseMatches(f0, f1, {}, {}, g, g, c));
  ASSERT_EQ(matches.count({0, 0, 0}), 1u);
  EXPECT_GT(matches.at({0, 0, 0}), 0.99f);
}

TEST(StreamedCoarseMatching, NoMatchesGivesEmptyTensors) {
  const GridSize g{5, 5};
  const torch::Tensor f = torch::zeros({1, g.tokens(), 4});
  CoarseMatchingConfig c;
  c.threshold = 0.99;
  const CoarseMatches m = StreamedCoarseMatches(f, f, {}, {}, g, g, c);
  EXPECT_EQ(m.size(), 0);
  EXPECT_EQ(m.mconf.numel(), 0);
}

}  // namespace
}  // namespace loflat
