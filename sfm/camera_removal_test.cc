#include "sfm/camera_removal.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <sstream>

#include "common/subprocess.h"
#include "sfm/colmap_model.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

TEST(ShouldRemoveDoubted, OnlyAMinorityOfAtMostAThird) {
  EXPECT_FALSE(ShouldRemoveDoubted(0, 10));
  EXPECT_TRUE(ShouldRemoveDoubted(1, 3));
  EXPECT_TRUE(ShouldRemoveDoubted(3, 9));
  EXPECT_FALSE(ShouldRemoveDoubted(4, 11));  // 36%: the matches are suspect, not the cameras
  EXPECT_FALSE(ShouldRemoveDoubted(2, 2));
  EXPECT_FALSE(ShouldRemoveDoubted(11, 11));
}

// Four cameras on a line looking down +z at a grid of points seen by all of them.
ColmapModel FourCameraModel() {
  ColmapModel model;
  model.cameras[1] = {1, 0, "SIMPLE_PINHOLE", 640, 480, {500.0, 320.0, 240.0}};
  for (uint32_t id = 1; id <= 4; ++id) {
    ModelImage image;
    image.image_id = id;
    image.camera_id = 1;
    image.name = "view" + std::to_string(id) + ".png";
    image.t = Eigen::Vector3d(-0.2 * id, 0.0, 0.0);
    model.images[id] = image;
  }
  uint64_t point_id = 1;
  for (int gx = -2; gx <= 2; ++gx) {
    for (int gy = -2; gy <= 2; ++gy) {
      ModelPoint3D point;
      point.id = point_id;
      point.xyz = Eigen::Vector3d(0.5 * gx, 0.5 * gy, 5.0);
      point.error = 0.0;
      for (auto& [id, image] : model.images) {
        const Eigen::Vector3d x = image.R() * point.xyz + image.t;
        image.points2D.push_back(ProjectToPixel(model.cameras[1], x));
        image.point3D_ids.push_back(point_id);
        point.track.push_back({id, static_cast<uint32_t>(image.points2D.size() - 1)});
      }
      model.points[point_id++] = point;
    }
  }
  return model;
}

TEST(RemoveCameras, ColmapsImageDeleterDropsTheNamedCamerasAndKeepsTheOriginal) {
  if (!ProgramExists("colmap")) GTEST_SKIP() << "colmap is not on PATH";
  const fs::path dir = fs::temp_directory_path() / ("loflat_removal_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const fs::path model_dir = dir / "sparse" / "0";
  WriteColmapModelBinary(FourCameraModel(), model_dir.string());
  std::ostringstream progress;
  const CameraRemoval removal =
      RemoveCameras(ColmapSettings(), model_dir.string(), {"view3.png"}, dir.string(),
                    (dir / "colmap.log").string(), progress);
  ASSERT_TRUE(removal.failed_step.empty()) << progress.str();
  EXPECT_EQ(removal.removed, std::vector<std::string>{"view3.png"});
  EXPECT_EQ(removal.kept_dir, model_dir.string() + "_with_doubted");

  const ColmapModel cleaned = ReadColmapModel(model_dir.string());
  ASSERT_EQ(cleaned.images.size(), 3u);
  for (const auto& [id, image] : cleaned.images) EXPECT_NE(image.name, "view3.png");
  EXPECT_EQ(cleaned.points.size(), 25u);  // every point is still seen by three cameras
  for (const auto& [id, point] : cleaned.points) {
    EXPECT_EQ(point.track.size(), 3u);
    for (const auto& [image_id, idx] : point.track) EXPECT_NE(image_id, 3u);
  }
  const ColmapModel kept = ReadColmapModel(removal.kept_dir);
  EXPECT_EQ(kept.images.size(), 4u);
  EXPECT_FALSE(fs::exists(dir / "camera_removal"));
  // ListModels does not take the kept model for a second one.
  EXPECT_EQ(ListModels((dir / "sparse").string()), std::vector<std::string>{model_dir.string()});
  fs::remove_all(dir);
}

TEST(RemoveCameras, AFailedDeleterLeavesTheModelAsItWas) {
  const fs::path dir =
      fs::temp_directory_path() / ("loflat_removal_fail_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const fs::path model_dir = dir / "sparse" / "0";
  WriteColmapModelBinary(FourCameraModel(), model_dir.string());
  ColmapSettings settings;
  settings.colmap = "false";  // exits 1 whatever it is given
  std::ostringstream progress;
  const CameraRemoval removal =
      RemoveCameras(settings, model_dir.string(), {"view3.png"}, dir.string(),
                    (dir / "colmap.log").string(), progress);
  EXPECT_EQ(removal.failed_step, "image_deleter");
  EXPECT_TRUE(removal.removed.empty());
  EXPECT_EQ(ReadColmapModel(model_dir.string()).images.size(), 4u);
  EXPECT_FALSE(fs::exists(model_dir.string() + "_with_doubted"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace loflat
