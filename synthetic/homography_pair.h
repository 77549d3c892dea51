// Synthetic image pairs related by a known homography, with optional photometric augmentation,
// for training-free checks of the matcher (every match can be scored against H exactly).
//
// Pixel convention throughout: integer coordinates are pixel centres, as in cv::warpPerspective
// and cv::remap; image (x, y) is column x, row y.
#pragma once

#include <cstdint>
#include <random>

#include <opencv2/core.hpp>

namespace loflat {

// Distribution of the image-0 -> image-1 homography
//   H = T(c + t) * R(theta) * S(s) * P(p) * T(-c),
// with c the image centre ((w - 1) / 2, (h - 1) / 2). Reading right to left: centre, tilt in
// normalised coordinates, scale, rotate, translate. Draws use their own portable distributions,
// so one std::mt19937 seed gives the same homography with any standard library.
struct HomographySampling {
  // Isotropic scale s at the image-0 centre, drawn log-uniformly from [min_scale, max_scale].
  // s > 1 zooms in: image-0 content appears s times larger in image1.
  double min_scale = 0.5;
  double max_scale = 2.0;
  // In-plane rotation theta, uniform in [-max_rotation_deg, max_rotation_deg]. LoFTR-family
  // matchers are not rotation invariant; use ~30 or less for pairs they should solve.
  double max_rotation_deg = 180.0;
  // The chance that theta is instead uniform in [-180, 180] (views turned to portrait or
  // upside down); 0 draws nothing, so such samples stay those of earlier versions.
  double large_rotation_probability = 0.0;
  // Perspective strength. In normalised image-0 coordinates n (centre 0, edges at +-1 on each
  // axis) P maps n to n / (1 + p.n), with a random direction for p and |p| uniform in
  // [0, max_tilt]. A tilt t along x makes the denominator run from 1 - t at one side edge to
  // 1 + t at the other, so local scale changes by about (1 + t) / (1 - t) across the image
  // (0.4 -> 2.3x, 0.2 -> 1.5x). Must be in [0, 1).
  double max_tilt = 0.4;
  // Translation t of the centre, each axis uniform in [-max_translation, max_translation] times
  // the output width / height.
  double max_translation = 0.25;
  // Minimum co-visible fraction: the larger of (share of image0 whose points land inside image1)
  // and (share of image1 whose points come from inside image0). Taking the larger keeps strong
  // zooms valid: a 2x zoom-in shows only a quarter of image0, but fills all of image1.
  double min_overlap = 0.35;
  // Minimum share of image1 that shows source content rather than the black border, assuming
  // image0 is the centred crop of the source (as MakeHomographyPair does). With a source no
  // larger than the output, this rejects zoom-outs below about sqrt(min_valid_fraction).
  double min_valid_fraction = 0.4;
};

// Samples H_0to1 (x1 ~ H x0) for image0 = the centred `out_size` crop of a source of
// `source_size`, image1 = the source warped to `out_size`. Candidates are redrawn when the
// homographic denominator falls below 0.25 at an image-0 corner (near-degenerate, horizon
// close to the image), when the co-visible fraction is below `min_overlap`, or when image1
// would show less than `min_valid_fraction` source content. H is scaled so that its
// denominator (third row times (x, y, 1)) is positive over image0.
// Throws std::invalid_argument for a non-positive `out_size`, a `source_size` smaller than
// `out_size`, or inconsistent sampling parameters; std::runtime_error when 1000 candidates
// all fail.
cv::Matx33d SampleHomography(cv::Size source_size, cv::Size out_size,
                             const HomographySampling& sampling, std::mt19937& rng);

struct HomographyPair {
  cv::Mat image0;      // CV_8UC1, out_size: centred crop of the (grey, possibly enlarged) source
  cv::Mat image1;      // CV_8UC1, out_size: the source warped by H; 0 where no source content
  cv::Matx33d H_0to1;  // x1 ~ H_0to1 * x0, pixel-centre coordinates
};

// Builds a pair from `source` (CV_8U with 1, 3 (BGR) or 4 (BGRA) channels). A source smaller
// than `out_size` in either dimension is first enlarged (aspect kept) to cover it. image1 is
// rendered with cv::warpPerspective (INTER_LINEAR, BORDER_CONSTANT 0) so that
// image1(H x0) == image0(x0) up to interpolation; pixels that would come from beyond the
// homography's horizon are set to 0 as well.
// Throws std::invalid_argument for an empty or non-8-bit source or a non-positive `out_size`,
// plus whatever SampleHomography throws.
HomographyPair MakeHomographyPair(const cv::Mat& source, cv::Size out_size,
                                  const HomographySampling& sampling, std::mt19937& rng);

// Each effect is applied independently with its probability, in the order gamma, contrast,
// brightness, exposure, vignetting, blur, noise, JPEG. Intensities are 8-bit grey levels. The
// exposure and vignetting draws are skipped at probability 0, so augmentations without them are
// those of earlier versions.
struct PhotometricAugmentation {
  double gamma_min = 0.7;  // out = 255 * (in / 255)^gamma, gamma log-uniform in [min, max]
  double gamma_max = 1.5;
  double gamma_probability = 0.5;
  double contrast_min = 0.7;  // gain about the image mean, uniform in [min, max]
  double contrast_max = 1.3;
  double contrast_probability = 0.5;
  double brightness_max = 30.0;  // additive offset, uniform in [-max, max]
  double brightness_probability = 0.5;
  double exposure_min = 0.35;  // multiplicative gain (dusk to overexposed), log-uniform
  double exposure_max = 1.6;
  double exposure_probability = 0.0;
  double vignette_max = 0.6;  // darkening at the corners, uniform in [0, max], ~ radius^2
  double vignette_probability = 0.0;
  double blur_sigma_max = 1.5;  // Gaussian blur sigma, uniform in [min(0.5, max), max]
  double blur_probability = 0.3;
  double noise_sigma_max = 8.0;  // additive Gaussian noise sigma, uniform in [0, max]
  double noise_probability = 0.5;
  int jpeg_quality_min = 30;  // JPEG re-encoding quality, uniform integer in [min, max]
  int jpeg_quality_max = 95;
  double jpeg_probability = 0.3;
};

// Returns an augmented copy of `grey` (CV_8UC1, same size). With every probability 0 the
// result equals the input. Throws std::invalid_argument for an empty or non-CV_8UC1 image or
// inconsistent parameters, std::runtime_error if JPEG encoding/decoding fails.
cv::Mat ApplyPhotometric(const cv::Mat& grey, const PhotometricAugmentation& augmentation,
                         std::mt19937& rng);

// Applies H to p with the perspective division. Throws std::invalid_argument if p lies on
// H's horizon (homogeneous coordinate exactly 0).
cv::Point2d ApplyHomography(const cv::Matx33d& H, cv::Point2d p);

}  // namespace loflat
