#include "training/homography_dataset.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

namespace loflat {
namespace {

// Uniform integer in [lo, hi] from the raw generator (portable across standard libraries).
int UniformInt(std::mt19937& rng, int lo, int hi) {
  return lo + static_cast<int>(rng() % static_cast<uint32_t>(hi - lo + 1));
}

}  // namespace

HomographyDatasetOptions DefaultTrainingDataOptions(cv::Size size) {
  HomographyDatasetOptions o;
  o.size = size;
  o.sampling.min_scale = 0.5;
  o.sampling.max_scale = 2.0;
  o.sampling.max_rotation_deg = 30.0;
  o.sampling.max_tilt = 0.5;
  o.sampling.max_translation = 0.25;
  o.sampling.min_overlap = 0.35;
  return o;
}

HomographyDatasetOptions HardTrainingDataOptions(cv::Size size) {
  HomographyDatasetOptions o = DefaultTrainingDataOptions(size);
  o.sampling.min_scale = 0.4;
  o.sampling.max_scale = 2.5;
  o.sampling.large_rotation_probability = 0.15;
  o.photometric.exposure_probability = 0.3;
  o.photometric.vignette_probability = 0.3;
  return o;
}

HomographyDataset::HomographyDataset(const std::string& root, DataSplit split,
                                     HomographyDatasetOptions options)
    : options_(std::move(options)) {
  for (const std::string& file : SplitImageFiles(root, split)) {
    cv::Mat image = cv::imread(file, cv::IMREAD_GRAYSCALE);
    if (!image.empty()) sources_.push_back(std::move(image));  // unreadable files are skipped
  }
  if (sources_.empty()) {
    throw std::runtime_error("no readable image of the " + std::string(SplitName(split)) +
                             " split under '" + root + "'");
  }
}

HomographySample HomographyDataset::Sample(uint64_t seed, uint64_t index) const {
  std::seed_seq seq{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32),
                    static_cast<uint32_t>(index), static_cast<uint32_t>(index >> 32)};
  std::mt19937 rng(seq);
  // A source/crop that admits no valid homography (too small, too thin) is replaced by another
  // draw from the same generator, so the result stays a function of (seed, index).
  constexpr int kAttempts = 8;
  for (int attempt = 0;; ++attempt) {
    const cv::Mat& source = sources_[rng() % sources_.size()];
    const cv::Size crop(
        std::min(source.cols, static_cast<int>(options_.size.width * options_.crop_factor)),
        std::min(source.rows, static_cast<int>(options_.size.height * options_.crop_factor)));
    const int x = UniformInt(rng, 0, source.cols - crop.width);
    const int y = UniformInt(rng, 0, source.rows - crop.height);
    try {
      const HomographyPair pair = MakeHomographyPair(
          source(cv::Rect(x, y, crop.width, crop.height)), options_.size, options_.sampling, rng);
      HomographySample sample;
      sample.image0 = ApplyPhotometric(pair.image0, options_.photometric, rng);
      sample.image1 = ApplyPhotometric(pair.image1, options_.photometric, rng);
      sample.H_0to1 = pair.H_0to1;
      return sample;
    } catch (const std::runtime_error&) {
      if (attempt + 1 == kAttempts) throw;
    }
  }
}

}  // namespace loflat
