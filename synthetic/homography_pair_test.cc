#include "synthetic/homography_pair.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;
const cv::Size kOut(640, 480);
const cv::Size kSource(960, 720);

bool Identical(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::countNonZero(a != b) == 0;
}

// Jacobian of x -> H x at p, by central differences (independent of how H was composed).
cv::Matx22d NumericJacobian(const cv::Matx33d& H, cv::Point2d p) {
  constexpr double kStep = 1e-3;
  const cv::Point2d dx = (ApplyHomography(H, p + cv::Point2d(kStep, 0)) -
                          ApplyHomography(H, p - cv::Point2d(kStep, 0))) /
                         (2 * kStep);
  const cv::Point2d dy = (ApplyHomography(H, p + cv::Point2d(0, kStep)) -
                          ApplyHomography(H, p - cv::Point2d(0, kStep))) /
                         (2 * kStep);
  return cv::Matx22d(dx.x, dy.x, dx.y, dy.y);
}

bool Inside(cv::Point2d p, cv::Size size, double margin) {
  return p.x >= margin && p.y >= margin && p.x <= size.width - 1 - margin &&
         p.y <= size.height - 1 - margin;
}

// Share of a fine lattice over image0 that H maps inside image1 (with H^-1: the share of image1
// coming from image0), computed here without the library's helpers.
double Image0InsideImage1(const cv::Matx33d& H, cv::Size size) {
  constexpr int kN = 100;
  int inside = 0;
  for (int j = 0; j < kN; ++j) {
    for (int i = 0; i < kN; ++i) {
      const cv::Point2d x0((i + 0.5) * size.width / kN - 0.5, (j + 0.5) * size.height / kN - 0.5);
      if (Inside(ApplyHomography(H, x0), size, -0.5)) ++inside;
    }
  }
  return static_cast<double>(inside) / (kN * kN);
}

double Ncc(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat fa, fb;
  a.convertTo(fa, CV_64F);
  b.convertTo(fb, CV_64F);
  fa -= cv::mean(fa)[0];
  fb -= cv::mean(fb)[0];
  const double denominator = std::sqrt(fa.dot(fa) * fb.dot(fb));
  return denominator > 0 ? fa.dot(fb) / denominator : 0.0;
}

constexpr int kPatchRadius = 7;

// image1 sampled bilinearly at H applied to the (2r+1)^2 pixel centres around x0; empty if any
// of them falls within 2 px of image1's border.
cv::Mat SampleImage1(const cv::Mat& image1, const cv::Matx33d& H, cv::Point x0) {
  const int side = 2 * kPatchRadius + 1;
  cv::Mat map_x(side, side, CV_32F), map_y(side, side, CV_32F);
  for (int dy = -kPatchRadius; dy <= kPatchRadius; ++dy) {
    for (int dx = -kPatchRadius; dx <= kPatchRadius; ++dx) {
      const cv::Point2d x1 = ApplyHomography(H, cv::Point2d(x0.x + dx, x0.y + dy));
      if (!Inside(x1, image1.size(), 2.0)) return cv::Mat();
      map_x.at<float>(dy + kPatchRadius, dx + kPatchRadius) = static_cast<float>(x1.x);
      map_y.at<float>(dy + kPatchRadius, dx + kPatchRadius) = static_cast<float>(x1.y);
    }
  }
  cv::Mat patch;
  cv::remap(image1, patch, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  return patch;
}

cv::Matx33d ShiftedInImage1(const cv::Matx33d& H, double dx, double dy) {
  return cv::Matx33d(1, 0, dx, 0, 1, dy, 0, 0, 1) * H;
}

struct NccStats {
  int patches = 0;
  int correct_above_09 = 0;      // patches with NCC > 0.9 under variants[0]
  std::vector<double> mean_ncc;  // per variant, over the same patches
};

// Textured patches of image0 against image1 sampled under each of `variants` (variants[0] is
// normally the true H); only patches that stay inside image1 under every variant are used.
NccStats ComparePatches(const HomographyPair& pair, const std::vector<cv::Matx33d>& variants,
                        std::mt19937& rng) {
  std::uniform_int_distribution<int> px(kPatchRadius, pair.image0.cols - 1 - kPatchRadius);
  std::uniform_int_distribution<int> py(kPatchRadius, pair.image0.rows - 1 - kPatchRadius);
  NccStats stats;
  stats.mean_ncc.assign(variants.size(), 0.0);
  for (int attempt = 0; attempt < 2000 && stats.patches < 200; ++attempt) {
    const cv::Point x0(px(rng), py(rng));
    const cv::Rect rect(x0.x - kPatchRadius, x0.y - kPatchRadius, 2 * kPatchRadius + 1,
                        2 * kPatchRadius + 1);
    const cv::Mat patch0 = pair.image0(rect);
    cv::Scalar mean, stddev;
    cv::meanStdDev(patch0, mean, stddev);
    if (stddev[0] < 8.0) continue;  // NCC is meaningless on flat patches
    std::vector<cv::Mat> sampled;
    for (const cv::Matx33d& H : variants) {
      sampled.push_back(SampleImage1(pair.image1, H, x0));
      if (sampled.back().empty()) break;
    }
    if (sampled.back().empty()) continue;
    ++stats.patches;
    for (size_t v = 0; v < variants.size(); ++v) {
      const double ncc = Ncc(patch0, sampled[v]);
      stats.mean_ncc[v] += ncc;
      if (v == 0 && ncc > 0.9) ++stats.correct_above_09;
    }
  }
  for (double& m : stats.mean_ncc) m /= std::max(1, stats.patches);
  return stats;
}

TEST(ProceduralTextureTest, DeterministicPerSeedAndDifferentAcrossSeeds) {
  const cv::Mat a = ProceduralTexture(kOut, 3);
  const cv::Mat b = ProceduralTexture(kOut, 3);
  const cv::Mat c = ProceduralTexture(kOut, 4);
  ASSERT_EQ(a.type(), CV_8UC1);
  ASSERT_EQ(a.size(), kOut);
  EXPECT_TRUE(Identical(a, b));
  // Unrelated images: the vast majority of pixels differ.
  EXPECT_GT(cv::countNonZero(a != c), static_cast<int>(0.8 * a.total()));
}

TEST(ProceduralTextureTest, EveryTileIsTextured) {
  const std::vector<cv::Size> sizes = {kOut, cv::Size(333, 257), cv::Size(1024, 256)};
  for (const cv::Size& size : sizes) {
    for (uint32_t seed = 0; seed < 5; ++seed) {
      const cv::Mat texture = ProceduralTexture(size, seed);
      cv::Mat gx, gy, magnitude;
      cv::Sobel(texture, gx, CV_32F, 1, 0);
      cv::Sobel(texture, gy, CV_32F, 0, 1);
      cv::magnitude(gx, gy, magnitude);
      for (int y = 0; y + 64 <= size.height; y += 64) {
        for (int x = 0; x + 64 <= size.width; x += 64) {
          const cv::Rect tile(x, y, 64, 64);
          cv::Scalar mean, stddev;
          cv::meanStdDev(texture(tile), mean, stddev);
          EXPECT_GT(stddev[0], 15.0) << size << " seed " << seed << " tile " << tile;
          // Real edges, not just grain: Sobel magnitude is 8x the grey-level step per pixel,
          // and > 20 levels/px is far beyond the fine grain. 1% of a tile is a ~20 px edge.
          const int strong = cv::countNonZero(magnitude(tile) > 8.0 * 20.0);
          EXPECT_GT(strong, 0.01 * tile.area()) << size << " seed " << seed << " tile " << tile;
        }
      }
    }
  }
}

TEST(ProceduralTextureTest, RejectsEmptySize) {
  EXPECT_THROW(ProceduralTexture(cv::Size(0, 10), 0), std::invalid_argument);
  EXPECT_THROW(ProceduralTexture(cv::Size(10, -1), 0), std::invalid_argument);
}

TEST(SampleHomographyTest, CentreScaleAndRotationWithinRange) {
  HomographySampling sampling;
  sampling.max_rotation_deg = 30.0;
  std::mt19937 rng(1);
  const cv::Point2d centre((kOut.width - 1) / 2.0, (kOut.height - 1) / 2.0);
  double smallest = 1e9, largest = 0;
  for (int i = 0; i < 300; ++i) {
    const cv::Matx33d H = SampleHomography(kSource, kOut, sampling, rng);
    const cv::Matx22d J = NumericJacobian(H, centre);
    const double det = cv::determinant(J);
    ASSERT_GT(det, 0.0) << "orientation must be preserved";
    const double scale = std::sqrt(det);
    EXPECT_GE(scale, sampling.min_scale * (1 - 1e-5));
    EXPECT_LE(scale, sampling.max_scale * (1 + 1e-5));
    EXPECT_LE(std::abs(std::atan2(J(1, 0), J(0, 0))) * 180.0 / kPi,
              sampling.max_rotation_deg + 1e-3);
    smallest = std::min(smallest, scale);
    largest = std::max(largest, scale);
  }
  // The range is actually explored, not just respected.
  EXPECT_LT(smallest, sampling.min_scale * 1.15);
  EXPECT_GT(largest, sampling.max_scale / 1.15);
}

TEST(SampleHomographyTest, RespectsOverlapAndStaysNonDegenerate) {
  HomographySampling sampling;
  sampling.min_valid_fraction = 0.0;  // isolate the overlap rule
  sampling.min_overlap = 0.6;
  sampling.max_translation = 0.6;  // plenty of candidates that overlap too little
  sampling.max_tilt = 0.9;         // and some whose horizon comes too close to image0
  std::mt19937 rng(2);
  for (int i = 0; i < 200; ++i) {
    const cv::Matx33d H = SampleHomography(kOut, kOut, sampling, rng);
    const double forward = Image0InsideImage1(H, kOut);
    const double backward = Image0InsideImage1(H.inv(), kOut);
    EXPECT_GE(std::max(forward, backward), sampling.min_overlap - 0.05) << "sample " << i;
    // Denominator positive and at least the documented 0.25 at image0's corners, hence over
    // all of image0 (it is affine in x): the horizon stays clear of the image.
    const double w = kOut.width - 0.5, h = kOut.height - 0.5;
    for (const cv::Point2d corner :
         {cv::Point2d(-0.5, -0.5), cv::Point2d(w, -0.5), cv::Point2d(-0.5, h), cv::Point2d(w, h)}) {
      EXPECT_GE(H(2, 0) * corner.x + H(2, 1) * corner.y + H(2, 2), 0.25 - 1e-9) << "sample " << i;
    }
  }
}

TEST(SampleHomographyTest, DeterministicForSeed) {
  const HomographySampling sampling;
  std::mt19937 a(9), b(9);
  for (int i = 0; i < 5; ++i) {
    const cv::Matx33d Ha = SampleHomography(kSource, kOut, sampling, a);
    const cv::Matx33d Hb = SampleHomography(kSource, kOut, sampling, b);
    EXPECT_EQ(cv::norm(Ha - Hb, cv::NORM_INF), 0.0);
  }
}

TEST(SampleHomographyTest, ThrowsWhenConstraintsCannotBeMet) {
  HomographySampling sampling;
  sampling.min_scale = sampling.max_scale = 0.5;  // image1 shows at most a quarter of the source
  sampling.min_valid_fraction = 0.9;
  std::mt19937 rng(0);
  EXPECT_THROW(SampleHomography(kOut, kOut, sampling, rng), std::runtime_error);
}

TEST(SampleHomographyTest, RejectsBadArguments) {
  std::mt19937 rng(0);
  const HomographySampling good;
  EXPECT_THROW(SampleHomography(kSource, cv::Size(0, 480), good, rng), std::invalid_argument);
  EXPECT_THROW(SampleHomography(cv::Size(320, 240), kOut, good, rng), std::invalid_argument);
  HomographySampling bad = good;
  bad.max_tilt = 1.0;
  EXPECT_THROW(SampleHomography(kSource, kOut, bad, rng), std::invalid_argument);
  bad = good;
  bad.min_scale = 0.0;
  EXPECT_THROW(SampleHomography(kSource, kOut, bad, rng), std::invalid_argument);
  bad = good;
  bad.max_scale = 0.4;
  EXPECT_THROW(SampleHomography(kSource, kOut, bad, rng), std::invalid_argument);
  bad = good;
  bad.min_overlap = 1.5;
  EXPECT_THROW(SampleHomography(kSource, kOut, bad, rng), std::invalid_argument);
}

TEST(MakeHomographyPairTest, Image1AgreesWithImage0UnderH) {
  const HomographySampling sampling;  // the wide defaults: scale 0.5-2, any rotation, tilt 0.4
  std::mt19937 rng(5);
  std::mt19937 point_rng(6);
  for (uint32_t seed = 0; seed < 6; ++seed) {
    // A slightly smoothed source keeps bilinear resampling and the aliasing of zoom-outs small
    // next to the geometric errors this test is after.
    cv::Mat source;
    cv::GaussianBlur(ProceduralTexture(kSource, seed), source, cv::Size(0, 0), 1.0);
    const HomographyPair pair = MakeHomographyPair(source, kOut, sampling, rng);
    ASSERT_EQ(pair.image0.type(), CV_8UC1);
    ASSERT_EQ(pair.image1.type(), CV_8UC1);
    ASSERT_EQ(pair.image0.size(), kOut);
    ASSERT_EQ(pair.image1.size(), kOut);
    const cv::Matx33d& H = pair.H_0to1;
    // The true H, H off by 5 px, and H off by half a pixel each way: a pixel-centre convention
    // slip would make one of the half-pixel variants fit better than H itself.
    const std::vector<cv::Matx33d> variants = {H,
                                               ShiftedInImage1(H, 5, 0),
                                               ShiftedInImage1(H, 0.5, 0),
                                               ShiftedInImage1(H, -0.5, 0),
                                               ShiftedInImage1(H, 0, 0.5),
                                               ShiftedInImage1(H, 0, -0.5)};
    const NccStats stats = ComparePatches(pair, variants, point_rng);
    ASSERT_GE(stats.patches, 50) << "seed " << seed;
    EXPECT_GE(stats.correct_above_09, 0.9 * stats.patches) << "seed " << seed;
    EXPECT_GT(stats.mean_ncc[0], 0.97) << "seed " << seed;
    EXPECT_LT(stats.mean_ncc[1], stats.mean_ncc[0] - 0.3) << "seed " << seed;
    for (size_t v = 2; v < variants.size(); ++v) {
      EXPECT_LT(stats.mean_ncc[v], stats.mean_ncc[0]) << "seed " << seed << " variant " << v;
    }
  }
}

TEST(MakeHomographyPairTest, SharpSourceStillCorrelates) {
  // Unsmoothed texture under mild motion: the brief's "NCC > 0.9 for most patches".
  HomographySampling sampling;
  sampling.min_scale = 0.7;
  sampling.max_scale = 1.4;
  sampling.max_rotation_deg = 25.0;
  sampling.max_tilt = 0.25;
  std::mt19937 rng(15), point_rng(16);
  for (uint32_t seed = 0; seed < 4; ++seed) {
    const HomographyPair pair =
        MakeHomographyPair(ProceduralTexture(kSource, seed), kOut, sampling, rng);
    const NccStats stats =
        ComparePatches(pair, {pair.H_0to1, ShiftedInImage1(pair.H_0to1, 5, 0)}, point_rng);
    ASSERT_GE(stats.patches, 50) << "seed " << seed;
    EXPECT_GE(stats.correct_above_09, 0.8 * stats.patches) << "seed " << seed;
    EXPECT_LT(stats.mean_ncc[1], stats.mean_ncc[0] - 0.3) << "seed " << seed;
  }
}

TEST(MakeHomographyPairTest, ColourAndSmallSourcesGiveConsistentGreyPairs) {
  const cv::Mat grey = ProceduralTexture(cv::Size(400, 200), 11);  // smaller than kOut
  cv::Mat colour;
  cv::merge(std::vector<cv::Mat>{grey, grey, grey}, colour);
  HomographySampling sampling;
  sampling.max_rotation_deg = 30.0;
  std::mt19937 rng(7), point_rng(8);
  const HomographyPair pair = MakeHomographyPair(colour, kOut, sampling, rng);
  EXPECT_EQ(pair.image0.type(), CV_8UC1);
  EXPECT_EQ(pair.image0.size(), kOut);
  EXPECT_EQ(pair.image1.size(), kOut);
  const NccStats stats = ComparePatches(pair, {pair.H_0to1}, point_rng);
  ASSERT_GE(stats.patches, 50);
  EXPECT_GE(stats.correct_above_09, 0.8 * stats.patches);
}

TEST(MakeHomographyPairTest, NothingShownBeyondTheHorizon) {
  // Strong tilt and zoom-out bring the vanishing line into image1; warpPerspective alone would
  // paint a mirrored copy of the source on its far side.
  HomographySampling sampling;
  sampling.min_scale = sampling.max_scale = 0.5;
  sampling.max_tilt = 0.9;
  sampling.min_valid_fraction = 0.0;
  // A large uniform source: anything drawn from beyond the horizon would show up as 200.
  const cv::Mat source(10 * kOut.height, 10 * kOut.width, CV_8UC1, cv::Scalar(200));
  std::mt19937 rng(17);
  int beyond_total = 0;
  for (int i = 0; i < 20; ++i) {
    const HomographyPair pair = MakeHomographyPair(source, kOut, sampling, rng);
    const cv::Matx33d H_inv = pair.H_0to1.inv();
    for (int y = 0; y < kOut.height; ++y) {
      for (int x = 0; x < kOut.width; ++x) {
        if (H_inv(2, 0) * x + H_inv(2, 1) * y + H_inv(2, 2) > 0) continue;
        ++beyond_total;
        ASSERT_EQ(pair.image1.at<uint8_t>(y, x), 0) << "pair " << i << " at " << x << "," << y;
      }
    }
  }
  EXPECT_GT(beyond_total, 0) << "the test never reached the horizon case";
}

TEST(MakeHomographyPairTest, DeterministicForSeed) {
  const cv::Mat source = ProceduralTexture(kSource, 1);
  const HomographySampling sampling;
  std::mt19937 a(3), b(3);
  const HomographyPair pa = MakeHomographyPair(source, kOut, sampling, a);
  const HomographyPair pb = MakeHomographyPair(source, kOut, sampling, b);
  EXPECT_TRUE(Identical(pa.image0, pb.image0));
  EXPECT_TRUE(Identical(pa.image1, pb.image1));
  EXPECT_EQ(cv::norm(pa.H_0to1 - pb.H_0to1, cv::NORM_INF), 0.0);
}

TEST(MakeHomographyPairTest, RejectsBadInputs) {
  const HomographySampling sampling;
  std::mt19937 rng(0);
  EXPECT_THROW(MakeHomographyPair(cv::Mat(), kOut, sampling, rng), std::invalid_argument);
  const cv::Mat source = ProceduralTexture(kSource, 0);
  EXPECT_THROW(MakeHomographyPair(source, cv::Size(0, 0), sampling, rng), std::invalid_argument);
  EXPECT_THROW(MakeHomographyPair(source, cv::Size(640, 0), sampling, rng), std::invalid_argument);
  cv::Mat float_source;
  source.convertTo(float_source, CV_32F);
  EXPECT_THROW(MakeHomographyPair(float_source, kOut, sampling, rng), std::invalid_argument);
}

TEST(ApplyPhotometricTest, KeepsSizeAndTypeAndChangesPixels) {
  const cv::Mat grey = ProceduralTexture(kOut, 2);
  PhotometricAugmentation all;
  all.gamma_probability = all.contrast_probability = all.brightness_probability = 1.0;
  all.blur_probability = all.noise_probability = all.jpeg_probability = 1.0;
  std::mt19937 rng(4);
  for (int i = 0; i < 5; ++i) {
    const cv::Mat out = ApplyPhotometric(grey, all, rng);
    EXPECT_EQ(out.size(), grey.size());
    EXPECT_EQ(out.type(), CV_8UC1);
    EXPECT_GT(cv::countNonZero(out != grey), static_cast<int>(0.5 * grey.total()));
    // Still the same picture, not noise.
    EXPECT_GT(Ncc(out, grey), 0.5);
  }
}

TEST(ApplyPhotometricTest, EachEffectAloneChangesPixels) {
  const cv::Mat grey = ProceduralTexture(kOut, 2);
  PhotometricAugmentation none;
  none.gamma_probability = none.contrast_probability = none.brightness_probability = 0.0;
  none.blur_probability = none.noise_probability = none.jpeg_probability = 0.0;
  // Ranges kept away from the identity so every draw must visibly change the image.
  none.gamma_min = 1.3;
  none.contrast_min = 1.2;
  none.brightness_max = 20.0;
  none.noise_sigma_max = 5.0;
  none.jpeg_quality_max = 60;
  const std::vector<double PhotometricAugmentation::*> effects = {
      &PhotometricAugmentation::gamma_probability,
      &PhotometricAugmentation::contrast_probability,
      &PhotometricAugmentation::brightness_probability,
      &PhotometricAugmentation::blur_probability,
      &PhotometricAugmentation::noise_probability,
      &PhotometricAugmentation::jpeg_probability};
  std::mt19937 rng(21);
  for (size_t e = 0; e < effects.size(); ++e) {
    PhotometricAugmentation only = none;
    only.*effects[e] = 1.0;
    // Brightness and noise ranges reach down to ~0, so look at the strongest of a few draws.
    int most_changed = 0;
    for (int draw = 0; draw < 4; ++draw) {
      const cv::Mat out = ApplyPhotometric(grey, only, rng);
      most_changed = std::max(most_changed, cv::countNonZero(out != grey));
    }
    EXPECT_GT(most_changed, 0.3 * grey.total()) << "effect " << e;
  }
}

TEST(ApplyPhotometricTest, IdentityWhenNothingFiresAndDeterministic) {
  const cv::Mat grey = ProceduralTexture(kOut, 2);
  PhotometricAugmentation none;
  none.gamma_probability = none.contrast_probability = none.brightness_probability = 0.0;
  none.blur_probability = none.noise_probability = none.jpeg_probability = 0.0;
  std::mt19937 rng(4);
  EXPECT_TRUE(Identical(ApplyPhotometric(grey, none, rng), grey));

  const PhotometricAugmentation defaults;
  std::mt19937 a(12), b(12);
  for (int i = 0; i < 5; ++i) {
    EXPECT_TRUE(
        Identical(ApplyPhotometric(grey, defaults, a), ApplyPhotometric(grey, defaults, b)));
  }
}

TEST(ApplyPhotometricTest, RejectsBadInputs) {
  std::mt19937 rng(0);
  const PhotometricAugmentation good;
  EXPECT_THROW(ApplyPhotometric(cv::Mat(), good, rng), std::invalid_argument);
  EXPECT_THROW(ApplyPhotometric(cv::Mat(10, 10, CV_8UC3, cv::Scalar::all(0)), good, rng),
               std::invalid_argument);
  PhotometricAugmentation bad = good;
  bad.jpeg_quality_min = 0;
  EXPECT_THROW(ApplyPhotometric(cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)), bad, rng),
               std::invalid_argument);
  bad = good;
  bad.noise_probability = 2.0;
  EXPECT_THROW(ApplyPhotometric(cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)), bad, rng),
               std::invalid_argument);
}

TEST(ApplyHomographyTest, DividesByTheHomogeneousCoordinate) {
  const cv::Matx33d H(2, 0, 1, 0, 3, -1, 0.5, 0, 1);
  const cv::Point2d p = ApplyHomography(H, cv::Point2d(2, 4));
  // (2*2 + 1, 3*4 - 1, 0.5*2 + 1) = (5, 11, 2)
  EXPECT_DOUBLE_EQ(p.x, 2.5);
  EXPECT_DOUBLE_EQ(p.y, 5.5);
  EXPECT_THROW(ApplyHomography(H, cv::Point2d(-2, 0)), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
