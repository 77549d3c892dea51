// Pair geometry from depth maps and a relative pose (LOFLAT_SPEC section 3.1, step 2):
// unproject with the source depth, move into the other camera, project, and keep the point
// only where the other camera sees the same surface (depth consistency).
#pragma once

#include <torch/torch.h>
#include <opencv2/core.hpp>

#include "training/supervision.h"

namespace loflat {

class DepthGeometry : public PairGeometry {
 public:
  // depth0, depth1: CV_32F at the model-input size of each image, metres along the optical
  // axis, 0 = no depth. x_cam1 = R_0to1 x_cam0 + t_0to1; pixel ~ K x_cam with pixel centres
  // at integers. A warped point is kept when |d_other - z| / d_other < max_relative_difference
  // with d_other the other depth map at the nearest pixel (the spec's 0.2); LoFTR's coarse
  // supervision ignores this mask, here occluded points come out NaN as PairGeometry asks.
  // Throws std::invalid_argument for empty or non-CV_32F depth maps.
  DepthGeometry(cv::Mat depth0, cv::Mat depth1, const cv::Matx33d& K0, const cv::Matx33d& K1,
                const cv::Matx33d& R_0to1, const cv::Vec3d& t_0to1,
                double max_relative_difference = 0.2);

  torch::Tensor Warp0To1(const torch::Tensor& points0) const override;
  torch::Tensor Warp1To0(const torch::Tensor& points1) const override;

 private:
  struct View {
    cv::Mat depth;
    cv::Matx33d K, K_inv;
  };
  torch::Tensor Warp(const View& from, const View& to, const cv::Matx33d& R, const cv::Vec3d& t,
                     const torch::Tensor& points) const;

  View view0_, view1_;
  cv::Matx33d R_0to1_, R_1to0_;
  cv::Vec3d t_0to1_, t_1to0_;
  double max_relative_difference_;
};

// Depth of `depth` (CV_32F, 0 = none) at sub-pixel point (x, y): the bilinear interpolation
// of inverse depth when the four neighbours lie on one plane (inverse depth is affine in the
// pixel coordinates on a plane, so this is exact there), else the nearest pixel's depth.
// 0 outside the image (beyond the half-pixel margin) or without depth.
double SampleDepth(const cv::Mat& depth, double x, double y);

}  // namespace loflat
