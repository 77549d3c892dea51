// Rendering of piecewise-planar worlds, checked against independent ray casting, reprojection
// between views, a hand-made occlusion and a minified checkerboard.
#include "synthetic/scene_rendering.h"
#include "synthetic/scene_test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <opencv2/imgproc.hpp>

namespace loflat {
namespace {

cv::Mat Checkerboard(int size, int cell) {
  cv::Mat m(size, size, CV_8UC1);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) m.at<uchar>(y, x) = ((x / cell + y / cell) % 2) ? 255 : 0;
  }
  return m;
}

PlanarFace Rect(cv::Vec3d origin, cv::Vec3d u, cv::Vec3d v, double w, double h, int texture) {
  PlanarFace f;
  f.origin = origin;
  f.axis_u = u;
  f.axis_v = v;
  f.width = w;
  f.height = h;
  f.texture = texture;
  return f;
}

WorldOptions SmallWorld() {
  WorldOptions o;
  o.procedural_count = 4;
  o.procedural_size = {128, 128};
  return o;
}

TEST(SceneCamera, LookAtAndScaling) {
  const cv::Matx33d K = Intrinsics(300, {159.5, 119.5});
  const SceneCameraModel c =
      SceneCameraModel::LookAt(K, {320, 240}, {5, -3, 2}, {0.5, 1, 0.7}, 0.2);
  const cv::Vec3d p = Project(c, {0.5, 1, 0.7});
  EXPECT_NEAR(p[0], 159.5, 1e-9);
  EXPECT_NEAR(p[1], 119.5, 1e-9);
  EXPECT_NEAR(cv::norm(c.Centre() - cv::Vec3d(5, -3, 2)), 0, 1e-12);
  EXPECT_NEAR(cv::determinant(c.R), 1.0, 1e-12);
  EXPECT_LT(cv::norm(c.R * c.R.t() - cv::Matx33d::eye()), 1e-12);
  // Without roll, world up (+z) projects upwards in the image (smaller y).
  const SceneCameraModel flat = SceneCameraModel::LookAt(K, {320, 240}, {5, 0, 1}, {0, 0, 1});
  EXPECT_LT(Project(flat, {0, 0, 2})[1], 119.5);
  // Half resolution: pixel p becomes (p + 0.5) / 2 - 0.5.
  const cv::Vec3d X(1, 2, 0.3);
  const cv::Vec3d full = Project(c, X), half = Project(c.Scaled(0.5), X);
  EXPECT_NEAR(half[0], (full[0] + 0.5) / 2 - 0.5, 1e-9);
  EXPECT_NEAR(half[1], (full[1] + 0.5) / 2 - 0.5, 1e-9);
  EXPECT_EQ(c.Scaled(0.5).size, cv::Size(160, 120));
  EXPECT_THROW(SceneCameraModel::LookAt(K, {320, 240}, {0, 0, 5}, {0, 0, 0}),
               std::invalid_argument);
}

TEST(SceneRendering, DepthEqualsIndependentRayCasting) {
  const PlanarWorld world = PlanarWorld::Random(3, SmallWorld(), {});
  std::mt19937 rng(11);
  PairCameraOptions po;
  po.size = {160, 120};
  const CameraPair pair = SampleCameraPair(world, po, rng);
  const RenderedView view = world.Render(pair.camera0);
  ASSERT_EQ(view.depth.type(), CV_32F);
  ASSERT_EQ(view.image.type(), CV_8UC3);
  int checked = 0, agree = 0, surfaces = 0;
  for (int v = 0; v < 120; v += 3) {
    for (int u = 0; u < 160; u += 3) {
      const auto [depth, id] = CastRay(world.faces(), pair.camera0, u, v);
      const float rendered = view.depth.at<float>(v, u);
      ++checked;
      if (id < 0) {
        agree += rendered == 0.f && view.face_id.at<int>(v, u) == -1;
        continue;
      }
      ++surfaces;
      // Pixels exactly on an edge between faces may go either way; depth must still agree
      // unless the edge is a depth discontinuity.
      agree += std::abs(rendered - depth) < 1e-5 * depth;
    }
  }
  EXPECT_GT(surfaces, checked / 2);
  EXPECT_GE(agree, checked - 2) << "of " << checked;
}

TEST(SceneRendering, ReprojectedPixelsShowTheSameTexture) {
  const PlanarWorld world = PlanarWorld::Random(5, SmallWorld(), {});
  std::mt19937 rng(5);
  PairCameraOptions po;
  po.size = {320, 240};
  po.max_rotation_deg = 40;
  const CameraPair pair = SampleCameraPair(world, po, rng);
  const RenderedView a = world.Render(pair.camera0), b = world.Render(pair.camera1);
  cv::Mat grey_a, grey_b;
  cv::cvtColor(a.image, grey_a, cv::COLOR_BGR2GRAY);
  cv::cvtColor(b.image, grey_b, cv::COLOR_BGR2GRAY);
  cv::Matx33d R;
  cv::Vec3d t;
  RelativePose(pair.camera0, pair.camera1, R, t);
  // Median |A(p) - B(warp(p))| over co-visible pixels, for the true pose and a wrong one.
  const auto median_difference = [&](const cv::Vec3d& t_used) {
    std::vector<double> diffs;
    cv::Mat map_x(240, 320, CV_32F, cv::Scalar(-100)), map_y(240, 320, CV_32F, cv::Scalar(-100));
    for (int v = 2; v < 238; ++v) {
      for (int u = 2; u < 318; ++u) {
        const float d = a.depth.at<float>(v, u);
        if (d <= 0) continue;
        const cv::Vec3d X1 = R * (d * (pair.camera0.K.inv() * cv::Vec3d(u, v, 1))) + t_used;
        const cv::Vec3d p = pair.camera1.K * X1;
        const double x = p[0] / p[2], y = p[1] / p[2];
        if (!(x > 1 && y > 1 && x < 318 && y < 238)) continue;
        const float d1 = b.depth.at<float>(cvRound(y), cvRound(x));
        if (d1 <= 0 || std::abs(d1 - X1[2]) > 0.02 * d1) continue;  // occluded
        map_x.at<float>(v, u) = static_cast<float>(x);
        map_y.at<float>(v, u) = static_cast<float>(y);
      }
    }
    cv::Mat warped;
    cv::remap(grey_b, warped, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
    for (int v = 0; v < 240; ++v) {
      for (int u = 0; u < 320; ++u) {
        if (map_x.at<float>(v, u) < 0) continue;
        diffs.push_back(std::abs(warped.at<uchar>(v, u) - grey_a.at<uchar>(v, u)));
      }
    }
    EXPECT_GT(diffs.size(), 320u * 240u / 10);
    std::nth_element(diffs.begin(), diffs.begin() + diffs.size() / 2, diffs.end());
    return diffs[diffs.size() / 2];
  };
  const double good = median_difference(t);
  const double wrong = median_difference(t + cv::Vec3d(0.15, 0, 0));
  EXPECT_LT(good, 5.0);
  EXPECT_GT(wrong, 2 * good + 3);
}

TEST(SceneRendering, NearerBoxOccludesWall) {
  const cv::Mat grey(64, 64, CV_8UC1, cv::Scalar(100)), bright(64, 64, CV_8UC1, cv::Scalar(200));
  // Camera at the origin looking along +y (world); a wall at y = 10, a square at y = 5.
  std::vector<PlanarFace> faces = {Rect({-20, 10, 20}, {1, 0, 0}, {0, 0, -1}, 40, 40, 0),
                                   Rect({-1, 5, 1}, {1, 0, 0}, {0, 0, -1}, 2, 2, 1)};
  faces[1].shade = 0.5;  // 100 grey levels, so colour alone does not tell the faces apart
  const PlanarWorld world(faces, {grey, bright});
  const SceneCameraModel cam =
      SceneCameraModel::LookAt(Intrinsics(100, {49.5, 49.5}), {100, 100}, {0, 0, 0}, {0, 1, 0});
  const RenderedView view = world.Render(cam);
  EXPECT_EQ(view.image.type(), CV_8UC1);
  // The square spans +-1 m at 5 m: +-20 px about the centre.
  EXPECT_NEAR(view.depth.at<float>(50, 50), 5.0, 1e-5);
  EXPECT_EQ(view.face_id.at<int>(50, 50), 1);
  EXPECT_NEAR(view.depth.at<float>(50, 80), 10.0, 1e-5);
  EXPECT_EQ(view.face_id.at<int>(50, 80), 0);
  EXPECT_EQ(view.face_id.at<int>(50, 68), 1);
  EXPECT_EQ(view.face_id.at<int>(50, 71), 0);
  // Swapping the face order must not change who wins.
  std::swap(faces[0], faces[1]);
  faces[0].texture = 1;
  faces[1].texture = 0;
  const RenderedView swapped = PlanarWorld(faces, {grey, bright}).Render(cam);
  EXPECT_EQ(cv::norm(view.depth, swapped.depth, cv::NORM_INF), 0.0);
  // Off-axis depth is along the optical axis, not the ray length.
  EXPECT_NEAR(view.depth.at<float>(50, 95), 10.0, 1e-5);
}

TEST(SceneRendering, MinifiedCheckerboardIsNotAliased) {
  // A 1-texel checkerboard seen from far away averages to grey; point sampling would show
  // black and white noise.
  const cv::Mat board = Checkerboard(256, 1);
  PlanarFace f = Rect({-10, 20, 5}, {1, 0, 0}, {0, 0, -1}, 20, 10, 0);
  f.texels_per_metre = 200;  // at 20 m and focal 100: about 40 texels per pixel
  const PlanarWorld world({f}, {board});
  const SceneCameraModel cam =
      SceneCameraModel::LookAt(Intrinsics(100, {49.5, 49.5}), {100, 100}, {0, 0, 0}, {0, 1, 0});
  const cv::Mat centre = world.Render(cam).image(cv::Rect(30, 30, 40, 40));
  cv::Scalar mean, stddev;
  cv::meanStdDev(centre, mean, stddev);
  EXPECT_NEAR(mean[0], 127.5, 6.0);
  EXPECT_LT(stddev[0], 8.0);
  // A grazing view of the ground (strong anisotropy) stays smooth too.
  PlanarFace ground = Rect({-50, 0, 0}, {1, 0, 0}, {0, 1, 0}, 100, 100, 0);
  ground.texels_per_metre = 64;
  const SceneCameraModel low =
      SceneCameraModel::LookAt(Intrinsics(100, {49.5, 49.5}), {100, 100}, {0, 0, 1}, {0, 30, 0});
  const cv::Mat far_ground =
      PlanarWorld({ground}, {board}).Render(low).image(cv::Rect(10, 55, 80, 20));
  cv::meanStdDev(far_ground, mean, stddev);
  EXPECT_NEAR(mean[0], 127.5, 10.0);
  EXPECT_LT(stddev[0], 20.0);
}

TEST(SceneRendering, DeterministicForASeed) {
  const PlanarWorld a = PlanarWorld::Random(9, SmallWorld(), {});
  const PlanarWorld b = PlanarWorld::Random(9, SmallWorld(), {});
  const PlanarWorld c = PlanarWorld::Random(10, SmallWorld(), {});
  std::mt19937 r1(4), r2(4);
  PairCameraOptions po;
  po.size = {96, 72};
  const CameraPair p1 = SampleCameraPair(a, po, r1), p2 = SampleCameraPair(b, po, r2);
  EXPECT_EQ(cv::norm(p1.camera1.R - p2.camera1.R), 0.0);
  const RenderedView va = a.Render(p1.camera1), vb = b.Render(p2.camera1),
                     vc = c.Render(p1.camera1);
  EXPECT_EQ(cv::norm(va.image, vb.image, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(va.depth, vb.depth, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(va.image, vc.image, cv::NORM_L1), 0.0);
  std::mt19937 n1(1), n2(1);
  EXPECT_EQ(cv::norm(ApplyViewPhotometric(va.image, {}, n1), ApplyViewPhotometric(va.image, {}, n2),
                     cv::NORM_INF),
            0.0);
}

TEST(SceneRendering, PairCamerasRespectTheBaselineOptions) {
  const PlanarWorld world = PlanarWorld::Random(21, SmallWorld(), {});
  PairCameraOptions po;
  po.size = {160, 120};
  po.max_rotation_deg = 50;
  po.min_overlap = 0.25;
  std::mt19937 rng(2);
  double largest = 0;
  for (int i = 0; i < 6; ++i) {
    const CameraPair pair = SampleCameraPair(world, po, rng);
    const double angle = RotationAngleDeg(pair.camera0, pair.camera1);
    EXPECT_LE(angle, 50.0 + 1e-9);
    largest = std::max(largest, angle);
    EXPECT_GE(pair.overlap, 0.25);
    EXPECT_TRUE(world.IsFreeViewpoint(pair.camera0.Centre()));
    // Full-resolution co-visibility agrees with the quarter-resolution estimate.
    const cv::Mat d0 = world.Render(pair.camera0).depth, d1 = world.Render(pair.camera1).depth;
    EXPECT_GT(CovisibleFraction(d0, pair.camera0, d1, pair.camera1), 0.8 * pair.overlap);
    const double f = pair.camera0.K(0, 0) / 160;
    EXPECT_TRUE(f >= 0.7 && f <= 1.5) << f;
  }
  EXPECT_GT(largest, 10.0);  // not all near-identical views
}

TEST(SceneRendering, OrbitCamerasLookAtTheTarget) {
  const PlanarWorld world = PlanarWorld::Random(1, SmallWorld(), {});
  OrbitOptions o;
  o.views = 5;
  o.size = {200, 150};
  o.step_deg = 12;
  const std::vector<SceneCameraModel> cams = OrbitCameras(world, o);
  ASSERT_EQ(cams.size(), 5u);
  for (size_t i = 0; i < cams.size(); ++i) {
    const cv::Vec3d p = Project(cams[i], o.target);
    EXPECT_NEAR(p[0], 99.5, 1e-9);
    EXPECT_NEAR(p[1], 74.5, 1e-9);
    if (i > 0) {
      EXPECT_NEAR(RotationAngleDeg(cams[i - 1], cams[i]), 12.0, 0.5);
    }
  }
  o.radius = 100;  // beyond the walls
  EXPECT_THROW(OrbitCameras(world, o), std::runtime_error);
}

TEST(SceneRendering, PhotographTexturesAndGreyWorlds) {
  TexturePool pool;
  cv::Mat photo(300, 400, CV_8UC3);
  cv::randu(photo, 0, 255);
  pool.photos = {photo};
  WorldOptions o = SmallWorld();
  o.grey = true;
  const PlanarWorld world = PlanarWorld::Random(2, o, pool);
  EXPECT_EQ(world.channels(), 1);
  const SceneCameraModel cam =
      SceneCameraModel::LookAt(Intrinsics(80, {39.5, 29.5}), {80, 60}, {8, 0, 2}, {0, 0, 1});
  EXPECT_EQ(world.Render(cam).image.type(), CV_8UC1);
  EXPECT_THROW(PlanarWorld::Random(
                   2,
                   [] {
                     WorldOptions bad;
                     bad.min_walls = 5;
                     bad.max_walls = 2;
                     return bad;
                   }(),
                   pool),
               std::invalid_argument);
}

}  // namespace
}  // namespace loflat
