// Training pairs from synthetic piecewise-planar scenes (matcher/scene_rendering.h): a random
// world textured with crops of the training photographs, seen by two cameras with a wide
// baseline, rendered directly at the training size with exact depth. Every sample is a pure
// function of (seed, index), so a resumed run sees exactly the data it would have seen.
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "matcher/homography_pair.h"
#include "matcher/scene_rendering.h"
#include "matcher/training/depth_geometry.h"
#include "matcher/training/homography_dataset.h"
#include "matcher/training/photo_split.h"

namespace loflat {

struct SceneSample {
  cv::Mat image0, image1;  // CV_8UC1, the training size
  cv::Mat depth0, depth1;  // CV_32F, metres along the optical axis, 0 = sky
  cv::Matx33d K0, K1;
  cv::Matx33d R_0to1;  // x_cam1 = R_0to1 x_cam0 + t_0to1
  cv::Vec3d t_0to1;
  double overlap = 0;  // co-visible fraction (the smaller of both ways)
};

// The geometry the supervision uses (depth consistency 0.2, LOFLAT_SPEC section 3.1).
DepthGeometry GeometryOf(const SceneSample& sample);

struct SceneDatasetOptions {
  WorldOptions world;         // grey is forced on
  PairCameraOptions cameras;  // size is the training size
  PhotometricAugmentation photometric;
};

// Rotation up to 60 degrees, distance ratio 0.6-1.6, focal 0.7-1.5 x width, overlap >= 0.3.
SceneDatasetOptions DefaultSceneDataOptions(cv::Size size);

class SceneDataset {
 public:
  // Loads the photographs under `root` of `split` (SplitImageFiles, the homographic pairs'
  // split), as grey; those under a path containing "urban",
  // "facade" or "building" also texture walls preferentially. Throws std::runtime_error if
  // `root` holds no image of that split.
  SceneDataset(const std::string& root, DataSplit split, SceneDatasetOptions options);

  size_t source_count() const { return pool_.photos.size(); }
  const SceneDatasetOptions& options() const { return options_; }
  SceneSample Sample(uint64_t seed, uint64_t index) const;

 private:
  SceneDatasetOptions options_;
  TexturePool pool_;
};

}  // namespace loflat
