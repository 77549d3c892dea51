// Synthetic piecewise-planar 3D scenes with exact per-pixel depth: a textured ground, walls
// (facades) around it and boxes on it, rendered by pinhole cameras. Each face is a textured
// rectangle; rendering maps every pixel to the nearest face by a z-buffer whose depth comes
// analytically from the face's plane, then samples the face texture through the face's
// image-to-texture homography with anisotropic trilinear mip-mapping (no texture aliasing).
// Used for wide-baseline training pairs, the multi-view end-to-end test scene and the demo.
//
// Conventions: world z is up, the ground is z = 0 and the scene centre is the origin. Cameras
// are world-to-camera, x_cam = R x_world + t, pixel ~ K x_cam with pixel centres at integers;
// depth is x_cam.z in metres (distance along the optical axis), 0 where no face is seen (sky).
// Every random draw uses portable generators, so a seed gives the same scene and the same
// pixels with any standard library.
#pragma once

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace loflat {

struct SceneCameraModel {
  cv::Matx33d K = cv::Matx33d::eye();
  cv::Matx33d R = cv::Matx33d::eye();  // world -> camera
  cv::Vec3d t{0, 0, 0};
  cv::Size size;

  cv::Vec3d Centre() const { return -(R.t() * t); }
  // The same camera rendering at `factor` times the resolution (pixel-centre convention kept).
  SceneCameraModel Scaled(double factor) const;
  // A camera at `centre` looking at `target` with world up +z (not parallel to the view
  // direction), rolled by `roll_rad` about its optical axis. Throws std::invalid_argument when
  // centre == target or the view direction is vertical.
  static SceneCameraModel LookAt(const cv::Matx33d& K, cv::Size size, const cv::Vec3d& centre,
                                 const cv::Vec3d& target, double roll_rad = 0.0);
};

// Pinhole intrinsics with focal `focal` (pixels, square pixels) and principal point `pp`.
cv::Matx33d Intrinsics(double focal, cv::Point2d pp);

// Relative pose x_cam_to = R_rel x_cam_from + t_rel.
void RelativePose(const SceneCameraModel& from, const SceneCameraModel& to, cv::Matx33d& R_rel,
                  cv::Vec3d& t_rel);

// Angle between the two cameras' orientations (degrees).
double RotationAngleDeg(const SceneCameraModel& a, const SceneCameraModel& b);

// A textured rectangle origin + a axis_u + b axis_v, a in [0, width], b in [0, height].
// Texture coordinate (s, t) = texels_per_metre (a, b) + texture_offset (level-0 texels,
// texel centres at integers); the texture repeats mirrored beyond its size.
struct PlanarFace {
  cv::Vec3d origin;
  cv::Vec3d axis_u, axis_v;  // orthonormal
  double width = 1, height = 1;
  int texture = 0;  // index into the world's textures
  double texels_per_metre = 64;
  cv::Point2d texture_offset{0, 0};
  double shade = 1.0;   // Lambertian brightness, the same from every viewpoint
  double albedo = 1.0;  // reflectance where a Lighting is given (RenderOptions::lighting)

  cv::Vec3d Normal() const { return axis_u.cross(axis_v); }
};

// A solid cuboid (a box on the ground, a slab on a wall), upright, turned by `yaw` about +z.
// Only used to keep cameras out of solids.
struct SceneBox {
  cv::Vec3d centre{0, 0, 0};
  cv::Vec3d half_size{0.5, 0.5, 0.5};  // along the box's own x, y and z
  double yaw = 0;                      // radians
  bool Contains(const cv::Vec3d& p, double margin) const;
};

// Photographs to texture faces with (random crops). `facades` are preferred for walls.
struct TexturePool {
  std::vector<cv::Mat> photos;   // CV_8UC1 or CV_8UC3 (BGR), all of one type
  std::vector<cv::Mat> facades;  // optional subset (e.g. urban photographs)
  bool empty() const { return photos.empty() && facades.empty(); }
};

// Reads `files` (grey when `grey`, else BGR). Paths containing "urban", "facade" or "building"
// (any case) also go to `facades`. Throws std::runtime_error naming an unreadable file, unless
// `skip_unreadable`.
TexturePool LoadTexturePool(const std::vector<std::string>& files, bool grey,
                            bool skip_unreadable = false);

struct WorldOptions {
  double ground_half_size = 24;  // the ground is the square [-g, g]^2
  int ground_tiles = 8;          // split into tiles x tiles faces with their own textures
  int min_walls = 3, max_walls = 6;
  double wall_distance_min = 13, wall_distance_max = 18;  // from the centre
  double wall_height_min = 5, wall_height_max = 16;
  double panel_width_min = 4, panel_width_max = 9;    // walls are grids of panels, each
  double panel_height_min = 3, panel_height_max = 8;  // with its own photograph crop
  int max_wall_slabs = 3;                             // protrusions (balconies, pillars) per wall
  int min_boxes = 2, max_boxes = 7;
  double box_radius = 5;  // box centres lie within this distance of the centre
  double box_size_min = 0.6, box_size_max = 3.0;
  // Boxes and slabs: crops of this side (clipped to the photograph) at this texel density.
  // Ground tiles and wall panels show a crop spanning them (ground: 1-2 times, mirrored).
  double texels_per_metre_min = 40, texels_per_metre_max = 140;
  int crop_min = 96, crop_max = 400;
  // Without photographs: this many procedural textures of this size per world.
  int procedural_count = 10;
  cv::Size procedural_size{256, 256};
  bool grey = false;  // render CV_8UC1 (photographs are converted); else CV_8UC3
};

// A point light (a lamp): brightness intensity / (1 + (distance / falloff)^2) times the cosine.
struct PointLight {
  cv::Vec3d position{0, 0, 2};
  double intensity = 1.0;
  double falloff = 3.0;  // metres
};

// Explicit illumination, evaluated per pixel at the surface point, so it depends on the scene
// and the lights but not on the viewpoint: ambient + sun + lamps, times the face's albedo. A
// face is lit by a light on the side it is seen from; with `shadows`, a light hidden from the
// point by a box of the world (PlanarWorld::boxes) does not reach it.
struct Lighting {
  double ambient = 0.55;
  cv::Vec3d sun{0, 0, 1};  // unit direction towards the sun; zero for none
  double sun_strength = 0.45;
  std::vector<PointLight> lamps;
  bool shadows = false;
};

struct RenderOptions {
  int max_anisotropy = 4;              // texture samples along the footprint's major axis
  bool shade = true;                   // false: depth and face ids only (image left empty)
  const Lighting* lighting = nullptr;  // null: each face's constant `shade`
};

struct RenderedView {
  cv::Mat image;    // CV_8UC3 (CV_8UC1 for a grey world)
  cv::Mat depth;    // CV_32F, metres along the optical axis, 0 = sky
  cv::Mat face_id;  // CV_32S, index into faces(), -1 = sky
};

class PlanarWorld {
 public:
  // A random world from `seed`. Textures are random crops of `pool`'s photographs, or
  // procedural textures when the pool is empty. Throws std::invalid_argument on inconsistent
  // options or photographs of mixed types.
  static PlanarWorld Random(uint64_t seed, const WorldOptions& options, const TexturePool& pool);

  // An explicit world: faces, one texture per index (CV_8UC1 or CV_8UC3, one type), solids
  // `boxes` (viewpoints and shadows), `bounds` planes a viewpoint must stay on the origin's side
  // of (walls, a ceiling), and the lighting its faces' `shade` was computed for.
  PlanarWorld(std::vector<PlanarFace> faces, const std::vector<cv::Mat>& textures,
              std::vector<SceneBox> boxes = {}, std::vector<PlanarFace> bounds = {},
              Lighting lighting = {});

  RenderedView Render(const SceneCameraModel& camera, const RenderOptions& options = {}) const;

  const std::vector<PlanarFace>& faces() const { return faces_; }
  const std::vector<SceneBox>& boxes() const { return boxes_; }
  // The lighting the faces' constant shades stand for (the sun of Random's worlds).
  const Lighting& lighting() const { return lighting_; }
  int channels() const { return channels_; }
  // A camera centre here is outside every box (with `margin`), above the ground and inside
  // the walls (on the centre's side of each wall plane it lies in front of).
  bool IsFreeViewpoint(const cv::Vec3d& p, double margin = 0.3) const;

 private:
  friend class CourtyardBuilder;  // Random's steps
  PlanarWorld() = default;
  void AddTexture(const cv::Mat& level0);

  std::vector<PlanarFace> faces_;
  std::vector<std::vector<cv::Mat>> mip_;  // per texture: level 0, 1, ... (pyrDown)
  std::vector<SceneBox> boxes_;
  std::vector<PlanarFace> wall_planes_;  // whole walls (their panels are faces)
  Lighting lighting_;
  int channels_ = 3;
  cv::Vec3f sky_horizon_{235, 225, 215}, sky_zenith_{200, 150, 90};  // BGR
};

// Share of all pixels of view 0 whose depth warps into view 1 with a consistent depth there
// (|d1 - z| / d1 < max_relative_difference, d1 sampled at the nearest pixel).
double CovisibleFraction(const cv::Mat& depth0, const SceneCameraModel& camera0,
                         const cv::Mat& depth1, const SceneCameraModel& camera1,
                         double max_relative_difference = 0.2);

// The faces of a cuboid with centre `c`, horizontal unit axes `ex`, `ey` and half sizes `h`
// (the `which` mask of CuboidFace), appended to `faces` as copies of `base` with random texture
// offsets. Side faces carry upright textures, not mirrored when seen from outside.
enum CuboidFace { kPosX = 1, kNegX = 2, kPosY = 4, kNegY = 8, kTop = 16, kBottom = 32 };
void AppendCuboidFaces(const cv::Vec3d& c, const cv::Vec3d& ex, const cv::Vec3d& ey,
                       const cv::Vec3d& h, int which, const PlanarFace& base, std::mt19937& rng,
                       std::vector<PlanarFace>& faces);

// Where the first hit of the segment p + s d, s in (s_min, s_max), enters the box; +inf if none.
double RayBoxEntry(const SceneBox& box, const cv::Vec3d& p, const cv::Vec3d& d, double s_min,
                   double s_max);

struct PairCameraOptions {
  cv::Size size{320, 240};
  double focal_min = 0.7, focal_max = 1.5;     // times the width
  double principal_jitter = 0.03;              // times the size
  double distance_min = 4, distance_max = 11;  // camera 0 to the look-at target (m)
  double height_min = 0.8, height_max = 4.5;
  double max_rotation_deg = 60;             // between the two orientations
  double min_scale = 0.6, max_scale = 1.6;  // distance ratio camera 1 / camera 0
  double max_roll_deg = 8;
  // Per view, the chance that its roll is instead uniform in [-180, 180] degrees (photo
  // collections hold portrait and upside-down views).
  double large_roll_probability = 0;
  double target_jitter = 0.8;  // look-at point jitter (m)
  // The orbit's centre: x, y uniform in +-target_extent, z in [target_z_min, target_z_max].
  double target_extent = 2, target_z_min = 0.3, target_z_max = 2.0;
  double min_overlap = 0.3;  // CovisibleFraction both ways, at 1/4 resolution
};

struct CameraPair {
  SceneCameraModel camera0, camera1;
  double overlap = 0;  // the smaller of the two co-visible fractions
};

// Two cameras orbiting a target near the centre with the options' baseline, from free
// viewpoints, redrawn until they overlap enough. Throws std::runtime_error after 200 draws.
CameraPair SampleCameraPair(const PlanarWorld& world, const PairCameraOptions& options,
                            std::mt19937& rng);

struct OrbitOptions {
  int views = 8;
  cv::Size size{640, 480};
  double focal_factor = 1.0;  // focal = factor x width
  double radius = 9;          // distance of the cameras from the centre axis (m)
  double height = 2.5;
  double step_deg = 10;  // azimuth between consecutive views
  double start_deg = 0;
  cv::Vec3d target{0, 0, 1.0};
};

// Cameras on an arc around the centre, all looking at `target`. Throws std::runtime_error if
// a viewpoint is not free in `world`.
std::vector<SceneCameraModel> OrbitCameras(const PlanarWorld& world, const OrbitOptions& options);

// Mild per-view photometric change for any 8-bit image: exposure gain exp(U(-e, e)), gamma
// exp(U(-g, g)), Gaussian noise sigma U(0, noise).
struct ViewPhotometric {
  double exposure = 0.15;
  double gamma = 0.12;
  double noise = 2.5;
};
cv::Mat ApplyViewPhotometric(const cv::Mat& image, const ViewPhotometric& options,
                             std::mt19937& rng);

}  // namespace loflat
