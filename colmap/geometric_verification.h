// Built-in two-view geometric verification: F, H and (for calibrated pairs) E by OpenCV's USAC with
// MAGSAC++, then COLMAP 3.8's decision between the configurations
// (src/estimators/two_view_geometry.cc@3.8, EstimateCalibrated / EstimateUncalibrated /
// DetectWatermark / EstimateRelativePose), so that the rows it writes into two_view_geometries
// mean what `colmap matches_importer` would have written.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace loflat {

// Pinhole intrinsics in COLMAP's pixel convention (pixel centres at +0.5). width/height are only
// used by watermark detection; 0 means "2 cx" / "2 cy" (COLMAP's default principal point).
struct PinholeIntrinsics {
  double fx, fy, cx, cy;
  bool prior_focal;  // the focal length is trusted: E is estimated when both views have it
  int width = 0, height = 0;
};

// COLMAP 3.8's SiftMatchingOptions / TwoViewGeometry::Options defaults (src/feature/sift.h@3.8,
// src/estimators/two_view_geometry.h@3.8).
struct VerificationOptions {
  double max_error_px = 4.0;  // squared Sampson (F, E) / transfer (H) error <= max_error^2
  double confidence = 0.999;
  int max_iterations = 10000;
  int min_num_inliers = 15;
  // As in COLMAP, only the a-priori inlier ratio that caps the number of iterations
  // (optim/ransac.h@3.8: ceil(3 log(1 - confidence) / log(1 - ratio^sample_size))); it rejects
  // no pair by itself.
  double min_inlier_ratio = 0.25;
  // Not COLMAP's (0 keeps its behaviour): a geometry whose inliers are fewer than this share of
  // the pair's matches is DEGENERATE. A dense matcher gives hundreds of matches on any pair, so
  // a false pair still reaches min_num_inliers by chance; its share stays low.
  double min_inlier_share = 0.0;
  double max_h_inlier_ratio = 0.8;
  double min_e_f_inlier_ratio = 0.95;
  bool detect_watermark = true;
  double watermark_min_inlier_ratio = 0.7;
  double watermark_border_size = 0.1;  // fraction of the image diagonal
  int random_seed = 0;                 // USAC's generator state: runs are reproducible
};

// COLMAP's TwoViewGeometry::ConfigurationType values.
enum TwoViewConfig : int {
  kUndefined = 0,
  kDegenerate = 1,
  kCalibrated = 2,
  kUncalibrated = 3,
  kPlanar = 4,
  kPanoramic = 5,
  kPlanarOrPanoramic = 6,
  kWatermark = 7,
};

struct VerifiedGeometry {
  std::vector<uint32_t> inlier_indices;  // into the input match list, ascending
  int config = kUndefined;
  std::array<double, 9> F{}, E{}, H{};     // row-major; zeros when not estimated
  std::array<double, 4> qvec{1, 0, 0, 0};  // (w, x, y, z), x_b = R x_a + t
  std::array<double, 3> tvec{0, 0, 0};
};

// Verifies the correspondences points_a[i] <-> points_b[i] (COLMAP pixel convention).
// - Fewer than min_num_inliers matches: config UNDEFINED (0), no inliers (COLMAP's verifier does
//   not estimate such pairs).
// - F (7-point minimal) and H by MAGSAC++ on pixels; E (5-point) when both cameras have a prior
//   focal, on normalised coordinates with threshold max_error / mean focal (averaged over the two
//   views). Inliers are counted with COLMAP's residuals for the model USAC returns.
// - Calibrated: E inliers / F inliers > min_e_f ratio -> CALIBRATED, inliers of the larger of E
//   and F; else F -> UNCALIBRATED; else H alone -> PLANAR_OR_PANORAMIC. H inliers / (E or F)
//   inliers > max_h ratio -> PLANAR_OR_PANORAMIC (H's inliers if more). Nothing with enough
//   inliers -> DEGENERATE (1), no inliers. Watermark: as COLMAP's DetectWatermark.
// - PLANAR_OR_PANORAMIC is split as COLMAP's relative pose does: PANORAMIC when K_b^-1 H K_a is a
//   rotation up to scale (|H'^T H' - I|_inf < 1e-3), or (more tolerant of pixel noise) when one
//   rotation explains more than max_h_inlier_ratio of H's inliers; else PLANAR.
// - The chosen configuration's inliers below min_inlier_share of the matches -> DEGENERATE.
// - qvec/tvec: cv::recoverPose on the inliers when CALIBRATED; identity/zero otherwise.
// Deterministic for given inputs and random_seed. Throws std::invalid_argument on mismatched
// sizes, non-finite points or invalid options.
VerifiedGeometry VerifyTwoView(const std::vector<std::array<float, 2>>& points_a,
                               const std::vector<std::array<float, 2>>& points_b,
                               const PinholeIntrinsics& cam_a, const PinholeIntrinsics& cam_b,
                               const VerificationOptions& options);

}  // namespace loflat
