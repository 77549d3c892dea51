#include "synthetic/world_textures.h"

#include <algorithm>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "synthetic/portable_random.h"
#include "synthetic/procedural_texture.h"

namespace loflat {

WorldTextures::WorldTextures(const TexturePool& pool, bool grey)
    : pool_(pool), type_(grey ? CV_8UC1 : CV_8UC3) {}

cv::Mat WorldTextures::RandomPhoto(std::mt19937& rng, bool facade) {
  cv::Mat photo;
  if (pool_.empty()) {
    photo = ProceduralTexture({512, 512}, static_cast<uint32_t>(rng()));
  } else {
    const bool from_facades =
        !pool_.facades.empty() && (pool_.photos.empty() || (facade && Bernoulli(rng, 0.7)));
    const std::vector<cv::Mat>& source = from_facades ? pool_.facades : pool_.photos;
    photo = source[UniformInt(rng, 0, static_cast<int>(source.size()) - 1)];
  }
  if (photo.empty() || photo.depth() != CV_8U || (photo.channels() != 1 && photo.channels() != 3)) {
    throw std::invalid_argument("WorldTextures: photographs must be non-empty 8-bit grey or BGR");
  }
  if (photo.type() == type_) return photo;
  cv::Mat converted;
  cv::cvtColor(photo, converted, photo.channels() == 1 ? cv::COLOR_GRAY2BGR : cv::COLOR_BGR2GRAY);
  return converted;
}

int WorldTextures::Crop(std::mt19937& rng, int side_min, int side_max, bool facade) {
  const cv::Mat photo = RandomPhoto(rng, facade);
  const int side = UniformInt(rng, side_min, side_max);
  const double aspect = LogUniform(rng, 0.75, 1.33);
  const int w = std::clamp(cvRound(side * std::sqrt(aspect)), 1, photo.cols);
  const int h = std::clamp(cvRound(side / std::sqrt(aspect)), 1, photo.rows);
  const int x = UniformInt(rng, 0, photo.cols - w), y = UniformInt(rng, 0, photo.rows - h);
  textures_.push_back(photo(cv::Rect(x, y, w, h)).clone());
  return static_cast<int>(textures_.size()) - 1;
}

int WorldTextures::Plain(std::mt19937& rng) {
  const cv::Mat photo = RandomPhoto(rng, false);
  const int w = std::min(photo.cols, 256), h = std::min(photo.rows, 256);
  const int x = UniformInt(rng, 0, photo.cols - w), y = UniformInt(rng, 0, photo.rows - h);
  cv::Mat f;
  photo(cv::Rect(x, y, w, h)).convertTo(f, CV_32F);
  cv::GaussianBlur(f, f, cv::Size(0, 0), Uniform(rng, 12, 30));
  const cv::Scalar mean = cv::mean(f);
  const double contrast = Uniform(rng, 0.04, 0.2);
  const double level = Uniform(rng, 90, 215);
  f = (f - mean) * contrast + cv::Scalar::all(level);
  cv::Mat grain(f.size(), f.type());
  cv::RNG grain_rng(Next64(rng));
  grain_rng.fill(grain, cv::RNG::NORMAL, 0.0, Uniform(rng, 0.5, 3.0));
  f += grain;
  cv::Mat out;
  f.convertTo(out, CV_8U);
  textures_.push_back(out);
  return static_cast<int>(textures_.size()) - 1;
}

}  // namespace loflat
