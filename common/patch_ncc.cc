#include "common/patch_ncc.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>

namespace loflat {
namespace {

// Cubic convolution weights of the four taps around fraction t in [0, 1).
inline void CubicWeights(float t, float w[4]) {
  const float t2 = t * t, t3 = t2 * t;
  w[0] = -0.5f * t3 + t2 - 0.5f * t;
  w[1] = 1.5f * t3 - 2.5f * t2 + 1.0f;
  w[2] = -1.5f * t3 + 2.0f * t2 + 0.5f * t;
  w[3] = 0.5f * t3 - 0.5f * t2;
}

template <typename Pixel>
float Convolve(const cv::Mat& image, int x0, int y0, const float wx[4], const float wy[4]) {
  float sum = 0.0f;
  for (int j = 0; j < 4; ++j) {
    const Pixel* row = image.ptr<Pixel>(y0 - 1 + j) + (x0 - 1);
    sum += wy[j] * (wx[0] * static_cast<float>(row[0]) + wx[1] * static_cast<float>(row[1]) +
                    wx[2] * static_cast<float>(row[2]) + wx[3] * static_cast<float>(row[3]));
  }
  return sum;
}

// NCC of `values` (whose sum is `sum`) against a NormalizeReference'd reference.
double NccAgainst(const std::vector<float>& values, double sum,
                  const std::vector<float>& reference) {
  const double mean = sum / static_cast<double>(values.size());
  double dot = 0.0, norm2 = 0.0;
  for (size_t i = 0; i < values.size(); ++i) {
    const double b = values[i] - mean;
    dot += reference[i] * b;
    norm2 += b * b;
  }
  return norm2 > 1e-9 ? dot / std::sqrt(norm2) : 0.0;
}

// The NCC of the template at every integer offset in [-R, R]^2 from `start`, row-major. The
// fractional part of a sample's position is the same at every integer offset, so its cubic
// weights are computed once, not (2R + 1)^2 times. False if a sample leaves the image at some
// offset (as PatchNcc would there).
template <typename Pixel>
bool IntegerNccGrid(const cv::Mat& image, const NccTemplate& tpl, const Eigen::Vector2d& start,
                    int R, std::vector<double>& scores) {
  const size_t n = tpl.offsets.size();
  std::vector<int> x0(n), y0(n);
  std::vector<float> wx(4 * n), wy(4 * n);
  for (size_t i = 0; i < n; ++i) {
    const double x = start.x() + tpl.offsets[i].x(), y = start.y() + tpl.offsets[i].y();
    const double fx0 = std::floor(x), fy0 = std::floor(y);
    if (!(fx0 - R >= 1.0 && fy0 - R >= 1.0 && fx0 + R + 2.0 < image.cols &&
          fy0 + R + 2.0 < image.rows)) {
      return false;
    }
    x0[i] = static_cast<int>(fx0), y0[i] = static_cast<int>(fy0);
    CubicWeights(static_cast<float>(x - fx0), &wx[4 * i]);
    CubicWeights(static_cast<float>(y - fy0), &wy[4 * i]);
  }
  const int side = 2 * R + 1;
  scores.assign(static_cast<size_t>(side * side), 0.0);
  std::vector<float> values(n);
  for (int dy = -R; dy <= R; ++dy) {
    for (int dx = -R; dx <= R; ++dx) {
      double sum = 0.0;
      for (size_t i = 0; i < n; ++i) {
        values[i] = Convolve<Pixel>(image, x0[i] + dx, y0[i] + dy, &wx[4 * i], &wy[4 * i]);
        sum += values[i];
      }
      scores[(dy + R) * side + (dx + R)] = NccAgainst(values, sum, *tpl.reference);
    }
  }
  return true;
}

}  // namespace

bool SampleCubic(const cv::Mat& image, double x, double y, float* value) {
  const double fx0 = std::floor(x), fy0 = std::floor(y);
  if (!(fx0 >= 1.0 && fy0 >= 1.0 && fx0 + 2.0 < image.cols && fy0 + 2.0 < image.rows)) {
    return false;  // also rejects NaN
  }
  const int x0 = static_cast<int>(fx0), y0 = static_cast<int>(fy0);
  float wx[4], wy[4];
  CubicWeights(static_cast<float>(x - fx0), wx);
  CubicWeights(static_cast<float>(y - fy0), wy);
  switch (image.type()) {
    case CV_8UC1:
      *value = Convolve<uint8_t>(image, x0, y0, wx, wy);
      return true;
    case CV_32FC1:
      *value = Convolve<float>(image, x0, y0, wx, wy);
      return true;
    default:
      throw std::invalid_argument("SampleCubic: the image must be CV_8UC1 or CV_32FC1");
  }
}

bool NormalizeReference(std::vector<float>& samples, double min_std) {
  if (samples.empty()) return false;
  const auto n = static_cast<double>(samples.size());
  double mean = 0.0;
  for (const float v : samples) mean += v;
  mean /= n;
  double norm2 = 0.0;
  for (float& v : samples) {
    v = static_cast<float>(v - mean);
    norm2 += static_cast<double>(v) * v;
  }
  if (!(std::sqrt(norm2 / n) >= std::max(min_std, 1e-6))) return false;
  const auto scale = static_cast<float>(1.0 / std::sqrt(norm2));
  for (float& v : samples) v *= scale;
  return true;
}

bool PatchNcc(const cv::Mat& image, const NccTemplate& tpl, const Eigen::Vector2d& centre,
              std::vector<float>& scratch, double* ncc) {
  const size_t n = tpl.offsets.size();
  scratch.resize(n);
  double sum = 0.0;
  for (size_t i = 0; i < n; ++i) {
    if (!SampleCubic(image, centre.x() + tpl.offsets[i].x(), centre.y() + tpl.offsets[i].y(),
                     &scratch[i])) {
      return false;
    }
    sum += scratch[i];
  }
  *ncc = NccAgainst(scratch, sum, *tpl.reference);
  return true;
}

bool QuadraticPeak(const double f[3][3], Eigen::Vector2d* peak) {
  double gx = 0, gy = 0, hxx = 0, hyy = 0;
  for (int k = 0; k < 3; ++k) {
    gx += f[k][2] - f[k][0];
    gy += f[2][k] - f[0][k];
    hxx += f[k][2] + f[k][0] - 2.0 * f[k][1];
    hyy += f[2][k] + f[0][k] - 2.0 * f[1][k];
  }
  gx /= 6.0, gy /= 6.0, hxx /= 3.0, hyy /= 3.0;
  const double hxy = (f[2][2] - f[0][2] - f[2][0] + f[0][0]) / 4.0;
  const double det = hxx * hyy - hxy * hxy;
  if (!(hxx < 0.0 && det > 0.0)) return false;
  *peak = Eigen::Vector2d(-(hyy * gx - hxy * gy) / det, -(hxx * gy - hxy * gx) / det);
  return peak->allFinite() && peak->cwiseAbs().maxCoeff() <= 1.0;
}

NccSearchResult SearchNccPeak(const cv::Mat& image, const NccTemplate& tpl,
                              const Eigen::Vector2d& start, const NccSearchOptions& options,
                              std::vector<float>& scratch) {
  NccSearchResult out;
  const int R = options.search_radius;
  const int side = 2 * R + 1;
  std::vector<double> scores;
  const bool inside =
      image.type() == CV_8UC1 ? IntegerNccGrid<uint8_t>(image, tpl, start, R, scores)
      : image.type() == CV_32FC1
          ? IntegerNccGrid<float>(image, tpl, start, R, scores)
          : throw std::invalid_argument("SearchNccPeak: the image must be CV_8UC1 or CV_32FC1");
  if (!inside) {
    out.status = NccSearchStatus::kOutside;
    return out;
  }
  const int best =
      static_cast<int>(std::max_element(scores.begin(), scores.end()) - scores.begin());
  const int bx = best % side - R, by = best / side - R;
  if (std::abs(bx) == R || std::abs(by) == R) {
    out.status = NccSearchStatus::kSearchEdge;
    return out;
  }
  double f[3][3];
  for (int j = -1; j <= 1; ++j) {
    for (int i = -1; i <= 1; ++i) f[j + 1][i + 1] = scores[(by + j + R) * side + (bx + i + R)];
  }
  Eigen::Vector2d delta;
  if (!QuadraticPeak(f, &delta)) {
    out.status = NccSearchStatus::kNoPeak;
    return out;
  }
  Eigen::Vector2d position = start + Eigen::Vector2d(bx, by) + delta;
  double step = 1.0;
  for (int iteration = 0; iteration < options.subpixel_iterations; ++iteration) {
    step *= 0.5;
    bool inside = true;
    for (int j = -1; j <= 1 && inside; ++j) {
      for (int i = -1; i <= 1 && inside; ++i) {
        inside = PatchNcc(image, tpl, position + step * Eigen::Vector2d(i, j), scratch,
                          &f[j + 1][i + 1]);
      }
    }
    if (!inside || !QuadraticPeak(f, &delta)) break;
    position += step * delta;
  }
  if (!PatchNcc(image, tpl, position, scratch, &out.ncc)) {
    out.status = NccSearchStatus::kOutside;
    return out;
  }
  out.position = position;
  out.status = (position - start).cwiseAbs().maxCoeff() >= R ? NccSearchStatus::kSearchEdge
                                                             : NccSearchStatus::kFound;
  return out;
}

}  // namespace loflat
