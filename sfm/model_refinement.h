// --refine of loflat_reconstruct: photometric track refinement of the mapper's model, then
// COLMAP's point_triangulator and bundle_adjuster on the moved observations.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "sfm/colmap_model.h"
#include "sfm/reconstruction_pipeline.h"
#include "sfm/step_runner.h"
#include "sfm/track_refinement.h"

namespace loflat {

// --refine: photometric track refinement, re-triangulation and bundle adjustment of one model.
struct RefineSettings {
  TrackRefinementOptions tracks;
  bool clear_points = false;  // point_triangulator --clear_points (default: keep the tracks)
  // > 0: tracks.search_radius is replaced by AutoRefineRadius(model, auto_radius_resize).
  int auto_radius_resize = 0;
};

// The search radius for matches made at `matching_resize` (longer side) on larger photos:
// keypoints are merged in cells of 2 matching pixels, so their offsets grow with the downscale
// s = (largest camera side) / matching_resize: max(2, round(1.5 s)), at most 16. Measured on
// Herz-Jesus-P8 (3072 px photos, 840 px matching, s = 3.7): radius 2 left 11122 of 19316
// observations at the search edge (AUC@1 31.2 -> 49.5 %), radius 5 4072 (-> 61.9 %).
int AutoRefineRadius(const ColmapModel& model, int matching_resize);

struct RefinementRun {
  std::string model_dir;          // the refined model, in the mapper's folder (W/sparse/N)
  std::string unrefined_dir;      // the mapper's model, moved to W/sparse/N_unrefined
  std::vector<StageTime> stages;  // track_refinement, point_triangulator, bundle_adjuster
  TrackRefinementStats tracks;
  int keypoint_rows_rewritten = 0;  // database keypoints rows (images) rewritten
  bool clear_points = false;
  // The step that failed ("track_refinement: <why>", "point_triangulator", ...); empty on
  // success. After a failure model_dir still holds the mapper's model and the database its
  // original keypoints.
  std::string failed_step;
};

// Refines the mapper's model `model_dir` of `run` (images read from `image_path`): moves the
// observations (RefineTracks), writes them into the database's keypoints rows (same indices) and
// a copy of the model, runs `point_triangulator` and `bundle_adjuster` in W/refine/, then moves
// `model_dir` to `model_dir`_unrefined and the result to `model_dir`. Other models of sparse/
// are left as they are (the database rows of their images may have moved). Failures are
// recorded, not thrown, except for folders that cannot be written.
RefinementRun RefineModel(const PipelineSettings& settings, const RefineSettings& refine,
                          const PipelineRun& run, const std::string& model_dir,
                          const std::string& image_path, std::ostream& progress);

}  // namespace loflat
