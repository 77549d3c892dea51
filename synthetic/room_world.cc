#include "synthetic/room_world.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "synthetic/portable_random.h"
#include "synthetic/world_textures.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;

void Require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}

void Validate(const RoomOptions& o) {
  Require(o.width_min > 1 && o.width_max >= o.width_min && o.depth_min > 1 &&
              o.depth_max >= o.depth_min && o.height_min > 1.5 && o.height_max >= o.height_min,
          "RoomOptions: need 1 < width_min <= width_max, the same for depth, and "
          "1.5 < height_min <= height_max");
  Require(o.min_furniture >= 0 && o.max_furniture >= o.min_furniture && o.max_pictures >= 0 &&
              o.min_lamps >= 0 && o.max_lamps >= o.min_lamps,
          "RoomOptions: need 0 <= min <= max for furniture and lamps, max_pictures >= 0");
  Require(o.plain_wall_probability >= 0 && o.plain_wall_probability <= 1 &&
              o.stack_probability >= 0 && o.stack_probability <= 1,
          "RoomOptions: probabilities must be in [0, 1]");
}

// A face covering `width` x `height` metres with texture `texture` stretched over it once.
PlanarFace Panel(const WorldTextures& textures, int texture, const cv::Vec3d& origin,
                 const cv::Vec3d& u, const cv::Vec3d& v, double width, double height) {
  PlanarFace f;
  f.origin = origin;
  f.axis_u = u;
  f.axis_v = v;
  f.width = width;
  f.height = height;
  f.texture = texture;
  f.texels_per_metre = textures.width(texture) / width;
  return f;
}

struct Builder {
  std::mt19937& rng;
  WorldTextures textures;
  std::vector<PlanarFace> faces;
  std::vector<SceneBox> boxes;
  std::vector<PlanarFace> bounds;

  // Every face gets a reflectance of its own.
  void Add(PlanarFace f) {
    f.albedo = Uniform(rng, 0.7, 1.1);
    f.shade = f.albedo * 0.8;
    faces.push_back(f);
  }
};

// The wall whose outward normal is `out`, at `distance` from the centre, `length` wide:
// painted, or tiled with 1-3 photograph panels side by side.
void AddWall(Builder& b, const RoomOptions& o, const cv::Vec3d& out, double distance, double length,
             double height) {
  const cv::Vec3d ez(0, 0, 1);
  const cv::Vec3d u = out.cross(ez), v = -ez;  // upright, unmirrored seen from inside
  const cv::Vec3d top_left = out * distance - u * (length / 2) + ez * height;
  PlanarFace plane;
  plane.origin = top_left;
  plane.axis_u = u;
  plane.axis_v = v;
  b.bounds.push_back(plane);
  if (Bernoulli(b.rng, o.plain_wall_probability)) {
    PlanarFace f = Panel(b.textures, b.textures.Plain(b.rng), top_left, u, v, length, height);
    f.texels_per_metre = Uniform(b.rng, 40, 90);  // the paint's grain, repeated mirrored
    b.Add(f);
    return;
  }
  const int panels = UniformInt(b.rng, 1, 3);
  for (int i = 0; i < panels; ++i) {
    const int t = b.textures.Crop(b.rng, 200, 640, true);
    b.Add(
        Panel(b.textures, t, top_left + u * (i * length / panels), u, v, length / panels, height));
  }
}

// A framed photograph a centimetre in front of a wall.
void AddPicture(Builder& b, const Room& r) {
  const int wall = UniformInt(b.rng, 0, 3);
  const cv::Vec3d outs[4] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}};
  const cv::Vec3d out = outs[wall];
  const double distance = (wall < 2 ? r.width : r.depth) / 2 - 0.01;
  const double length = wall < 2 ? r.depth : r.width;
  const double w = Uniform(b.rng, 0.4, std::min(1.8, length * 0.5));
  const double h = Uniform(b.rng, 0.3, std::min(1.2, r.height * 0.4));
  const double along = Uniform(b.rng, -length / 2 + w / 2 + 0.1, length / 2 - w / 2 - 0.1);
  const double top = Uniform(b.rng, h + 0.8, r.height - 0.2);
  const cv::Vec3d ez(0, 0, 1);
  const cv::Vec3d u = out.cross(ez), v = -ez;
  const cv::Vec3d origin = out * distance + u * (along - w / 2) + ez * top;
  b.Add(Panel(b.textures, b.textures.Crop(b.rng, 150, 500), origin, u, v, w, h));
}

// A cuboid standing at (x, y, z0), turned by `yaw`, textured (or painted) on its visible faces.
SceneBox AddBox(Builder& b, double x, double y, double z0, const cv::Vec3d& half, double yaw) {
  const cv::Vec3d c(x, y, z0 + half[2]);
  const cv::Vec3d ex(std::cos(yaw), std::sin(yaw), 0), ey(-std::sin(yaw), std::cos(yaw), 0);
  PlanarFace base;
  base.texture = Bernoulli(b.rng, 0.3) ? b.textures.Plain(b.rng) : b.textures.Crop(b.rng, 96, 400);
  base.texels_per_metre = LogUniform(b.rng, 60, 300);
  const size_t first = b.faces.size();
  AppendCuboidFaces(c, ex, ey, half, kPosX | kNegX | kPosY | kNegY | kTop, base, b.rng, b.faces);
  for (size_t k = first; k < b.faces.size(); ++k) {
    b.faces[k].albedo = Uniform(b.rng, 0.7, 1.1);
    b.faces[k].shade = b.faces[k].albedo * 0.8;
  }
  const SceneBox box{c, half, yaw};
  b.boxes.push_back(box);
  return box;
}

}  // namespace

Room RandomRoom(uint64_t seed, const RoomOptions& o, const TexturePool& pool) {
  Validate(o);
  std::seed_seq seq{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32), 0x4003u};
  std::mt19937 rng(seq);
  Builder b{rng, WorldTextures(pool, o.grey), {}, {}, {}};
  Room room{PlanarWorld({}, {cv::Mat(1, 1, CV_8UC1)}), 0, 0, 0};
  room.width = Uniform(rng, o.width_min, o.width_max);
  room.depth = Uniform(rng, o.depth_min, o.depth_max);
  room.height = Uniform(rng, o.height_min, o.height_max);
  const double W = room.width, D = room.depth, H = room.height;

  // Floor: tiles of photographs (parquet, carpet, stone) repeated at their own density.
  const int tiles_x = UniformInt(rng, 1, 3), tiles_y = UniformInt(rng, 1, 3);
  for (int i = 0; i < tiles_x; ++i) {
    for (int j = 0; j < tiles_y; ++j) {
      PlanarFace f = Panel(b.textures, b.textures.Crop(rng, 128, 480),
                           {-W / 2 + i * W / tiles_x, -D / 2 + j * D / tiles_y, 0}, {1, 0, 0},
                           {0, 1, 0}, W / tiles_x, D / tiles_y);
      f.texels_per_metre = LogUniform(rng, 80, 300);
      b.Add(f);
    }
  }
  // Ceiling: painted.
  PlanarFace ceiling =
      Panel(b.textures, b.textures.Plain(rng), {-W / 2, -D / 2, H}, {1, 0, 0}, {0, 1, 0}, W, D);
  ceiling.texels_per_metre = Uniform(rng, 40, 90);
  b.Add(ceiling);
  b.bounds.push_back(ceiling);
  AddWall(b, o, {1, 0, 0}, W / 2, D, H);
  AddWall(b, o, {-1, 0, 0}, W / 2, D, H);
  AddWall(b, o, {0, 1, 0}, D / 2, W, H);
  AddWall(b, o, {0, -1, 0}, D / 2, W, H);
  const int pictures = UniformInt(rng, 0, o.max_pictures);
  for (int i = 0; i < pictures; ++i) AddPicture(b, room);

  // Furniture, mostly aligned with the walls, kept inside the room; some with a box on top.
  const int furniture = UniformInt(rng, o.min_furniture, o.max_furniture);
  for (int i = 0; i < furniture; ++i) {
    // Below the lamps (at least 2 m up, see below) even with a box on top.
    const double hx = Uniform(rng, 0.2, 1.0), hy = Uniform(rng, 0.2, 0.8);
    const cv::Vec3d half(hx, hy, Uniform(rng, 0.2, std::min(1.0, 0.35 * H)));
    const double yaw = UniformInt(rng, 0, 3) * kPi / 2 + Uniform(rng, -0.2, 0.2);
    const double reach = std::hypot(half[0], half[1]);
    const double x = Uniform(rng, -W / 2 + reach, W / 2 - reach);
    const double y = Uniform(rng, -D / 2 + reach, D / 2 - reach);
    if (W / 2 - reach <= -W / 2 + reach || D / 2 - reach <= -D / 2 + reach) continue;
    const SceneBox base = AddBox(b, x, y, 0, half, yaw);
    if (Bernoulli(rng, o.stack_probability)) {
      const cv::Vec3d top(half[0] * Uniform(rng, 0.2, 0.6), half[1] * Uniform(rng, 0.2, 0.6),
                          Uniform(rng, 0.08, 0.3));
      AddBox(b, x, y, base.centre[2] + half[2], top, yaw + Uniform(rng, -0.5, 0.5));
    }
  }

  Lighting lighting;
  lighting.ambient = Uniform(rng, 0.15, 0.35);
  lighting.sun = {0, 0, 0};
  lighting.sun_strength = 0;
  lighting.shadows = true;
  const int lamps = UniformInt(rng, o.min_lamps, o.max_lamps);
  for (int i = 0; i < lamps; ++i) {
    PointLight lamp;
    const double x = Uniform(rng, -W / 2 + 0.3, W / 2 - 0.3);
    const double y = Uniform(rng, -D / 2 + 0.3, D / 2 - 0.3);
    lamp.position = {x, y, H - Uniform(rng, 0.15, 0.4)};
    lamp.intensity = Uniform(rng, 0.6, 1.6) / lamps;
    lamp.falloff = Uniform(rng, 1.5, 4.0);
    lighting.lamps.push_back(lamp);
  }
  room.world = PlanarWorld(std::move(b.faces), b.textures.textures(), std::move(b.boxes),
                           std::move(b.bounds), lighting);
  return room;
}

PairCameraOptions RoomCameraOptions(const Room& room, cv::Size size) {
  PairCameraOptions o;
  o.size = size;
  o.focal_min = 0.5;
  o.focal_max = 1.1;
  const double span = std::min(room.width, room.depth);
  o.distance_min = 0.6;
  o.distance_max = std::max(0.8, std::min(3.5, 0.8 * span));
  o.height_min = 1.0;
  o.height_max = std::min(1.9, room.height - 0.3);
  o.max_rotation_deg = 70;
  o.min_scale = 0.5;
  o.max_scale = 2.0;
  o.target_jitter = 0.3;
  o.target_extent = std::max(0.0, span / 2 - 0.5);
  o.target_z_min = 0.3;
  o.target_z_max = std::min(2.0, room.height - 0.4);
  o.min_overlap = 0.25;
  return o;
}

}  // namespace loflat
