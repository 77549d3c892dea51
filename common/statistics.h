// Order statistics of small samples (benchmark repeats, per-image errors).
#pragma once

#include <vector>

namespace loflat {

// The median (the mean of the two middle values for an even count); NaN for no values.
double Median(std::vector<double> values);

}  // namespace loflat
