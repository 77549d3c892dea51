// Training pairs from synthetic 3D scenes with exact depth, rendered directly at the training
// size: courtyards (synthetic/scene_rendering.h), indoor rooms (room_world.h), object rings
// (object_world.h) and extreme views of planes (plane_world.h), textured with crops of the
// training photographs. Every sample is a pure function of (seed, index), so a resumed run sees
// exactly the data it would have seen.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "synthetic/homography_pair.h"
#include "synthetic/object_world.h"
#include "synthetic/plane_world.h"
#include "synthetic/room_world.h"
#include "synthetic/scene_rendering.h"
#include "training/depth_geometry.h"
#include "training/homography_dataset.h"
#include "training/photo_split.h"

namespace loflat {

enum class SceneKind { kCourtyard, kRoom, kObjects, kPlane };
constexpr SceneKind kSceneKinds[] = {SceneKind::kCourtyard, SceneKind::kRoom, SceneKind::kObjects,
                                     SceneKind::kPlane};
// "courtyard", "room", "objects", "plane".
const char* SceneKindName(SceneKind kind);
// Throws std::invalid_argument for an unknown name.
SceneKind ParseSceneKind(const std::string& name);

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
  SceneKind kind = SceneKind::kCourtyard;
  WorldOptions world;         // courtyards; grey is forced on
  PairCameraOptions cameras;  // courtyards (rooms and object rings derive theirs); size is used
  RoomOptions room;
  ObjectWorldOptions objects;
  PlanePairOptions plane;
  PhotometricAugmentation photometric;
  // Per view, the chance of an in-plane roll uniform in [-180, 180] degrees.
  double large_roll_probability = 0;
  // The chance that view 1 is lit differently (another sun, ambient, lamp strengths).
  double relight_probability = 0;
};

// Courtyards: rotation up to 60 degrees, distance ratio 0.6-1.6, focal 0.7-1.5 x width,
// overlap >= 0.3, upright views, the same light in both.
SceneDatasetOptions DefaultSceneDataOptions(cv::Size size);

// The hard cases of `kind` at `size`: every view may be rolled (probability 0.15 each), view 1
// relit with probability 0.5, exposure and vignetting changes on top of the usual photometric
// ones; for courtyards distance ratios 0.4-2.5, for planes tilts to 80 degrees and scale
// 0.25-4x.
SceneDatasetOptions HardSceneDataOptions(SceneKind kind, cv::Size size);

// `base` with its sun turned (elevation 15-75 degrees, azimuth up to 120 degrees away), its
// ambient scaled by 0.7-1.3 and each lamp's intensity by 0.3-1.7.
Lighting ChangedLighting(const Lighting& base, std::mt19937& rng);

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
  SceneSample SampleOnce(std::mt19937& rng) const;

  SceneDatasetOptions options_;
  TexturePool pool_;
};

}  // namespace loflat
