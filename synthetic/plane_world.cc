#include "synthetic/plane_world.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "synthetic/portable_random.h"
#include "synthetic/world_textures.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kMaxDraws = 200;

void Validate(const PlanePairOptions& o) {
  if (!(o.size.width > 0 && o.size.height > 0 && o.max_tilt0_deg >= 0 && o.max_tilt0_deg < 85 &&
        o.min_tilt1_deg >= 0 && o.max_tilt1_deg >= o.min_tilt1_deg && o.max_tilt1_deg < 88 &&
        o.min_scale > 0 && o.max_scale >= o.min_scale && o.focal_min > 0 &&
        o.focal_max >= o.focal_min && o.large_roll_probability >= 0 &&
        o.large_roll_probability <= 1)) {
    throw std::invalid_argument(
        "PlanePairOptions: need a positive size, tilts in [0, 85) and [0, 88), 0 < min <= max "
        "for scale and focal, large_roll_probability in [0, 1]");
  }
}

// The wall y = 0 (normal -y, towards the cameras) holding photograph `texture` `width` m wide.
PlanarFace WallFace(const WorldTextures& textures, int texture, double width, double y) {
  PlanarFace f;
  f.texture = texture;
  const cv::Mat& t = textures.textures()[texture];
  f.width = width;
  f.height = width * t.rows / t.cols;
  f.texels_per_metre = t.cols / width;
  f.axis_u = {1, 0, 0};
  f.axis_v = {0, 0, -1};
  f.origin = {-width / 2, y, f.height / 2};
  return f;
}

}  // namespace

PlanePair RandomPlanePair(uint64_t seed, const PlanePairOptions& o, const TexturePool& pool) {
  Validate(o);
  std::seed_seq seq{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32), 0x91a7eu};
  std::mt19937 rng(seq);
  WorldTextures textures(pool, o.grey);
  // The photograph at about one texel per pixel of camera 0 at 4 m with a focal of one width.
  const int photo = textures.Crop(rng, 400, 640);
  const double width = 4.0 * textures.width(photo) / o.size.width;
  const int back = textures.Crop(rng, 300, 640);
  std::vector<PlanarFace> faces = {WallFace(textures, photo, width, 0),
                                   WallFace(textures, back, 6 * width, Uniform(rng, 1, 4))};
  faces[1].texels_per_metre *= UniformInt(rng, 2, 4);  // repeated, mirrored
  Lighting lighting;
  lighting.sun = {0, -1, 0};
  lighting.ambient = 0.5;
  lighting.sun_strength = 0.5;
  for (PlanarFace& f : faces) f.shade = f.albedo = Uniform(rng, 0.85, 1.1);
  PlanePair pair{PlanarWorld(faces, textures.textures(), {}, {}, lighting), {}, {}, 0, 0};

  const auto roll = [&] {
    const double max_roll = Bernoulli(rng, o.large_roll_probability) ? 180.0 : o.max_roll_deg;
    return Uniform(rng, -max_roll, max_roll) * kPi / 180;
  };
  const auto intrinsics = [&] {
    const double f = Uniform(rng, o.focal_min, o.focal_max) * o.size.width;
    return Intrinsics(f, {(o.size.width - 1) / 2.0, (o.size.height - 1) / 2.0});
  };
  // A camera d metres from `target`, its axis `tilt` from the wall's normal towards `azimuth`.
  const auto camera = [&](const cv::Vec3d& target, double tilt, double azimuth, double d) {
    const cv::Vec3d dir(std::sin(tilt) * std::cos(azimuth), std::cos(tilt),
                        std::sin(tilt) * std::sin(azimuth));
    const cv::Matx33d K = intrinsics();
    return SceneCameraModel::LookAt(K, o.size, target - d * dir, target, roll());
  };
  RenderOptions depth_only;
  depth_only.shade = false;
  const double half_w = faces[0].width / 2, half_h = faces[0].height / 2;
  for (int draw = 0; draw < kMaxDraws; ++draw) {
    const double tx = Uniform(rng, -0.3, 0.3) * half_w,
                 tz = half_h + Uniform(rng, -0.3, 0.3) * half_h;
    const cv::Vec3d target(tx, 0, tz);
    const double d0 = Uniform(rng, 2.5, 6.0);
    const double tilt0 = Uniform(rng, 0, o.max_tilt0_deg) * kPi / 180;
    const double tilt1 = Uniform(rng, o.min_tilt1_deg, o.max_tilt1_deg) * kPi / 180;
    const double az0 = Uniform(rng, 0, 2 * kPi), az1 = Uniform(rng, 0, 2 * kPi);
    const double d1 = d0 / LogUniform(rng, o.min_scale, o.max_scale);
    const double jx = Uniform(rng, -0.15, 0.15) * half_w, jz = Uniform(rng, -0.15, 0.15) * half_h;
    // Vertical view directions have no upright camera; such draws are redrawn.
    if (std::abs(std::sin(tilt0) * std::sin(az0)) > 0.98 ||
        std::abs(std::sin(tilt1) * std::sin(az1)) > 0.98) {
      continue;
    }
    pair.camera0 = camera(target, tilt0, az0, d0);
    pair.camera1 = camera(target + cv::Vec3d(jx, 0, jz), tilt1, az1, d1);
    const SceneCameraModel s0 = pair.camera0.Scaled(0.25), s1 = pair.camera1.Scaled(0.25);
    const cv::Mat z0 = pair.world.Render(s0, depth_only).depth;
    const cv::Mat z1 = pair.world.Render(s1, depth_only).depth;
    pair.overlap = std::min(CovisibleFraction(z0, s0, z1, s1), CovisibleFraction(z1, s1, z0, s0));
    pair.tilt1_deg = tilt1 * 180 / kPi;
    if (pair.overlap >= o.min_overlap) return pair;
  }
  throw std::runtime_error(
      "RandomPlanePair: no camera pair with overlap >= " + std::to_string(o.min_overlap) + " in " +
      std::to_string(kMaxDraws) + " draws");
}

}  // namespace loflat
