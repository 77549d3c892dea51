// Training pairs from photographs: random crops warped by random homographies (scale, in-plane
// rotation, perspective tilt, translation) with photometric changes. Every sample is a pure
// function of (seed, index), so a resumed run sees exactly the data it would have seen.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "synthetic/homography_pair.h"
#include "training/photo_split.h"

namespace loflat {

struct HomographySample {
  cv::Mat image0, image1;  // CV_8UC1
  cv::Matx33d H_0to1;
};

struct HomographyDatasetOptions {
  cv::Size size{320, 240};
  HomographySampling sampling;
  PhotometricAugmentation photometric;
  double crop_factor = 1.6;  // source crop side = crop_factor x output side (capped by the image)
};

// Training defaults: scale 0.5-2x, rotation up to 30 degrees (the matcher is not rotation
// invariant; upright photographs rarely rotate more), strong tilt, translation.
HomographyDatasetOptions DefaultTrainingDataOptions(cv::Size size);

// The defaults plus the hard cases: scale 0.4-2.5x, a chance of 0.15 that the rotation is
// anything up to 180 degrees, exposure (dusk to overexposed) and vignetting changes with
// probability 0.3 each.
HomographyDatasetOptions HardTrainingDataOptions(cv::Size size);

class HomographyDataset {
 public:
  // Loads every image under `root` (recursively: jpg, jpeg, png, bmp, ppm, pgm, tif, tiff) of
  // the split, as grey. Throws std::runtime_error if `root` holds no image of that split.
  HomographyDataset(const std::string& root, DataSplit split, HomographyDatasetOptions options);

  size_t source_count() const { return sources_.size(); }
  const HomographyDatasetOptions& options() const { return options_; }
  HomographySample Sample(uint64_t seed, uint64_t index) const;

 private:
  HomographyDatasetOptions options_;
  std::vector<cv::Mat> sources_;
};

}  // namespace loflat
