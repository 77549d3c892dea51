#include "sfm/model_refinement.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

TEST(AutoRefineRadiusTest, FollowsTheMatchingDownscale) {
  ColmapModel model;
  const auto add_camera = [&](uint32_t id, uint64_t w, uint64_t h) {
    ModelCamera camera;
    camera.camera_id = id;
    camera.width = w;
    camera.height = h;
    model.cameras[id] = camera;
  };
  add_camera(1, 3072, 2048);  // Strecha photos matched at 840: s = 3.66, 1.5 s = 5.49
  EXPECT_EQ(AutoRefineRadius(model, 840), 5);
  EXPECT_EQ(AutoRefineRadius(model, 3072), 2);  // matched at full size: 1.5 -> the floor of 2
  add_camera(2, 2048, 6000);                    // the largest side of any camera counts
  EXPECT_EQ(AutoRefineRadius(model, 1000), 9);
  EXPECT_EQ(AutoRefineRadius(model, 100), 16);  // capped
  ColmapModel small;
  small.cameras[1].width = 640;
  small.cameras[1].height = 480;
  EXPECT_EQ(AutoRefineRadius(small, 840), 2);  // upscaled matching
  EXPECT_THROW(AutoRefineRadius(small, 0), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
