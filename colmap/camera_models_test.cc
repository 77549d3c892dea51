#include "colmap/camera_models.h"

#include <gtest/gtest.h>

#include <set>

namespace loflat {
namespace {

TEST(CameraModelsTest, ElevenModelsWithColmapIdsAndParameterCounts) {
  // src/base/camera_models.h@3.8: id, name, number of parameters.
  const std::vector<std::tuple<int, std::string, size_t>> expected = {
      {0, "SIMPLE_PINHOLE", 3},
      {1, "PINHOLE", 4},
      {2, "SIMPLE_RADIAL", 4},
      {3, "RADIAL", 5},
      {4, "OPENCV", 8},
      {5, "OPENCV_FISHEYE", 8},
      {6, "FULL_OPENCV", 12},
      {7, "FOV", 5},
      {8, "SIMPLE_RADIAL_FISHEYE", 4},
      {9, "RADIAL_FISHEYE", 5},
      {10, "THIN_PRISM_FISHEYE", 12}};
  ASSERT_EQ(CameraModels().size(), expected.size());
  for (const auto& [id, name, num_params] : expected) {
    const CameraModelInfo& by_name = CameraModelByName(name);
    EXPECT_EQ(by_name.id, id);
    EXPECT_EQ(by_name.num_params(), num_params) << name;
    EXPECT_EQ(&CameraModelById(id), &by_name);
    // Focal, principal point and extra indices partition the parameters.
    std::set<int> all;
    for (int i : by_name.focal_length_idxs) all.insert(i);
    for (int i : by_name.principal_point_idxs) all.insert(i);
    for (int i : by_name.extra_params_idxs) all.insert(i);
    EXPECT_EQ(all.size(), num_params) << name;
  }
  EXPECT_EQ(CameraModelByName("OPENCV").ParamsInfo(), "fx, fy, cx, cy, k1, k2, p1, p2");
  EXPECT_EQ(CameraModelByName("THIN_PRISM_FISHEYE").ParamsInfo(),
            "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1");
  EXPECT_EQ(CameraModelByName("OPENCV_FISHEYE").ParamsInfo(), "fx, fy, cx, cy, k1, k2, k3, k4");
}

TEST(CameraModelsTest, UnknownModelsAreRefusedWithTheValidNames) {
  try {
    CameraModelByName("simple_radial");
    FAIL() << "lower-case name accepted";
  } catch (const std::invalid_argument& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("'simple_radial'"), std::string::npos) << message;
    EXPECT_NE(message.find("SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL"), std::string::npos);
    EXPECT_NE(message.find("THIN_PRISM_FISHEYE"), std::string::npos);
  }
  EXPECT_THROW(CameraModelById(11), std::invalid_argument);
  EXPECT_THROW(CameraModelById(-1), std::invalid_argument);
}

TEST(CameraModelsTest, InitialParamsAsColmap) {
  EXPECT_EQ(InitialCameraParams(CameraModelByName("SIMPLE_RADIAL"), 768, 640, 480),
            (std::vector<double>{768, 320, 240, 0}));
  EXPECT_EQ(InitialCameraParams(CameraModelByName("SIMPLE_PINHOLE"), 100, 641, 481),
            (std::vector<double>{100, 320.5, 240.5}));
  EXPECT_EQ(InitialCameraParams(CameraModelByName("OPENCV"), 768, 640, 480),
            (std::vector<double>{768, 768, 320, 240, 0, 0, 0, 0}));
  EXPECT_EQ(InitialCameraParams(CameraModelByName("RADIAL_FISHEYE"), 50, 10, 20),
            (std::vector<double>{50, 5, 10, 0, 0}));
  // Measured with colmap feature_extractor 3.8 (--ImageReader.camera_model FOV, 640x480 PNG).
  EXPECT_EQ(InitialCameraParams(CameraModelByName("FOV"), 768, 640, 480),
            (std::vector<double>{768, 768, 320, 240, 0.01}));
  const std::vector<double> full = InitialCameraParams(CameraModelByName("FULL_OPENCV"), 1, 2, 4);
  EXPECT_EQ(full, (std::vector<double>{1, 1, 1, 2, 0, 0, 0, 0, 0, 0, 0, 0}));
}

}  // namespace
}  // namespace loflat
