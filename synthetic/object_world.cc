#include "synthetic/object_world.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "synthetic/portable_random.h"
#include "synthetic/world_textures.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;

void Validate(const ObjectWorldOptions& o) {
  if (!(o.min_objects >= 1 && o.max_objects >= o.min_objects && o.cluster_radius_min > 0 &&
        o.cluster_radius_max >= o.cluster_radius_min && o.object_size_min > 0 &&
        o.object_size_max >= o.object_size_min && o.stack_probability >= 0 &&
        o.stack_probability <= 1 && o.repeat_probability >= 0 && o.repeat_probability <= 1 &&
        o.wall_distance_min > o.cluster_radius_max && o.wall_distance_max >= o.wall_distance_min)) {
    throw std::invalid_argument(
        "ObjectWorldOptions: need 1 <= min_objects <= max_objects, 0 < min <= max for the "
        "cluster radius and object sizes, probabilities in [0, 1], and walls beyond the cluster");
  }
}

// The faces of `object` moved by `shift` (an identical copy: same textures, same offsets).
void AppendShiftedCopy(std::vector<PlanarFace>& faces, size_t first, size_t end,
                       const cv::Vec3d& shift) {
  for (size_t k = first; k < end; ++k) {
    PlanarFace f = faces[k];
    f.origin += shift;
    faces.push_back(f);
  }
}

// What RandomObjectWorld draws, in its order: the sun, the ground, the far walls, the cluster.
struct ObjectWorldParts {
  std::mt19937& rng;
  WorldTextures& textures;
  Lighting lighting;
  std::vector<PlanarFace> faces, walls;
  std::vector<SceneBox> boxes;

  // A face's albedo and its shade under the sun.
  void Finish(PlanarFace& f) {
    f.albedo = Uniform(rng, 0.8, 1.1);
    f.shade = f.albedo *
              (lighting.ambient + lighting.sun_strength * std::abs(f.Normal().dot(lighting.sun)));
  }
};

void DrawSun(ObjectWorldParts& p) {
  const double sun_el = Uniform(p.rng, 25, 70) * kPi / 180, sun_az = Uniform(p.rng, 0, 2 * kPi);
  p.lighting.sun = {std::cos(sun_el) * std::cos(sun_az), std::cos(sun_el) * std::sin(sun_az),
                    std::sin(sun_el)};
  p.lighting.ambient = Uniform(p.rng, 0.35, 0.6);
  p.lighting.sun_strength = 1 - p.lighting.ambient;
  p.lighting.shadows = true;
}

// A table top or floor of 3 x 3 tiles around the cluster.
void AddGround(ObjectWorldParts& p, const ObjectWorldOptions& o) {
  const double g = o.wall_distance_max + 1, tile = 2 * g / 3;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      PlanarFace f;
      f.texture = p.textures.Crop(p.rng, 128, 480);
      f.texels_per_metre = LogUniform(p.rng, 60, 250);
      f.origin = {-g + i * tile, -g + j * tile, 0};
      f.axis_u = {1, 0, 0};
      f.axis_v = {0, 1, 0};
      f.width = f.height = tile;
      p.Finish(f);
      p.faces.push_back(f);
    }
  }
}

// Far walls all around, each one photograph.
void AddFarWalls(ObjectWorldParts& p, const ObjectWorldOptions& o) {
  const double phase = Uniform(p.rng, 0, kPi / 2);
  for (int i = 0; i < 4; ++i) {
    const double phi = phase + i * kPi / 2;
    const double d = Uniform(p.rng, o.wall_distance_min, o.wall_distance_max);
    const double h = Uniform(p.rng, 3, 8);
    const cv::Vec3d out(std::cos(phi), std::sin(phi), 0), ez(0, 0, 1);
    PlanarFace f;
    f.axis_u = out.cross(ez);
    f.axis_v = -ez;
    f.width = 2 * d * 1.05;
    f.height = h;
    f.origin = out * d - f.axis_u * (f.width / 2) + ez * h;
    f.texture = p.textures.Crop(p.rng, 300, 640, true);
    f.texels_per_metre = p.textures.width(f.texture) / f.width * UniformInt(p.rng, 1, 3);
    p.Finish(f);
    p.faces.push_back(f);
    p.walls.push_back(f);
  }
}

// The cluster: boxes within `cluster_radius`, some stacked on the previous one, some identical
// copies beside it.
void AddCluster(ObjectWorldParts& p, const ObjectWorldOptions& o, double cluster_radius) {
  const int objects = UniformInt(p.rng, o.min_objects, o.max_objects);
  SceneBox previous{{0, 0, 0}, {0, 0, 0}, 0};
  size_t previous_first = p.faces.size(), previous_end = p.faces.size();
  for (int i = 0; i < objects; ++i) {
    const bool has_previous = i > 0;
    if (has_previous && Bernoulli(p.rng, o.repeat_probability)) {
      // An identical copy beside the previous object, along its own x axis.
      const double gap = 2 * previous.half_size[0] + Uniform(p.rng, 0.02, 0.3);
      const cv::Vec3d shift(gap * std::cos(previous.yaw), gap * std::sin(previous.yaw), 0);
      const size_t first = p.faces.size();
      AppendShiftedCopy(p.faces, previous_first, previous_end, shift);
      previous.centre += shift;
      p.boxes.push_back(previous);
      previous_first = first;
      previous_end = p.faces.size();
      continue;
    }
    const cv::Vec3d half(Uniform(p.rng, o.object_size_min, o.object_size_max) / 2,
                         Uniform(p.rng, o.object_size_min, o.object_size_max) / 2,
                         Uniform(p.rng, o.object_size_min, 1.5 * o.object_size_max) / 2);
    const double yaw = Uniform(p.rng, 0, kPi);
    cv::Vec3d c;
    if (has_previous && Bernoulli(p.rng, o.stack_probability)) {
      c = {previous.centre[0], previous.centre[1],
           previous.centre[2] + previous.half_size[2] + half[2]};
    } else {
      const double r = cluster_radius * std::sqrt(Uniform01(p.rng));
      const double a = Uniform(p.rng, 0, 2 * kPi);
      c = {r * std::cos(a), r * std::sin(a), half[2]};
    }
    const cv::Vec3d ex(std::cos(yaw), std::sin(yaw), 0), ey(-std::sin(yaw), std::cos(yaw), 0);
    PlanarFace base;
    base.texture = p.textures.Crop(p.rng, 64, 320);
    base.texels_per_metre = LogUniform(p.rng, 150, 600);
    const size_t first = p.faces.size();
    AppendCuboidFaces(c, ex, ey, half, kPosX | kNegX | kPosY | kNegY | kTop, base, p.rng, p.faces);
    for (size_t k = first; k < p.faces.size(); ++k) p.Finish(p.faces[k]);
    previous = {c, half, yaw};
    p.boxes.push_back(previous);
    previous_first = first;
    previous_end = p.faces.size();
  }
}

}  // namespace

ObjectWorld RandomObjectWorld(uint64_t seed, const ObjectWorldOptions& o, const TexturePool& pool) {
  Validate(o);
  std::seed_seq seq{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32), 0x0b1ec7u};
  std::mt19937 rng(seq);
  WorldTextures textures(pool, o.grey);
  ObjectWorld scene{PlanarWorld({}, {cv::Mat(1, 1, CV_8UC1)}), 1};
  scene.cluster_radius = Uniform(rng, o.cluster_radius_min, o.cluster_radius_max);
  ObjectWorldParts parts{rng, textures, {}, {}, {}, {}};
  DrawSun(parts);
  AddGround(parts, o);
  AddFarWalls(parts, o);
  AddCluster(parts, o, scene.cluster_radius);
  scene.world = PlanarWorld(std::move(parts.faces), textures.textures(), std::move(parts.boxes),
                            parts.walls, parts.lighting);
  return scene;
}

PairCameraOptions ObjectRingCameraOptions(const ObjectWorld& scene, cv::Size size) {
  PairCameraOptions o;
  o.size = size;
  o.focal_min = 0.9;
  o.focal_max = 1.8;
  o.distance_min = 1.6 * scene.cluster_radius + 0.6;
  o.distance_max = 3.5 * scene.cluster_radius + 0.8;
  o.height_min = 0.3;
  o.height_max = 2.5;
  o.max_rotation_deg = 90;
  o.min_scale = 0.7;
  o.max_scale = 1.4;
  o.max_roll_deg = 8;
  o.target_jitter = 0.15;
  o.target_extent = 0.3 * scene.cluster_radius;
  o.target_z_min = 0.1;
  o.target_z_max = 0.5;
  o.min_overlap = 0.2;
  return o;
}

}  // namespace loflat
