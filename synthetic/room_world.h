// Synthetic indoor rooms for wide-baseline training pairs: a box interior (floor, ceiling and
// four walls, many of them plain and poorly textured), furniture standing on the floor, framed
// photographs on the walls, and lamps whose light falls off and casts the furniture's shadows.
// Cameras move inside the room at close range, so pairs show strong parallax.
#pragma once

#include <cstdint>

#include "synthetic/scene_rendering.h"

namespace loflat {

struct RoomOptions {
  double width_min = 3, width_max = 7;  // along x (m)
  double depth_min = 3, depth_max = 8;  // along y
  double height_min = 2.4, height_max = 3.2;
  double plain_wall_probability = 0.6;  // a wall painted rather than covered in photographs
  int min_furniture = 2, max_furniture = 8;
  double stack_probability = 0.3;  // a smaller box put on a piece of furniture
  int max_pictures = 4;            // framed photographs on the walls
  int min_lamps = 1, max_lamps = 3;
  bool grey = true;
};

struct Room {
  PlanarWorld world;  // its lighting() is the room's lamps, with shadows
  double width = 0, depth = 0, height = 0;
};

// A random room from `seed`, centred at the origin with its floor at z = 0; textures from
// `pool` (procedural when empty). Throws std::invalid_argument on inconsistent options.
Room RandomRoom(uint64_t seed, const RoomOptions& options, const TexturePool& pool);

// Camera pairs for `room`: eye heights 1-1.9 m, 0.6-3.5 m from the point looked at (within
// the room's size), up to 70 degrees apart, wide-angle focal 0.5-1.1 x width.
PairCameraOptions RoomCameraOptions(const Room& room, cv::Size size);

}  // namespace loflat
