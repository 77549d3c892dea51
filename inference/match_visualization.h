// Side-by-side picture of a pair's matches, each line coloured by its confidence.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "inference/pair_matcher.h"

namespace loflat {

// Both images side by side (scaled to the same height, at most `max_height` px), one line per
// match coloured by confidence (turbo colour map, low = blue, high = red), a caption and a
// colour bar. Inputs may be grey or colour.
cv::Mat DrawMatches(const cv::Mat& image0, const cv::Mat& image1,
                    const std::vector<PointMatch>& matches, const std::string& caption,
                    int max_height = 720);

}  // namespace loflat
