#include "evaluation/sift_matcher.h"

#include <stdexcept>

namespace loflat {

cv::Mat PreparedGrey8(const cv::Mat& image, int resize_longer_side, const std::string& name,
                      ImageTransform* transform) {
  // Going through PrepareImage guarantees the LoFLAT path's pixels; its [0, 1] floats are k/255,
  // so scaling back and rounding recovers the 8-bit values exactly.
  const PreparedImage prepared = PrepareImage(image, resize_longer_side, name);
  const torch::Tensor bytes =
      (prepared.image[0][0] * 255.0).round().clamp(0, 255).to(torch::kUInt8).contiguous();
  cv::Mat grey(static_cast<int>(bytes.size(0)), static_cast<int>(bytes.size(1)), CV_8UC1,
               bytes.data_ptr<uint8_t>());
  if (transform != nullptr) *transform = prepared.transform;
  return grey.clone();
}

SiftMatcher::SiftMatcher(SiftMatcherOptions options)
    : options_(options), sift_(cv::SIFT::create()) {
  if (!(options_.ratio > 0 && options_.ratio <= 1)) {
    throw std::invalid_argument("SIFT ratio must lie in (0, 1]");
  }
}

SiftFeatures SiftMatcher::Extract(const cv::Mat& image, const std::string& name) const {
  SiftFeatures features;
  const cv::Mat grey = PreparedGrey8(image, options_.resize_longer_side, name, &features.transform);
  std::vector<cv::KeyPoint> keypoints;
  sift_->detectAndCompute(grey, cv::noArray(), keypoints, features.descriptors);
  features.keypoints.reserve(keypoints.size());
  for (const cv::KeyPoint& k : keypoints) {
    const cv::Point2d p = features.transform.ToOriginal(cv::Point2d(k.pt.x, k.pt.y));
    features.keypoints.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
  }
  return features;
}

std::vector<PointMatch> SiftMatcher::Match(const SiftFeatures& a, const SiftFeatures& b) const {
  std::vector<PointMatch> matches;
  if (a.keypoints.size() < 2 || b.keypoints.size() < 2) return matches;
  const cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> forward;
  matcher.knnMatch(a.descriptors, b.descriptors, forward, 2);
  std::vector<cv::DMatch> backward;
  if (options_.mutual) matcher.match(b.descriptors, a.descriptors, backward);
  for (const std::vector<cv::DMatch>& knn : forward) {
    if (knn.size() < 2) continue;
    const cv::DMatch& best = knn[0];
    if (!(best.distance < options_.ratio * knn[1].distance)) continue;
    if (options_.mutual && backward[best.trainIdx].trainIdx != best.queryIdx) continue;
    const cv::Point2f& p0 = a.keypoints[best.queryIdx];
    const cv::Point2f& p1 = b.keypoints[best.trainIdx];
    const float confidence = knn[1].distance > 0 ? 1.0f - best.distance / knn[1].distance : 0.0f;
    matches.push_back({p0.x, p0.y, p1.x, p1.y, confidence});
  }
  return matches;
}

}  // namespace loflat
