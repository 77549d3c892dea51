#include "synthetic/homography_pair.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "synthetic/portable_random.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kMaxAttempts = 1000;
// Lowest homographic denominator allowed at an image-0 corner; keeps the horizon well away
// from image0, so local scale varies by at most 1 / 0.25 across it.
constexpr double kMinDenominator = 0.25;
// Overlap and coverage are estimated on a kGrid x kGrid lattice of cell centres.
constexpr int kGrid = 32;

std::string SizeString(cv::Size size) {
  return std::to_string(size.width) + "x" + std::to_string(size.height);
}

// Throws std::invalid_argument("<where>.<field> must be <rule>, got <value>") unless `ok`.
void Require(bool ok, const char* where, const char* field, const char* rule, double value) {
  if (ok) return;
  std::ostringstream message;
  message << where << "." << field << " must be " << rule << ", got " << value;
  throw std::invalid_argument(message.str());
}

void Validate(const HomographySampling& s) {
  constexpr const char* kWhere = "HomographySampling";
  // Written as !(bad) comparisons so NaN fails too.
  Require(s.min_scale > 0.0 && std::isfinite(s.min_scale), kWhere, "min_scale", "> 0", s.min_scale);
  Require(s.max_scale >= s.min_scale && std::isfinite(s.max_scale), kWhere, "max_scale",
          ">= min_scale", s.max_scale);
  Require(s.max_rotation_deg >= 0.0 && s.max_rotation_deg <= 180.0, kWhere, "max_rotation_deg",
          "in [0, 180]", s.max_rotation_deg);
  Require(s.max_tilt >= 0.0 && s.max_tilt < 1.0, kWhere, "max_tilt", "in [0, 1)", s.max_tilt);
  Require(s.max_translation >= 0.0 && std::isfinite(s.max_translation), kWhere, "max_translation",
          ">= 0", s.max_translation);
  Require(s.min_overlap >= 0.0 && s.min_overlap <= 1.0, kWhere, "min_overlap", "in [0, 1]",
          s.min_overlap);
  Require(s.min_valid_fraction >= 0.0 && s.min_valid_fraction <= 1.0, kWhere, "min_valid_fraction",
          "in [0, 1]", s.min_valid_fraction);
  Require(s.large_rotation_probability >= 0.0 && s.large_rotation_probability <= 1.0, kWhere,
          "large_rotation_probability", "in [0, 1]", s.large_rotation_probability);
}

void Validate(const PhotometricAugmentation& a) {
  constexpr const char* kWhere = "PhotometricAugmentation";
  Require(a.gamma_min > 0.0 && std::isfinite(a.gamma_min), kWhere, "gamma_min", "> 0", a.gamma_min);
  Require(a.gamma_max >= a.gamma_min && std::isfinite(a.gamma_max), kWhere, "gamma_max",
          ">= gamma_min", a.gamma_max);
  Require(a.contrast_min >= 0.0 && std::isfinite(a.contrast_min), kWhere, "contrast_min", ">= 0",
          a.contrast_min);
  Require(a.contrast_max >= a.contrast_min && std::isfinite(a.contrast_max), kWhere, "contrast_max",
          ">= contrast_min", a.contrast_max);
  Require(a.brightness_max >= 0.0 && std::isfinite(a.brightness_max), kWhere, "brightness_max",
          ">= 0", a.brightness_max);
  Require(a.exposure_min > 0.0 && std::isfinite(a.exposure_min), kWhere, "exposure_min", "> 0",
          a.exposure_min);
  Require(a.exposure_max >= a.exposure_min && std::isfinite(a.exposure_max), kWhere, "exposure_max",
          ">= exposure_min", a.exposure_max);
  Require(a.vignette_max >= 0.0 && a.vignette_max <= 1.0, kWhere, "vignette_max", "in [0, 1]",
          a.vignette_max);
  Require(a.blur_sigma_max >= 0.0 && std::isfinite(a.blur_sigma_max), kWhere, "blur_sigma_max",
          ">= 0", a.blur_sigma_max);
  Require(a.noise_sigma_max >= 0.0 && std::isfinite(a.noise_sigma_max), kWhere, "noise_sigma_max",
          ">= 0", a.noise_sigma_max);
  Require(a.jpeg_quality_min >= 1 && a.jpeg_quality_min <= 100, kWhere, "jpeg_quality_min",
          "in [1, 100]", a.jpeg_quality_min);
  Require(a.jpeg_quality_max >= a.jpeg_quality_min && a.jpeg_quality_max <= 100, kWhere,
          "jpeg_quality_max", "in [jpeg_quality_min, 100]", a.jpeg_quality_max);
  const std::pair<const char*, double> probabilities[] = {
      {"gamma_probability", a.gamma_probability},
      {"contrast_probability", a.contrast_probability},
      {"brightness_probability", a.brightness_probability},
      {"exposure_probability", a.exposure_probability},
      {"vignette_probability", a.vignette_probability},
      {"blur_probability", a.blur_probability},
      {"noise_probability", a.noise_probability},
      {"jpeg_probability", a.jpeg_probability}};
  for (const auto& [field, p] : probabilities) {
    Require(p >= 0.0 && p <= 1.0, kWhere, field, "in [0, 1]", p);
  }
}

void RequirePositive(cv::Size size, const char* where, const char* what) {
  if (size.width <= 0 || size.height <= 0) {
    throw std::invalid_argument(std::string(where) + ": " + what + " must be positive, got " +
                                SizeString(size));
  }
}

// image0 is the centred crop; this is its top-left corner in source pixels.
cv::Point CropOffset(cv::Size source_size, cv::Size out_size) {
  return cv::Point((source_size.width - out_size.width) / 2,
                   (source_size.height - out_size.height) / 2);
}

cv::Matx33d Translation(double tx, double ty) {
  return {1, 0, tx, 0, 1, ty, 0, 0, 1};
}

// Pixel-area rectangle of an image: pixel centres are integers, so edges lie at -0.5.
bool InsideImage(cv::Point2d p, cv::Size size) {
  return p.x >= -0.5 && p.x <= size.width - 0.5 && p.y >= -0.5 && p.y <= size.height - 0.5;
}

// Fraction of a kGrid x kGrid lattice over an image of `size` for which `inside` holds.
template <typename Predicate>
double LatticeFraction(cv::Size size, const Predicate& inside) {
  int count = 0;
  for (int j = 0; j < kGrid; ++j) {
    for (int i = 0; i < kGrid; ++i) {
      const cv::Point2d p((i + 0.5) * size.width / kGrid - 0.5,
                          (j + 0.5) * size.height / kGrid - 0.5);
      if (inside(p)) ++count;
    }
  }
  return static_cast<double>(count) / (kGrid * kGrid);
}

// Maps p by the inverse homography `H_inv` (exact inverse of an H whose denominator is
// positive over the region of interest). A non-positive denominator here means the preimage
// lies beyond H's horizon, which no point of image0 does; returns false for those.
bool MapInverse(const cv::Matx33d& H_inv, cv::Point2d p, cv::Point2d* out) {
  const cv::Vec3d q = H_inv * cv::Vec3d(p.x, p.y, 1.0);
  if (!(q[2] > 1e-12)) return false;
  *out = cv::Point2d(q[0] / q[2], q[1] / q[2]);
  return true;
}

double Denominator(const cv::Matx33d& H, cv::Point2d p) {
  return H(2, 0) * p.x + H(2, 1) * p.y + H(2, 2);
}

cv::Matx33d DrawCandidate(cv::Size out_size, const HomographySampling& s, std::mt19937& rng) {
  const double w = out_size.width, h = out_size.height;
  const double scale = std::exp(Uniform(rng, std::log(s.min_scale), std::log(s.max_scale)));
  const bool large_rotation =
      s.large_rotation_probability > 0 && Bernoulli(rng, s.large_rotation_probability);
  const double max_rotation_deg = large_rotation ? 180.0 : s.max_rotation_deg;
  const double theta = Uniform(rng, -max_rotation_deg, max_rotation_deg) * kPi / 180.0;
  const double tilt = Uniform(rng, 0.0, s.max_tilt);
  const double tilt_direction = Uniform(rng, 0.0, 2.0 * kPi);
  const double tx = Uniform(rng, -s.max_translation, s.max_translation) * w;
  const double ty = Uniform(rng, -s.max_translation, s.max_translation) * h;

  const double cx = (w - 1.0) / 2.0, cy = (h - 1.0) / 2.0;
  // Perspective row in centred pixel units: p.n with n = (x - c) / (w / 2, h / 2).
  const double px = tilt * std::cos(tilt_direction) * 2.0 / w;
  const double py = tilt * std::sin(tilt_direction) * 2.0 / h;
  const cv::Matx33d perspective(1, 0, 0, 0, 1, 0, px, py, 1);
  const double c = std::cos(theta), sn = std::sin(theta);
  const cv::Matx33d rotate_scale(scale * c, -scale * sn, 0, scale * sn, scale * c, 0, 0, 0, 1);
  return Translation(cx + tx, cy + ty) * rotate_scale * perspective * Translation(-cx, -cy);
}

// The failed constraint of a candidate, or nullptr if it is acceptable.
const char* Reject(const cv::Matx33d& H, cv::Size source_size, cv::Size out_size,
                   const HomographySampling& s) {
  const double w = out_size.width, h = out_size.height;
  const cv::Point2d corners[] = {
      {-0.5, -0.5}, {w - 0.5, -0.5}, {-0.5, h - 0.5}, {w - 0.5, h - 0.5}};
  for (const cv::Point2d& corner : corners) {
    if (!(Denominator(H, corner) >= kMinDenominator)) return "degenerate";
  }
  const cv::Matx33d H_inv = H.inv();
  const double image0_in_image1 = LatticeFraction(
      out_size, [&](cv::Point2d x0) { return InsideImage(ApplyHomography(H, x0), out_size); });
  const double image1_from_image0 = LatticeFraction(out_size, [&](cv::Point2d x1) {
    cv::Point2d x0;
    return MapInverse(H_inv, x1, &x0) && InsideImage(x0, out_size);
  });
  if (std::max(image0_in_image1, image1_from_image0) < s.min_overlap) return "min_overlap";
  const cv::Point offset = CropOffset(source_size, out_size);
  const double valid = LatticeFraction(out_size, [&](cv::Point2d x1) {
    cv::Point2d x0;
    return MapInverse(H_inv, x1, &x0) &&
           InsideImage(x0 + cv::Point2d(offset.x, offset.y), source_size);
  });
  if (valid < s.min_valid_fraction) return "min_valid_fraction";
  return nullptr;
}

cv::Mat ToGrey8(const cv::Mat& source) {
  if (source.empty()) throw std::invalid_argument("MakeHomographyPair: source image is empty");
  if (source.depth() != CV_8U) {
    throw std::invalid_argument("MakeHomographyPair: source must be 8-bit, got depth " +
                                std::to_string(source.depth()));
  }
  cv::Mat grey;
  switch (source.channels()) {
    case 1:
      return source;
    case 3:
      cv::cvtColor(source, grey, cv::COLOR_BGR2GRAY);
      return grey;
    case 4:
      cv::cvtColor(source, grey, cv::COLOR_BGRA2GRAY);
      return grey;
    default:
      throw std::invalid_argument("MakeHomographyPair: source must have 1, 3 or 4 channels, got " +
                                  std::to_string(source.channels()));
  }
}

// Enlarges (aspect kept) a source that does not cover `out_size`, so a full crop exists.
cv::Mat CoverOutput(const cv::Mat& grey, cv::Size out_size) {
  if (grey.cols >= out_size.width && grey.rows >= out_size.height) return grey;
  const double f = std::max(static_cast<double>(out_size.width) / grey.cols,
                            static_cast<double>(out_size.height) / grey.rows);
  const cv::Size size(std::max(out_size.width, static_cast<int>(std::ceil(grey.cols * f))),
                      std::max(out_size.height, static_cast<int>(std::ceil(grey.rows * f))));
  cv::Mat enlarged;
  cv::resize(grey, enlarged, size, 0, 0, cv::INTER_LINEAR);
  return enlarged;
}

}  // namespace

cv::Point2d ApplyHomography(const cv::Matx33d& H, cv::Point2d p) {
  const double d = Denominator(H, p);
  if (d == 0.0) {
    std::ostringstream message;
    message << "ApplyHomography: point (" << p.x << ", " << p.y << ") lies on the horizon";
    throw std::invalid_argument(message.str());
  }
  return cv::Point2d((H(0, 0) * p.x + H(0, 1) * p.y + H(0, 2)) / d,
                     (H(1, 0) * p.x + H(1, 1) * p.y + H(1, 2)) / d);
}

cv::Matx33d SampleHomography(cv::Size source_size, cv::Size out_size,
                             const HomographySampling& sampling, std::mt19937& rng) {
  RequirePositive(out_size, "SampleHomography", "out_size");
  if (source_size.width < out_size.width || source_size.height < out_size.height) {
    throw std::invalid_argument("SampleHomography: source_size " + SizeString(source_size) +
                                " is smaller than out_size " + SizeString(out_size));
  }
  Validate(sampling);
  const char* last_failure = "";
  for (int attempt = 0; attempt < kMaxAttempts; ++attempt) {
    const cv::Matx33d H = DrawCandidate(out_size, sampling, rng);
    last_failure = Reject(H, source_size, out_size, sampling);
    if (last_failure == nullptr) return H;
  }
  throw std::runtime_error(std::string("SampleHomography: no acceptable homography in ") +
                           std::to_string(kMaxAttempts) + " attempts (last rejected by " +
                           last_failure + "); loosen HomographySampling");
}

HomographyPair MakeHomographyPair(const cv::Mat& source, cv::Size out_size,
                                  const HomographySampling& sampling, std::mt19937& rng) {
  RequirePositive(out_size, "MakeHomographyPair", "out_size");
  const cv::Mat grey = CoverOutput(ToGrey8(source), out_size);
  const cv::Matx33d H = SampleHomography(grey.size(), out_size, sampling, rng);
  const cv::Point offset = CropOffset(grey.size(), out_size);

  HomographyPair pair;
  pair.H_0to1 = H;
  pair.image0 = grey(cv::Rect(offset, out_size)).clone();
  // image1 -> source: undo H, then step from crop to source coordinates.
  const cv::Matx33d H_inv = H.inv();
  const cv::Matx33d image1_to_source = Translation(offset.x, offset.y) * H_inv;
  cv::warpPerspective(grey, pair.image1, cv::Mat(image1_to_source), out_size,
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, cv::Scalar(0));
  // Beyond the horizon warpPerspective would show a mirrored copy of the source; black it out.
  // The translation leaves the third row alone, so H_inv's denominator decides.
  for (int y = 0; y < out_size.height; ++y) {
    auto* row = pair.image1.ptr<uint8_t>(y);
    for (int x = 0; x < out_size.width; ++x) {
      if (!(Denominator(H_inv, cv::Point2d(x, y)) > 0.0)) row[x] = 0;
    }
  }
  return pair;
}

cv::Mat ApplyPhotometric(const cv::Mat& grey, const PhotometricAugmentation& augmentation,
                         std::mt19937& rng) {
  if (grey.empty()) throw std::invalid_argument("ApplyPhotometric: image is empty");
  if (grey.type() != CV_8UC1) {
    throw std::invalid_argument("ApplyPhotometric: image must be CV_8UC1, got type " +
                                std::to_string(grey.type()));
  }
  Validate(augmentation);
  const PhotometricAugmentation& a = augmentation;

  cv::Mat work;
  grey.convertTo(work, CV_32F);
  if (Bernoulli(rng, a.gamma_probability)) {
    const double gamma = std::exp(Uniform(rng, std::log(a.gamma_min), std::log(a.gamma_max)));
    work *= 1.0 / 255.0;
    cv::pow(work, gamma, work);
    work *= 255.0;
  }
  if (Bernoulli(rng, a.contrast_probability)) {
    // About the mean, so a dark or bright image is not pushed into saturation.
    const double gain = Uniform(rng, a.contrast_min, a.contrast_max);
    const double mean = cv::mean(work)[0];
    work = (work - mean) * gain + mean;
  }
  if (Bernoulli(rng, a.brightness_probability)) {
    work += Uniform(rng, -a.brightness_max, a.brightness_max);
  }
  if (a.exposure_probability > 0 && Bernoulli(rng, a.exposure_probability)) {
    work *= LogUniform(rng, a.exposure_min, a.exposure_max);
  }
  if (a.vignette_probability > 0 && Bernoulli(rng, a.vignette_probability)) {
    // Gain 1 - strength r^2, r the distance from the centre over the half diagonal.
    const double strength = Uniform(rng, 0.0, a.vignette_max);
    const double cx = (work.cols - 1) / 2.0, cy = (work.rows - 1) / 2.0;
    const double inv_r2 = 1.0 / (cx * cx + cy * cy + 1e-12);
    for (int y = 0; y < work.rows; ++y) {
      float* row = work.ptr<float>(y);
      for (int x = 0; x < work.cols; ++x) {
        const double r2 = ((x - cx) * (x - cx) + (y - cy) * (y - cy)) * inv_r2;
        row[x] *= static_cast<float>(1.0 - strength * r2);
      }
    }
  }
  if (Bernoulli(rng, a.blur_probability)) {
    // Below ~0.5 a 3-tap Gaussian barely differs from the identity.
    const double sigma = Uniform(rng, std::min(0.5, a.blur_sigma_max), a.blur_sigma_max);
    if (sigma > 0.0) cv::GaussianBlur(work, work, cv::Size(0, 0), sigma);
  }
  if (Bernoulli(rng, a.noise_probability)) {
    const double sigma = Uniform(rng, 0.0, a.noise_sigma_max);
    // A local cv::RNG seeded from `rng`, not cv::theRNG(), keeps the result reproducible.
    const uint64_t seed_hi = rng();  // separate statements: operand order is unspecified
    const uint64_t seed_lo = rng();
    cv::RNG noise_rng((seed_hi << 32) | seed_lo);
    cv::Mat noise(work.size(), CV_32F);
    noise_rng.fill(noise, cv::RNG::NORMAL, 0.0, sigma);
    work += noise;
  }
  cv::Mat out;
  work.convertTo(out, CV_8U);  // rounds and saturates
  if (Bernoulli(rng, a.jpeg_probability)) {
    const int quality = UniformInt(rng, a.jpeg_quality_min, a.jpeg_quality_max);
    std::vector<uint8_t> buffer;
    if (!cv::imencode(".jpg", out, buffer, {cv::IMWRITE_JPEG_QUALITY, quality})) {
      throw std::runtime_error("ApplyPhotometric: JPEG encoding failed");
    }
    out = cv::imdecode(buffer, cv::IMREAD_GRAYSCALE);
    if (out.empty()) throw std::runtime_error("ApplyPhotometric: JPEG decoding failed");
  }
  return out;
}

}  // namespace loflat
