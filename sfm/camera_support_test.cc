#include "sfm/camera_support.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>

namespace loflat {
namespace {

ModelCamera RadialCamera(uint32_t id, double k) {
  ModelCamera camera;
  camera.camera_id = id;
  camera.model_id = CameraModelId("SIMPLE_RADIAL");
  camera.model_name = "SIMPLE_RADIAL";
  camera.width = 640;
  camera.height = 480;
  camera.params = {500.0, 320.0, 240.0, k};
  return camera;
}

// Camera `index` of `count` on a ring of radius 4 around the origin, looking at it.
ModelImage RingImage(uint32_t id, int index, int count) {
  const double angle = 2 * M_PI * 0.12 * index / count;
  const Eigen::Vector3d centre(4 * std::sin(angle), 0.3 * index, -4 * std::cos(angle));
  const Eigen::Vector3d forward = (-centre).normalized();
  const Eigen::Vector3d right = Eigen::Vector3d::UnitY().cross(forward).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d R;
  R.row(0) = right;
  R.row(1) = down;
  R.row(2) = forward;
  ModelImage image;
  image.image_id = id;
  image.camera_id = 1;
  image.name = "view" + std::to_string(id) + ".png";
  image.q = Eigen::Quaterniond(R);
  image.t = -R * centre;
  return image;
}

Eigen::Vector2d Pixel(const ColmapModel& model, const ModelImage& image, const Eigen::Vector3d& X) {
  return ProjectToPixel(model.cameras.at(image.camera_id), image.R() * X + image.t);
}

TEST(PixelToNormalized, InvertsTheDistortedProjection) {
  ModelCamera opencv;
  opencv.model_id = CameraModelId("OPENCV");
  opencv.model_name = "OPENCV";
  opencv.params = {520, 510, 330, 250, -0.12, 0.03, 0.001, -0.002};
  for (const ModelCamera& camera : {RadialCamera(1, 0.08), opencv}) {
    for (const Eigen::Vector2d n : {Eigen::Vector2d(0.3, -0.2), Eigen::Vector2d(-0.5, 0.4)}) {
      const Eigen::Vector2d pixel = ProjectToPixel(camera, n.homogeneous());
      EXPECT_NEAR((PixelToNormalized(camera, pixel) - n).norm(), 0, 1e-9) << camera.model_name;
    }
  }
}

// For pinhole cameras of one focal length the distance equals the Sampson distance of the
// pixel fundamental matrix F = K^-T E K^-1, computed here independently.
TEST(SampsonDistancePx, MatchesThePixelFundamentalMatrix) {
  ColmapModel model;
  model.cameras[1] = RadialCamera(1, 0.0);
  model.images[1] = RingImage(1, 0, 4);
  model.images[2] = RingImage(2, 1, 4);
  const ModelImage &a = model.images[1], &b = model.images[2];
  Eigen::Matrix3d K;
  K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  const Eigen::Matrix3d R = b.R() * a.R().transpose();
  const Eigen::Vector3d t = (b.t - R * a.t).normalized();
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  const Eigen::Matrix3d F = K.inverse().transpose() * tx * R * K.inverse();
  const Eigen::Vector3d X(0.2, -0.1, 0.3);
  const Eigen::Vector2d pa = Pixel(model, a, X);
  EXPECT_NEAR(SampsonDistancePx(model, a, b, pa, Pixel(model, b, X)), 0, 1e-6);
  const Eigen::Vector2d pb = Pixel(model, b, X) + Eigen::Vector2d(2.5, -1.0);
  const Eigen::Vector3d Fa = F * pa.homogeneous(), Ftb = F.transpose() * pb.homogeneous();
  const double expected =
      std::abs(pb.homogeneous().dot(Fa)) /
      std::sqrt(Fa.x() * Fa.x() + Fa.y() * Fa.y() + Ftb.x() * Ftb.x() + Ftb.y() * Ftb.y());
  EXPECT_GT(expected, 0.5);
  EXPECT_NEAR(SampsonDistancePx(model, a, b, pa, pb), expected, 1e-9);
}

class CameraSupportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_.cameras[1] = RadialCamera(1, 0.05);
    for (uint32_t id = 1; id <= 4; ++id) model_.images[id] = RingImage(id, id - 1, 4);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<Eigen::Vector3d> points;
    for (int i = 0; i < 200; ++i) points.emplace_back(u(rng), u(rng) + 0.5, u(rng));
    for (uint32_t a = 1; a <= 4; ++a) {
      for (uint32_t b = a + 1; b <= 4; ++b) {
        PairPoints pair{a, b, {}, {}};
        for (const Eigen::Vector3d& X : points) {
          pair.a.push_back(Pixel(model_, model_.images[a], X));
          pair.b.push_back(Pixel(model_, model_.images[b], X));
        }
        pairs_.push_back(pair);
      }
    }
  }
  ColmapModel model_;
  std::vector<PairPoints> pairs_;
};

TEST_F(CameraSupportTest, RightCamerasAreSupportedByEveryPair) {
  const std::vector<CameraSupport> support = MeasureCameraSupport(model_, pairs_);
  ASSERT_EQ(support.size(), 4u);
  for (const CameraSupport& s : support) {
    EXPECT_EQ(s.pairs, 3);
    EXPECT_EQ(s.agreeing_pairs, 3);
    EXPECT_EQ(s.agreeing_matches, s.matches);
  }
  EXPECT_TRUE(DoubtedCameras(support).empty());
}

// A view of a ring also has false pairs (with the views opposite): a few random matches each.
// They contradict the model, yet the camera's many true matches keep it.
TEST_F(CameraSupportTest, FewFalseMatchesDoNotDoubtARightCamera) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> x(0, 640), y(0, 480);
  for (int k = 0; k < 5; ++k) {
    PairPoints false_pair{1, static_cast<uint32_t>(2 + k % 3), {}, {}};
    for (int m = 0; m < 20; ++m) {
      false_pair.a.emplace_back(x(rng), y(rng));
      false_pair.b.emplace_back(x(rng), y(rng));
    }
    pairs_.push_back(false_pair);
  }
  const std::vector<CameraSupport> support = MeasureCameraSupport(model_, pairs_);
  EXPECT_EQ(support[0].pairs, 8);
  EXPECT_LT(support[0].agreeing_pairs, 4);  // most of its pairs disagree
  EXPECT_GE(support[0].agreeing_matches, 600);
  EXPECT_TRUE(DoubtedCameras(support).empty());
}

TEST_F(CameraSupportTest, ATurnedCameraIsDoubtedAndTheOthersAreNot) {
  // Camera 3 turned by 20 degrees about its own centre: its matches with every other camera
  // now contradict the model.
  ModelImage& wrong = model_.images[3];
  const Eigen::Vector3d centre = wrong.Centre();
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(20 * M_PI / 180, Eigen::Vector3d(0.2, 1, 0.1).normalized()) * wrong.R();
  wrong.q = Eigen::Quaterniond(R);
  wrong.t = -R * centre;
  const std::vector<CameraSupport> support = MeasureCameraSupport(model_, pairs_);
  EXPECT_EQ(DoubtedCameras(support), std::vector<uint32_t>{3});
  EXPECT_EQ(support[2].agreeing_pairs, 0);
  EXPECT_EQ(support[0].agreeing_pairs, 2);  // its pair with camera 3 disagrees
  // Unregistered images' pairs are skipped.
  model_.images.erase(4);
  for (const CameraSupport& s : MeasureCameraSupport(model_, pairs_)) EXPECT_EQ(s.pairs, 2);
}

}  // namespace
}  // namespace loflat
