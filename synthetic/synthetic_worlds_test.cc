// The hard-case generators: rooms, object rings and extreme plane views render depth equal to
// independent ray casting, their two views agree pixel for pixel where the geometry says they
// should, and their options (rolls, tilts, ring angles, repeats, shadows) do what they say.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "synthetic/homography_pair.h"
#include "synthetic/object_world.h"
#include "synthetic/plane_world.h"
#include "synthetic/room_world.h"
#include "synthetic/scene_rendering.h"
#include "synthetic/scene_test_util.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;
const cv::Size kSize(160, 120);

// Share of sampled pixels whose rendered depth equals the ray-cast depth (or sky for both).
double DepthAgreement(const PlanarWorld& world, const SceneCameraModel& camera,
                      const cv::Mat& depth) {
  int checked = 0, agree = 0;
  for (int v = 0; v < depth.rows; v += 3) {
    for (int u = 0; u < depth.cols; u += 3) {
      const auto [z, id] = CastRay(world.faces(), camera, u, v);
      const float rendered = depth.at<float>(v, u);
      ++checked;
      agree += id < 0 ? rendered == 0.f : std::abs(rendered - z) < 1e-5 * z;
    }
  }
  return static_cast<double>(agree) / checked;
}

// Median absolute grey difference between view 0 and view 1 at the pixels of view 0 whose
// depth reprojects onto the same surface in view 1 (nearest pixel); also how many there were.
std::pair<double, int> ReprojectionDifference(const SceneCameraModel& c0, const RenderedView& v0,
                                              const SceneCameraModel& c1, const RenderedView& v1) {
  std::vector<double> diffs;
  const cv::Matx33d back = c0.R.t() * c0.K.inv();
  for (int v = 2; v < v0.depth.rows - 2; v += 2) {
    for (int u = 2; u < v0.depth.cols - 2; u += 2) {
      const float z = v0.depth.at<float>(v, u);
      if (!(z > 0)) continue;
      const cv::Vec3d X = c0.Centre() + z * (back * cv::Vec3d(u, v, 1));
      const cv::Vec3d p = Project(c1, X);
      const int x = cvRound(p[0]), y = cvRound(p[1]);
      if (p[2] <= 0 || x < 2 || y < 2 || x >= v1.depth.cols - 2 || y >= v1.depth.rows - 2) continue;
      const float z1 = v1.depth.at<float>(y, x);
      if (!(z1 > 0) || std::abs(z1 - p[2]) > 1e-3 * p[2]) continue;
      diffs.push_back(std::abs(v0.image.at<uchar>(v, u) - v1.image.at<uchar>(y, x)));
    }
  }
  if (diffs.empty()) return {255.0, 0};
  std::nth_element(diffs.begin(), diffs.begin() + diffs.size() / 2, diffs.end());
  return {diffs[diffs.size() / 2], static_cast<int>(diffs.size())};
}

// The camera's roll about its axis, degrees, for LookAt cameras (world up +z).
double RollDeg(const SceneCameraModel& c) {
  return std::atan2(c.R(0, 2), -c.R(1, 2)) * 180 / kPi;
}

TEST(RoomWorld, RendersExactDepthAndConsistentViewsInsideTheRoom) {
  for (const uint64_t seed : {1u, 2u, 3u}) {
    const Room room = RandomRoom(seed, RoomOptions{}, {});
    EXPECT_GE(room.width, 3);
    EXPECT_LE(room.depth, 8);
    ASSERT_FALSE(room.world.lighting().lamps.empty());
    EXPECT_TRUE(room.world.lighting().shadows);
    std::mt19937 rng(seed);
    const CameraPair pair = SampleCameraPair(room.world, RoomCameraOptions(room, kSize), rng);
    for (const SceneCameraModel* c : {&pair.camera0, &pair.camera1}) {
      const cv::Vec3d centre = c->Centre();
      EXPECT_LT(std::abs(centre[0]), room.width / 2);
      EXPECT_LT(std::abs(centre[1]), room.depth / 2);
      EXPECT_GT(centre[2], 0);
      EXPECT_LT(centre[2], room.height);
    }
    EXPECT_LE(RotationAngleDeg(pair.camera0, pair.camera1), 70 + 1e-9);
    RenderOptions lit;
    lit.lighting = &room.world.lighting();
    const RenderedView v0 = room.world.Render(pair.camera0, lit);
    const RenderedView v1 = room.world.Render(pair.camera1, lit);
    // A closed room: every pixel sees a surface, and the depth is the ray-cast one.
    EXPECT_EQ(cv::countNonZero(v0.depth > 0), kSize.area());
    EXPECT_GT(DepthAgreement(room.world, pair.camera0, v0.depth), 0.99);
    // Lighting depends on the surface point only, so corresponding pixels agree.
    const auto [median, count] = ReprojectionDifference(pair.camera0, v0, pair.camera1, v1);
    EXPECT_GT(count, 200);
    EXPECT_LE(median, 6) << "seed " << seed;
  }
}

TEST(RoomWorld, DeterministicPerSeed) {
  const Room a = RandomRoom(7, RoomOptions{}, {}), b = RandomRoom(7, RoomOptions{}, {});
  const Room c = RandomRoom(8, RoomOptions{}, {});
  ASSERT_EQ(a.world.faces().size(), b.world.faces().size());
  const SceneCameraModel cam =
      SceneCameraModel::LookAt(Intrinsics(100, {79.5, 59.5}), kSize, {0.3, -0.4, 1.5}, {1, 1, 1});
  RenderOptions lit;
  lit.lighting = &a.world.lighting();
  const cv::Mat ia = a.world.Render(cam, lit).image, ib = b.world.Render(cam, lit).image;
  EXPECT_EQ(cv::norm(ia, ib, cv::NORM_INF), 0);
  EXPECT_NE(a.width, c.width);
  EXPECT_THROW(RandomRoom(1,
                          [] {
                            RoomOptions o;
                            o.width_min = 0.5;
                            return o;
                          }(),
                          {}),
               std::invalid_argument);
}

TEST(Lighting, BoxesCastShadowsFromLampsAndTheSun) {
  // Ground z = 0, a 1 m cube at the origin, a lamp at (-2, 0, 2): (1.5, 0, 0) lies in the
  // cube's shadow, (1.5, 2, 0) does not.
  std::vector<PlanarFace> faces(1);
  faces[0].origin = {-10, -10, 0};
  faces[0].axis_u = {1, 0, 0};
  faces[0].axis_v = {0, 1, 0};
  faces[0].width = faces[0].height = 20;
  const cv::Mat white(8, 8, CV_8UC1, cv::Scalar(200));
  const SceneBox cube{{0, 0, 0.5}, {0.5, 0.5, 0.5}, 0.3};
  Lighting lamp;
  lamp.ambient = 0.2;
  lamp.sun = {0, 0, 0};
  lamp.sun_strength = 0;
  lamp.lamps = {{{-2, 0, 2}, 1.0, 3.0}};
  lamp.shadows = true;
  const PlanarWorld world(faces, {white}, {cube}, {}, lamp);
  const SceneCameraModel cam =
      SceneCameraModel::LookAt(Intrinsics(120, {79.5, 59.5}), kSize, {1.5, -4, 4}, {1.5, 1, 0});
  Lighting no_shadows = lamp;
  no_shadows.shadows = false;
  RenderOptions with, without;
  with.lighting = &lamp;
  without.lighting = &no_shadows;
  const cv::Mat a = world.Render(cam, with).image, b = world.Render(cam, without).image;
  const auto pixel = [&](const cv::Vec3d& X) {
    const cv::Vec3d p = Project(cam, X);
    return cv::Point(cvRound(p[0]), cvRound(p[1]));
  };
  const cv::Point shadowed = pixel({1.5, 0, 0}), lit = pixel({1.5, 2, 0});
  // In the shadow only the ambient term is left: 200 * 0.2 = 40 grey levels.
  EXPECT_NEAR(a.at<uchar>(shadowed), 40, 1);
  EXPECT_GT(b.at<uchar>(shadowed), 60);
  EXPECT_EQ(a.at<uchar>(lit), b.at<uchar>(lit));
  // The ray-box test on its own: the segment from (1.5, 0, 0) to the lamp enters the cube.
  const cv::Vec3d from(1.5, 0, 0), to = cv::Vec3d(-2, 0, 2) - from;
  EXPECT_LT(RayBoxEntry(cube, from, to / cv::norm(to), 1e-3, cv::norm(to)), cv::norm(to));
  EXPECT_EQ(RayBoxEntry(cube, {1.5, 2, 0}, {0, 0, 1}, 1e-3, 10), kInf);
  EXPECT_NEAR(RayBoxEntry({{0, 0, 0}, {1, 1, 1}, 0}, {-3, 0, 0}, {1, 0, 0}, 0, 10), 2, 1e-12);
}

TEST(ObjectWorld, RingPairsAreUpTo90DegreesApartAndExact) {
  double widest = 0;
  for (uint64_t seed = 1; seed <= 12; ++seed) {
    const ObjectWorld scene = RandomObjectWorld(seed, ObjectWorldOptions{}, {});
    std::mt19937 rng(seed);
    const CameraPair pair =
        SampleCameraPair(scene.world, ObjectRingCameraOptions(scene, kSize), rng);
    const double angle = RotationAngleDeg(pair.camera0, pair.camera1);
    EXPECT_LE(angle, 90 + 1e-9);
    widest = std::max(widest, angle);
    if (seed <= 2) {
      RenderOptions lit;
      lit.lighting = &scene.world.lighting();
      const RenderedView v0 = scene.world.Render(pair.camera0, lit);
      const RenderedView v1 = scene.world.Render(pair.camera1, lit);
      EXPECT_GT(DepthAgreement(scene.world, pair.camera0, v0.depth), 0.99);
      const auto [median, count] = ReprojectionDifference(pair.camera0, v0, pair.camera1, v1);
      EXPECT_GT(count, 200);
      EXPECT_LE(median, 6);
    }
  }
  EXPECT_GT(widest, 55);
}

TEST(ObjectWorld, RepeatedObjectsAreIdenticalCopies) {
  ObjectWorldOptions o;
  o.min_objects = o.max_objects = 2;
  o.repeat_probability = 1;
  const ObjectWorld scene = RandomObjectWorld(3, o, {});
  const std::vector<PlanarFace>& f = scene.world.faces();
  // 9 ground tiles, 4 walls, then the object's 5 faces and their copy.
  ASSERT_EQ(f.size(), 9u + 4u + 10u);
  const cv::Vec3d shift = f[18].origin - f[13].origin;
  EXPECT_GT(cv::norm(shift), 0.1);
  for (int k = 0; k < 5; ++k) {
    EXPECT_EQ(f[18 + k].texture, f[13 + k].texture);
    EXPECT_EQ(f[18 + k].texture_offset, f[13 + k].texture_offset);
    EXPECT_LT(cv::norm(f[18 + k].origin - f[13 + k].origin - shift), 1e-12);
  }
  EXPECT_EQ(scene.world.boxes().size(), 2u);
}

TEST(PlaneWorld, TiltsReach80DegreesAndTheViewsAgree) {
  PlanePairOptions o;
  o.size = kSize;
  o.min_tilt1_deg = 20;
  o.max_tilt1_deg = 80;
  double steepest = 0;
  for (uint64_t seed = 1; seed <= 16; ++seed) {
    const PlanePair p = RandomPlanePair(seed, o, {});
    EXPECT_GE(p.tilt1_deg, 20);
    EXPECT_LE(p.tilt1_deg, 80);
    EXPECT_GE(p.overlap, o.min_overlap);
    // The camera's axis makes the drawn angle with the wall's normal (+y).
    const cv::Vec3d axis(p.camera1.R(2, 0), p.camera1.R(2, 1), p.camera1.R(2, 2));
    EXPECT_LT(std::abs(std::acos(axis[1]) * 180 / kPi - p.tilt1_deg), 12);
    steepest = std::max(steepest, p.tilt1_deg);
    if (seed <= 3) {
      const RenderedView v0 = p.world.Render(p.camera0), v1 = p.world.Render(p.camera1);
      EXPECT_GT(DepthAgreement(p.world, p.camera0, v0.depth), 0.99);
      EXPECT_GT(DepthAgreement(p.world, p.camera1, v1.depth), 0.99);
    }
  }
  EXPECT_GT(steepest, 65);
}

TEST(CameraRolls, LargeRollsTurnViewsAnyWayAndDefaultsStayUpright) {
  const PlanarWorld world = PlanarWorld::Random(3,
                                                [] {
                                                  WorldOptions w;
                                                  w.procedural_count = 2;
                                                  w.procedural_size = {64, 64};
                                                  return w;
                                                }(),
                                                {});
  PairCameraOptions upright;
  upright.size = {80, 60};
  PairCameraOptions turned = upright;
  turned.large_roll_probability = 1;
  double largest = 0;
  std::mt19937 rng_a(4), rng_b(4);
  for (int i = 0; i < 8; ++i) {
    const CameraPair a = SampleCameraPair(world, upright, rng_a);
    EXPECT_LE(std::abs(RollDeg(a.camera0)), upright.max_roll_deg + 1e-6);
    const CameraPair b = SampleCameraPair(world, turned, rng_b);
    largest = std::max({largest, std::abs(RollDeg(b.camera0)), std::abs(RollDeg(b.camera1))});
  }
  EXPECT_GT(largest, 100);
}

TEST(HomographyRotation, LargeRotationProbabilityTurnsUpTo180Degrees) {
  HomographySampling s;
  s.max_rotation_deg = 30;
  s.max_tilt = 0;
  s.min_scale = s.max_scale = 1;
  s.max_translation = 0;
  s.min_overlap = 0;
  s.min_valid_fraction = 0;
  s.large_rotation_probability = 1;
  std::mt19937 rng(2);
  double largest = 0;
  for (int i = 0; i < 20; ++i) {
    const cv::Matx33d H = SampleHomography({320, 240}, {320, 240}, s, rng);
    largest = std::max(largest, std::abs(std::atan2(H(1, 0), H(0, 0))) * 180 / kPi);
  }
  EXPECT_GT(largest, 120);
}

TEST(Photometric, VignettingDarkensCornersAndExposureScales) {
  const cv::Mat flat(60, 80, CV_8UC1, cv::Scalar(160));
  PhotometricAugmentation none;
  none.gamma_probability = none.contrast_probability = none.brightness_probability = 0;
  none.blur_probability = none.noise_probability = none.jpeg_probability = 0;
  PhotometricAugmentation vignette = none;
  vignette.vignette_probability = 1;
  vignette.vignette_max = 0.6;
  std::mt19937 rng(3);
  const cv::Mat v = ApplyPhotometric(flat, vignette, rng);
  EXPECT_NEAR(v.at<uchar>(30, 40), 160, 1);
  EXPECT_LT(v.at<uchar>(0, 0), v.at<uchar>(30, 40));
  PhotometricAugmentation exposure = none;
  exposure.exposure_probability = 1;
  exposure.exposure_min = exposure.exposure_max = 0.5;
  EXPECT_EQ(ApplyPhotometric(flat, exposure, rng).at<uchar>(10, 10), 80);
  exposure.vignette_max = 1.5;
  EXPECT_THROW(ApplyPhotometric(flat, exposure, rng), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
