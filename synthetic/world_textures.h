// The texture list of a synthetic world under construction: crops of photographs and plain
// painted surfaces (low texture), each added once and referred to by its index from faces.
#pragma once

#include <random>
#include <vector>

#include <opencv2/core.hpp>

#include "synthetic/scene_rendering.h"

namespace loflat {

class WorldTextures {
 public:
  // Textures come from `pool` (procedural ones when it is empty), as grey or BGR.
  WorldTextures(const TexturePool& pool, bool grey);

  // A random crop of a photograph, its side uniform in [side_min, side_max] (clipped to the
  // photograph), aspect within 3:4-4:3; facades preferred when `facade`. Returns its index.
  int Crop(std::mt19937& rng, int side_min, int side_max, bool facade = false);
  // A painted surface: a photograph crop reduced to its lowest frequencies, at 4-20% of its
  // contrast around a random grey, with fine grain; what walls and ceilings of rooms show.
  int Plain(std::mt19937& rng);

  int width(int index) const { return textures_.at(index).cols; }
  const std::vector<cv::Mat>& textures() const { return textures_; }

 private:
  cv::Mat RandomPhoto(std::mt19937& rng, bool facade);

  const TexturePool& pool_;
  int type_;
  std::vector<cv::Mat> textures_;
};

}  // namespace loflat
