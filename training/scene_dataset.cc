#include "training/scene_dataset.h"

#include <cmath>
#include <stdexcept>

#include "synthetic/portable_random.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A world and the two cameras that see it.
struct ScenePair {
  PlanarWorld world;
  SceneCameraModel camera0, camera1;
  double overlap = 0;
  bool explicit_lighting = false;  // lamps or cast shadows: rendered per pixel
};

ScenePair DrawScenePair(const SceneDatasetOptions& o, const TexturePool& pool, std::mt19937& rng) {
  const uint64_t world_seed = Next64(rng);
  const cv::Size size = o.cameras.size;
  const auto with_rolls = [&](PairCameraOptions cameras) {
    cameras.size = size;
    cameras.large_roll_probability = o.large_roll_probability;
    return cameras;
  };
  const auto from_cameras = [&](PlanarWorld world, const PairCameraOptions& cameras,
                                bool explicit_lighting) {
    const CameraPair cams = SampleCameraPair(world, cameras, rng);
    return ScenePair{std::move(world), cams.camera0, cams.camera1, cams.overlap, explicit_lighting};
  };
  switch (o.kind) {
    case SceneKind::kCourtyard:
      return from_cameras(PlanarWorld::Random(world_seed, o.world, pool), with_rolls(o.cameras),
                          false);
    case SceneKind::kRoom: {
      const Room room = RandomRoom(world_seed, o.room, pool);
      return from_cameras(room.world, with_rolls(RoomCameraOptions(room, size)), true);
    }
    case SceneKind::kObjects: {
      const ObjectWorld scene = RandomObjectWorld(world_seed, o.objects, pool);
      return from_cameras(scene.world, with_rolls(ObjectRingCameraOptions(scene, size)), true);
    }
    case SceneKind::kPlane: {
      PlanePairOptions plane = o.plane;
      plane.size = size;
      plane.large_roll_probability = o.large_roll_probability;
      PlanePair p = RandomPlanePair(world_seed, plane, pool);
      return ScenePair{std::move(p.world), p.camera0, p.camera1, p.overlap, false};
    }
  }
  throw std::logic_error("DrawScenePair: unknown scene kind");
}

}  // namespace

const char* SceneKindName(SceneKind kind) {
  switch (kind) {
    case SceneKind::kCourtyard:
      return "courtyard";
    case SceneKind::kRoom:
      return "room";
    case SceneKind::kObjects:
      return "objects";
    case SceneKind::kPlane:
      return "plane";
  }
  return "?";
}

SceneKind ParseSceneKind(const std::string& name) {
  for (const SceneKind kind : kSceneKinds) {
    if (name == SceneKindName(kind)) return kind;
  }
  throw std::invalid_argument("unknown scene kind '" + name +
                              "' (courtyard, room, objects or plane)");
}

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
  o.plane.size = size;
  return o;
}

SceneDatasetOptions HardSceneDataOptions(SceneKind kind, cv::Size size) {
  SceneDatasetOptions o = DefaultSceneDataOptions(size);
  o.kind = kind;
  o.cameras.min_scale = 0.4;  // courtyards: distance ratios to 2.5x
  o.cameras.max_scale = 2.5;
  o.large_roll_probability = 0.15;
  o.relight_probability = 0.5;
  o.photometric.exposure_probability = 0.3;
  o.photometric.vignette_probability = 0.3;
  o.plane.min_tilt1_deg = 20;
  o.plane.max_tilt1_deg = 80;
  o.plane.min_scale = 0.25;
  o.plane.max_scale = 4;
  return o;
}

Lighting ChangedLighting(const Lighting& base, std::mt19937& rng) {
  Lighting l = base;
  if (cv::norm(base.sun) > 0) {
    const double elevation = Uniform(rng, 15, 75) * kPi / 180;
    const double azimuth =
        std::atan2(base.sun[1], base.sun[0]) + Uniform(rng, -120, 120) * kPi / 180;
    l.sun = {std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
             std::sin(elevation)};
  }
  l.ambient = std::min(0.9, base.ambient * Uniform(rng, 0.7, 1.3));
  for (PointLight& lamp : l.lamps) lamp.intensity *= Uniform(rng, 0.3, 1.7);
  return l;
}

SceneDataset::SceneDataset(const std::string& root, DataSplit split, SceneDatasetOptions options)
    : options_(std::move(options)) {
  options_.world.grey = true;
  options_.room.grey = true;
  options_.objects.grey = true;
  options_.plane.grey = true;
  const std::vector<std::string> paths = SplitImageFiles(root, split);
  pool_ = LoadTexturePool(paths, /*grey=*/true, /*skip_unreadable=*/true);
  if (pool_.photos.empty()) {
    throw std::runtime_error("no readable image of the " + std::string(SplitName(split)) +
                             " split under '" + root + "'");
  }
}

SceneSample SceneDataset::SampleOnce(std::mt19937& rng) const {
  const ScenePair p = DrawScenePair(options_, pool_, rng);
  const bool relight =
      options_.relight_probability > 0 && Bernoulli(rng, options_.relight_probability);
  const Lighting light0 = p.world.lighting();
  const Lighting light1 = relight ? ChangedLighting(light0, rng) : light0;
  RenderOptions render0, render1;
  if (p.explicit_lighting || relight) {
    render0.lighting = &light0;
    render1.lighting = &light1;
  }
  const RenderedView v0 = p.world.Render(p.camera0, render0);
  const RenderedView v1 = p.world.Render(p.camera1, render1);
  SceneSample s;
  s.image0 = ApplyPhotometric(v0.image, options_.photometric, rng);
  s.image1 = ApplyPhotometric(v1.image, options_.photometric, rng);
  s.depth0 = v0.depth;
  s.depth1 = v1.depth;
  s.K0 = p.camera0.K;
  s.K1 = p.camera1.K;
  RelativePose(p.camera0, p.camera1, s.R_0to1, s.t_0to1);
  s.overlap = p.overlap;
  return s;
}

SceneSample SceneDataset::Sample(uint64_t seed, uint64_t index) const {
  // A tag keeps these draws apart from the homography dataset's for the same (seed, index).
  std::seed_seq seq{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32),
                    static_cast<uint32_t>(index), static_cast<uint32_t>(index >> 32), 0x3d5ceu};
  std::mt19937 rng(seq);
  // A world where no camera pair overlaps enough is replaced by another draw.
  constexpr int kAttempts = 4;
  for (int attempt = 0;; ++attempt) {
    try {
      return SampleOnce(rng);
    } catch (const std::runtime_error&) {
      if (attempt + 1 == kAttempts) throw;
    }
  }
}

}  // namespace loflat
