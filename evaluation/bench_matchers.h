// The matchers that loflat_eval_pairs compares, behind one face: LoFLAT and the OpenCV SIFT
// reference, each computing an image's features once per cache entry.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "common/point_match.h"
#include "evaluation/pair_benchmark.h"
#include "evaluation/sift_matcher.h"
#include "inference/feature_cache.h"
#include "inference/pair_matcher.h"
#include "model/io/model_loading.h"

namespace loflat {

// One matcher of a benchmark: matches of pair (i, j) of its images, in original pixels.
class BenchMatcher {
 public:
  virtual ~BenchMatcher() = default;
  virtual std::string name() const = 0;
  virtual std::string description() const = 0;
  virtual std::vector<PointMatch> Match(int i, int j) = 0;
};

// The features cache of both matchers: at most `cache_images` images (2 or more), lowest image
// index evicted first (the order pairs are visited in, pair_evaluation.h).
FeatureCacheLimits BenchCacheLimits(size_t cache_images);

class SiftBenchMatcher : public BenchMatcher {
 public:
  // `benchmark` must outlive the matcher.
  SiftBenchMatcher(const PairBenchmark& benchmark, int resize, size_t cache_images);
  std::string name() const override { return "sift"; }
  std::string description() const override;
  std::vector<PointMatch> Match(int i, int j) override;

 private:
  SiftMatcher matcher_;
  FeatureCache<SiftFeatures> cache_;
};

class LoflatBenchMatcher : public BenchMatcher {
 public:
  // `benchmark` must outlive the matcher. A pair whose estimated peak memory exceeds
  // `memory_budget` bytes is refused (Match throws std::runtime_error naming the larger image
  // and a --resize that would fit).
  LoflatBenchMatcher(const PairBenchmark& benchmark, LoadedModel loaded, PairMatcherOptions options,
                     size_t cache_images, int64_t memory_budget);
  std::string name() const override { return "loflat"; }
  std::string description() const override { return description_; }
  std::vector<PointMatch> Match(int i, int j) override;

 private:
  void CheckMemoryBudget(const ImageFeatures& a, const ImageFeatures& b, int i, int j);

  int64_t memory_budget_;
  std::vector<std::string> paths_;
  std::string description_;
  PairMatcher matcher_;
  FeatureCache<ImageFeatures> cache_;
};

}  // namespace loflat
