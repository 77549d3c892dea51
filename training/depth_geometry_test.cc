// Depth-based pair geometry against the homography a plane induces, occlusion rejection at
// the spec's 0.2 relative depth difference, and the scene dataset.
#include "training/depth_geometry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "model/io/weights_io.h"
#include "model/loflat_model.h"
#include "synthetic/procedural_texture.h"
#include "training/scene_dataset.h"
#include "training/test_folders.h"
#include "training/trainer.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

const cv::Size kSize0(96, 64), kSize1(88, 72);

cv::Matx33d RotationXY(double ax, double ay) {
  const cv::Matx33d rx(1, 0, 0, 0, std::cos(ax), -std::sin(ax), 0, std::sin(ax), std::cos(ax));
  const cv::Matx33d ry(std::cos(ay), 0, std::sin(ay), 0, 1, 0, -std::sin(ay), 0, std::cos(ay));
  return ry * rx;
}

// Depth map of the plane n . X = d (camera coordinates) seen through K.
cv::Mat PlaneDepth(cv::Size size, const cv::Matx33d& K, const cv::Vec3d& n, double d) {
  cv::Mat depth(size, CV_32F);
  const cv::Matx33d K_inv = K.inv();
  for (int v = 0; v < size.height; ++v) {
    for (int u = 0; u < size.width; ++u) {
      depth.at<float>(v, u) = static_cast<float>(d / n.dot(K_inv * cv::Vec3d(u, v, 1)));
    }
  }
  return depth;
}

// A tilted plane seen by two cameras, and the homography it induces.
struct PlaneScene {
  cv::Matx33d K0{110, 0, 47.5, 0, 105, 31.5, 0, 0, 1};
  cv::Matx33d K1{125, 0, 44, 0, 125, 36, 0, 0, 1};
  cv::Matx33d R = RotationXY(0.08, -0.15);
  cv::Vec3d t{0.5, -0.1, 0.3};
  cv::Vec3d n = cv::normalize(cv::Vec3d(0.25, -0.15, 1.0));
  double d = 6.0;
  cv::Mat depth0 = PlaneDepth(kSize0, K0, n, d);
  cv::Mat depth1 = PlaneDepth(kSize1, K1, R* n, d + (R * n).dot(t));
  cv::Matx33d H() const { return K1 * (R + t * n.t() * (1.0 / d)) * K0.inv(); }
};

torch::Tensor RandomPoints(int n, cv::Size size, double margin, uint64_t seed) {
  torch::manual_seed(seed);
  const torch::Tensor r = torch::rand({n, 2}, torch::kFloat64);
  return torch::stack({margin + r.select(1, 0) * (size.width - 1 - 2 * margin),
                       margin + r.select(1, 1) * (size.height - 1 - 2 * margin)},
                      1);
}

TEST(DepthGeometry, TiltedPlaneWarpsLikeItsHomography) {
  const PlaneScene s;
  const DepthGeometry depth(s.depth0, s.depth1, s.K0, s.K1, s.R, s.t);
  const HomographyGeometry homography(s.H(), kSize0, kSize1);
  for (const bool forward : {true, false}) {
    const torch::Tensor p = RandomPoints(2000, forward ? kSize0 : kSize1, 0.0, forward ? 1 : 2);
    const torch::Tensor a = forward ? depth.Warp0To1(p) : depth.Warp1To0(p);
    const torch::Tensor b = forward ? homography.Warp0To1(p) : homography.Warp1To0(p);
    const torch::Tensor both = torch::isfinite(a).all(1) & torch::isfinite(b).all(1);
    // Same validity (a single plane occludes nothing), same points to float32 depth precision.
    EXPECT_TRUE(torch::equal(torch::isfinite(a).all(1), torch::isfinite(b).all(1)));
    EXPECT_GT(both.sum().item<int64_t>(), 800);
    EXPECT_LT((a.index({both}) - b.index({both})).abs().max().item<double>(), 1e-4);
  }
  // The coarse ground truth is the same as the homography's.
  const GridSize grid0{kSize0.height / 8, kSize0.width / 8},
      grid1{kSize1.height / 8, kSize1.width / 8};
  const CoarseSupervision sd = BuildCoarseSupervision({&depth}, grid0, grid1, 8);
  const CoarseSupervision sh = BuildCoarseSupervision({&homography}, grid0, grid1, 8);
  EXPECT_GT(sd.matches.size(), 20);
  EXPECT_TRUE(torch::equal(sd.conf_gt, sh.conf_gt));
}

TEST(DepthGeometry, SampleDepthIsExactOnPlanesAndNearestAtEdges) {
  const PlaneScene s;
  const cv::Matx33d K_inv = s.K0.inv();
  const double x = 40.3, y = 21.7;
  EXPECT_NEAR(SampleDepth(s.depth0, x, y), s.d / s.n.dot(K_inv * cv::Vec3d(x, y, 1)), 1e-5);
  cv::Mat step = s.depth0.clone();
  step(cv::Rect(41, 0, 55, 64)) = 2.0f;  // a depth edge between columns 40 and 41
  EXPECT_NEAR(SampleDepth(step, 40.3, 21.0), step.at<float>(21, 40), 1e-6);
  EXPECT_NEAR(SampleDepth(step, 40.7, 21.0), 2.0, 1e-6);
  EXPECT_EQ(SampleDepth(step, -0.6, 3.0), 0.0);
  EXPECT_EQ(SampleDepth(step, 95.4, 3.0), 2.0f);
}

TEST(DepthGeometry, OccludedAndDepthlessPointsAreNaN) {
  const PlaneScene s;
  const HomographyGeometry homography(s.H(), kSize0, kSize1);
  const torch::Tensor p = RandomPoints(3000, kSize0, 1.0, 3);
  const torch::Tensor expected = homography.Warp0To1(p);
  // An occluder in image 1 nearer by `ratio` over a block of pixels.
  const cv::Rect block(20, 15, 30, 25);
  for (const double ratio : {0.85, 0.75}) {
    cv::Mat depth1 = s.depth1.clone();
    depth1(block) *= ratio;
    cv::Mat depth0 = s.depth0.clone();
    depth0(cv::Rect(0, 0, 10, 64)) = 0.0f;  // no depth in the first 10 columns of image 0
    const DepthGeometry g(depth0, depth1, s.K0, s.K1, s.R, s.t);
    const torch::Tensor got = g.Warp0To1(p);
    int64_t in_block = 0, kept_in_block = 0, outside_ok = 0, outside = 0;
    for (int64_t i = 0; i < p.size(0); ++i) {
      const double x0 = p[i][0].item<double>();
      const double ex = expected[i][0].item<double>(), ey = expected[i][1].item<double>();
      const bool finite = std::isfinite(got[i][0].item<double>());
      if (x0 < 11) {  // next to the depthless columns the depth is the nearest pixel's
        if (std::lround(x0) < 10) {
          EXPECT_FALSE(finite);
        }
        continue;
      }
      if (!std::isfinite(ex)) continue;
      const bool occluded =
          block.contains({static_cast<int>(std::lround(ex)), static_cast<int>(std::lround(ey))});
      if (occluded) {
        ++in_block;
        kept_in_block += finite;
      } else {
        ++outside;
        outside_ok += finite && std::abs(got[i][0].item<double>() - ex) < 1e-4;
      }
    }
    EXPECT_GT(in_block, 200);
    // 15 % nearer is within the spec's 0.2 and kept; 25 % nearer is an occluder.
    if (ratio > 0.8) {
      EXPECT_EQ(kept_in_block, in_block);
    } else {
      EXPECT_EQ(kept_in_block, 0);
    }
    EXPECT_EQ(outside_ok, outside);
  }
}

fs::path MakeDataFolder() {
  return MakeTextureFolder(24, {200, 150}, [](int i) {
    return (i % 2 ? "urban/tex_" : "tex_") + std::to_string(i) + ".png";
  });
}

TEST(SceneDataset, SamplesArePureAndGeometricallyConsistent) {
  const fs::path data = MakeDataFolder();
  const cv::Size size(160, 120);
  const SceneDataset train(data.string(), DataSplit::kTrain, DefaultSceneDataOptions(size));
  const SceneDataset val(data.string(), DataSplit::kValidation, DefaultSceneDataOptions(size));
  EXPECT_GE(val.source_count(), 1u);
  EXPECT_GE(train.source_count(), 20u);
  const SceneSample a = train.Sample(1, 7), b = train.Sample(1, 7), c = train.Sample(1, 8);
  EXPECT_EQ(cv::norm(a.image0, b.image0, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.depth1, b.depth1, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a.image0, c.image0, cv::NORM_L1), 0.0);
  EXPECT_EQ(a.image0.type(), CV_8UC1);
  EXPECT_EQ(a.image0.size(), size);
  EXPECT_EQ(a.depth0.size(), size);
  EXPECT_GE(a.overlap, 0.3);

  // Round trip 0 -> 1 -> 0 returns the point wherever both warps are defined.
  const DepthGeometry g = GeometryOf(a);
  const torch::Tensor p = RandomPoints(2000, size, 0.0, 4);
  const torch::Tensor p1 = g.Warp0To1(p);
  const torch::Tensor back = g.Warp1To0(p1);
  const torch::Tensor ok = torch::isfinite(back).all(1);
  EXPECT_GT(ok.sum().item<int64_t>(), 300);
  const torch::Tensor err = (back.index({ok}) - p.index({ok})).norm(2, 1);
  // Exact on planes; near depth edges the nearest pixel's depth stands in (LoFTR's rule).
  const auto share = [&](double px) {
    return (err < px).to(torch::kFloat64).mean().item<double>();
  };
  EXPECT_GT(share(1e-3), 0.9);
  EXPECT_GT(share(1.0), 0.97) << share(1e-3) << " " << share(0.1);
  // Enough coarse ground truth to train on.
  const GridSize grid{size.height / 8, size.width / 8};
  EXPECT_GT(BuildCoarseSupervision({&g}, grid, grid, 8).matches.size(), grid.tokens() / 10);
  EXPECT_THROW(
      SceneDataset((data / "missing").string(), DataSplit::kTrain, DefaultSceneDataOptions(size)),
      std::runtime_error);
  fs::remove_all(data);
}

TrainerOptions TinySceneRun(const fs::path& data, const fs::path& run, int64_t max_steps,
                            std::vector<std::pair<SceneKind, double>> mix = {
                                {SceneKind::kCourtyard, 0.5}}) {
  TrainerOptions o;
  o.data_dir = data.string();
  o.run_dir = run.string();
  o.config = "loflat-s";
  o.size = {96, 64};
  o.batch = 2;
  o.warmup_steps = 2;
  o.total_steps = 10;
  o.max_steps = max_steps;
  o.validate_every = 1000;
  o.validation_pairs = 2;
  o.scene_mix = std::move(mix);
  return o;
}

TEST(SceneDataset, TrainingWithScenesResumesExactly) {
  const fs::path data = MakeDataFolder();
  const fs::path straight = TestDir("straight");
  const fs::path resumed = TestDir("resumed");
  fs::remove_all(straight);
  fs::remove_all(resumed);
  Train(TinySceneRun(data, straight, 3));
  Train(TinySceneRun(data, resumed, 2));
  Train(TinySceneRun(data, resumed, 3));
  // The final step validates on scenes too, into its own log.
  ASSERT_TRUE(fs::exists(straight / "scene_val.csv"));
  std::ifstream scene_log(straight / "scene_val.csv");
  std::string header, row;
  std::getline(scene_log, header);
  std::getline(scene_log, row);
  EXPECT_EQ(header, "step,val_precision,val_recall,val_f1,val_epe_px");
  EXPECT_EQ(row.substr(0, 2), "3,");
  LoflatModel a(ModelConfig::Preset("loflat-s")), b(ModelConfig::Preset("loflat-s"));
  LoadWeights(*a, (straight / "last.safetensors").string());
  LoadWeights(*b, (resumed / "last.safetensors").string());
  const auto ta = NamedTensors(*a), tb = NamedTensors(*b);
  double max_diff = 0;
  for (const auto& [name, t] : ta) {
    max_diff = std::max(max_diff, (t - tb.at(name)).abs().max().item<double>());
  }
  EXPECT_LT(max_diff, 1e-6);
  for (const auto& dir : {data, straight, resumed}) fs::remove_all(dir);
}

TEST(SceneDataset, HardMixTrainingResumesExactlyAndValidatesEveryKind) {
  const fs::path data = MakeDataFolder();
  const fs::path straight = TestDir("straight");
  const fs::path resumed = TestDir("resumed");
  fs::remove_all(straight);
  fs::remove_all(resumed);
  const std::vector<std::pair<SceneKind, double>> mix = {{SceneKind::kCourtyard, 0.2},
                                                         {SceneKind::kRoom, 0.2},
                                                         {SceneKind::kObjects, 0.2},
                                                         {SceneKind::kPlane, 0.2}};
  TrainerOptions a = TinySceneRun(data, straight, 3, mix), b = TinySceneRun(data, resumed, 2, mix);
  a.hard_cases = b.hard_cases = true;
  Train(a);
  Train(b);
  b.max_steps = 3;
  Train(b);
  for (const char* log : {"scene_val.csv", "room_val.csv", "objects_val.csv", "plane_val.csv"}) {
    ASSERT_TRUE(fs::exists(straight / log)) << log;
    std::ifstream in(straight / log);
    std::string header, row;
    std::getline(in, header);
    std::getline(in, row);
    EXPECT_EQ(row.substr(0, 2), "3,") << log;
  }
  LoflatModel ma(ModelConfig::Preset("loflat-s")), mb(ModelConfig::Preset("loflat-s"));
  LoadWeights(*ma, (straight / "last.safetensors").string());
  LoadWeights(*mb, (resumed / "last.safetensors").string());
  const auto ta = NamedTensors(*ma), tb = NamedTensors(*mb);
  double max_diff = 0;
  for (const auto& [name, t] : ta) {
    max_diff = std::max(max_diff, (t - tb.at(name)).abs().max().item<double>());
  }
  EXPECT_LT(max_diff, 1e-6);
  for (const auto& dir : {data, straight, resumed}) fs::remove_all(dir);
}

}  // namespace
}  // namespace loflat
