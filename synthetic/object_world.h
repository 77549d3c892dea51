// Synthetic object-centred scenes for wide-baseline training pairs: a cluster of boxes on a
// textured ground (some stacked, some identical copies side by side: repeated structure), far
// walls behind, sunlight with cast shadows. Cameras stand on a ring around the cluster, up to
// 90 degrees apart, so objects occlude themselves and each other differently in each view.
#pragma once

#include <cstdint>

#include "synthetic/scene_rendering.h"

namespace loflat {

struct ObjectWorldOptions {
  int min_objects = 3, max_objects = 8;
  double cluster_radius_min = 0.5, cluster_radius_max = 1.2;  // object centres within it (m)
  double object_size_min = 0.15, object_size_max = 0.9;       // side lengths (m)
  double stack_probability = 0.3;                             // an object put on the previous one
  double repeat_probability = 0.3;  // an identical copy of the previous object beside it
  double wall_distance_min = 6, wall_distance_max = 10;
  bool grey = true;
};

struct ObjectWorld {
  PlanarWorld world;  // its lighting() is the sun, with shadows
  double cluster_radius = 1;
};

// A random object scene from `seed` around the origin; textures from `pool` (procedural when
// empty). Throws std::invalid_argument on inconsistent options.
ObjectWorld RandomObjectWorld(uint64_t seed, const ObjectWorldOptions& options,
                              const TexturePool& pool);

// Camera pairs on a ring around the cluster: 1.6-3.5 cluster radii away, eye heights 0.3-2.5
// m, looking at the cluster, up to 90 degrees apart.
PairCameraOptions ObjectRingCameraOptions(const ObjectWorld& scene, cv::Size size);

}  // namespace loflat
