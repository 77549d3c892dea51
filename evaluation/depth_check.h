// Dense ground truth from depth maps: reading them (16-bit PNG/PGM, MegaDepth HDF5) and checking
// matches against the depth-projected truth, as a second measure beside the pose AUC.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "evaluation/pose_metrics.h"
#include "inference/pair_matcher.h"

namespace loflat {

// A depth map (CV_32FC1, z along the optical axis, 0 = unknown) of an image of size image_size
// with intrinsics K; the map may have another resolution than the image (same aspect ratio).
struct DepthView {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  cv::Mat depth;
  cv::Size image_size;
};

// Reads a depth map as CV_32FC1 times `scale`: `.h5` (HDF5 dataset "depth", floating point) or
// any single-channel image OpenCV reads unchanged (16-bit PNG/PGM). Non-finite and negative
// values become 0. Throws std::runtime_error naming the file when it is missing, unreadable or
// not single-channel.
cv::Mat ReadDepthMap(const std::string& path, double scale = 1.0);

// The view of a camera with a depth map (camera.depth_path, camera.depth_scale) of its image of
// `image_size`. Throws std::runtime_error naming the file when the map is unreadable or its aspect
// ratio differs from the image's by more than a pixel of the map.
DepthView LoadDepthView(const Eigen::Matrix3d& K, const std::string& depth_path, double scale,
                        cv::Size image_size);

// The depth at image pixel (x, y) (pixel centres at integers): the nearest map pixel after scaling
// image coordinates to the map's resolution; 0 outside the map or where it is unknown.
double DepthAt(const DepthView& view, double x, double y);

struct DepthCheckOptions {
  double max_error_px = 3.0;  // an image-1 end this close to the projected truth is correct
  // the projected point's depth and depth 1 there must agree to this relative difference
  double max_relative_depth_difference = 0.2;
};

// Counts of one pair's (or a sum of pairs') matches against the depth-projected truth.
struct DepthCheck {
  int matches = 0;
  int no_depth = 0;  // image-0 end without depth: not counted
  // depth 1 at the projection differs from the projected depth by the relative threshold or
  // more (occluded in image 1, or the maps disagree): counted apart
  int occluded = 0;
  int checked = 0;     // the rest, the denominator of the share
  int unverified = 0;  // of checked: projection behind camera 1, outside image 1 or without depth 1
  int within = 0;      // of checked: image-1 end within max_error_px of the projection
  double Share() const { return checked > 0 ? static_cast<double>(within) / checked : 0.0; }
  DepthCheck& operator+=(const DepthCheck& other);
};

// Unprojects each match's image-0 end with depth 0 and K0, moves it by T_0to1 (x_1 = R x_0 + t,
// metric like the depth maps) and projects it with K1; matches in original pixels of
// undistorted images.
DepthCheck CheckMatchesWithDepth(const std::vector<PointMatch>& matches, const DepthView& view0,
                                 const DepthView& view1, const RelativePose& T_0to1,
                                 const DepthCheckOptions& options = {});

}  // namespace loflat
