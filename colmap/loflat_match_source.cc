#include "colmap/loflat_match_source.h"

#include <algorithm>
#include <chrono>
#include <sstream>
#include <stdexcept>

#include "common/image_files.h"
#include "common/stopwatch.h"
#include "inference/anchor_lattice.h"
#include "inference/image_preprocess.h"
#include "inference/turn_search.h"
#include "model/io/model_loading.h"

namespace loflat {

namespace {

FeatureCacheLimits ByteLimits(int64_t cache_bytes) {
  FeatureCacheLimits limits;
  limits.max_bytes = cache_bytes;
  limits.eviction = CacheEviction::kLeastRecentlyUsed;
  return limits;
}

}  // namespace

std::vector<float> CoarseGlobalDescriptor(const torch::Tensor& coarse) {
  torch::NoGradGuard no_grad;
  // [1, C, H, W] -> [C]
  const torch::Tensor x = torch::relu(coarse.to(torch::kFloat32)).clamp_min(1e-6);
  torch::Tensor pooled = x.pow(3).mean({2, 3}).pow(1.0 / 3.0).flatten();
  pooled = pooled / pooled.norm().clamp_min(1e-12);
  pooled = pooled.contiguous();
  return {pooled.data_ptr<float>(), pooled.data_ptr<float>() + pooled.numel()};
}

LoflatMatchSource::LoflatMatchSource(std::vector<std::string> image_paths,
                                     const LoflatSourceOptions& options)
    : image_paths_(std::move(image_paths)),
      options_(options),
      cache_(
          ByteLimits(options.cache_bytes), [this](int index) { return ExtractImage(index); },
          FeatureBytes) {
  if (options_.resize_longer_side < kMinModelSide && options_.resize_longer_side > 0) {
    throw std::invalid_argument("resize must be at least " + std::to_string(kMinModelSide));
  }
  LoadedModel loaded = LoadModel(options_.weights, options_.config);
  weights_description_ =
      loaded.weights_path.empty() ? "random (no weights found)" : loaded.weights_path;
  PairMatcherOptions& matcher_options = matcher_options_;
  matcher_options.resize_longer_side = options_.resize_longer_side;
  matcher_options.threshold = options_.threshold;
  matcher_options.refine_matches = options_.refine_matches;
  const std::string preset = loaded.model->config().name;
  if (!(options_.max_upscale >= 1.0)) throw std::invalid_argument("max_upscale must be >= 1");
  matcher_ = std::make_unique<PairMatcher>(loaded.model, matcher_options);
  std::ostringstream fp;
  fp << "loflat config=" << preset << " weights=" << weights_description_
     << " resize=" << options_.resize_longer_side << " threshold=" << options_.threshold
     << " bidirectional=" << options_.bidirectional;
  if (options_.anchor_stride < 1) throw std::invalid_argument("anchor_stride must be >= 1");
  if (options_.anchor_stride > 1) fp << " anchor_stride=" << options_.anchor_stride;
  if (options_.turn_search) fp << " turn_search=1";
  // Unrefined ends were the only kind before the option existed: no suffix keeps their resume.
  if (options_.refine_matches) {
    fp << " refine=" << DescribeMatchRefinementOptions(matcher_options.refinement);
  }
  fingerprint_ = fp.str();
}

void LoflatMatchSource::SetImagePaths(std::vector<std::string> image_paths) {
  image_paths_ = std::move(image_paths);
  cache_.Clear();
  pixel_scale_.clear();
}

int LoflatMatchSource::ResizeFor(const cv::Size& original) const {
  const int requested = options_.resize_longer_side;
  const double limit = options_.max_upscale * std::max(original.width, original.height);
  if (requested <= 0 || requested <= limit) return requested;
  return static_cast<int>(limit);
}

cv::Size LoflatMatchSource::ModelSize(const cv::Size& original) const {
  return ModelInputSize(original, ResizeFor(original));
}

PairMemoryModel LoflatMatchSource::MemoryModel() const {
  int64_t weight_bytes = 0;
  for (const torch::Tensor& p : matcher_->model()->parameters()) {
    weight_bytes += p.numel() * static_cast<int64_t>(sizeof(float));
  }
  PairMemoryModel model = MemoryModelOf(matcher_->model()->config(), weight_bytes,
                                        matcher_->fast_path() != nullptr, torch::get_num_threads());
  model.any_quarter_turn = options_.turn_search;
  return model;
}

void LoflatMatchSource::DeclareImageSizes(const std::vector<cv::Size>& sizes) {
  std::ostringstream text;
  text << " max_upscale=" << options_.max_upscale;
  const std::string suffix = text.str();
  const bool limited = std::any_of(sizes.begin(), sizes.end(), [&](const cv::Size& size) {
    return ResizeFor(size) != options_.resize_longer_side;
  });
  const bool noted =
      fingerprint_.size() >= suffix.size() &&
      fingerprint_.compare(fingerprint_.size() - suffix.size(), suffix.size(), suffix) == 0;
  if (limited && !noted) fingerprint_ += suffix;
  if (!limited && noted) fingerprint_.resize(fingerprint_.size() - suffix.size());
}

PairMatcher& LoflatMatchSource::ExtractorFor(int resize) {
  if (resize == options_.resize_longer_side) return *matcher_;
  std::unique_ptr<PairMatcher>& extractor = reduced_extractors_[resize];
  if (!extractor) {
    PairMatcherOptions reduced = matcher_options_;
    reduced.resize_longer_side = resize;
    extractor = std::make_unique<PairMatcher>(matcher_->model(), reduced);
  }
  return *extractor;
}

const ImageFeatures& LoflatMatchSource::Features(int index, int keep, int quarter_turns) {
  const int count = static_cast<int>(image_paths_.size());
  if (index < 0 || index >= count) {
    throw std::out_of_range("image index " + std::to_string(index) + " out of range");
  }
  // Whatever the budget, the cache keeps the two images of the current pair.
  return cache_.Get(index + quarter_turns * count, keep);
}

ImageFeatures LoflatMatchSource::ExtractImage(int key) {
  const auto start = std::chrono::steady_clock::now();
  const int count = static_cast<int>(image_paths_.size());
  const int index = key % count, quarter_turns = key / count;
  CheckImageDataComplete(image_paths_[index]);
  const cv::Mat image = ReadGreyImage(image_paths_[index]);
  ImageFeatures features =
      ExtractorFor(ResizeFor(image.size())).Extract(image, image_paths_[index], quarter_turns);
  image_seconds_ += SecondsSince(start);
  pixel_scale_[index] = std::max(features.transform.scale_x(), features.transform.scale_y());
  return features;
}

int LoflatMatchSource::CacheCapacityImages() {
  if (image_paths_.empty()) return 2;
  const ImageFeatures& first = Features(0);
  const int64_t bytes = std::max<int64_t>(1, FeatureBytes(first));
  return static_cast<int>(std::clamp<int64_t>(options_.cache_bytes / bytes, 2, 1 << 30));
}

double LoflatMatchSource::PixelScale(int index) {
  const auto found = pixel_scale_.find(index);
  if (found != pixel_scale_.end()) return found->second;
  // The resize factor needs only the image size, not the features.
  const cv::Mat image = ReadGreyImage(image_paths_.at(index));
  const cv::Size model = ModelSize(image.size());
  const double scale = std::max(static_cast<double>(image.cols) / model.width,
                                static_cast<double>(image.rows) / model.height);
  pixel_scale_[index] = scale;
  return scale;
}

std::vector<float> LoflatMatchSource::GlobalDescriptor(int index) {
  return CoarseGlobalDescriptor(Features(index).maps.coarse);
}

std::vector<PointMatch> LoflatMatchSource::Match(int a, int b) {
  // Both feature sets must be alive together: fetch b, then a, which keeps b (the cache's
  // references stay valid until their entry is evicted).
  const ImageFeatures& fb = Features(b);
  const ImageFeatures& fa = Features(a, b);
  const auto start = std::chrono::steady_clock::now();
  std::vector<PointMatch> out;
  int turns = 0;
  if (options_.turn_search) {
    // b_at(0) is matched and done with before the turned features may evict it.
    TurnSearchResult search = MatchOverQuarterTurns(
        *matcher_, fa,
        [&](int k) -> const ImageFeatures& { return k == 0 ? fb : Features(b, a, k); });
    out = std::move(search.matches);
    turns = search.quarter_turns;
  } else {
    out = matcher_->Match(fa, fb);
  }
  out = KeepAnchoredOnLattice(std::move(out), fa.transform, options_.anchor_stride);
  if (options_.bidirectional) {
    const ImageFeatures& turned_b = Features(b, a, turns);  // fb may be evicted by now
    const std::vector<PointMatch> reverse = KeepAnchoredOnLattice(
        matcher_->Match(turned_b, fa), turned_b.transform, options_.anchor_stride);
    for (const PointMatch& m : reverse) out.push_back({m.x1, m.y1, m.x0, m.y0, m.confidence});
  }
  pair_seconds_ += SecondsSince(start);
  return out;
}

}  // namespace loflat
