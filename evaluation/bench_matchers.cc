#include "evaluation/bench_matchers.h"

#include <algorithm>
#include <limits>
#include <stdexcept>

#include "common/memory_budget.h"
#include "inference/image_preprocess.h"

namespace loflat {

FeatureCacheLimits BenchCacheLimits(size_t cache_images) {
  FeatureCacheLimits limits;
  limits.max_entries = cache_images;
  limits.eviction = CacheEviction::kLowestIndex;
  return limits;
}

SiftBenchMatcher::SiftBenchMatcher(const PairBenchmark& benchmark, int resize, size_t cache_images)
    : matcher_(SiftMatcherOptions{resize}),
      cache_(BenchCacheLimits(cache_images), [&benchmark, this](int index) {
        const std::string& path = benchmark.image_paths[index];
        return matcher_.Extract(ReadGreyImage(path), path);
      }) {}

std::string SiftBenchMatcher::description() const {
  return "OpenCV SIFT (default parameters), ratio 0.8, mutual check";
}

std::vector<PointMatch> SiftBenchMatcher::Match(int i, int j) {
  const SiftFeatures& a = cache_.Get(i, j);
  const SiftFeatures& b = cache_.Get(j, i);
  return matcher_.Match(a, b);
}

LoflatBenchMatcher::LoflatBenchMatcher(const PairBenchmark& benchmark, LoadedModel loaded,
                                       PairMatcherOptions options, size_t cache_images,
                                       int64_t memory_budget)
    : memory_budget_(memory_budget),
      paths_(benchmark.image_paths),
      description_("LoFLAT '" + loaded.model->config().name + "', " +
                   (loaded.weights_path.empty() ? "random weights" : loaded.weights_path) +
                   (options.refine_matches ? ", NCC-refined ends" : ", fine-stage ends")),
      matcher_(loaded.model, options),
      cache_(BenchCacheLimits(cache_images), [&benchmark, this](int index) {
        const std::string& path = benchmark.image_paths[index];
        return matcher_.Extract(ReadGreyImage(path), path);
      }) {}

std::vector<PointMatch> LoflatBenchMatcher::Match(int i, int j) {
  const ImageFeatures& a = cache_.Get(i, j);
  const ImageFeatures& b = cache_.Get(j, i);
  CheckMemoryBudget(a, b, i, j);
  return matcher_.Match(a, b);
}

// The estimate comes from the pair's padded coarse grid at the matching resize.
void LoflatBenchMatcher::CheckMemoryBudget(const ImageFeatures& a, const ImageFeatures& b, int i,
                                           int j) {
  int64_t weight_bytes = 0;
  for (const torch::Tensor& p : matcher_.model()->parameters()) {
    weight_bytes += p.numel() * static_cast<int64_t>(sizeof(float));
  }
  const PairMemoryModel model =
      MemoryModelOf(matcher_.model()->config(), weight_bytes, matcher_.fast_path() != nullptr,
                    torch::get_num_threads());
  const auto bytes_at = [&](int resize) {
    try {
      const cv::Size sa = ModelInputSize(a.transform.original, resize);
      const cv::Size sb = ModelInputSize(b.transform.original, resize);
      return EstimatePairPeakBytes(model, std::max(sa.height, sb.height) / 8,
                                   std::max(sa.width, sb.width) / 8);
    } catch (const std::invalid_argument&) {  // an image too small at this size
      return std::numeric_limits<int64_t>::max();
    }
  };
  const int resize = matcher_.options().resize_longer_side;
  const int64_t need = bytes_at(resize);
  if (need <= memory_budget_) return;
  const bool a_larger = a.transform.model.area() >= b.transform.model.area();
  const int fits = LargestFittingResize(
      bytes_at, resize > 0 ? resize : std::max(a.transform.model.width, a.transform.model.height),
      memory_budget_);
  throw std::runtime_error("matching image '" + (a_larger ? paths_[i] : paths_[j]) +
                           "' would need about " + FormatBytes(need) +
                           " (estimated pair peak), over the budget of " +
                           FormatBytes(memory_budget_) + " (--max_memory_mb); " +
                           (fits > 0 ? "--resize " + std::to_string(fits) + " would fit"
                                     : std::string("no --resize fits")));
}

}  // namespace loflat
