#include "evaluation/turned_views.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>

namespace loflat {
namespace {

Eigen::Vector2d Project(const SceneCamera& c, const Eigen::Vector3d& X) {
  const Eigen::Vector3d p = c.K * (c.R * X + c.t);
  return p.head<2>() / p.z();
}

// The turned pixel of (u, v) in a width x height image, turned clockwise one step at a time.
Eigen::Vector2d TurnPixel(Eigen::Vector2d uv, int turns, int width, int height) {
  for (int k = 0; k < turns; ++k) {
    uv = Eigen::Vector2d(height - 1 - uv.y(), uv.x());
    std::swap(width, height);
  }
  return uv;
}

SceneCamera ExampleCamera() {
  SceneCamera c;
  c.name = "view.png";
  c.K << 1520.4, 0.7, 302.3, 0, 1525.9, 246.9, 0, 0, 1;
  c.R = Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.3, -1, 0.2).normalized()).toRotationMatrix();
  c.t = Eigen::Vector3d(0.1, -0.05, 0.6);
  return c;
}

TEST(TurnCamera, ProjectsEveryPointWhereTheTurnedImageShowsIt) {
  const SceneCamera camera = ExampleCamera();
  const int width = 640, height = 480;
  for (int turns = 0; turns < 4; ++turns) {
    const SceneCamera turned = TurnCamera(camera, turns, width, height);
    EXPECT_EQ(turned.width, turns % 2 ? height : width);
    EXPECT_EQ(turned.height, turns % 2 ? width : height);
    EXPECT_NEAR((turned.R * turned.R.transpose() - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
    EXPECT_NEAR(turned.R.determinant(), 1, 1e-12);
    for (const Eigen::Vector3d X :
         {Eigen::Vector3d(0.02, 0.01, 0.05), Eigen::Vector3d(-0.05, 0.04, 0.1),
          Eigen::Vector3d(0.0, -0.03, -0.02)}) {
      const Eigen::Vector2d expected = TurnPixel(Project(camera, X), turns, width, height);
      const Eigen::Vector2d got = Project(turned, X);
      EXPECT_NEAR(got.x(), expected.x(), 1e-9) << turns;
      EXPECT_NEAR(got.y(), expected.y(), 1e-9) << turns;
    }
    // The camera centre stays where it was.
    const Eigen::Vector3d centre = -camera.R.transpose() * camera.t;
    EXPECT_NEAR((-turned.R.transpose() * turned.t - centre).norm(), 0, 1e-12);
  }
  EXPECT_THROW(TurnCamera(camera, 4, width, height), std::invalid_argument);
}

TEST(WriteMiddleburyCameras, ReadsBackTheSameCameras) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / "loflat_turned_views_test";
  std::filesystem::create_directories(dir);
  SceneCamera a = ExampleCamera();
  a.K(0, 1) = 0;  // the format's reader takes upper-triangular K, which a turned skew breaks
  const SceneCamera b = TurnCamera(a, 1, 640, 480);
  const std::string par = (dir / "cams_par.txt").string();
  WriteMiddleburyCameras(par, {a, b});
  const std::vector<SceneCamera> read = ReadMiddleburyCameras(par);
  ASSERT_EQ(read.size(), 2u);
  EXPECT_EQ(read[0].name, "view.png");
  EXPECT_EQ(read[0].image_path, (dir / "view.png").string());
  EXPECT_NEAR((read[1].K - b.K).norm(), 0, 1e-12);
  EXPECT_NEAR((read[1].R - b.R).norm(), 0, 1e-12);
  EXPECT_NEAR((read[1].t - b.t).norm(), 0, 1e-15);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace loflat
