#include "inference/turn_search.h"

namespace loflat {

TurnSearchResult MatchOverQuarterTurns(PairMatcher& matcher, const ImageFeatures& a,
                                       const std::function<const ImageFeatures&(int)>& b_at,
                                       const TurnSearchOptions& options) {
  TurnSearchResult result;
  result.matches = matcher.Match(a, b_at(0));
  const int own = static_cast<int>(result.matches.size());
  result.match_counts[0] = own;
  if (own >= options.enough_matches) return result;
  for (int turns = 1; turns < 4; ++turns) {
    std::vector<PointMatch> matches = matcher.Match(a, b_at(turns));
    const int count = static_cast<int>(matches.size());
    result.match_counts[turns] = count;
    const int best = static_cast<int>(result.matches.size());
    const bool beats_own = count > options.margin * own;
    if (beats_own && count > best) {
      result.matches = std::move(matches);
      result.quarter_turns = turns;
    }
  }
  return result;
}

}  // namespace loflat
