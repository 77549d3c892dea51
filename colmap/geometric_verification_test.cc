#include "colmap/geometric_verification.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <set>
#include <stdexcept>

#include "common/statistics.h"

namespace loflat {
namespace {

constexpr int kWidth = 1000, kHeight = 800;
constexpr double kFocal = 800;

PinholeIntrinsics Camera(bool prior_focal) {
  return {kFocal, kFocal, kWidth / 2.0, kHeight / 2.0, prior_focal, kWidth, kHeight};
}

enum class Scene { kGeneral, kPlanar, kRotation };

struct Synthetic {
  std::vector<std::array<float, 2>> a, b;
  std::set<uint32_t> inliers;  // rows that are true correspondences
  Eigen::Matrix3d R;           // x_b = R x_a + t
  Eigen::Vector3d t;
};

// Two views of random 3D points (pixel noise sigma 0.5) plus uniformly random outliers.
Synthetic MakePair(Scene scene, int num_inliers, double outlier_fraction, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(-3, 3), uy(-2, 2), uz(6, 12);
  std::uniform_real_distribution<double> px(0, kWidth), py(0, kHeight), unit(0, 1);
  std::normal_distribution<double> noise(0, 0.5);
  Synthetic s;
  s.R = (Eigen::AngleAxisd(8 * M_PI / 180, Eigen::Vector3d(0.1, 1, 0.05).normalized()))
            .toRotationMatrix();
  s.t = scene == Scene::kRotation ? Eigen::Vector3d::Zero() : Eigen::Vector3d(-1.5, 0.2, 0.3);
  const Eigen::Vector2d c(kWidth / 2.0, kHeight / 2.0);
  auto project = [&](const Eigen::Vector3d& X) -> Eigen::Vector2d {
    return kFocal * X.hnormalized() + c;
  };
  auto visible = [](const Eigen::Vector2d& p) {
    return p.x() >= 0 && p.x() < kWidth && p.y() >= 0 && p.y() < kHeight;
  };
  const int num_outliers =
      static_cast<int>(std::round(num_inliers * outlier_fraction / (1 - outlier_fraction)));
  int made_inliers = 0, made_outliers = 0;
  while (made_inliers < num_inliers || made_outliers < num_outliers) {
    const bool outlier = made_inliers >= num_inliers ||
                         (made_outliers < num_outliers && unit(rng) < outlier_fraction);
    if (outlier) {
      s.a.push_back({static_cast<float>(px(rng)), static_cast<float>(py(rng))});
      s.b.push_back({static_cast<float>(px(rng)), static_cast<float>(py(rng))});
      ++made_outliers;
      continue;
    }
    Eigen::Vector3d X(ux(rng), uy(rng), uz(rng));
    if (scene == Scene::kPlanar) X.z() = 8 + 0.3 * X.x() - 0.2 * X.y();
    const Eigen::Vector3d Xb = s.R * X + s.t;
    if (Xb.z() <= 0.1) continue;
    const Eigen::Vector2d pa = project(X), pb = project(Xb);
    if (!visible(pa) || !visible(pb)) continue;
    s.inliers.insert(static_cast<uint32_t>(s.a.size()));
    s.a.push_back(
        {static_cast<float>(pa.x() + noise(rng)), static_cast<float>(pa.y() + noise(rng))});
    s.b.push_back(
        {static_cast<float>(pb.x() + noise(rng)), static_cast<float>(pb.y() + noise(rng))});
    ++made_inliers;
  }
  return s;
}

struct Scores {
  double precision, recall;
};

Scores Score(const VerifiedGeometry& g, const std::set<uint32_t>& truth) {
  size_t hits = 0;
  for (const uint32_t i : g.inlier_indices) hits += truth.count(i);
  return {g.inlier_indices.empty() ? 0.0 : static_cast<double>(hits) / g.inlier_indices.size(),
          static_cast<double>(hits) / truth.size()};
}

Eigen::Matrix3d FromRowMajor(const std::array<double, 9>& m) {
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out(r, c) = m[3 * r + c];
  }
  return out;
}

// Symmetric point-to-epipolar-line distance in pixels, computed independently of the library.
double EpipolarDistance(const Eigen::Matrix3d& F, const std::array<float, 2>& a,
                        const std::array<float, 2>& b) {
  const Eigen::Vector3d xa(a[0], a[1], 1), xb(b[0], b[1], 1);
  const Eigen::Vector3d lb = F * xa, la = F.transpose() * xb;
  const double e = std::abs(xb.dot(lb));
  return 0.5 * (e / lb.head<2>().norm() + e / la.head<2>().norm());
}

TEST(VerifyTwoView, CalibratedGeneralSceneWithOutliers) {
  const Synthetic s = MakePair(Scene::kGeneral, 400, 0.3, 1);
  ASSERT_NEAR(static_cast<double>(s.a.size() - s.inliers.size()) / s.a.size(), 0.3, 0.01);
  const VerifiedGeometry g = VerifyTwoView(s.a, s.b, Camera(true), Camera(true), {});
  EXPECT_EQ(g.config, kCalibrated);
  const Scores score = Score(g, s.inliers);
  EXPECT_GT(score.precision, 0.95);
  EXPECT_GT(score.recall, 0.95);
  EXPECT_TRUE(std::is_sorted(g.inlier_indices.begin(), g.inlier_indices.end()));

  // F and E agree with the epipolar constraint on the true correspondences.
  const Eigen::Matrix3d F = FromRowMajor(g.F);
  std::vector<double> dist;
  for (const uint32_t i : s.inliers) dist.push_back(EpipolarDistance(F, s.a[i], s.b[i]));
  EXPECT_LT(Median(dist), 1.0);  // noise sigma 0.5 px per coordinate
  const Eigen::Matrix3d K =
      (Eigen::Matrix3d() << kFocal, 0, kWidth / 2.0, 0, kFocal, kHeight / 2.0, 0, 0, 1).finished();
  const Eigen::Matrix3d F_from_E = K.inverse().transpose() * FromRowMajor(g.E) * K.inverse();
  dist.clear();
  for (const uint32_t i : s.inliers) dist.push_back(EpipolarDistance(F_from_E, s.a[i], s.b[i]));
  EXPECT_LT(Median(dist), 1.0);  // noise sigma 0.5 px per coordinate

  // Relative pose against the ground truth.
  const Eigen::Quaterniond q(g.qvec[0], g.qvec[1], g.qvec[2], g.qvec[3]);
  const double rot_err = Eigen::AngleAxisd(q.toRotationMatrix() * s.R.transpose()).angle();
  EXPECT_LT(rot_err * 180 / M_PI, 0.75);
  const Eigen::Vector3d t(g.tvec[0], g.tvec[1], g.tvec[2]);
  EXPECT_NEAR(t.norm(), 1.0, 1e-6);
  EXPECT_LT(std::acos(std::min(1.0, t.dot(s.t.normalized()))) * 180 / M_PI, 3.0);
}

TEST(VerifyTwoView, UncalibratedWithoutPriorFocal) {
  const Synthetic s = MakePair(Scene::kGeneral, 400, 0.3, 2);
  const VerifiedGeometry g = VerifyTwoView(s.a, s.b, Camera(false), Camera(true), {});
  EXPECT_EQ(g.config, kUncalibrated);
  const Scores score = Score(g, s.inliers);
  EXPECT_GT(score.precision, 0.95);
  EXPECT_GT(score.recall, 0.95);
  EXPECT_EQ(g.E, (std::array<double, 9>{}));  // not estimated
  EXPECT_EQ(g.qvec, (std::array<double, 4>{1, 0, 0, 0}));
  std::vector<double> dist;
  for (const uint32_t i : s.inliers)
    dist.push_back(EpipolarDistance(FromRowMajor(g.F), s.a[i], s.b[i]));
  EXPECT_LT(Median(dist), 1.0);  // noise sigma 0.5 px per coordinate
}

TEST(VerifyTwoView, PlanarScene) {
  const Synthetic s = MakePair(Scene::kPlanar, 300, 0.2, 3);
  for (const bool prior : {true, false}) {
    const VerifiedGeometry g = VerifyTwoView(s.a, s.b, Camera(prior), Camera(prior), {});
    EXPECT_EQ(g.config, kPlanar) << "prior focal " << prior;
    EXPECT_GT(Score(g, s.inliers).recall, 0.95);
    // H maps a to b on the true correspondences.
    const Eigen::Matrix3d H = FromRowMajor(g.H);
    std::vector<double> err;
    for (const uint32_t i : s.inliers) {
      const Eigen::Vector2d pb = (H * Eigen::Vector3d(s.a[i][0], s.a[i][1], 1)).hnormalized();
      err.push_back((pb - Eigen::Vector2d(s.b[i][0], s.b[i][1])).norm());
    }
    EXPECT_LT(Median(err), 1.5);
  }
}

TEST(VerifyTwoView, PureRotationIsPanoramic) {
  const Synthetic s = MakePair(Scene::kRotation, 300, 0.2, 4);
  for (const bool prior : {true, false}) {
    const VerifiedGeometry g = VerifyTwoView(s.a, s.b, Camera(prior), Camera(prior), {});
    EXPECT_EQ(g.config, kPanoramic) << "config " << g.config << " prior focal " << prior;
    EXPECT_GT(Score(g, s.inliers).recall, 0.9);
  }
}

TEST(VerifyTwoView, TooFewOrRandomMatches) {
  const Synthetic few = MakePair(Scene::kGeneral, 10, 0.0, 5);
  const VerifiedGeometry g = VerifyTwoView(few.a, few.b, Camera(true), Camera(true), {});
  EXPECT_EQ(g.config, kUndefined);
  EXPECT_TRUE(g.inlier_indices.empty());

  // Pure outliers: no model has 15 inliers.
  Synthetic random;
  std::mt19937 rng(6);
  std::uniform_real_distribution<float> px(0, kWidth), py(0, kHeight);
  for (int i = 0; i < 40; ++i) {
    random.a.push_back({px(rng), py(rng)});
    random.b.push_back({px(rng), py(rng)});
  }
  const VerifiedGeometry r = VerifyTwoView(random.a, random.b, Camera(true), Camera(true), {});
  EXPECT_EQ(r.config, kDegenerate);
  EXPECT_TRUE(r.inlier_indices.empty());
  EXPECT_TRUE(VerifyTwoView({}, {}, Camera(true), Camera(true), {}).inlier_indices.empty());
}

// A geometry that explains less than min_inlier_share of the matches is rejected; COLMAP's
// default (0) accepts it on its inlier count alone.
TEST(VerifyTwoView, MinInlierShareRejectsAPairMostOfWhoseMatchesAreWrong) {
  const Synthetic mostly_wrong = MakePair(Scene::kGeneral, 400, 0.6, 11);
  VerificationOptions share;
  share.min_inlier_share = 0.5;
  EXPECT_EQ(VerifyTwoView(mostly_wrong.a, mostly_wrong.b, Camera(true), Camera(true), {}).config,
            kCalibrated);
  const VerifiedGeometry rejected =
      VerifyTwoView(mostly_wrong.a, mostly_wrong.b, Camera(true), Camera(true), share);
  EXPECT_EQ(rejected.config, kDegenerate);
  EXPECT_TRUE(rejected.inlier_indices.empty());
  const Synthetic mostly_right = MakePair(Scene::kGeneral, 400, 0.3, 12);
  EXPECT_EQ(VerifyTwoView(mostly_right.a, mostly_right.b, Camera(true), Camera(true), share).config,
            kCalibrated);
  share.min_inlier_share = 1.5;
  EXPECT_THROW(VerifyTwoView(mostly_right.a, mostly_right.b, Camera(true), Camera(true), share),
               std::invalid_argument);
}

TEST(VerifyTwoView, Deterministic) {
  const Synthetic s = MakePair(Scene::kGeneral, 300, 0.4, 7);
  const VerifiedGeometry g1 = VerifyTwoView(s.a, s.b, Camera(true), Camera(true), {});
  const VerifiedGeometry g2 = VerifyTwoView(s.a, s.b, Camera(true), Camera(true), {});
  EXPECT_EQ(g1.inlier_indices, g2.inlier_indices);
  EXPECT_EQ(g1.F, g2.F);
  EXPECT_EQ(g1.E, g2.E);
  EXPECT_EQ(g1.H, g2.H);
  EXPECT_EQ(g1.qvec, g2.qvec);
  EXPECT_EQ(g1.config, g2.config);
}

TEST(VerifyTwoView, WatermarkInTheBorder) {
  // A logo-like pattern: the same translation for all matches, all in the border band of both
  // images (COLMAP: border = 0.1 x diagonal = 128 px here).
  std::mt19937 rng(8);
  std::uniform_real_distribution<float> band(0, 100), along(0, kWidth - 40);
  Synthetic s;
  for (int i = 0; i < 200; ++i) {
    const std::array<float, 2> a = {along(rng), band(rng)};
    s.a.push_back(a);
    s.b.push_back({a[0] + 30.f, a[1] + 5.f});
  }
  const VerifiedGeometry g = VerifyTwoView(s.a, s.b, Camera(true), Camera(true), {});
  EXPECT_EQ(g.config, kWatermark);
  EXPECT_GT(g.inlier_indices.size(), 190u);
  VerificationOptions off;
  off.detect_watermark = false;
  EXPECT_NE(VerifyTwoView(s.a, s.b, Camera(true), Camera(true), off).config, kWatermark);
}

TEST(VerifyTwoView, RejectsBadInput) {
  const std::vector<std::array<float, 2>> two = {{1, 2}, {3, 4}}, one = {{1, 2}};
  EXPECT_THROW(VerifyTwoView(two, one, Camera(true), Camera(true), {}), std::invalid_argument);
  VerificationOptions bad;
  bad.max_error_px = 0;
  EXPECT_THROW(VerifyTwoView(two, two, Camera(true), Camera(true), bad), std::invalid_argument);
  PinholeIntrinsics cam = Camera(true);
  cam.fx = 0;
  EXPECT_THROW(VerifyTwoView(two, two, cam, Camera(true), {}), std::invalid_argument);
  const std::vector<std::array<float, 2>> nan = {{std::nanf(""), 2}, {3, 4}};
  EXPECT_THROW(VerifyTwoView(nan, two, Camera(true), Camera(true), {}), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
