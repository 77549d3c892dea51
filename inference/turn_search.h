// The network is not rotation-invariant: a view turned by 90 or 180 degrees against the other
// (portrait against landscape, an upside-down photo) gets few matches. The turn search matches
// image b at each quarter turn and keeps the turn that matches best.
#pragma once

#include <array>
#include <functional>
#include <vector>

#include "common/point_match.h"
#include "inference/pair_matcher.h"

namespace loflat {

struct TurnSearchOptions {
  // A pair with at least this many matches at b's own orientation is taken as it is.
  int enough_matches = 300;
  // Another turn wins only with more than this many times the matches of b's own orientation.
  double margin = 1.5;
};

struct TurnSearchResult {
  int quarter_turns = 0;                            // image b's winning turn, clockwise
  std::array<int, 4> match_counts{-1, -1, -1, -1};  // per turn; -1 where not tried
  std::vector<PointMatch> matches;                  // of the winning turn, in original pixels
};

// Matches a with b_at(0) and, unless that gives enough matches, with b_at(1..3); b_at(k) gives
// image b's features at k quarter turns (the caller keeps them for other pairs).
TurnSearchResult MatchOverQuarterTurns(PairMatcher& matcher, const ImageFeatures& a,
                                       const std::function<const ImageFeatures&(int)>& b_at,
                                       const TurnSearchOptions& options = {});

}  // namespace loflat
