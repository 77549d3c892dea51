// Deterministic synthetic grey images with matchable structure at every scale, used as
// sources for synthetic homography pairs when no photographs are at hand.
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

namespace loflat {

// Returns a CV_8UC1 image of `size`: multi-octave value noise overlaid with random
// filled/outlined polygons, ellipses, rectangles and lines drawn from coarse to fine scales,
// a few rotated checker and brick patches, and a faint fine-grain noise so that flat fills are
// not featureless. The same (size, seed) gives the same pixels on every run; it uses OpenCV's
// own cv::RNG, whose sequence does not depend on the standard library.
// Throws std::invalid_argument if `size` is not positive.
cv::Mat ProceduralTexture(cv::Size size, uint32_t seed);

}  // namespace loflat
