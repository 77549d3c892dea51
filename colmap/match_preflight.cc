#include "colmap/match_preflight.h"

#include <algorithm>
#include <limits>
#include <ostream>
#include <stdexcept>

namespace loflat {

namespace {

cv::Size ToCvSize(const ImageSize& size) {
  return cv::Size(static_cast<int>(size.width), static_cast<int>(size.height));
}

}  // namespace

void CheckModelSizes(const NamedImageSizes& sizes, const MatchingBackend& matcher) {
  std::vector<std::string> problems;
  for (const auto& [name, size] : sizes) {
    try {
      matcher.ModelSize(ToCvSize(size));
    } catch (const std::invalid_argument& e) {
      problems.push_back("image '" + name + "': " + e.what());
    }
  }
  if (problems.empty()) return;
  std::string message = std::to_string(problems.size()) + " image(s) too small for the model";
  for (size_t i = 0; i < problems.size() && i < 5; ++i) message += "; " + problems[i];
  throw std::runtime_error(message + ". Nothing was written");
}

MemoryNeed EstimateRunMemory(const NamedImageSizes& sizes, const MatchingBackend& matcher,
                             const PairMemoryModel& model, int resize, int64_t cache_bytes) {
  MemoryNeed need;
  int64_t grid_h = 0, grid_w = 0, features = 0, largest = -1;
  for (const auto& [name, size] : sizes) {
    const cv::Size input = matcher.ModelSizeAt(ToCvSize(size), resize);
    const int64_t h = input.height / 8, w = input.width / 8;
    grid_h = std::max(grid_h, h);
    grid_w = std::max(grid_w, w);
    features += EstimateFeatureBytes(model, h, w);
    if (h * w > largest) {
      largest = h * w;
      need.image = name;
      need.model_size = input;
    }
  }
  // A turn search caches up to four turns of an image.
  if (model.any_quarter_turn) features *= 4;
  need.bytes = EstimatePairPeakBytes(model, grid_h, grid_w) + std::min(cache_bytes, features);
  return need;
}

void CheckMemoryBudget(const NamedImageSizes& sizes, const MatchingBackend& matcher,
                       int requested_resize, int64_t cache_bytes, int64_t budget,
                       std::ostream& log) {
  const PairMemoryModel model = matcher.MemoryModel();
  const MemoryNeed need = EstimateRunMemory(sizes, matcher, model, requested_resize, cache_bytes);
  log << "loflat_colmap_match: estimated peak memory " << FormatBytes(need.bytes)
      << " (largest model input " << need.model_size.width << "x" << need.model_size.height << ", '"
      << need.image << "'), budget " << FormatBytes(budget) << "\n";
  if (need.bytes <= budget) return;
  const int fits = LargestFittingResize(
      [&](int resize) {
        try {
          return EstimateRunMemory(sizes, matcher, model, resize, cache_bytes).bytes;
        } catch (const std::invalid_argument&) {  // some image too small at this size
          return std::numeric_limits<int64_t>::max();
        }
      },
      requested_resize, budget);
  throw std::runtime_error(
      "matching image '" + need.image + "' at " + std::to_string(need.model_size.width) + "x" +
      std::to_string(need.model_size.height) + " would need about " + FormatBytes(need.bytes) +
      " (pair peak and feature cache, estimated), over the budget of " + FormatBytes(budget) +
      " (--max_memory_mb); " +
      (fits > 0 ? "--resize " + std::to_string(fits) + " would fit"
                : std::string("no --resize fits; lower --cache_mb or raise --max_memory_mb")) +
      ". Nothing was written");
}

}  // namespace loflat
