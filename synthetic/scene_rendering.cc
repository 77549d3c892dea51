#include "synthetic/scene_rendering.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "synthetic/portable_random.h"
#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kNear = 0.05;  // metres; nearer surfaces are clipped
constexpr double kFar = 1e4;
constexpr int kMaxPairDraws = 200;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

void Require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

void Validate(const WorldOptions& o) {
  Require(o.ground_half_size > 0 && o.ground_tiles >= 1 && o.ground_tiles <= 32,
          "WorldOptions: ground_half_size must be > 0 and ground_tiles in [1, 32]");
  Require(o.min_walls >= 0 && o.max_walls >= o.min_walls && o.max_walls <= 64,
          "WorldOptions: need 0 <= min_walls <= max_walls <= 64");
  Require(o.wall_distance_min > 0 && o.wall_distance_max >= o.wall_distance_min,
          "WorldOptions: need 0 < wall_distance_min <= wall_distance_max");
  Require(o.wall_height_min > 0 && o.wall_height_max >= o.wall_height_min,
          "WorldOptions: need 0 < wall_height_min <= wall_height_max");
  Require(o.min_boxes >= 0 && o.max_boxes >= o.min_boxes && o.max_wall_slabs >= 0,
          "WorldOptions: need 0 <= min_boxes <= max_boxes and max_wall_slabs >= 0");
  Require(o.box_radius >= 0 && o.box_size_min > 0 && o.box_size_max >= o.box_size_min,
          "WorldOptions: need box_radius >= 0 and 0 < box_size_min <= box_size_max");
  Require(o.panel_width_min > 0 && o.panel_width_max >= o.panel_width_min &&
              o.panel_height_min > 0 && o.panel_height_max >= o.panel_height_min,
          "WorldOptions: need 0 < panel_width_min <= panel_width_max and the same for heights");
  Require(o.texels_per_metre_min > 0 && o.texels_per_metre_max >= o.texels_per_metre_min,
          "WorldOptions: need 0 < texels_per_metre_min <= texels_per_metre_max");
  Require(o.crop_min >= 8 && o.crop_max >= o.crop_min,
          "WorldOptions: need 8 <= crop_min <= crop_max");
  Require(
      o.procedural_count >= 1 && o.procedural_size.width >= 16 && o.procedural_size.height >= 16,
      "WorldOptions: need procedural_count >= 1 and procedural_size >= 16x16");
}

cv::Vec3d Normalized(const cv::Vec3d& v) {
  return v / cv::norm(v);
}

// Mirrored repetition with period 2n (BORDER_REFLECT), so bilinear taps are seamless.
inline int Mirror(int i, int n) {
  const int period = 2 * n;
  int m = i % period;
  if (m < 0) m += period;
  return m < n ? m : period - 1 - m;
}

template <int C>
inline void Bilinear(const cv::Mat& level, double s, double t, float* out) {
  const double fs = std::floor(s), ft = std::floor(t);
  const int x0 = static_cast<int>(fs), y0 = static_cast<int>(ft);
  const float ax = static_cast<float>(s - fs), ay = static_cast<float>(t - ft);
  const int xa = Mirror(x0, level.cols), xb = Mirror(x0 + 1, level.cols);
  const uchar* r0 = level.ptr<uchar>(Mirror(y0, level.rows));
  const uchar* r1 = level.ptr<uchar>(Mirror(y0 + 1, level.rows));
  for (int c = 0; c < C; ++c) {
    const float top = r0[xa * C + c] + ax * (r0[xb * C + c] - r0[xa * C + c]);
    const float bottom = r1[xa * C + c] + ax * (r1[xb * C + c] - r1[xa * C + c]);
    out[c] = top + ay * (bottom - top);
  }
}

// Anisotropic trilinear filtering: up to `max_aniso` bilinear samples along the footprint's
// major axis, at the mip level of the minor axis (or major / max_aniso, if coarser), blended
// between the two nearest levels. (ds_du, dt_du), (ds_dv, dt_dv) are the texel footprint of
// one pixel.
template <int C>
void SampleTexture(const std::vector<cv::Mat>& mip, double s, double t, double ds_du, double dt_du,
                   double ds_dv, double dt_dv, int max_aniso, float* out) {
  const double lu = std::hypot(ds_du, dt_du), lv = std::hypot(ds_dv, dt_dv);
  const double major = std::max(lu, lv), minor = std::max(std::min(lu, lv), 1e-9);
  const int n = std::clamp(static_cast<int>(std::ceil(major / minor - 1e-6)), 1, max_aniso);
  const double footprint = std::max(minor, major / max_aniso);
  const double lod =
      std::clamp(std::log2(std::max(footprint, 1e-9)), 0.0, static_cast<double>(mip.size() - 1));
  const int l0 = static_cast<int>(lod);
  const int l1 = std::min(l0 + 1, static_cast<int>(mip.size()) - 1);
  const float wl = static_cast<float>(lod - l0);
  const double step_s = lu >= lv ? ds_du : ds_dv, step_t = lu >= lv ? dt_du : dt_dv;
  float acc[C] = {};
  for (int i = 0; i < n; ++i) {
    const double f = (i + 0.5) / n - 0.5;
    const double ps = s + f * step_s, pt = t + f * step_t;
    float a[C], b[C];
    // Level-L texel i is centred on level-0 coordinate 2^L i (pyrDown's kernel at 2i).
    const double scale0 = 1.0 / (1 << l0), scale1 = 1.0 / (1 << l1);
    Bilinear<C>(mip[l0], ps * scale0, pt * scale0, a);
    if (wl > 0 && l1 != l0) {
      Bilinear<C>(mip[l1], ps * scale1, pt * scale1, b);
      for (int c = 0; c < C; ++c) a[c] += wl * (b[c] - a[c]);
    }
    for (int c = 0; c < C; ++c) acc[c] += a[c];
  }
  for (int c = 0; c < C; ++c) out[c] = acc[c] / n;
}

// Pixel -> (a, b, 1/z) of a face: rows 0 and 1 divided by row 2 give the face coordinates in
// metres, row 2 is the inverse depth (exact, not up to scale).
struct FaceProjection {
  cv::Matx33d H;
  cv::Rect pixels;  // bounding box of the (near-clipped) projected face, inside the image
  bool visible = false;
};

FaceProjection ProjectFace(const PlanarFace& f, const SceneCameraModel& cam) {
  FaceProjection out;
  const cv::Matx33d Kinv = cam.K.inv();
  const cv::Vec3d n_c = cam.R * f.Normal();
  const cv::Vec3d o_c = cam.R * f.origin + cam.t;
  const double d_c = n_c.dot(o_c);
  if (std::abs(d_c) < 1e-9) return out;  // seen edge-on
  // 1/z = n_c . (K^-1 p) / d_c; a = z (R e_u) . (K^-1 p) + e_u . (C - O).
  const cv::Vec3d q = Kinv.t() * n_c / d_c;
  const cv::Vec3d C = cam.Centre();
  const cv::Vec3d A = Kinv.t() * (cam.R * f.axis_u) + f.axis_u.dot(C - f.origin) * q;
  const cv::Vec3d B = Kinv.t() * (cam.R * f.axis_v) + f.axis_v.dot(C - f.origin) * q;
  out.H = cv::Matx33d(A[0], A[1], A[2], B[0], B[1], B[2], q[0], q[1], q[2]);

  // Clip the rectangle against the near plane (Sutherland-Hodgman), project, bound.
  const std::array<cv::Vec3d, 4> corners = {
      o_c, o_c + f.width * (cam.R * f.axis_u),
      o_c + f.width * (cam.R * f.axis_u) + f.height * (cam.R * f.axis_v),
      o_c + f.height * (cam.R * f.axis_v)};
  std::vector<cv::Vec3d> poly;
  for (size_t i = 0; i < 4; ++i) {
    const cv::Vec3d& p = corners[i];
    const cv::Vec3d& q2 = corners[(i + 1) % 4];
    const bool pin = p[2] >= kNear, qin = q2[2] >= kNear;
    if (pin) poly.push_back(p);
    if (pin != qin) poly.push_back(p + (q2 - p) * ((kNear - p[2]) / (q2[2] - p[2])));
  }
  if (poly.empty()) return out;
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  for (const cv::Vec3d& p : poly) {
    const cv::Vec3d h = cam.K * p;
    const double x = h[0] / h[2], y = h[1] / h[2];
    x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
  }
  const int ix0 = std::max(0, static_cast<int>(std::floor(std::max(x0, -1e6))) - 1);
  const int iy0 = std::max(0, static_cast<int>(std::floor(std::max(y0, -1e6))) - 1);
  const int ix1 = std::min(cam.size.width - 1, static_cast<int>(std::ceil(std::min(x1, 1e6))) + 1);
  const int iy1 = std::min(cam.size.height - 1, static_cast<int>(std::ceil(std::min(y1, 1e6))) + 1);
  if (ix1 < ix0 || iy1 < iy0) return out;
  out.pixels = cv::Rect(ix0, iy0, ix1 - ix0 + 1, iy1 - iy0 + 1);
  out.visible = true;
  return out;
}

// Whether a box of `boxes` blocks the segment from x (just off the surface) s_max along d.
bool Shadowed(const std::vector<SceneBox>& boxes, const cv::Vec3d& x, const cv::Vec3d& d,
              double s_max) {
  constexpr double kSurfaceOffset = 1e-3;  // metres: the point's own box must not shadow it
  for (const SceneBox& b : boxes) {
    if (RayBoxEntry(b, x, d, kSurfaceOffset, s_max) < kInfinity) return true;
  }
  return false;
}

// Light reaching surface point x with normal n, seen from `eye`: ambient, then the sun and each
// lamp where they are on the seen side (and, with shadows, not hidden by a box).
double Irradiance(const Lighting& l, const std::vector<SceneBox>& boxes, const cv::Vec3d& x,
                  const cv::Vec3d& n, const cv::Vec3d& eye) {
  const double side = n.dot(eye - x) >= 0 ? 1.0 : -1.0;
  double e = l.ambient;
  const double sun_cos = side * n.dot(l.sun);
  if (l.sun_strength > 0 && sun_cos > 0 && !(l.shadows && Shadowed(boxes, x, l.sun, kFar))) {
    e += l.sun_strength * sun_cos;
  }
  for (const PointLight& lamp : l.lamps) {
    const cv::Vec3d to = lamp.position - x;
    const double dist = cv::norm(to);
    if (dist < 1e-9) continue;
    const double cosine = side * n.dot(to) / dist;
    if (cosine <= 0 || (l.shadows && Shadowed(boxes, x, to / dist, dist))) continue;
    const double r = dist / lamp.falloff;
    e += lamp.intensity * cosine / (1 + r * r);
  }
  return e;
}

template <int C>
void Shade(const std::vector<PlanarFace>& faces, const std::vector<FaceProjection>& proj,
           const std::vector<std::vector<cv::Mat>>& mip, const SceneCameraModel& cam,
           const cv::Mat& face_id, const cv::Mat& depth, const Lighting* lighting,
           const std::vector<SceneBox>& boxes, const cv::Vec3f& horizon, const cv::Vec3f& zenith,
           int max_aniso, cv::Mat& image) {
  const cv::Vec3d eye = cam.Centre();
  const cv::Matx33d Rt_Kinv = cam.R.t() * cam.K.inv();
  float sky_h[C], sky_z[C];
  for (int c = 0; c < C; ++c) {
    sky_h[c] =
        C == 1 ? 0.114f * horizon[0] + 0.587f * horizon[1] + 0.299f * horizon[2] : horizon[c];
    sky_z[c] = C == 1 ? 0.114f * zenith[0] + 0.587f * zenith[1] + 0.299f * zenith[2] : zenith[c];
  }
  for (int v = 0; v < image.rows; ++v) {
    const int* id = face_id.ptr<int>(v);
    uchar* row = image.ptr<uchar>(v);
    for (int u = 0; u < image.cols; ++u) {
      float colour[C];
      if (id[u] < 0) {
        // Sky at infinity: a gradient by the ray's world elevation, the same in every view.
        const cv::Vec3d d = Rt_Kinv * cv::Vec3d(u, v, 1);
        const double e = std::clamp(d[2] / cv::norm(d), 0.0, 1.0);
        const float w = static_cast<float>(std::pow(e, 0.6));
        for (int c = 0; c < C; ++c) colour[c] = sky_h[c] + w * (sky_z[c] - sky_h[c]);
      } else {
        const PlanarFace& f = faces[id[u]];
        const cv::Matx33d& H = proj[id[u]].H;
        const double w = H(2, 0) * u + H(2, 1) * v + H(2, 2);
        const double a = (H(0, 0) * u + H(0, 1) * v + H(0, 2)) / w;
        const double b = (H(1, 0) * u + H(1, 1) * v + H(1, 2)) / w;
        const double k = f.texels_per_metre / w;
        SampleTexture<C>(mip[f.texture], f.texels_per_metre * a + f.texture_offset.x,
                         f.texels_per_metre * b + f.texture_offset.y, k * (H(0, 0) - a * H(2, 0)),
                         k * (H(1, 0) - b * H(2, 0)), k * (H(0, 1) - a * H(2, 1)),
                         k * (H(1, 1) - b * H(2, 1)), max_aniso, colour);
        double gain = f.shade;
        if (lighting != nullptr) {
          const cv::Vec3d x = eye + depth.at<float>(v, u) * (Rt_Kinv * cv::Vec3d(u, v, 1));
          gain = f.albedo * Irradiance(*lighting, boxes, x, f.Normal(), eye);
        }
        for (int c = 0; c < C; ++c) colour[c] *= static_cast<float>(gain);
      }
      for (int c = 0; c < C; ++c) row[u * C + c] = cv::saturate_cast<uchar>(colour[c]);
    }
  }
}

bool ContainsCaseInsensitive(std::string text, const std::string& lower_word) {
  std::transform(text.begin(), text.end(), text.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  return text.find(lower_word) != std::string::npos;
}

}  // namespace

void AppendCuboidFaces(const cv::Vec3d& c, const cv::Vec3d& ex, const cv::Vec3d& ey,
                       const cv::Vec3d& h, int which, const PlanarFace& base, std::mt19937& rng,
                       std::vector<PlanarFace>& faces) {
  const cv::Vec3d ez(0, 0, 1);
  const auto side = [&](const cv::Vec3d& n, double h_n, double h_t) {
    PlanarFace f = base;
    f.axis_u = (-n).cross(ez);
    f.axis_v = -ez;
    f.origin = c + n * h_n - f.axis_u * h_t + ez * h[2];
    f.width = 2 * h_t;
    f.height = 2 * h[2];
    f.texture_offset = {Uniform(rng, 0, 512), Uniform(rng, 0, 512)};
    faces.push_back(f);
  };
  if (which & kPosX) side(ex, h[0], h[1]);
  if (which & kNegX) side(-ex, h[0], h[1]);
  if (which & kPosY) side(ey, h[1], h[0]);
  if (which & kNegY) side(-ey, h[1], h[0]);
  for (const int cap : {kTop, kBottom}) {
    if (!(which & cap)) continue;
    PlanarFace f = base;
    f.axis_u = ex;
    f.axis_v = ey;
    f.origin = c + (cap == kTop ? 1.0 : -1.0) * ez * h[2] - ex * h[0] - ey * h[1];
    f.width = 2 * h[0];
    f.height = 2 * h[1];
    f.texture_offset = {Uniform(rng, 0, 512), Uniform(rng, 0, 512)};
    faces.push_back(f);
  }
}

double RayBoxEntry(const SceneBox& box, const cv::Vec3d& p, const cv::Vec3d& d, double s_min,
                   double s_max) {
  // Slab test in the box's frame (yaw about +z).
  const double c = std::cos(box.yaw), sn = std::sin(box.yaw);
  const cv::Vec3d q = p - box.centre;
  const double lp[3] = {c * q[0] + sn * q[1], -sn * q[0] + c * q[1], q[2]};
  const double ld[3] = {c * d[0] + sn * d[1], -sn * d[0] + c * d[1], d[2]};
  double lo = s_min, hi = s_max;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(ld[k]) < 1e-15) {
      if (std::abs(lp[k]) > box.half_size[k]) return kInfinity;
      continue;
    }
    double a = (-box.half_size[k] - lp[k]) / ld[k], b = (box.half_size[k] - lp[k]) / ld[k];
    if (a > b) std::swap(a, b);
    lo = std::max(lo, a);
    hi = std::min(hi, b);
    if (lo > hi) return kInfinity;
  }
  return lo;
}

SceneCameraModel SceneCameraModel::Scaled(double factor) const {
  SceneCameraModel out = *this;
  out.K(0, 0) *= factor;
  out.K(0, 1) *= factor;
  out.K(1, 1) *= factor;
  out.K(0, 2) = (K(0, 2) + 0.5) * factor - 0.5;
  out.K(1, 2) = (K(1, 2) + 0.5) * factor - 0.5;
  out.size = cv::Size(std::max(1, cvRound(size.width * factor)),
                      std::max(1, cvRound(size.height * factor)));
  return out;
}

SceneCameraModel SceneCameraModel::LookAt(const cv::Matx33d& K, cv::Size size,
                                          const cv::Vec3d& centre, const cv::Vec3d& target,
                                          double roll_rad) {
  const cv::Vec3d d = target - centre;
  Require(cv::norm(d) > 1e-12, "SceneCameraModel::LookAt: centre and target coincide");
  const cv::Vec3d forward = Normalized(d);
  const cv::Vec3d right_raw = forward.cross(cv::Vec3d(0, 0, 1));
  Require(cv::norm(right_raw) > 1e-9, "SceneCameraModel::LookAt: vertical view direction");
  const cv::Vec3d right = Normalized(right_raw);
  const cv::Vec3d down = forward.cross(right);
  const cv::Matx33d base(right[0], right[1], right[2], down[0], down[1], down[2], forward[0],
                         forward[1], forward[2]);
  const double c = std::cos(roll_rad), s = std::sin(roll_rad);
  const cv::Matx33d roll(c, -s, 0, s, c, 0, 0, 0, 1);
  SceneCameraModel cam;
  cam.K = K;
  cam.size = size;
  cam.R = roll * base;
  cam.t = -(cam.R * centre);
  return cam;
}

cv::Matx33d Intrinsics(double focal, cv::Point2d pp) {
  return cv::Matx33d(focal, 0, pp.x, 0, focal, pp.y, 0, 0, 1);
}

void RelativePose(const SceneCameraModel& from, const SceneCameraModel& to, cv::Matx33d& R_rel,
                  cv::Vec3d& t_rel) {
  R_rel = to.R * from.R.t();
  t_rel = to.t - R_rel * from.t;
}

double RotationAngleDeg(const SceneCameraModel& a, const SceneCameraModel& b) {
  const cv::Matx33d R = b.R * a.R.t();
  const double c = std::clamp((R(0, 0) + R(1, 1) + R(2, 2) - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / kPi;
}

bool SceneBox::Contains(const cv::Vec3d& p, double margin) const {
  const double dx = p[0] - centre[0], dy = p[1] - centre[1];
  const double c = std::cos(yaw), s = std::sin(yaw);
  const double lx = c * dx + s * dy, ly = -s * dx + c * dy;
  return std::abs(lx) <= half_size[0] + margin && std::abs(ly) <= half_size[1] + margin &&
         std::abs(p[2] - centre[2]) <= half_size[2] + margin;
}

TexturePool LoadTexturePool(const std::vector<std::string>& files, bool grey,
                            bool skip_unreadable) {
  TexturePool pool;
  for (const std::string& file : files) {
    cv::Mat image = cv::imread(file, grey ? cv::IMREAD_GRAYSCALE : cv::IMREAD_COLOR);
    if (image.empty() && skip_unreadable) continue;
    if (image.empty()) throw std::runtime_error("cannot read texture image '" + file + "'");
    if (ContainsCaseInsensitive(file, "urban") || ContainsCaseInsensitive(file, "facade") ||
        ContainsCaseInsensitive(file, "building")) {
      pool.facades.push_back(image);
    }
    pool.photos.push_back(std::move(image));
  }
  return pool;
}

PlanarWorld::PlanarWorld(std::vector<PlanarFace> faces, const std::vector<cv::Mat>& textures,
                         std::vector<SceneBox> boxes, std::vector<PlanarFace> bounds,
                         Lighting lighting)
    : faces_(std::move(faces)),
      boxes_(std::move(boxes)),
      wall_planes_(std::move(bounds)),
      lighting_(std::move(lighting)) {
  Require(!textures.empty(), "PlanarWorld: no texture");
  channels_ = textures[0].channels();
  for (const cv::Mat& t : textures) {
    Require(t.depth() == CV_8U && t.channels() == channels_ && (channels_ == 1 || channels_ == 3),
            "PlanarWorld: textures must all be CV_8UC1 or all CV_8UC3");
    AddTexture(t);
  }
  for (const PlanarFace& f : faces_) {
    Require(f.texture >= 0 && f.texture < static_cast<int>(mip_.size()),
            "PlanarWorld: face texture index out of range");
  }
}

void PlanarWorld::AddTexture(const cv::Mat& level0) {
  std::vector<cv::Mat> levels{level0};
  while (std::min(levels.back().cols, levels.back().rows) >= 8) {
    cv::Mat next;
    cv::pyrDown(levels.back(), next);
    levels.push_back(next);
  }
  mip_.push_back(std::move(levels));
}

// PlanarWorld::Random's steps, drawing from one generator in a fixed order (so that a seed
// always gives the same world): textures, lighting and sky, ground, walls, boxes.
class CourtyardBuilder {
 public:
  CourtyardBuilder(uint64_t seed, const WorldOptions& options, const TexturePool& pool)
      : o_(options), pool_(pool), type_(options.grey ? CV_8UC1 : CV_8UC3) {
    std::seed_seq seq{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32), 0x5ce9e5u};
    rng_.seed(seq);
    world_.channels_ = options.grey ? 1 : 3;
  }

  PlanarWorld Build() {
    if (pool_.empty()) AddProceduralTextures();
    DrawLighting();
    DrawSky();
    AddGround();
    const int walls = UniformInt(rng_, o_.min_walls, o_.max_walls);
    const double phase = Uniform(rng_, 0, 2 * kPi);
    for (int i = 0; i < walls; ++i) AddWall(i, walls, phase);
    const int boxes = UniformInt(rng_, o_.min_boxes, o_.max_boxes);
    for (int i = 0; i < boxes; ++i) AddGroundBox();
    return std::move(world_);
  }

 private:
  cv::Mat ToType(const cv::Mat& m) const {
    if (m.type() == type_) return m;
    Require(m.depth() == CV_8U && (m.channels() == 1 || m.channels() == 3),
            "PlanarWorld::Random: photographs must be 8-bit grey or BGR");
    cv::Mat out;
    cv::cvtColor(m, out, m.channels() == 1 ? cv::COLOR_GRAY2BGR : cv::COLOR_BGR2GRAY);
    return out;
  }

  void AddProceduralTextures() {
    for (int i = 0; i < o_.procedural_count; ++i) {
      const cv::Mat grey = ProceduralTexture(o_.procedural_size, rng_());
      if (o_.grey) {
        world_.AddTexture(grey);
        continue;
      }
      // A random tint so that faces differ in colour as well as in pattern.
      std::vector<cv::Mat> channels(3);
      for (auto& ch : channels) {
        const double gain = Uniform(rng_, 0.55, 1.0);
        grey.convertTo(ch, CV_8U, gain, Uniform(rng_, 0, 40));
      }
      cv::Mat colour;
      cv::merge(channels, colour);
      world_.AddTexture(colour);
    }
  }

  // A new texture: a random crop of a photograph (facades preferred for walls) of the given
  // aspect (width / height, 0: random), or one of the procedural textures. Returns the
  // texture index and its width in texels.
  std::pair<int, int> Texture(bool facade, double aspect) {
    if (pool_.empty()) {
      return {UniformInt(rng_, 0, o_.procedural_count - 1), o_.procedural_size.width};
    }
    const bool from_facades =
        !pool_.facades.empty() && (pool_.photos.empty() || (facade && Uniform01(rng_) < 0.7));
    const std::vector<cv::Mat>& source = from_facades ? pool_.facades : pool_.photos;
    const cv::Mat& photo = source[UniformInt(rng_, 0, static_cast<int>(source.size()) - 1)];
    Require(!photo.empty(), "PlanarWorld::Random: empty photograph in the texture pool");
    int w, h;
    if (aspect > 0) {  // the largest crop of that aspect, scaled by 0.5-1
      const double scale = Uniform(rng_, 0.5, 1.0);
      const double fit_w = std::min<double>(photo.cols, photo.rows * aspect);
      w = std::clamp(cvRound(scale * fit_w), 1, photo.cols);
      h = std::clamp(cvRound(scale * fit_w / aspect), 1, photo.rows);
    } else {
      const int side = UniformInt(rng_, o_.crop_min, o_.crop_max);
      const double a = LogUniform(rng_, 0.75, 1.33);
      w = std::clamp(cvRound(side * std::sqrt(a)), 1, photo.cols);
      h = std::clamp(cvRound(side / std::sqrt(a)), 1, photo.rows);
    }
    const int x = UniformInt(rng_, 0, photo.cols - w), y = UniformInt(rng_, 0, photo.rows - h);
    world_.AddTexture(ToType(photo(cv::Rect(x, y, w, h))));
    return {static_cast<int>(world_.mip_.size()) - 1, w};
  }

  // Lambertian shading under a random sun; faces are seen from one side, so |n . sun|.
  void DrawLighting() {
    const double sun_el = Uniform(rng_, 25, 70) * kPi / 180, sun_az = Uniform(rng_, 0, 2 * kPi);
    sun_ = {std::cos(sun_el) * std::cos(sun_az), std::cos(sun_el) * std::sin(sun_az),
            std::sin(sun_el)};
    ambient_ = Uniform(rng_, 0.45, 0.65);
    world_.lighting_.ambient = ambient_;
    world_.lighting_.sun = sun_;
    world_.lighting_.sun_strength = 1 - ambient_;
  }

  double Lambert(const cv::Vec3d& n) const {
    return ambient_ + (1 - ambient_) * std::abs(n.dot(sun_));
  }
  double Shade(const cv::Vec3d& n) { return Lambert(n) * Uniform(rng_, 0.9, 1.1); }
  // Each face's albedo is its shade over the sun's Lambertian term.
  void SetShade(PlanarFace& f) {
    f.shade = Shade(f.Normal());
    f.albedo = f.shade / Lambert(f.Normal());
  }

  // A face whose texture spans `width` metres `repeats` times (mirrored); width 0: a random
  // crop at a random texel density (boxes).
  PlanarFace TexturedFace(bool facade, double width, double height, double repeats) {
    PlanarFace f;
    const auto [index, texels] = Texture(facade, width > 0 ? width / height : 0.0);
    f.texture = index;
    f.texels_per_metre = width > 0
                             ? texels * repeats / width
                             : LogUniform(rng_, o_.texels_per_metre_min, o_.texels_per_metre_max);
    if (pool_.empty() || width == 0) {
      f.texture_offset = {Uniform(rng_, 0, 512), Uniform(rng_, 0, 512)};
    }
    f.width = width;
    f.height = height;
    return f;
  }

  void DrawSky() {
    // Braced lists evaluate their draws in order (a call's arguments need not).
    world_.sky_horizon_ = cv::Vec3f{static_cast<float>(Uniform(rng_, 200, 245)),
                                    static_cast<float>(Uniform(rng_, 200, 240)),
                                    static_cast<float>(Uniform(rng_, 195, 235))};
    world_.sky_zenith_ = cv::Vec3f{static_cast<float>(Uniform(rng_, 170, 235)),
                                   static_cast<float>(Uniform(rng_, 110, 170)),
                                   static_cast<float>(Uniform(rng_, 60, 120))};
  }

  // Ground tiles, each its own photograph crop repeated 1-2 times across it.
  void AddGround() {
    const double tile = 2 * o_.ground_half_size / o_.ground_tiles;
    for (int i = 0; i < o_.ground_tiles; ++i) {
      for (int j = 0; j < o_.ground_tiles; ++j) {
        PlanarFace f = TexturedFace(false, tile, tile, Uniform(rng_, 1.0, 2.0));
        f.origin = {-o_.ground_half_size + i * tile, -o_.ground_half_size + j * tile, 0};
        f.axis_u = {1, 0, 0};
        f.axis_v = {0, 1, 0};
        SetShade(f);
        world_.faces_.push_back(f);
      }
    }
  }

  // Wall `i` of `walls` (a facade) around the centre, facing it, wide enough to close its
  // sector, made of panels (one photograph crop each, spanning it once); some with slabs
  // (balconies, pillars) standing out of it.
  void AddWall(int i, int walls, double phase) {
    const double sector = 2 * kPi / walls;
    const double phi = phase + i * sector + Uniform(rng_, -0.2, 0.2) * sector;
    const double d = Uniform(rng_, o_.wall_distance_min, o_.wall_distance_max);
    const double width = 2 * d * std::tan(std::min(sector / 2, 1.3)) * Uniform(rng_, 1.0, 1.3);
    const double height = Uniform(rng_, o_.wall_height_min, o_.wall_height_max);
    const cv::Vec3d out_dir(std::cos(phi), std::sin(phi), 0);
    const cv::Vec3d axis_u(std::sin(phi), -std::cos(phi), 0), axis_v(0, 0, -1);
    const cv::Vec3d top_left = d * out_dir - axis_u * (width / 2) + cv::Vec3d(0, 0, height);
    const int columns =
        std::max(1, cvRound(width / Uniform(rng_, o_.panel_width_min, o_.panel_width_max)));
    const int rows =
        std::max(1, cvRound(height / Uniform(rng_, o_.panel_height_min, o_.panel_height_max)));
    PlanarFace wall;  // the whole wall, for IsFreeViewpoint
    wall.origin = top_left;
    wall.axis_u = axis_u;
    wall.axis_v = axis_v;
    world_.wall_planes_.push_back(wall);
    for (int c = 0; c < columns; ++c) {
      for (int r = 0; r < rows; ++r) {
        PlanarFace f = TexturedFace(true, width / columns, height / rows, 1.0);
        f.axis_u = axis_u;
        f.axis_v = axis_v;
        f.origin = top_left + axis_u * (c * f.width) + axis_v * (r * f.height);
        SetShade(f);
        world_.faces_.push_back(f);
      }
    }
    const int slabs = UniformInt(rng_, 0, o_.max_wall_slabs);
    for (int k = 0; k < slabs; ++k) AddWallSlab(d, out_dir, axis_u, width, height);
  }

  void AddWallSlab(double d, const cv::Vec3d& out_dir, const cv::Vec3d& axis_u, double width,
                   double height) {
    const double sw = Uniform(rng_, 1.0, std::min(4.0, width / 2));
    const double sh = Uniform(rng_, 0.3, std::min(3.0, height / 2));
    const double depth = Uniform(rng_, 0.3, 1.2);
    const double along = Uniform(rng_, sw / 2, width - sw / 2) - width / 2;
    const double bottom = Uniform(rng_, 0.5, height - sh);
    // Box frame: x along the wall, y towards the centre; the back sinks 5 cm into the wall so
    // no face is coplanar with it.
    const cv::Vec3d ex = axis_u, ey = -out_dir;
    const cv::Vec3d c =
        d * out_dir + ex * along + ey * (depth / 2 - 0.05) + cv::Vec3d(0, 0, bottom + sh / 2);
    const cv::Vec3d half(sw / 2, depth / 2, sh / 2);
    PlanarFace sf = TexturedFace(true, 0, 0, 1);
    sf.shade = Shade(ey);
    sf.albedo = sf.shade / Lambert(ey);
    AppendCuboidFaces(c, ex, ey, half, kPosX | kNegX | kPosY | kTop | kBottom, sf, rng_,
                      world_.faces_);
    world_.boxes_.push_back({c, half, std::atan2(ex[1], ex[0])});
  }

  // A box standing on the ground near the centre.
  void AddGroundBox() {
    const double r = o_.box_radius * std::sqrt(Uniform01(rng_)), a = Uniform(rng_, 0, 2 * kPi);
    const double yaw = Uniform(rng_, 0, kPi);
    const double hx = Uniform(rng_, o_.box_size_min, o_.box_size_max) / 2;
    const double hy = Uniform(rng_, o_.box_size_min, o_.box_size_max) / 2;
    const double hz = Uniform(rng_, o_.box_size_min, 1.5 * o_.box_size_max) / 2;
    const cv::Vec3d half(hx, hy, hz);
    const cv::Vec3d c(r * std::cos(a), r * std::sin(a), half[2]);
    const cv::Vec3d ex(std::cos(yaw), std::sin(yaw), 0), ey(-std::sin(yaw), std::cos(yaw), 0);
    const PlanarFace bf = TexturedFace(false, 0, 0, 1);
    const size_t first = world_.faces_.size();
    AppendCuboidFaces(c, ex, ey, half, kPosX | kNegX | kPosY | kNegY | kTop, bf, rng_,
                      world_.faces_);
    for (size_t k = first; k < world_.faces_.size(); ++k) SetShade(world_.faces_[k]);
    world_.boxes_.push_back({c, half, yaw});
  }

  const WorldOptions& o_;
  const TexturePool& pool_;
  const int type_;
  std::mt19937 rng_;
  PlanarWorld world_;
  cv::Vec3d sun_;
  double ambient_ = 0.0;
};

PlanarWorld PlanarWorld::Random(uint64_t seed, const WorldOptions& o, const TexturePool& pool) {
  Validate(o);
  return CourtyardBuilder(seed, o, pool).Build();
}

bool PlanarWorld::IsFreeViewpoint(const cv::Vec3d& p, double margin) const {
  if (p[2] < margin) return false;
  for (const SceneBox& b : boxes_) {
    if (b.Contains(p, margin)) return false;
  }
  const cv::Vec3d centre(0, 0, 0);
  for (const PlanarFace& f : wall_planes_) {
    const cv::Vec3d n = f.Normal();
    const double side = n.dot(centre - f.origin) >= 0 ? 1.0 : -1.0;
    if (side * n.dot(p - f.origin) < margin) return false;
  }
  return true;
}

RenderedView PlanarWorld::Render(const SceneCameraModel& cam, const RenderOptions& options) const {
  Require(cam.size.width > 0 && cam.size.height > 0, "PlanarWorld::Render: empty image size");
  Require(options.max_anisotropy >= 1 && options.max_anisotropy <= 16,
          "PlanarWorld::Render: max_anisotropy must be in [1, 16]");
  RenderedView view;
  view.depth = cv::Mat::zeros(cam.size, CV_32F);
  view.face_id = cv::Mat(cam.size, CV_32S, cv::Scalar(-1));
  cv::Mat zbuf(cam.size, CV_64F, cv::Scalar(std::numeric_limits<double>::infinity()));
  std::vector<FaceProjection> proj(faces_.size());
  for (size_t i = 0; i < faces_.size(); ++i) {
    const PlanarFace& f = faces_[i];
    proj[i] = ProjectFace(f, cam);
    if (!proj[i].visible) continue;
    const cv::Matx33d& H = proj[i].H;
    const cv::Rect& r = proj[i].pixels;
    for (int v = r.y; v < r.y + r.height; ++v) {
      double* z_row = zbuf.ptr<double>(v);
      int* id_row = view.face_id.ptr<int>(v);
      for (int u = r.x; u < r.x + r.width; ++u) {
        const double w = H(2, 0) * u + H(2, 1) * v + H(2, 2);  // inverse depth
        if (w <= 1.0 / kFar || w > 1.0 / kNear) continue;
        const double z = 1.0 / w;
        if (z >= z_row[u]) continue;
        const double a = (H(0, 0) * u + H(0, 1) * v + H(0, 2)) * z;
        const double b = (H(1, 0) * u + H(1, 1) * v + H(1, 2)) * z;
        if (a < 0 || a > f.width || b < 0 || b > f.height) continue;
        z_row[u] = z;
        id_row[u] = static_cast<int>(i);
      }
    }
  }
  for (int v = 0; v < cam.size.height; ++v) {
    const double* z = zbuf.ptr<double>(v);
    float* d = view.depth.ptr<float>(v);
    for (int u = 0; u < cam.size.width; ++u)
      d[u] = std::isfinite(z[u]) ? static_cast<float>(z[u]) : 0.f;
  }
  if (!options.shade) return view;
  view.image = cv::Mat(cam.size, channels_ == 1 ? CV_8UC1 : CV_8UC3);
  if (channels_ == 1) {
    Shade<1>(faces_, proj, mip_, cam, view.face_id, view.depth, options.lighting, boxes_,
             sky_horizon_, sky_zenith_, options.max_anisotropy, view.image);
  } else {
    Shade<3>(faces_, proj, mip_, cam, view.face_id, view.depth, options.lighting, boxes_,
             sky_horizon_, sky_zenith_, options.max_anisotropy, view.image);
  }
  return view;
}

double CovisibleFraction(const cv::Mat& depth0, const SceneCameraModel& camera0,
                         const cv::Mat& depth1, const SceneCameraModel& camera1,
                         double max_relative_difference) {
  Require(depth0.type() == CV_32F && depth1.type() == CV_32F && depth0.size() == camera0.size &&
              depth1.size() == camera1.size,
          "CovisibleFraction: depth maps must be CV_32F of the cameras' sizes");
  cv::Matx33d R;
  cv::Vec3d t;
  RelativePose(camera0, camera1, R, t);
  const cv::Matx33d M = camera1.K * R * camera0.K.inv();
  const cv::Vec3d m = camera1.K * t;
  int64_t covisible = 0;
  for (int v = 0; v < depth0.rows; ++v) {
    const float* d0 = depth0.ptr<float>(v);
    for (int u = 0; u < depth0.cols; ++u) {
      if (!(d0[u] > 0)) continue;
      const cv::Vec3d p = d0[u] * (M * cv::Vec3d(u, v, 1)) + m;  // K1 (R X0 + t)
      if (p[2] <= 1e-9) continue;
      const int x = cvRound(p[0] / p[2]), y = cvRound(p[1] / p[2]);
      if (x < 0 || y < 0 || x >= depth1.cols || y >= depth1.rows) continue;
      const float d1 = depth1.at<float>(y, x);
      if (d1 > 0 && std::abs(d1 - p[2]) / d1 < max_relative_difference) ++covisible;
    }
  }
  return static_cast<double>(covisible) / static_cast<double>(depth0.total());
}

CameraPair SampleCameraPair(const PlanarWorld& world, const PairCameraOptions& o,
                            std::mt19937& rng) {
  Require(o.size.width > 0 && o.size.height > 0, "PairCameraOptions: empty size");
  Require(o.focal_min > 0 && o.focal_max >= o.focal_min, "PairCameraOptions: bad focal range");
  Require(o.distance_min > 0 && o.distance_max >= o.distance_min,
          "PairCameraOptions: bad distance range");
  Require(o.min_scale > 0 && o.max_scale >= o.min_scale, "PairCameraOptions: bad scale range");
  Require(o.max_rotation_deg >= 0 && o.max_rotation_deg < 180,
          "PairCameraOptions: max_rotation_deg must be in [0, 180)");
  Require(o.large_roll_probability >= 0 && o.large_roll_probability <= 1,
          "PairCameraOptions: large_roll_probability must be in [0, 1]");
  Require(o.target_extent >= 0 && o.target_z_max >= o.target_z_min,
          "PairCameraOptions: need target_extent >= 0 and target_z_min <= target_z_max");
  const auto intrinsics = [&] {
    // One draw per statement: the order of draws inside one call's arguments is unspecified.
    const double f = Uniform(rng, o.focal_min, o.focal_max) * o.size.width;
    const double jx = Uniform(rng, -1, 1) * o.principal_jitter * o.size.width;
    const double jy = Uniform(rng, -1, 1) * o.principal_jitter * o.size.height;
    return Intrinsics(f, {(o.size.width - 1) / 2.0 + jx, (o.size.height - 1) / 2.0 + jy});
  };
  const auto jitter = [&](const cv::Vec3d& p) {
    const double x = Uniform(rng, -1, 1), y = Uniform(rng, -1, 1), z = Uniform(rng, -0.5, 0.5);
    return p + cv::Vec3d(x, y, z) * o.target_jitter;
  };
  const double max_roll = o.max_roll_deg * kPi / 180;
  // No extra draw without large rolls, so such pairs stay those of earlier versions.
  const auto roll = [&] {
    if (o.large_roll_probability > 0 && Bernoulli(rng, o.large_roll_probability)) {
      return Uniform(rng, -kPi, kPi);
    }
    return Uniform(rng, -max_roll, max_roll);
  };
  RenderOptions depth_only;
  depth_only.shade = false;
  for (int draw = 0; draw < kMaxPairDraws; ++draw) {
    const double tx = Uniform(rng, -o.target_extent, o.target_extent);
    const double ty = Uniform(rng, -o.target_extent, o.target_extent);
    const double tz = Uniform(rng, o.target_z_min, o.target_z_max);
    const cv::Vec3d target(tx, ty, tz);
    const double az0 = Uniform(rng, 0, 2 * kPi);
    const double delta =
        (Uniform01(rng) < 0.5 ? -1 : 1) * Uniform(rng, 0, o.max_rotation_deg) * kPi / 180;
    const double d0 = Uniform(rng, o.distance_min, o.distance_max);
    const double d1 = d0 * LogUniform(rng, o.min_scale, o.max_scale);
    const double h0 = Uniform(rng, o.height_min, o.height_max);
    const double h1 = Uniform(rng, o.height_min, o.height_max);
    const cv::Vec3d c0(tx + d0 * std::cos(az0), ty + d0 * std::sin(az0), h0);
    const cv::Vec3d c1(tx + d1 * std::cos(az0 + delta), ty + d1 * std::sin(az0 + delta), h1);
    const cv::Matx33d K0 = intrinsics(), K1 = intrinsics();
    const cv::Vec3d t0 = jitter(target), t1 = jitter(target);
    const double roll0 = roll(), roll1 = roll();
    if (!world.IsFreeViewpoint(c0) || !world.IsFreeViewpoint(c1)) continue;
    CameraPair pair;
    pair.camera0 = SceneCameraModel::LookAt(K0, o.size, c0, t0, roll0);
    pair.camera1 = SceneCameraModel::LookAt(K1, o.size, c1, t1, roll1);
    if (RotationAngleDeg(pair.camera0, pair.camera1) > o.max_rotation_deg) continue;
    // Overlap on quarter-resolution depth (cheap, and enough to reject hopeless pairs).
    const SceneCameraModel s0 = pair.camera0.Scaled(0.25), s1 = pair.camera1.Scaled(0.25);
    const cv::Mat z0 = world.Render(s0, depth_only).depth, z1 = world.Render(s1, depth_only).depth;
    pair.overlap = std::min(CovisibleFraction(z0, s0, z1, s1), CovisibleFraction(z1, s1, z0, s0));
    if (pair.overlap >= o.min_overlap) return pair;
  }
  throw std::runtime_error(
      "SampleCameraPair: no camera pair with overlap >= " + std::to_string(o.min_overlap) + " in " +
      std::to_string(kMaxPairDraws) + " draws");
}

std::vector<SceneCameraModel> OrbitCameras(const PlanarWorld& world, const OrbitOptions& o) {
  Require(
      o.views >= 1 && o.size.width > 0 && o.size.height > 0 && o.focal_factor > 0 && o.radius > 0,
      "OrbitOptions: need views >= 1, a positive size, focal_factor and radius");
  const cv::Matx33d K = Intrinsics(o.focal_factor * o.size.width,
                                   {(o.size.width - 1) / 2.0, (o.size.height - 1) / 2.0});
  std::vector<SceneCameraModel> cameras;
  for (int i = 0; i < o.views; ++i) {
    const double az = (o.start_deg + i * o.step_deg) * kPi / 180;
    const cv::Vec3d c(o.radius * std::cos(az), o.radius * std::sin(az), o.height);
    if (!world.IsFreeViewpoint(c)) {
      std::ostringstream m;
      m << "OrbitCameras: view " << i << " at (" << c[0] << ", " << c[1] << ", " << c[2]
        << ") is inside a box or beyond a wall";
      throw std::runtime_error(m.str());
    }
    cameras.push_back(SceneCameraModel::LookAt(K, o.size, c, o.target));
  }
  return cameras;
}

cv::Mat ApplyViewPhotometric(const cv::Mat& image, const ViewPhotometric& o, std::mt19937& rng) {
  Require(!image.empty() && image.depth() == CV_8U,
          "ApplyViewPhotometric: need a non-empty 8-bit image");
  Require(o.exposure >= 0 && o.gamma >= 0 && o.noise >= 0,
          "ViewPhotometric: exposure, gamma and noise must be >= 0");
  const double gain = std::exp(Uniform(rng, -o.exposure, o.exposure));
  const double gamma = std::exp(Uniform(rng, -o.gamma, o.gamma));
  const double sigma = Uniform(rng, 0, o.noise);
  cv::Mat lut(1, 256, CV_8U);
  for (int i = 0; i < 256; ++i) {
    lut.at<uchar>(i) =
        cv::saturate_cast<uchar>(255.0 * std::pow(std::min(1.0, gain * i / 255.0), gamma));
  }
  cv::Mat out;
  cv::LUT(image, lut, out);
  if (sigma > 0) {
    cv::Mat noise(out.size(), CV_MAKETYPE(CV_32F, out.channels()));
    cv::RNG cv_rng(rng());
    cv_rng.fill(noise, cv::RNG::NORMAL, 0.0, sigma);
    cv::Mat f;
    out.convertTo(f, CV_32F);
    f += noise;
    f.convertTo(out, CV_8U);
  }
  return out;
}

}  // namespace loflat
