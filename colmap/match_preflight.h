// The checks loflat_colmap_match makes on the images and the matcher before the database is
// written: every image large enough for the model, and the estimated peak memory within budget.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <opencv2/core/types.hpp>
#include <string>
#include <utility>
#include <vector>

#include "colmap/image_registration.h"
#include "colmap/matching_backend.h"

namespace loflat {

using NamedImageSizes = std::vector<std::pair<std::string, ImageSize>>;

// Throws std::runtime_error ("N image(s) too small for the model", naming up to five, "Nothing
// was written") if the model input of any image is below the model's minimum.
void CheckModelSizes(const NamedImageSizes& sizes, const MatchingBackend& matcher);

// Peak memory of the worst pair (the images padded to the largest 1/8 grid of all images) plus
// the feature cache (at most `cache_bytes`, at most every image's features), at `resize`, with
// the image that sets the grid.
struct MemoryNeed {
  int64_t bytes = 0;
  std::string image;
  cv::Size model_size;
};
MemoryNeed EstimateRunMemory(const NamedImageSizes& sizes, const MatchingBackend& matcher,
                             const PairMemoryModel& model, int resize, int64_t cache_bytes);

// Writes the estimate to `log`; throws std::runtime_error, before anything is written, if it
// exceeds `budget`, naming the image that sets the grid and the --resize that would fit.
void CheckMemoryBudget(const NamedImageSizes& sizes, const MatchingBackend& matcher,
                       int requested_resize, int64_t cache_bytes, int64_t budget,
                       std::ostream& log);

}  // namespace loflat
