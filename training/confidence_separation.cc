#include "training/confidence_separation.h"

#include <algorithm>
#include <cstdint>

namespace loflat {

double RocAuc(const std::vector<std::pair<double, bool>>& scored) {
  std::vector<std::pair<double, bool>> s = scored;
  std::sort(s.begin(), s.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  double rank_sum = 0;  // of the right matches, ranks from 1, tied ranks averaged
  int64_t positives = 0;
  for (size_t i = 0; i < s.size();) {
    size_t j = i;
    while (j < s.size() && s[j].first == s[i].first) ++j;
    const double mean_rank = (i + 1 + j) / 2.0;
    for (size_t k = i; k < j; ++k) {
      if (s[k].second) rank_sum += mean_rank, ++positives;
    }
    i = j;
  }
  const int64_t negatives = static_cast<int64_t>(s.size()) - positives;
  if (positives == 0 || negatives == 0) return 0.0;
  return (rank_sum - positives * (positives + 1) / 2.0) /
         (static_cast<double>(positives) * static_cast<double>(negatives));
}

}  // namespace loflat
