// What the LoFLAT matcher of loflat_colmap_match is built from (the weights, preset, resolution and
// matching switches), apart from the matcher itself so that a shard plan can record it without
// LibTorch.
#pragma once

#include <cstdint>
#include <string>

namespace loflat {

struct LoflatSourceOptions {
  std::string weights;           // empty: the shipped default weights
  std::string config;            // empty: the weights' own preset
  int resize_longer_side = 840;  // matching resolution
  double threshold = -1.0;       // coarse threshold; < 0 keeps the model's
  // Match (a, b) and (b, a) and take the union: every image is image 0 of each of its pairs, so
  // its anchors (inference/anchor_lattice.h) are tracks through all the images that match them.
  bool bidirectional = true;
  // Keep only the matches whose anchor (image-0 end) lies on every anchor_stride-th coarse cell
  // in x and y: stride^2 fewer 3D points, each seen from as many images.
  int anchor_stride = 2;
  bool refine_matches = true;  // photometric sub-pixel refinement (match_refinement.h)
  // A pair that matches poorly is matched again with its second image turned by 90, 180 and 270
  // degrees, and the best turn kept (inference/turn_search.h): photos taken sideways or upside
  // down against the others.
  bool turn_search = true;
  int64_t cache_bytes = int64_t{3} << 30;  // backbone features kept in memory
  // An image is enlarged at most this much: a smaller one is matched at max_upscale x its longer
  // side instead of resize_longer_side (the features of a 12x upscale are no better, their
  // memory is 144x).
  double max_upscale = 2.0;
};

}  // namespace loflat
