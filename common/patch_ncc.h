// Normalised cross-correlation of a warped patch: the sub-pixel search that both the two-view
// match refinement (inference/match_refinement.h) and the multi-view track refinement
// (sfm/track_refinement.h) run. The caller decides the warp (the offset of each patch
// sample from the patch centre in the target image); this finds where the patch fits best.
//
// Coordinates have pixel centres at integers; images are single-channel CV_8U or CV_32F.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

namespace loflat {

// Keys' cubic convolution (a = -0.5) at (x, y); false where the 4x4 support leaves the image.
// Bilinear interpolation blurs by an amount that depends on the sub-pixel phase, which biases a
// correlation peak towards pixel centres; cubic convolution is closer to the band-limited image.
bool SampleCubic(const cv::Mat& image, double x, double y, float* value);

// Turns raw patch samples into a correlation reference: zero mean, unit norm. False (samples
// unspecified) if their standard deviation is below `min_std` (a flat patch has no peak).
bool NormalizeReference(std::vector<float>& samples, double min_std);

// A reference patch as seen in the target image.
struct NccTemplate {
  std::vector<Eigen::Vector2d> offsets;           // target-image offsets from the patch centre
  const std::vector<float>* reference = nullptr;  // NormalizeReference'd, one per offset
};

// NCC of the template with its centre at `centre`; false if a sample leaves the image.
// `scratch` is reused between calls to avoid allocations.
bool PatchNcc(const cv::Mat& image, const NccTemplate& tpl, const Eigen::Vector2d& centre,
              std::vector<float>& scratch, double* ncc);

// Maximum of the least-squares quadratic through a 3x3 grid f[dy + 1][dx + 1] (unit steps);
// false if the quadratic has no maximum or it lies more than one step from the centre.
bool QuadraticPeak(const double f[3][3], Eigen::Vector2d* peak);

struct NccSearchOptions {
  int search_radius = 2;        // R: integer offsets in [-R, R]^2 around the start
  int subpixel_iterations = 2;  // re-centred 3x3 quadratic fits on 1/2, 1/4, ... px stencils
};

enum class NccSearchStatus {
  kFound,       // a proper peak strictly inside the search window
  kOutside,     // the template left the image
  kSearchEdge,  // the best integer offset, or the refined peak, is R or more from the start
  kNoPeak,      // the quadratic through the best offset's neighbourhood has no maximum
};

struct NccSearchResult {
  NccSearchStatus status = NccSearchStatus::kNoPeak;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  double ncc = 0.0;  // at `position` (kFound only)
};

// Integer search in [-R, R]^2 around `start`, a quadratic fit of the best offset's 3x3
// neighbourhood, then `subpixel_iterations` re-centred fits on stencils of 1/2, 1/4, ... px: the
// NCC peak of a finite patch is not symmetric, so a +-1 px fit alone misplaces it by ~0.1 px
// (the local quadratic's error shrinks with the square of the stencil).
NccSearchResult SearchNccPeak(const cv::Mat& image, const NccTemplate& tpl,
                              const Eigen::Vector2d& start, const NccSearchOptions& options,
                              std::vector<float>& scratch);

}  // namespace loflat
