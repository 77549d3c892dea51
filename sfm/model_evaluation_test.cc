#include "sfm/model_evaluation.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>

#include "tests/shared_data.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

constexpr double kDeg = M_PI / 180.0;

// `n` cameras on a ring of radius 4 around the origin, looking at it, 640x480.
std::vector<SceneCamera> RingCameras(int n) {
  std::vector<SceneCamera> cameras;
  for (int i = 0; i < n; ++i) {
    const double angle = 2 * M_PI * i / n;
    const Eigen::Vector3d centre(4 * std::cos(angle), 0.3 * (i % 2), 4 * std::sin(angle));
    const Eigen::Vector3d z = (-centre).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    SceneCamera camera;
    camera.name = "img" + std::to_string(i) + ".png";
    camera.K << 500, 0, 319.5, 0, 500, 239.5, 0, 0, 1;
    camera.R.row(0) = x.transpose();
    camera.R.row(1) = z.cross(x).transpose();
    camera.R.row(2) = z.transpose();
    camera.t = -camera.R * centre;
    camera.width = 640;
    camera.height = 480;
    cameras.push_back(camera);
  }
  return cameras;
}

// The same cameras in another world frame X' = s Q X + d: R' = R Q^T, t' = s t - R Q^T d.
ColmapModel InOtherFrame(const std::vector<SceneCamera>& cameras, double s,
                         const Eigen::Matrix3d& Q, const Eigen::Vector3d& d) {
  ColmapModel model = ModelFromSceneCameras(cameras);
  for (auto& [id, image] : model.images) {
    const SceneCamera& camera = cameras[id - 1];
    const Eigen::Matrix3d R = camera.R * Q.transpose();
    image.q = Eigen::Quaterniond(R);
    image.t = s * camera.t - R * d;
  }
  return model;
}

const Eigen::Matrix3d kQ =
    Eigen::AngleAxisd(1.2, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
const Eigen::Vector3d kD(3, -1, 10);

TEST(EvaluateModel, GroundTruthInAnotherFrameIsPerfect) {
  const std::vector<SceneCamera> gt = RingCameras(6);
  const ModelEvaluation eval = EvaluateModel(InOtherFrame(gt, 2.5, kQ, kD), gt);
  EXPECT_EQ(eval.gt_images, 6);
  EXPECT_EQ(eval.registered, 6);
  ASSERT_TRUE(eval.aligned);
  EXPECT_NEAR(eval.alignment.sim3.s, 1 / 2.5, 1e-9);
  EXPECT_EQ(eval.alignment.num_inliers, 6);
  for (int i = 0; i < 6; ++i) {
    EXPECT_LT(eval.rotation_errors[i], 1e-5) << i;
    EXPECT_LT(eval.centre_errors[i], 1e-9) << i;
  }
  ASSERT_EQ(eval.pair_errors.size(), 15u);
  for (const double e : eval.pair_errors) EXPECT_LT(e, 1e-5);
  ASSERT_EQ(eval.auc.size(), 5u);
  for (const double auc : eval.auc) EXPECT_NEAR(auc, 1.0, 1e-5);
  EXPECT_LT(eval.median_rotation_error, 1e-5);
  EXPECT_LT(eval.median_centre_error, 1e-9);
}

TEST(EvaluateModel, RotatedCameraAndUnregisteredImageGiveHandCheckedAuc) {
  // 5 GT images, 10 pairs. Camera 0 turned by 2 degrees about its optical axis (centre kept):
  // its 3 pairs with registered images have rotation error 2 and translation error 0
  // (t_ij = t_j + R_j C_i does not change). Image 4 is unregistered: 4 failed pairs.
  // Sorted errors 0 0 0 2 2 2 inf inf inf inf, recall k/10:
  //   AUC@1  = 0.3 * 1 / 1                                  = 0.3
  //   AUC@3  = (trapezoid (0, .3)-(2, .4) = 0.7, + 1 * 0.6) / 3 = 1.3 / 3
  //   AUC@5  = (0.7 + 3 * 0.6) / 5                          = 0.5
  //   AUC@10 = (0.7 + 8 * 0.6) / 10                         = 0.55
  //   AUC@20 = (0.7 + 18 * 0.6) / 20                        = 0.575
  std::vector<SceneCamera> gt = RingCameras(5);
  std::vector<SceneCamera> estimate = gt;
  const Eigen::Vector3d centre0 = -gt[0].R.transpose() * gt[0].t;
  estimate[0].R =
      Eigen::AngleAxisd(2 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix() * gt[0].R;
  estimate[0].t = -estimate[0].R * centre0;
  estimate.pop_back();
  const ModelEvaluation eval = EvaluateModel(InOtherFrame(estimate, 0.7, kQ, kD), gt);
  EXPECT_EQ(eval.registered, 4);
  EXPECT_EQ(eval.is_registered, (std::vector<bool>{true, true, true, true, false}));
  ASSERT_EQ(eval.pairs.size(), 10u);
  EXPECT_EQ(eval.pairs[0], std::make_pair(0, 1));
  EXPECT_EQ(eval.pairs[9], std::make_pair(3, 4));
  for (size_t k = 0; k < eval.pairs.size(); ++k) {
    const auto [i, j] = eval.pairs[k];
    const double expected = j == 4 ? INFINITY : i == 0 ? 2.0 : 0.0;
    if (std::isinf(expected)) {
      EXPECT_TRUE(std::isinf(eval.pair_errors[k])) << i << "-" << j;
    } else {
      EXPECT_NEAR(eval.pair_errors[k], expected, 1e-5) << i << "-" << j;
    }
  }
  const std::vector<double> expected_auc = {0.3, 1.3 / 3, 0.5, 0.55, 0.575};
  ASSERT_EQ(eval.auc.size(), expected_auc.size());
  for (size_t k = 0; k < expected_auc.size(); ++k) {
    EXPECT_NEAR(eval.auc[k], expected_auc[k], 1e-5) << eval.auc_thresholds[k];
  }
  // Per image: the centres are exact, camera 0 is 2 degrees off, image 4 failed.
  ASSERT_TRUE(eval.aligned);
  EXPECT_NEAR(eval.rotation_errors[0], 2.0, 1e-5);
  for (int i = 1; i < 4; ++i) EXPECT_LT(eval.rotation_errors[i], 1e-5);
  for (int i = 0; i < 4; ++i) EXPECT_LT(eval.centre_errors[i], 1e-9);
  EXPECT_TRUE(std::isinf(eval.rotation_errors[4]));
  EXPECT_TRUE(std::isinf(eval.centre_errors[4]));
  EXPECT_LT(eval.median_rotation_error, 1e-5);  // median of {2, 0, 0, 0}
}

TEST(EvaluateModel, DisplacedCentreIsMeasuredInGroundTruthUnits) {
  // Camera 2's centre moved 1.5 GT units (an alignment outlier on a radius-4 ring), its
  // rotation kept: after alignment its centre error is 1.5 and the others' 0.
  std::vector<SceneCamera> gt = RingCameras(8);
  std::vector<SceneCamera> estimate = gt;
  const Eigen::Vector3d offset(0.9, 1.2, 0.0);  // |offset| = 1.5
  estimate[2].t -= estimate[2].R * offset;      // C' = C + offset
  EvaluationOptions options;
  options.alignment.inlier_threshold_fraction = 0.02;
  const ModelEvaluation eval = EvaluateModel(InOtherFrame(estimate, 3.0, kQ, kD), gt, options);
  ASSERT_TRUE(eval.aligned);
  EXPECT_EQ(eval.alignment.num_inliers, 7);
  EXPECT_FALSE(eval.alignment.inliers[2]);
  EXPECT_NEAR(eval.centre_errors[2], 1.5, 1e-4);
  for (int i = 0; i < 8; ++i) {
    if (i != 2) {
      EXPECT_LT(eval.centre_errors[i], 1e-4) << i;
    }
    EXPECT_LT(eval.rotation_errors[i], 1e-3) << i;
  }
}

TEST(EvaluateModel, MatchesByBasenameAndCountsMissingImagesAsFailures) {
  const std::vector<SceneCamera> gt = RingCameras(4);
  std::vector<SceneCamera> two = {gt[1], gt[3]};
  ColmapModel model = ModelFromSceneCameras(two);
  for (auto& [id, image] : model.images) image.name = "images/" + image.name;
  const ModelEvaluation eval = EvaluateModel(model, gt);
  EXPECT_EQ(eval.registered, 2);
  EXPECT_FALSE(eval.aligned);  // two centres fix no similarity
  EXPECT_TRUE(std::isinf(eval.median_rotation_error));
  // Of 6 pairs only (1, 3) is registered, with error 0: AUC@T = 1/6 for every T.
  int finite = 0;
  for (const double e : eval.pair_errors) finite += std::isfinite(e) ? 1 : 0;
  EXPECT_EQ(finite, 1);
  for (const double auc : eval.auc) EXPECT_NEAR(auc, 1.0 / 6.0, 1e-6);

  // Nothing registered at all: every pair fails.
  const ModelEvaluation none = EvaluateModel(ColmapModel{}, gt);
  EXPECT_EQ(none.registered, 0);
  for (const double auc : none.auc) EXPECT_EQ(auc, 0.0);
  EXPECT_THROW(EvaluateModel(model, {}), std::invalid_argument);
}

TEST(ReadLargestModel, PicksTheModelWithMostRegisteredImages) {
  const fs::path dir =
      fs::temp_directory_path() / ("loflat_model_evaluation_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const std::vector<SceneCamera> gt = RingCameras(5);
  WriteColmapModelBinary(ModelFromSceneCameras({gt[0], gt[1]}), (dir / "sparse/0").string());
  WriteColmapModelText(ModelFromSceneCameras({gt[0], gt[1], gt[2], gt[3]}),
                       (dir / "sparse/1").string());
  WriteColmapModelBinary(ModelFromSceneCameras({gt[4]}), (dir / "sparse/2").string());
  std::string chosen;
  const ColmapModel model = ReadLargestModel((dir / "sparse").string(), &chosen);
  EXPECT_EQ(model.images.size(), 4u);
  EXPECT_EQ(chosen, (dir / "sparse/1").string());
  fs::create_directories(dir / "empty");
  EXPECT_THROW(ReadLargestModel((dir / "empty").string()), std::runtime_error);
  fs::remove_all(dir);
}

TEST(EvaluateModel, StrechaGroundTruthAgainstItselfIsPerfect) {
  const fs::path scene = testing::SharedPath("data/scenes/Herz-Jesus-P8");
  if (scene.empty()) GTEST_SKIP() << "shared Herz-Jesus-P8 is absent";
  const std::vector<SceneCamera> gt =
      ReadStrechaCameras((scene / "images").string(), (scene / "gt_dense_cameras").string());
  const ModelEvaluation eval = EvaluateModel(ModelFromSceneCameras(gt), gt);
  EXPECT_EQ(eval.registered, static_cast<int>(gt.size()));
  ASSERT_TRUE(eval.aligned);
  EXPECT_NEAR(eval.alignment.sim3.s, 1.0, 1e-6);
  // The files' rotations are orthonormal to 1e-6 only: without re-orthonormalising the GT the
  // trace formula would report about 0.05 degrees here.
  for (const double e : eval.pair_errors) EXPECT_LT(e, 1e-3);
  EXPECT_NEAR(eval.auc[0], 1.0, 1e-3);
  for (int i = 0; i < eval.registered; ++i) EXPECT_LT(eval.centre_errors[i], 1e-6);
}

}  // namespace
}  // namespace loflat
