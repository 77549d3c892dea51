#include "training/depth_geometry.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace loflat {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Four inverse depths on one plane satisfy w00 + w11 = w01 + w10; float32 depths keep this to
// about 1e-7 relative, depth edges break it by far more.
constexpr double kPlanarTolerance = 1e-4;

bool Inside(const cv::Mat& m, double x, double y) {
  return x >= -0.5 && y >= -0.5 && x <= m.cols - 0.5 && y <= m.rows - 0.5;
}

}  // namespace

double SampleDepth(const cv::Mat& depth, double x, double y) {
  if (!(Inside(depth, x, y))) return 0.0;
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 >= 0 && y0 >= 0 && x0 + 1 < depth.cols && y0 + 1 < depth.rows) {
    const double d00 = depth.at<float>(y0, x0), d01 = depth.at<float>(y0, x0 + 1);
    const double d10 = depth.at<float>(y0 + 1, x0), d11 = depth.at<float>(y0 + 1, x0 + 1);
    if (d00 > 0 && d01 > 0 && d10 > 0 && d11 > 0) {
      const double w00 = 1 / d00, w01 = 1 / d01, w10 = 1 / d10, w11 = 1 / d11;
      const double scale = std::max({w00, w01, w10, w11});
      if (std::abs(w00 + w11 - w01 - w10) <= kPlanarTolerance * scale) {
        const double ax = x - x0, ay = y - y0;
        const double w = (1 - ay) * ((1 - ax) * w00 + ax * w01) + ay * ((1 - ax) * w10 + ax * w11);
        return 1.0 / w;
      }
    }
  }
  const int xi = std::clamp(static_cast<int>(std::lround(x)), 0, depth.cols - 1);
  const int yi = std::clamp(static_cast<int>(std::lround(y)), 0, depth.rows - 1);
  const float d = depth.at<float>(yi, xi);
  return d > 0 ? d : 0.0;
}

DepthGeometry::DepthGeometry(cv::Mat depth0, cv::Mat depth1, const cv::Matx33d& K0,
                             const cv::Matx33d& K1, const cv::Matx33d& R_0to1,
                             const cv::Vec3d& t_0to1, double max_relative_difference)
    : R_0to1_(R_0to1),
      R_1to0_(R_0to1.t()),
      t_0to1_(t_0to1),
      t_1to0_(-(R_0to1.t() * t_0to1)),
      max_relative_difference_(max_relative_difference) {
  for (const cv::Mat* d : {&depth0, &depth1}) {
    if (d->empty() || d->type() != CV_32F) {
      throw std::invalid_argument("DepthGeometry: depth maps must be non-empty CV_32F");
    }
  }
  view0_ = {std::move(depth0), K0, K0.inv()};
  view1_ = {std::move(depth1), K1, K1.inv()};
}

torch::Tensor DepthGeometry::Warp0To1(const torch::Tensor& points0) const {
  return Warp(view0_, view1_, R_0to1_, t_0to1_, points0);
}

torch::Tensor DepthGeometry::Warp1To0(const torch::Tensor& points1) const {
  return Warp(view1_, view0_, R_1to0_, t_1to0_, points1);
}

torch::Tensor DepthGeometry::Warp(const View& from, const View& to, const cv::Matx33d& R,
                                  const cv::Vec3d& t, const torch::Tensor& points) const {
  const torch::Tensor in = points.to(torch::kFloat64).contiguous();
  const int64_t n = in.size(0);
  torch::Tensor out = torch::empty({n, 2}, torch::kFloat64);
  const double* p = in.data_ptr<double>();
  double* q = out.data_ptr<double>();
  const cv::Matx33d M = to.K * R * from.K_inv;  // K_to (R z K_from^-1 p + t) = z M p + m
  const cv::Vec3d m = to.K * t;
  for (int64_t i = 0; i < n; ++i) {
    const double x = p[2 * i], y = p[2 * i + 1];
    q[2 * i] = q[2 * i + 1] = kNaN;
    const double z = std::isfinite(x) && std::isfinite(y) ? SampleDepth(from.depth, x, y) : 0.0;
    if (!(z > 0)) continue;
    const cv::Vec3d h = z * (M * cv::Vec3d(x, y, 1)) + m;  // h[2] is the depth in `to`
    if (!(h[2] > 1e-9)) continue;
    const double u = h[0] / h[2], v = h[1] / h[2];
    if (!Inside(to.depth, u, v)) continue;
    const int ui = std::clamp(static_cast<int>(std::lround(u)), 0, to.depth.cols - 1);
    const int vi = std::clamp(static_cast<int>(std::lround(v)), 0, to.depth.rows - 1);
    const double seen = to.depth.at<float>(vi, ui);
    if (!(seen > 0) || std::abs(seen - h[2]) / seen >= max_relative_difference_) continue;
    q[2 * i] = u;
    q[2 * i + 1] = v;
  }
  return out;
}

}  // namespace loflat
