// The reference matcher of the benchmarks: OpenCV SIFT with Lowe's ratio test and a mutual
// nearest-neighbour check, on exactly the pixels the LoFLAT path sees (same resize rule and
// interpolation, inference/image_preprocess.h), with matches in original-image pixels.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <string>
#include <vector>

#include "inference/image_preprocess.h"
#include "inference/pair_matcher.h"

namespace loflat {

struct SiftFeatures {
  std::vector<cv::Point2f> keypoints;  // original pixels (pixel centres at integers)
  cv::Mat descriptors;                 // CV_32F, one row per keypoint
  ImageTransform transform;
};

struct SiftMatcherOptions {
  int resize_longer_side = 840;  // <= 0 keeps the size; floored to multiples of 8 like LoFLAT's
  double ratio = 0.8;            // Lowe ratio: nearest / second nearest distance below this
  bool mutual = true;            // also require image 0's point to be image 1's nearest
};

// The 8-bit grey image at model-input size that PrepareImage feeds the network, and its
// transform. Throws what PrepareImage throws.
cv::Mat PreparedGrey8(const cv::Mat& image, int resize_longer_side, const std::string& name,
                      ImageTransform* transform);

class SiftMatcher {
 public:
  explicit SiftMatcher(SiftMatcherOptions options = {});

  SiftFeatures Extract(const cv::Mat& image, const std::string& name = "image") const;
  // Confidence = 1 - ratio of the two nearest distances.
  std::vector<PointMatch> Match(const SiftFeatures& a, const SiftFeatures& b) const;

  const SiftMatcherOptions& options() const { return options_; }

 private:
  SiftMatcherOptions options_;
  cv::Ptr<cv::SIFT> sift_;
};

}  // namespace loflat
