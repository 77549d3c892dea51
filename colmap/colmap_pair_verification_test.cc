#include "colmap/colmap_pair_verification.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "colmap/camera_models.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

bool Contains(const std::vector<std::string>& argv, const std::string& option,
              const std::string& value) {
  for (size_t i = 0; i + 1 < argv.size(); ++i) {
    if (argv[i] == option && argv[i + 1] == value) return true;
  }
  return false;
}

TEST(MatchesImporterCommand, PassesTheVerificationSettingsOnTheCpu) {
  VerificationOptions v;
  v.max_error_px = 2.5;
  v.confidence = 0.99;
  v.max_iterations = 500;
  v.min_inlier_ratio = 0.2;
  v.min_num_inliers = 30;
  const auto argv = MatchesImporterCommand("/opt/colmap", "w/db.db", "w/list.txt", 3, v);
  EXPECT_EQ(argv[0], "/opt/colmap");
  EXPECT_EQ(argv[1], "matches_importer");
  EXPECT_TRUE(Contains(argv, "--database_path", "w/db.db"));
  EXPECT_TRUE(Contains(argv, "--match_list_path", "w/list.txt"));
  EXPECT_TRUE(Contains(argv, "--match_type", "pairs"));
  EXPECT_TRUE(Contains(argv, "--SiftMatching.use_gpu", "0"));
  EXPECT_TRUE(Contains(argv, "--SiftMatching.num_threads", "3"));
  EXPECT_TRUE(Contains(argv, "--SiftMatching.max_error", std::to_string(2.5)));
  EXPECT_TRUE(Contains(argv, "--SiftMatching.confidence", std::to_string(0.99)));
  EXPECT_TRUE(Contains(argv, "--SiftMatching.max_num_trials", "500"));
  EXPECT_TRUE(Contains(argv, "--SiftMatching.min_inlier_ratio", std::to_string(0.2)));
  EXPECT_TRUE(Contains(argv, "--SiftMatching.min_num_inliers", "30"));
  EXPECT_EQ(argv.size(), 22u);
  // No thread count given: COLMAP's "all cores".
  for (const int threads : {0, -4}) {
    EXPECT_TRUE(Contains(MatchesImporterCommand("colmap", "d", "l", threads, v),
                         "--SiftMatching.num_threads", "-1"));
  }
}

// The option groups follow the release (3.9 moved the verification options to
// TwoViewGeometry.*, 3.13 use_gpu and num_threads to FeatureMatching.*).
TEST(MatchesImporterCommand, UsesTheOptionNamesOfTheRelease) {
  EXPECT_EQ(OptionNamesOfRelease(std::nullopt).verification, "SiftMatching");
  EXPECT_EQ(OptionNamesOfRelease(ColmapRelease{3, 8}).matching, "SiftMatching");
  const MatchesImporterOptionNames v3_12 = OptionNamesOfRelease(ColmapRelease{3, 12, 6});
  EXPECT_EQ(v3_12.verification, "TwoViewGeometry");
  EXPECT_EQ(v3_12.matching, "SiftMatching");
  const auto argv = MatchesImporterCommand("colmap", "d", "l", 2, {},
                                           OptionNamesOfRelease(ColmapRelease{3, 13, 0}));
  EXPECT_TRUE(Contains(argv, "--FeatureMatching.use_gpu", "0"));
  EXPECT_TRUE(Contains(argv, "--TwoViewGeometry.min_num_inliers", "15"));
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--SiftMatching.max_error"), 0);
}

class MatchedPairListTest : public testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fs::temp_directory_path() / ("loflat_pair_list_" + std::to_string(::getpid()) + "_" +
                                     testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // The images `names` on one camera, with four keypoints each.
  std::vector<ImageRow> AddImages(ColmapDatabase& db, const std::vector<std::string>& names) {
    CameraRow camera;
    camera.model_id = CameraModelByName("SIMPLE_PINHOLE").id;
    camera.width = 64;
    camera.height = 48;
    camera.params = {50, 32, 24};
    const camera_t camera_id = db.AddCamera(camera);
    std::vector<ImageRow> images;
    for (const std::string& name : names) {
      ImageRow image;
      image.name = name;
      image.camera_id = camera_id;
      image.image_id = db.AddImage(image);
      db.WriteKeypoints(image.image_id, {{1, 1}, {2, 2}, {3, 3}, {4, 4}});
      images.push_back(image);
    }
    return images;
  }

  static std::string Read(const std::string& path) {
    std::ifstream in(path);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }

  fs::path dir_;
};

TEST_F(MatchedPairListTest, ListsEveryMatchedPairByName) {
  ColmapDatabase db = ColmapDatabase::Open((dir_ / "db.db").string(), true);
  const std::vector<ImageRow> images = AddImages(db, {"a.png", "sub/b.png", "c.png"});
  db.WriteMatches(images[2].image_id, images[0].image_id, {{0, 1}});
  db.WriteMatches(images[1].image_id, images[2].image_id, {{2, 3}});
  const std::string list = (dir_ / "list.txt").string();
  WriteMatchedPairList(db, images, list);
  // Pair ids ascending, each pair as (smaller id, larger id).
  EXPECT_EQ(Read(list), "a.png c.png\nsub/b.png c.png\n");
}

TEST_F(MatchedPairListTest, RefusesNamesWithSpacesAndUnwritableLists) {
  ColmapDatabase db = ColmapDatabase::Open((dir_ / "db.db").string(), true);
  const std::vector<ImageRow> images = AddImages(db, {"a.png", "my photo.png"});
  db.WriteMatches(images[0].image_id, images[1].image_id, {{0, 0}});
  try {
    WriteMatchedPairList(db, images, (dir_ / "list.txt").string());
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("'my photo.png'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--verify builtin"), std::string::npos) << e.what();
  }
  EXPECT_THROW(WriteMatchedPairList(db, images, (dir_ / "no" / "list.txt").string()),
               std::runtime_error);
}

}  // namespace
}  // namespace loflat
