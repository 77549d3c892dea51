#include "matcher/training/scene_dataset.h"

#include <stdexcept>

namespace loflat {
namespace {

uint64_t Next64(std::mt19937& rng) {
  const uint64_t hi = rng();
  return (hi << 32) | rng();
}

}  // namespace

DepthGeometry GeometryOf(const SceneSample& s) {
  return DepthGeometry(s.depth0, s.depth1, s.K0, s.K1, s.R_0to1, s.t_0to1, 0.2);
}

SceneDatasetOptions DefaultSceneDataOptions(cv::Size size) {
  SceneDatasetOptions o;
  o.world.grey = true;
  o.cameras.size = size;
  o.cameras.max_rotation_deg = 60;
  o.cameras.min_scale = 0.6;
  o.cameras.max_scale = 1.6;
  o.cameras.min_overlap = 0.3;
  return o;
}

SceneDataset::SceneDataset(const std::string& root, DataSplit split, SceneDatasetOptions options)
    : options_(std::move(options)) {
  options_.world.grey = true;
  const std::vector<std::string> paths = SplitImageFiles(root, split);
  pool_ = LoadTexturePool(paths, /*grey=*/true, /*skip_unreadable=*/true);
  if (pool_.photos.empty()) {
    throw std::runtime_error("no readable image of the " + std::string(SplitName(split)) +
                             " split under '" + root + "'");
  }
}

SceneSample SceneDataset::Sample(uint64_t seed, uint64_t index) const {
  // A tag keeps these draws apart from the homography dataset's for the same (seed, index).
  std::seed_seq seq{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32),
                    static_cast<uint32_t>(index), static_cast<uint32_t>(index >> 32), 0x3d5ceu};
  std::mt19937 rng(seq);
  // A world where no camera pair overlaps enough is replaced by another draw.
  constexpr int kAttempts = 4;
  for (int attempt = 0;; ++attempt) {
    const PlanarWorld world = PlanarWorld::Random(Next64(rng), options_.world, pool_);
    try {
      const CameraPair cams = SampleCameraPair(world, options_.cameras, rng);
      SceneSample s;
      const RenderedView v0 = world.Render(cams.camera0), v1 = world.Render(cams.camera1);
      s.image0 = ApplyPhotometric(v0.image, options_.photometric, rng);
      s.image1 = ApplyPhotometric(v1.image, options_.photometric, rng);
      s.depth0 = v0.depth;
      s.depth1 = v1.depth;
      s.K0 = cams.camera0.K;
      s.K1 = cams.camera1.K;
      RelativePose(cams.camera0, cams.camera1, s.R_0to1, s.t_0to1);
      s.overlap = cams.overlap;
      return s;
    } catch (const std::runtime_error&) {
      if (attempt + 1 == kAttempts) throw;
    }
  }
}

}  // namespace loflat
