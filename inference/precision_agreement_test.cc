#include "inference/precision_agreement.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

MatchOutput Planted(std::vector<int64_t> i, std::vector<int64_t> j, std::vector<float> refined_xy) {
  MatchOutput out;
  const int64_t n = static_cast<int64_t>(i.size());
  out.coarse.b_ids = torch::zeros({n}, torch::kLong);
  out.coarse.i_ids = torch::tensor(i, torch::kLong);
  out.coarse.j_ids = torch::tensor(j, torch::kLong);
  out.coarse.mconf = torch::ones({n});
  out.mkpts1_f = torch::tensor(refined_xy).view({n, 2});
  return out;
}

// Tokens 1 and 3 keep their partners (moved by 0.5 and 1.0 px: median 0.75), token 2 changes
// partner and token 5 is new: 2 of the reference's 4 are identical.
TEST(PrecisionAgreementTest, IdenticalMatchesAndTheirMedianMove) {
  const MatchOutput reference = Planted({0, 1, 2, 3}, {10, 11, 12, 13}, {0, 0, 1, 1, 2, 2, 3, 3});
  const MatchOutput other = Planted({1, 2, 3, 5}, {11, 99, 13, 14}, {1, 1.5, 2, 2, 3.6, 3.8, 5, 5});
  const MatchAgreement agreement = CompareMatches(reference, other);
  EXPECT_EQ(agreement.reference_matches, 4);
  EXPECT_EQ(agreement.other_matches, 4);
  EXPECT_EQ(agreement.identical, 2);
  EXPECT_DOUBLE_EQ(agreement.IdenticalPercent(), 50.0);
  EXPECT_NEAR(agreement.median_refined_difference_px, 0.75, 1e-6);

  const MatchAgreement none = CompareMatches(reference, Planted({7}, {1}, {0, 0}));
  EXPECT_EQ(none.identical, 0);
  EXPECT_EQ(none.median_refined_difference_px, 0.0);
  EXPECT_EQ(CompareMatches(MatchOutput{}, MatchOutput{}).IdenticalPercent(), 0.0);
}

TEST(PrecisionAgreementTest, ShiftedPairIsACropOfOneTexture) {
  torch::manual_seed(1);
  const ShiftedPair pair = MakeShiftedTexturePair(64, 48, 21, 13);
  ASSERT_EQ(pair.image0.sizes(), (std::vector<int64_t>{1, 1, 48, 64}));
  ASSERT_EQ(pair.image1.sizes(), (std::vector<int64_t>{1, 1, 48, 64}));
  EXPECT_GE(pair.image0.min().item<float>(), 0.0f);
  EXPECT_LE(pair.image0.max().item<float>(), 1.0f);
  // image1(y, x) = image0(y + 13, x + 21) where both exist.
  EXPECT_TRUE(torch::equal(pair.image0.slice(2, 13, 48).slice(3, 21, 64),
                           pair.image1.slice(2, 0, 35).slice(3, 0, 43)));
  EXPECT_FALSE(torch::equal(pair.image0, pair.image1));
}

}  // namespace
}  // namespace loflat
