// Extreme viewpoint changes on planes: a photograph on a wall (with a second photograph further
// back as the background), seen by one camera from near its normal and by another tilted up to
// 80 degrees away from it, at 0.25-4 times the distance, either view possibly turned in-plane.
#pragma once

#include <cstdint>
#include <random>

#include "synthetic/scene_rendering.h"

namespace loflat {

struct PlanePairOptions {
  cv::Size size{320, 240};
  double max_tilt0_deg = 30;                     // camera 0 from the plane's normal
  double min_tilt1_deg = 0, max_tilt1_deg = 80;  // camera 1 from the plane's normal
  double min_scale = 0.25, max_scale = 4;        // distance ratio camera 0 / camera 1 (log-uniform)
  double focal_min = 0.8, focal_max = 1.4;       // times the width
  double max_roll_deg = 10;
  double large_roll_probability = 0;  // per view: roll uniform in [-180, 180] instead
  double min_overlap = 0.15;          // CovisibleFraction both ways, at 1/4 resolution
  bool grey = true;
};

struct PlanePair {
  PlanarWorld world;
  SceneCameraModel camera0, camera1;
  double overlap = 0;
  double tilt1_deg = 0;  // camera 1's angle from the plane's normal
};

// A random plane world and camera pair from `seed`; textures from `pool` (procedural when
// empty). Throws std::invalid_argument on inconsistent options, std::runtime_error when no
// drawn pair overlaps enough.
PlanePair RandomPlanePair(uint64_t seed, const PlanePairOptions& options, const TexturePool& pool);

}  // namespace loflat
