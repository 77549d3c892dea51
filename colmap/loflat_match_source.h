// PairMatchSource backed by the LoFLAT matcher: backbone features are computed once per image
// and kept in a byte-bounded least-recently-used cache, so a pair costs only the transformers and
// the fine stage while its images' features are cached.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "colmap/loflat_source_options.h"
#include "colmap/pair_match_source.h"
#include "common/memory_budget.h"
#include "inference/feature_cache.h"
#include "inference/pair_matcher.h"

namespace loflat {

class LoflatMatchSource : public PairMatchSource {
 public:
  // `image_paths` are full paths, in the order the indices refer to. Throws if the weights
  // cannot be loaded.
  LoflatMatchSource(std::vector<std::string> image_paths, const LoflatSourceOptions& options);

  // Replaces the image list (and forgets cached features), e.g. once the database is read.
  void SetImagePaths(std::vector<std::string> image_paths);

  // The longer side an image of `original` size is matched at: resize_longer_side, but at most
  // max_upscale x its own longer side.
  int ResizeFor(const cv::Size& original) const;
  // The model input size of an image (ModelInputSize at ResizeFor). Throws std::invalid_argument
  // if the image is too small for the model.
  cv::Size ModelSize(const cv::Size& original) const;
  // What EstimatePairPeakBytes needs to know of this matcher.
  PairMemoryModel MemoryModel() const;
  // Records the sizes of the images to be matched: if the upscale limit changes any of them
  // the fingerprint says so (a database matched without the limit is not resumed).
  void DeclareImageSizes(const std::vector<cv::Size>& sizes);

  std::vector<PointMatch> Match(int a, int b) override;
  double PixelScale(int index) override;
  std::vector<float> GlobalDescriptor(int index) override;
  std::string Fingerprint() const override { return fingerprint_; }
  int CacheCapacityImages() override;
  double ImageSeconds() const override { return image_seconds_; }
  double PairSeconds() const override { return pair_seconds_; }

  // Where the weights came from ("random" if none were found) and the preset in use.
  const std::string& weights_description() const { return weights_description_; }
  int64_t features_computed() const { return cache_.computed(); }
  int64_t cached_bytes() const { return cache_.bytes(); }

 private:
  // The features of `index` turned clockwise by `quarter_turns`, never evicting `keep` (the
  // other image of the pair, unturned). The cache holds each turn under its own key.
  const ImageFeatures& Features(int index, int keep = FeatureCache<ImageFeatures>::kKeepNone,
                                int quarter_turns = 0);
  // Reads and extracts the image and turn of cache key `key` (what the cache computes).
  ImageFeatures ExtractImage(int key);

  std::vector<std::string> image_paths_;
  LoflatSourceOptions options_;
  // The extractor for images matched at `resize` (ResizeFor): matcher_ or one made for it.
  PairMatcher& ExtractorFor(int resize);

  std::unique_ptr<PairMatcher> matcher_;
  PairMatcherOptions matcher_options_;
  std::map<int, std::unique_ptr<PairMatcher>> reduced_extractors_;  // by resize
  std::string fingerprint_, weights_description_;
  FeatureCache<ImageFeatures> cache_;  // byte-bounded, least recently used evicted first
  std::unordered_map<int, double> pixel_scale_;
  double image_seconds_ = 0, pair_seconds_ = 0;
};

// GeM pooling (p = 3) of ReLU'd coarse backbone features over the valid cells, L2-normalised:
// a cheap global descriptor whose dot products rank images by shared content.
std::vector<float> CoarseGlobalDescriptor(const torch::Tensor& coarse);

}  // namespace loflat
