// Ground truth for training from known pair geometry (LOFLAT_SPEC section 3): coarse matches by
// warping each image's coarse grid into the other image with a mutual check, and fine targets
// in the normalised window frame.
#pragma once

#include <torch/torch.h>
#include <opencv2/core.hpp>

#include "model/attention.h"
#include "model/coarse_matching.h"

namespace loflat {

// Maps model-input pixels of one image of a pair to the other (pixel centres at integers).
// Points without a valid correspondence (outside the other image, occluded, no depth) come out
// as NaN.
class PairGeometry {
 public:
  virtual ~PairGeometry() = default;
  virtual torch::Tensor Warp0To1(const torch::Tensor& points0) const = 0;  // [N, 2] float64
  virtual torch::Tensor Warp1To0(const torch::Tensor& points1) const = 0;
};

class HomographyGeometry : public PairGeometry {
 public:
  // x1 ~ H x0; image sizes bound the valid region of each image.
  HomographyGeometry(const cv::Matx33d& H_0to1, cv::Size size0, cv::Size size1);
  torch::Tensor Warp0To1(const torch::Tensor& points0) const override;
  torch::Tensor Warp1To0(const torch::Tensor& points1) const override;

 private:
  cv::Matx33d H_0to1_, H_1to0_;
  cv::Size size0_, size1_;
};

// Applies H to [N, 2] float64 points; NaN where the result falls outside `bounds` (with the
// half-pixel margin of the pixel-centre convention) or at or beyond the horizon.
torch::Tensor ApplyHomographyToPoints(const cv::Matx33d& H, const torch::Tensor& points,
                                      cv::Size bounds);

struct CoarseSupervision {
  torch::Tensor conf_gt;  // [B, L, S] float, 1 at ground-truth matches
  CoarseMatches matches;  // the ground-truth matches (mconf = 1)
  torch::Tensor warped0;  // [B, L, 2] image-0 coarse points warped into image 1 (NaN: none)
};

// For every batch element: cell i of image 0 (point stride * (x, y)) and cell j of image 1 are
// a ground-truth match when i warps into cell j (nearest cell) and j warps back into cell i.
CoarseSupervision BuildCoarseSupervision(const std::vector<const PairGeometry*>& geometry,
                                         GridSize grid0, GridSize grid1, int stride);

// Fine targets of `matches` in the [-1, 1] window frame: (warp(p0_i) - p1_j) / radius_px with
// radius_px = (window / 2) * fine stride. [M, 2]; NaN where there is no correspondence.
torch::Tensor FineTargets(const CoarseSupervision& supervision, const CoarseMatches& matches,
                          GridSize grid1, int stride, double radius_px);

// The coarse matches that feed the fine level in training (LoFTR's scheme): the predictions,
// subsampled to at most n_train - pad_min, then at least pad_min ground-truth matches drawn
// with replacement (mconf 0), n_train = floor(coarse_percent * batch * min(L, S)).
CoarseMatches TrainingFineMatches(const CoarseMatches& predicted, const CoarseMatches& truth,
                                  int64_t batch, int64_t tokens0, int64_t tokens1,
                                  double coarse_percent, int64_t pad_min);

}  // namespace loflat
