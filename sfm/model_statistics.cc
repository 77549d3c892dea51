#include "sfm/model_statistics.h"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace loflat {

std::vector<double> ReprojectionErrors(const ColmapModel& model, const ModelPoint3D& point) {
  std::vector<double> errors;
  errors.reserve(point.track.size());
  for (const auto& [image_id, point2D_idx] : point.track) {
    const auto image = model.images.find(image_id);
    if (image == model.images.end() || point2D_idx >= image->second.points2D.size()) {
      throw std::invalid_argument("track of point " + std::to_string(point.id) +
                                  " refers to image " + std::to_string(image_id) + " point " +
                                  std::to_string(point2D_idx) + ", which is not in the model");
    }
    const auto camera = model.cameras.find(image->second.camera_id);
    if (camera == model.cameras.end()) {
      throw std::invalid_argument("image " + image->second.name + " refers to missing camera " +
                                  std::to_string(image->second.camera_id));
    }
    const Eigen::Vector3d x_cam = image->second.R() * point.xyz + image->second.t;
    const Eigen::Vector2d pixel = ProjectToPixel(camera->second, x_cam);
    errors.push_back((pixel - image->second.points2D[point2D_idx]).norm());
  }
  return errors;
}

ModelStatistics ComputeStatistics(const ColmapModel& model) {
  ModelStatistics stats;
  stats.cameras = static_cast<int>(model.cameras.size());
  stats.registered_images = static_cast<int>(model.images.size());
  stats.total_images = stats.registered_images;
  stats.points = static_cast<int64_t>(model.points.size());

  bool projectable = !model.points.empty();
  for (const auto& [id, camera] : model.cameras) {
    projectable = projectable && CanProjectWithCameraModel(camera.model_id);
  }
  double stored_sum = 0.0, recomputed_sum = 0.0;
  int64_t stored_count = 0, recomputed_count = 0;
  for (const auto& [id, point] : model.points) {
    stats.observations += static_cast<int64_t>(point.track.size());
    if (point.error != -1.0) {  // COLMAP's "has error" test
      stored_sum += point.error;
      ++stored_count;
    }
    if (projectable && !point.track.empty()) {
      double sum = 0.0;
      for (const double e : ReprojectionErrors(model, point)) sum += e;
      recomputed_sum += sum / point.track.size();
      ++recomputed_count;
    }
  }
  if (stats.points > 0) {
    stats.mean_track_length = static_cast<double>(stats.observations) / stats.points;
  }
  if (stats.registered_images > 0) {
    stats.mean_observations_per_image =
        static_cast<double>(stats.observations) / stats.registered_images;
  }
  stats.mean_reprojection_error = stored_count > 0 ? stored_sum / stored_count : 0.0;
  stats.recomputed_reprojection_error = recomputed_count > 0
                                            ? recomputed_sum / recomputed_count
                                            : std::numeric_limits<double>::quiet_NaN();
  return stats;
}

}  // namespace loflat
