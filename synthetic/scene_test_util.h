// Independent references for the scene rendering tests: projection and brute-force ray casting.
#pragma once

#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "synthetic/scene_rendering.h"

namespace loflat {

constexpr double kInf = std::numeric_limits<double>::infinity();

inline cv::Vec3d Project(const SceneCameraModel& c, const cv::Vec3d& X) {
  const cv::Vec3d p = c.K * (c.R * X + c.t);
  return {p[0] / p[2], p[1] / p[2], p[2]};
}

// The nearest face hit by the ray through pixel (u, v), as depth along the optical axis, and
// its index; (inf, -1) for none.
inline std::pair<double, int> CastRay(const std::vector<PlanarFace>& faces,
                                      const SceneCameraModel& c, double u, double v) {
  const cv::Vec3d C = c.Centre();
  const cv::Vec3d dir = c.R.t() * (c.K.inv() * cv::Vec3d(u, v, 1));  // camera z = 1 per unit
  double best = kInf;
  int id = -1;
  for (size_t i = 0; i < faces.size(); ++i) {
    const PlanarFace& f = faces[i];
    const cv::Vec3d n = f.Normal();
    const double denom = n.dot(dir);
    if (std::abs(denom) < 1e-12) continue;
    const double s = n.dot(f.origin - C) / denom;  // X = C + s dir, and s is the camera depth
    if (s <= 0.05) continue;
    const cv::Vec3d X = C + s * dir;
    const double a = (X - f.origin).dot(f.axis_u), b = (X - f.origin).dot(f.axis_v);
    if (a < 0 || a > f.width || b < 0 || b > f.height) continue;
    if (s < best) best = s, id = static_cast<int>(i);
  }
  return {best, id};
}

}  // namespace loflat
