// Summary figures of a sparse model, as `colmap model_analyzer` prints them, plus a reprojection
// error recomputed from the poses, points and camera models.
#pragma once

#include <cstdint>

#include "sfm/colmap_model.h"

namespace loflat {

struct ModelStatistics {
  int cameras = 0;
  int registered_images = 0;
  int total_images = 0;  // not in the model: set by the caller (e.g. the database's images)
  int64_t points = 0;
  int64_t observations = 0;                  // sum of track lengths
  double mean_track_length = 0.0;            // observations / points
  double mean_observations_per_image = 0.0;  // observations / registered images
  // COLMAP's figure: the mean of the stored per-point errors (those that are not -1).
  double mean_reprojection_error = 0.0;
  // The same average recomputed here: per point the mean pixel distance between each observation
  // and the projection of the point, then the mean over points. NaN if a camera model cannot be
  // projected (see CanProjectWithCameraModel) or there are no points.
  double recomputed_reprojection_error = 0.0;
};

// Throws std::invalid_argument if a track refers to an image or 2D point not in the model.
ModelStatistics ComputeStatistics(const ColmapModel& model);

// Pixel distances between each observation of `point` and its projection. Throws
// std::invalid_argument for a track element not in the model or a camera model that cannot
// be projected.
std::vector<double> ReprojectionErrors(const ColmapModel& model, const ModelPoint3D& point);

}  // namespace loflat
