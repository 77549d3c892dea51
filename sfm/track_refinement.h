// Multi-view photometric track refinement (`loflat_reconstruct --refine`).
//
// loflat_colmap_match merges dense matches into one keypoint per cell at the confidence-weighted
// mean of the match ends, so the observations of one track are not exactly the same surface point
// in every image (sub-cell inconsistency of ~0.5-1 px). This moves every observation of a track
// onto the surface point that its reference observation sees:
//
//  - reference: the observation with the smallest reprojection error; observations within
//    `reference_tie_px` of it are tied and the most fronto-parallel view of the plane wins;
//  - local plane: through the 3D point, normal from PCA of the `normal_neighbours` nearest 3D
//    points of the model, or the direction to the reference camera when that neighbourhood is
//    not planar (or too small);
//  - warp: every pixel of a `patch_size` square around the reference observation is unprojected
//    (distortion removed exactly, by Newton iterations on the camera model), intersected with the
//    plane and projected into the target image with the target's camera model. This is the
//    plane-induced homography between the undistorted images, composed with each camera's own
//    distortion (SIMPLE_RADIAL, RADIAL, OPENCV), so no image is resampled by undistortion;
//  - search: the warped patch is placed on the target's current observation and moved by integer
//    offsets in [-search_radius, search_radius]^2; the NCC maximum is refined by a 2-D quadratic
//    fit of its 3x3 neighbourhood, then re-centred and fitted again on 3x3 stencils of 1/2, 1/4,
//    ... px (`subpixel_iterations` times): the NCC peak of a finite patch is not symmetric, so a
//    +-1 px fit alone leaves ~0.07 px errors (measured in track_refinement_test: 0.045 -> 0.01
//    px mean). Images are sampled with cubic convolution;
//  - accepted if NCC >= min_ncc, the quadratic is a proper maximum and the total shift stays
//    strictly below search_radius; otherwise the observation is kept where it was. Reference
//    patches whose grey-level standard deviation is below `min_patch_std` are not used.
//
// Images are 8-bit grey; pixel coordinates follow COLMAP (the top-left pixel's centre is
// (0.5, 0.5)). Nothing here links LibTorch or Ceres.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "sfm/colmap_model.h"

namespace loflat {

struct TrackRefinementOptions {
  int patch_size = 11;          // odd, pixels of the reference image
  int search_radius = 2;        // R: integer offsets in [-R, R]^2 around the current position
  int subpixel_iterations = 2;  // re-centred 3x3 quadratic fits after the first one
  double min_ncc = 0.8;
  double min_patch_std = 3.0;  // grey levels (0..255) of the reference patch
  int normal_neighbours = 12;
  // PCA of the neighbourhood: planar if smallest / middle eigenvalue is below this.
  double max_planarity_ratio = 0.3;
  double reference_tie_px = 0.05;
  // Observations whose viewing ray meets the plane at more than this angle from its normal are
  // not refined (the warp is ill-conditioned at grazing angles).
  double max_view_angle_deg = 75.0;
};

struct TrackRefinementStats {
  int64_t points = 0;                // 3D points of the model
  int64_t points_refined = 0;        // with >= 1 observation moved
  int64_t observations = 0;          // observations of points with a track of >= 2
  int64_t observations_moved = 0;    // accepted (the reference is never moved)
  int64_t references = 0;            // one per point with a track of >= 2
  int64_t rejected_low_texture = 0;  // observations of points whose reference patch is flat
  int64_t rejected_low_ncc = 0;
  int64_t rejected_search_edge = 0;  // maximum at the border of the search or shift >= R
  int64_t rejected_outside = 0;      // the warped patch leaves the target image
  int64_t rejected_geometry = 0;     // grazing view, point behind a camera, no quadratic peak
  int64_t normals_from_neighbours = 0;
  int64_t normals_from_camera = 0;
  double mean_shift_px = 0.0;  // over the moved observations
  double median_shift_px = 0.0;
  double seconds = 0.0;
};

// One moved observation: model image, its point2D index (= the keypoint row in the database).
struct ObservationUpdate {
  uint32_t image_id = 0;
  uint32_t point2D_idx = 0;
  Eigen::Vector2d before = Eigen::Vector2d::Zero();
  Eigen::Vector2d after = Eigen::Vector2d::Zero();
  double ncc = 0.0;
};

struct TrackRefinementResult {
  ColmapModel model;  // the input with the moved points2D (3D points are not re-triangulated)
  std::vector<ObservationUpdate> updates;  // sorted by (image_id, point2D_idx)
  TrackRefinementStats stats;
};

// Grey images by model image id. Every image that observes a point of a track of >= 2 must be
// there, at its camera's size; throws std::invalid_argument naming the image otherwise, and for
// bad options or camera models that cannot be projected. `progress`, if given, gets a progress
// line (points done/total, rate, ETA).
TrackRefinementResult RefineTracks(const ColmapModel& model,
                                   const std::map<uint32_t, cv::Mat>& grey_images,
                                   const TrackRefinementOptions& options = {},
                                   std::ostream* progress = nullptr);

// The images of `model` read from `image_path`/<name> as 8-bit grey. Throws std::runtime_error
// naming the file that is missing, cannot be decoded or does not have its camera's size.
std::map<uint32_t, cv::Mat> LoadModelImagesGrey(const ColmapModel& model,
                                                const std::string& image_path);

// Writes the updates into the keypoints table of the COLMAP database (same rows, so matches and
// two_view_geometries stay valid), in one transaction: `after` positions, or `before` ones with
// `revert` (undoing a refinement). Each touched keypoint row must hold `model`'s number of
// points2D for that image and, at each updated index, the position being replaced (within 1e-3
// px); otherwise nothing is written and a std::runtime_error names the database and the image.
// Returns the number of keypoint rows rewritten.
int WriteUpdatesToDatabase(const std::string& database_path, const ColmapModel& model,
                           const std::vector<ObservationUpdate>& updates, bool revert = false);

// One line: "moved 8123/20011 observations of 6001 points (mean 0.41 px), rejected: ...".
std::string DescribeRefinement(const TrackRefinementStats& stats);

}  // namespace loflat
