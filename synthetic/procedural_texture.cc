#include "synthetic/procedural_texture.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Sum of octaves of bicubically upsampled random grids, cell sizes from `max_cell` down to
// `min_cell` halving each time; amplitude grows with cell size (roughly 1/f) so every octave
// contributes visible structure. Returned with zero mean and unit standard deviation.
cv::Mat ValueNoise(cv::Size size, double max_cell, double min_cell, cv::RNG& rng) {
  cv::Mat acc = cv::Mat::zeros(size, CV_32F);
  for (double cell = max_cell; cell >= min_cell; cell /= 2.0) {
    // Three spare cells: one so the crop can start a random fraction of a cell in, two to keep
    // the crop away from the replicated border of the cubic interpolation.
    const int grid_w = static_cast<int>(std::ceil(size.width / cell)) + 3;
    const int grid_h = static_cast<int>(std::ceil(size.height / cell)) + 3;
    cv::Mat grid(grid_h, grid_w, CV_32F);
    rng.fill(grid, cv::RNG::UNIFORM, -1.0, 1.0);
    cv::Mat up;
    cv::resize(grid, up, cv::Size(cvRound(grid_w * cell), cvRound(grid_h * cell)), 0, 0,
               cv::INTER_CUBIC);
    const int ox = cvRound(cell) + rng.uniform(0, std::max(1, cvRound(cell)));
    const int oy = cvRound(cell) + rng.uniform(0, std::max(1, cvRound(cell)));
    const double amplitude = std::pow(cell, 0.6) * rng.uniform(0.5, 1.5);
    acc += amplitude * up(cv::Rect(cv::Point(ox, oy), size));
  }
  cv::Scalar mean, stddev;
  cv::meanStdDev(acc, mean, stddev);
  acc -= mean[0];
  acc /= std::max(stddev[0], 1e-6);
  return acc;
}

// An intensity that stands out from `background` by 50..180 grey levels, so every shape makes
// an edge worth matching instead of vanishing into its surroundings.
cv::Scalar ContrastingIntensity(int background, cv::RNG& rng) {
  const int delta = rng.uniform(50, 181);
  int value = rng.uniform(0, 2) ? background + delta : background - delta;
  if (value > 255 || value < 0) value = value > 255 ? background - delta : background + delta;
  return cv::Scalar(std::clamp(value, 0, 255));
}

std::vector<cv::Point> RandomPolygon(cv::Point2d centre, double radius, cv::RNG& rng) {
  const int n = rng.uniform(3, 9);
  std::vector<double> angles(n);
  for (double& a : angles) a = rng.uniform(0.0, 2.0 * kPi);
  std::sort(angles.begin(), angles.end());  // sorted angles keep the outline simple
  std::vector<cv::Point> points;
  // Drawing with 4 fractional bits gives sub-pixel vertex positions.
  constexpr double kFrac = 16.0;
  for (const double a : angles) {
    const double r = radius * rng.uniform(0.4, 1.0);
    points.emplace_back(cvRound((centre.x + r * std::cos(a)) * kFrac),
                        cvRound((centre.y + r * std::sin(a)) * kFrac));
  }
  return points;
}

// Ellipse semi-axes in 1/16 pixel units (drawing shift 4).
cv::Size RandomAxes(double radius, cv::RNG& rng) {
  const double a = radius * rng.uniform(0.3, 1.0);
  const double b = radius * rng.uniform(0.3, 1.0);
  return cv::Size(cvRound(a * 16.0), cvRound(b * 16.0));
}

void DrawRandomShape(cv::Mat& canvas, double radius, cv::RNG& rng) {
  constexpr int kShift = 4;
  constexpr double kFrac = 16.0;
  // Every draw is a separate statement: the evaluation order of function arguments is
  // unspecified, and the sequence must not depend on the compiler.
  const double cx = rng.uniform(-radius, canvas.cols + radius);
  const double cy = rng.uniform(-radius, canvas.rows + radius);
  const cv::Point2d centre(cx, cy);
  const cv::Point pixel(std::clamp(cvRound(centre.x), 0, canvas.cols - 1),
                        std::clamp(cvRound(centre.y), 0, canvas.rows - 1));
  const cv::Scalar colour = ContrastingIntensity(canvas.at<uint8_t>(pixel), rng);
  const int thickness = std::max(1, cvRound(radius * rng.uniform(0.05, 0.25)));
  const cv::Point fixed_centre(cvRound(centre.x * kFrac), cvRound(centre.y * kFrac));
  switch (rng.uniform(0, 6)) {
    case 0: {
      const std::vector<std::vector<cv::Point>> polys = {RandomPolygon(centre, radius, rng)};
      cv::fillPoly(canvas, polys, colour, cv::LINE_AA, kShift);
      break;
    }
    case 1: {
      const std::vector<std::vector<cv::Point>> polys = {RandomPolygon(centre, radius, rng)};
      cv::polylines(canvas, polys, true, colour, thickness, cv::LINE_AA, kShift);
      break;
    }
    case 2: {
      const cv::Size axes = RandomAxes(radius, rng);
      const double tilt = rng.uniform(0.0, 180.0);
      cv::ellipse(canvas, fixed_centre, axes, tilt, 0, 360, colour, cv::FILLED, cv::LINE_AA,
                  kShift);
      break;
    }
    case 3: {
      // Outlined ellipse or open arc: arcs give corners and line ends.
      const cv::Size axes = RandomAxes(radius, rng);
      const double tilt = rng.uniform(0.0, 180.0);
      const double start = rng.uniform(0.0, 360.0);
      const double extent = rng.uniform(0, 2) ? 360.0 : rng.uniform(90.0, 300.0);
      cv::ellipse(canvas, fixed_centre, axes, tilt, start, start + extent, colour, thickness,
                  cv::LINE_AA, kShift);
      break;
    }
    case 4: {
      const double a = rng.uniform(0.0, kPi);
      const cv::Point2d d(radius * std::cos(a), radius * std::sin(a));
      cv::line(canvas,
               cv::Point(cvRound((centre.x - d.x) * kFrac), cvRound((centre.y - d.y) * kFrac)),
               cv::Point(cvRound((centre.x + d.x) * kFrac), cvRound((centre.y + d.y) * kFrac)),
               colour, thickness, cv::LINE_AA, kShift);
      break;
    }
    default: {
      const double w = radius * rng.uniform(0.5, 2.0);
      const double h = radius * rng.uniform(0.5, 2.0);
      const double tilt = rng.uniform(0.0, 180.0);
      const cv::RotatedRect rect(centre, cv::Size2f(static_cast<float>(w), static_cast<float>(h)),
                                 static_cast<float>(tilt));
      cv::Point2f corners[4];
      rect.points(corners);
      std::vector<cv::Point> points;
      for (const cv::Point2f& c : corners) {
        points.emplace_back(cvRound(c.x * kFrac), cvRound(c.y * kFrac));
      }
      cv::fillConvexPoly(canvas, points, colour, cv::LINE_AA, kShift);
      break;
    }
  }
}

// A rotated rectangular patch of checkerboard or brick pattern. Rendered per pixel with 4x4
// supersampling so both the pattern and the patch outline are anti-aliased.
void DrawPatternPatch(cv::Mat& canvas, double max_side, cv::RNG& rng) {
  const double half_w = 0.5 * max_side * rng.uniform(0.06, 0.2);
  const double half_h = 0.5 * max_side * rng.uniform(0.06, 0.2);
  const double cell = rng.uniform(3.0, std::max(4.0, std::min(half_w, half_h) / 2.0));
  const bool brick = rng.uniform(0, 2) == 1;
  const double angle = rng.uniform(0.0, kPi);
  const double ca = std::cos(angle), sa = std::sin(angle);
  const double cx = rng.uniform(0.0, static_cast<double>(canvas.cols));
  const double cy = rng.uniform(0.0, static_cast<double>(canvas.rows));
  const cv::Point2d centre(cx, cy);
  const double light = rng.uniform(150.0, 255.0);
  const double dark = rng.uniform(0.0, 100.0);
  const double mortar = brick ? std::max(1.0, cell * 0.15) : 0.0;

  // Pattern value at patch coordinates (u, v), or a negative number outside the patch.
  const auto pattern = [&](double u, double v) -> double {
    if (std::abs(u) > half_w || std::abs(v) > half_h) return -1.0;
    if (!brick) {
      const long cu = static_cast<long>(std::floor(u / cell));
      const long cv_ = static_cast<long>(std::floor(v / cell));
      return ((cu + cv_) & 1) ? light : dark;
    }
    const double row = std::floor(v / cell);
    const double shifted = u + ((static_cast<long>(row) & 1) ? cell : 0.0);  // half-brick offset
    const double in_v = v - row * cell;
    const double in_u = shifted - std::floor(shifted / (2.0 * cell)) * 2.0 * cell;
    return (in_v < mortar || in_u < mortar) ? dark : light;
  };

  const double reach = std::hypot(half_w, half_h);
  const int x0 = std::max(0, static_cast<int>(std::floor(centre.x - reach)));
  const int x1 = std::min(canvas.cols - 1, static_cast<int>(std::ceil(centre.x + reach)));
  const int y0 = std::max(0, static_cast<int>(std::floor(centre.y - reach)));
  const int y1 = std::min(canvas.rows - 1, static_cast<int>(std::ceil(centre.y + reach)));
  constexpr int kSub = 4;
  for (int y = y0; y <= y1; ++y) {
    auto* row = canvas.ptr<uint8_t>(y);
    for (int x = x0; x <= x1; ++x) {
      double sum = 0.0;
      int inside = 0;
      for (int sy = 0; sy < kSub; ++sy) {
        for (int sx = 0; sx < kSub; ++sx) {
          const double dx = x + (sx + 0.5) / kSub - 0.5 - centre.x;
          const double dy = y + (sy + 0.5) / kSub - 0.5 - centre.y;
          const double value = pattern(ca * dx + sa * dy, -sa * dx + ca * dy);
          if (value >= 0.0) {
            sum += value;
            ++inside;
          }
        }
      }
      if (inside == 0) continue;
      const double coverage = static_cast<double>(inside) / (kSub * kSub);
      const double blended = coverage * (sum / inside) + (1.0 - coverage) * row[x];
      row[x] = cv::saturate_cast<uint8_t>(blended);
    }
  }
}

}  // namespace

cv::Mat ProceduralTexture(cv::Size size, uint32_t seed) {
  if (size.width <= 0 || size.height <= 0) {
    throw std::invalid_argument("ProceduralTexture: size must be positive, got " +
                                std::to_string(size.width) + "x" + std::to_string(size.height));
  }
  // cv::RNG maps state 0 to a fixed constant; XOR with an odd 64-bit constant keeps every
  // 32-bit seed distinct and non-zero.
  cv::RNG rng(0x9E3779B97F4A7C15ULL ^ static_cast<uint64_t>(seed));
  const double max_side = std::max(size.width, size.height);
  const double area = static_cast<double>(size.width) * size.height;

  // Smooth multi-octave background.
  const cv::Mat base_noise = ValueNoise(size, max_side / 2.0, 2.0, rng);
  cv::Mat canvas;
  base_noise.convertTo(canvas, CV_8U, 45.0, 128.0);

  // Shapes from coarse to fine ("dead leaves"), so large shapes survive partially under the
  // small ones and there are edges at every scale. The covered area fraction falls from ~0.2
  // at the coarsest scale to ~0.02 at the finest, else fine confetti hides everything else.
  const double max_radius = max_side / 5.0;
  constexpr double kMinRadius = 2.5;
  for (double radius = max_radius; radius >= kMinRadius; radius /= 1.6) {
    const double coarseness =
        max_radius > kMinRadius ? std::log(radius / kMinRadius) / std::log(max_radius / kMinRadius)
                                : 1.0;
    const double coverage = 0.02 + 0.18 * coarseness;
    const int count = std::max(1, cvRound(coverage * area / (radius * radius)));
    for (int i = 0; i < count; ++i) DrawRandomShape(canvas, radius * rng.uniform(0.7, 1.4), rng);
  }

  const int patches = 2 + cvRound(area / (400.0 * 400.0));
  for (int i = 0; i < patches; ++i) DrawPatternPatch(canvas, max_side, rng);

  // Faint fine grain so flat fills still carry some texture.
  const cv::Mat grain = ValueNoise(size, 8.0, 2.0, rng);
  cv::Mat textured;
  canvas.convertTo(textured, CV_32F);
  textured += 10.0 * grain;
  cv::Mat out;
  textured.convertTo(out, CV_8U);
  return out;
}

}  // namespace loflat
