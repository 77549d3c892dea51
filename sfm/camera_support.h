// Whether each registered camera of a model is borne out by the matches it was built from. Of
// the verified matches an image shares with the other registered images, a right camera's
// agree with the model's two poses (small epipolar distance); a camera registered through false
// two-view geometries (repeated or symmetric structure, a flipped near-planar pair) contradicts
// its other pairs. Such a camera is worse than a missing one: nothing else tells the user.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "sfm/colmap_model.h"

namespace loflat {

// The verified matches of one image pair, in COLMAP pixels of each image.
struct PairPoints {
  uint32_t image_a = 0, image_b = 0;
  std::vector<Eigen::Vector2d> a, b;
};

struct CameraSupport {
  uint32_t image_id = 0;
  std::string name;
  int pairs = 0;           // verified pairs with another registered image
  int agreeing_pairs = 0;  // of those, pairs most of whose matches the model's poses explain
  int64_t matches = 0, agreeing_matches = 0;
};

struct CameraSupportOptions {
  double max_error_px = 4.0;  // epipolar (Sampson) distance of a match the poses explain
  // A camera is doubted when the poses explain less than this share of its verified matches.
  // Counted over matches, not pairs: in a ring every view also has false pairs with the views
  // opposite, whose few matches contradict even a right camera.
  double min_agreeing_matches = 0.5;
};

// The normalised image coordinates (z = 1) that ProjectToPixel maps to `pixel`, by Gauss-Newton
// on the camera's distortion.
Eigen::Vector2d PixelToNormalized(const ModelCamera& camera, const Eigen::Vector2d& pixel);

// Sampson distance of a match under the relative pose of two model images, in pixels (the
// normalised distance times the cameras' mean focal length).
double SampsonDistancePx(const ColmapModel& model, const ModelImage& a, const ModelImage& b,
                         const Eigen::Vector2d& pixel_a, const Eigen::Vector2d& pixel_b);

// Support of every registered image from the pairs whose both images are registered, sorted by
// image id; pairs naming unregistered images are skipped.
std::vector<CameraSupport> MeasureCameraSupport(const ColmapModel& model,
                                                const std::vector<PairPoints>& pairs,
                                                const CameraSupportOptions& options = {});

// The images the measure doubts: verified pairs with at least two other registered images, and
// less than options.min_agreeing_matches of their matches explained by the model.
std::vector<uint32_t> DoubtedCameras(const std::vector<CameraSupport>& support,
                                     const CameraSupportOptions& options = {});

// The verified matches (two_view_geometries inliers) of every pair of the model's registered
// images, read from the COLMAP database they were mapped from (images matched by name).
// Throws std::runtime_error naming the database if it cannot be read.
std::vector<PairPoints> ReadVerifiedPairPoints(const std::string& database_path,
                                               const ColmapModel& model);

}  // namespace loflat
