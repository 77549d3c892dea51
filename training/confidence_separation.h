// How well a confidence separates right from wrong matches.
#pragma once

#include <utility>
#include <vector>

namespace loflat {

// ROC AUC of (confidence, right) pairs: the chance that a right match has a higher confidence
// than a wrong one, ties counted half (the Mann-Whitney statistic). 0 without both kinds.
double RocAuc(const std::vector<std::pair<double, bool>>& scored);

}  // namespace loflat
