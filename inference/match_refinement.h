// Photometric sub-pixel refinement of one pair's matches (PairMatcher runs it by default).
//
// The fine stage places the image-1 end of a match by a heatmap expectation over a 5x5 window at
// 1/2 resolution, a pixel or two from the truth, which limits homography and pose accuracy at
// tight thresholds. Correlating the image-0 patch of the match with image 1 does better where
// the surface is textured (docs/performance.md has the figures):
//
//  - local warp: an affine map x1 = A (x0 - p0) + b fitted by least squares to the matches whose
//    image-0 end lies within `neighbour_radius` of this one's (p0), refitted once without those
//    more than `max_fit_residual` off; dense matches sample a smooth surface densely enough
//    that this is its local plane-induced warp (to first order);
//  - template: `patch_size`^2 samples around p0 in image 0, at offsets A u in image 1;
//  - search: SearchNccPeak (common/patch_ncc.h) around b (or the end itself, `start_from_fit`);
//  - the end moves if a peak is found inside the search window with NCC >= `min_ncc`; it stays
//    where it was otherwise (flat patches, too few or collinear neighbours, a degenerate warp,
//    occlusion);
//  - all of this `passes` times, each pass fitting its warps to the ends of the previous one.
//
// Coordinates are those of the images given (pixel centres at integers); PairMatcher passes the
// model-input images, so sizes and radii are in matching pixels, whatever the original size.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace loflat {

struct MatchRefinementOptions {
  int patch_size = 11;    // odd, image-0 pixels
  int search_radius = 3;  // first pass: integer offsets in [-R, R]^2 around the start
  // Later passes: their warps and starts come from refined neighbours, so the ends are close.
  int later_search_radius = 1;
  int subpixel_iterations = 1;  // see NccSearchOptions
  double min_ncc = 0.7;
  double min_patch_std = 0.012;    // of the image-0 patch, image units (3/255 for [0, 1] images)
  double neighbour_radius = 40.0;  // image-0 pixels around p0 for the affine fit (5 coarse cells)
  int min_neighbours = 4;          // matches in the fit, this one included
  double max_fit_residual = 3.0;   // image-1 pixels
  double max_scale_change = 4.0;   // |det A| within [1/s^2, s^2]
  // Search around the fit's b (the neighbours' consensus for this end, which averages their
  // independent fine-stage errors) rather than around the end itself.
  bool start_from_fit = true;
  // Passes over all matches, each fitting its warps to the previous pass's ends: the first
  // pass's warps come from ~1-2 px ends, the next ones' from refined ones.
  int passes = 2;
};

struct MatchRefinementStats {
  int64_t matches = 0;
  int64_t moved = 0;
  int64_t no_warp = 0;      // too few neighbours, collinear ones, or a degenerate affine map
  int64_t low_texture = 0;  // flat image-0 patch
  int64_t not_found = 0;    // outside the image, at the search border or no proper peak
  int64_t low_ncc = 0;
  double mean_shift = 0.0;  // over the moved ends, pixels
  double seconds = 0.0;
};

// Throws std::invalid_argument for options that cannot work (even patch, radius < 1, ...).
void CheckMatchRefinementOptions(const MatchRefinementOptions& options);

// Moves `points1[k]` (the image-1 end of match k, whose image-0 end is `points0[k]`) onto the
// correlation peak of its image-0 patch. Images: single-channel CV_8U or CV_32F. Throws
// std::invalid_argument if the point lists differ in length or the options are bad.
MatchRefinementStats RefineMatches(const cv::Mat& image0, const cv::Mat& image1,
                                   const std::vector<Eigen::Vector2d>& points0,
                                   std::vector<Eigen::Vector2d>& points1,
                                   const MatchRefinementOptions& options = {});

// The settings in one line ("patch 11, radius 3 then 1, 2 passes, ..."): every field, so that
// two option sets describe alike only if they refine alike (loflat_colmap_match's resume check).
std::string DescribeMatchRefinementOptions(const MatchRefinementOptions& options);

// "moved 812/1004 (mean 0.62 px) in 0.05 s; kept: 20 no warp, 31 flat, 90 not found, 51 low NCC".
std::string DescribeMatchRefinement(const MatchRefinementStats& stats);

}  // namespace loflat
