#include "colmap/image_registration.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "colmap/camera_models.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("loflat_reg_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_ / "images");
  }
  ~TempDir() { fs::remove_all(path_); }
  fs::path operator/(const std::string& name) const { return path_ / name; }
  std::string images() const { return (path_ / "images").string(); }

 private:
  fs::path path_;
};

void WriteImage(const fs::path& path, int width, int height) {
  fs::create_directories(path.parent_path());
  const bool gray = path.extension() == ".pgm";
  cv::Mat image(height, width, gray ? CV_8UC1 : CV_8UC3);
  cv::randu(image, 0, 255);
  ASSERT_TRUE(cv::imwrite(path.string(), image)) << path;
}

std::string ErrorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(FindImagesTest, RecursiveByExtensionSorted) {
  TempDir dir;
  WriteImage(dir / "images/b.JPG", 8, 8);
  WriteImage(dir / "images/sub/a.png", 8, 8);
  WriteImage(dir / "images/sub/deeper/c.TiFf", 8, 8);
  WriteImage(dir / "images/A.bmp", 8, 8);
  WriteImage(dir / "images/x.webp", 8, 8);
  std::ofstream(dir / "images/notes.txt") << "not an image";
  std::ofstream(dir / "images/b.jpg.bak") << "not an image";
  EXPECT_EQ(FindImages(dir.images()), (std::vector<std::string>{"A.bmp", "b.JPG", "sub/a.png",
                                                                "sub/deeper/c.TiFf", "x.webp"}));
  EXPECT_NE(ErrorOf([&] { FindImages((dir / "nope").string()); }).find("does not exist"),
            std::string::npos);
  fs::create_directories(dir / "empty");
  EXPECT_NE(ErrorOf([&] { FindImages((dir / "empty").string()); }).find("holds no images"),
            std::string::npos);
}

TEST(ReadImageSizeTest, SizesAndFaults) {
  TempDir dir;
  WriteImage(dir / "images/a.jpg", 123, 45);
  WriteImage(dir / "images/b.png", 17, 300);
  WriteImage(dir / "images/c.pgm", 40, 30);
  EXPECT_EQ(ReadImageSize((dir / "images/a.jpg").string()).width, 123);
  EXPECT_EQ(ReadImageSize((dir / "images/a.jpg").string()).height, 45);
  EXPECT_EQ(ReadImageSize((dir / "images/b.png").string()).width, 17);
  EXPECT_EQ(ReadImageSize((dir / "images/b.png").string()).height, 300);
  EXPECT_EQ(ReadImageSize((dir / "images/c.pgm").string()).width, 40);
  std::ofstream(dir / "images/empty.jpg").close();
  EXPECT_NE(ErrorOf([&] { ReadImageSize((dir / "images/empty.jpg").string()); }).find("is empty"),
            std::string::npos);
  std::ofstream(dir / "images/text.png") << "hello";
  EXPECT_NE(
      ErrorOf([&] { ReadImageSize((dir / "images/text.png").string()); }).find("cannot be decoded"),
      std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { ReadImageSize((dir / "images/none.png").string()); }).find("does not exist"),
      std::string::npos);
}

TEST(RegisterImagesTest, PerImageCamerasLikeColmapAndIdempotent) {
  TempDir dir;
  WriteImage(dir / "images/0.png", 640, 480);
  WriteImage(dir / "images/1.png", 640, 480);
  WriteImage(dir / "images/2.jpg", 320, 200);
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  const std::vector<std::string> names = FindImages(dir.images());
  RegistrationSummary summary = RegisterImages(db, dir.images(), names, CameraOptions());
  EXPECT_EQ(summary.existing_images, 0);
  EXPECT_EQ(summary.added_images, 3);
  EXPECT_EQ(summary.added_cameras, 3);
  const std::vector<CameraRow> cameras = db.ReadCameras();
  ASSERT_EQ(cameras.size(), 3u);
  EXPECT_EQ(cameras[0].model_id, 2);  // SIMPLE_RADIAL
  EXPECT_EQ(cameras[0].params, (std::vector<double>{1.2 * 640, 320, 240, 0}));
  EXPECT_FALSE(cameras[0].prior_focal_length);
  EXPECT_EQ(cameras[2].width, 320);
  EXPECT_EQ(cameras[2].height, 200);
  EXPECT_EQ(cameras[2].params, (std::vector<double>{1.2 * 320, 160, 100, 0}));
  const std::vector<ImageRow> images = db.ReadImages();
  ASSERT_EQ(images.size(), 3u);
  EXPECT_EQ(images[2].name, "2.jpg");
  EXPECT_EQ(images[2].camera_id, cameras[2].camera_id);

  // Rerun with one more image: the listed ones are kept as they are.
  WriteImage(dir / "images/3.png", 100, 100);
  summary = RegisterImages(db, dir.images(), FindImages(dir.images()), CameraOptions());
  EXPECT_EQ(summary.existing_images, 3);
  EXPECT_EQ(summary.added_images, 1);
  EXPECT_EQ(db.ReadImages().size(), 4u);
  EXPECT_EQ(db.ReadImages()[0].camera_id, images[0].camera_id);
}

TEST(RegisterImagesTest, SharedCamerasPerFolderAndSingle) {
  TempDir dir;
  WriteImage(dir / "images/left/0.png", 64, 48);
  WriteImage(dir / "images/left/1.png", 64, 48);
  WriteImage(dir / "images/right/0.png", 32, 24);
  {
    ColmapDatabase db = ColmapDatabase::Open((dir / "folder.db").string(), true);
    CameraOptions options;
    options.mode = CameraOptions::Mode::kPerFolder;
    options.model = "PINHOLE";
    options.default_focal_factor = 2.0;
    const RegistrationSummary s =
        RegisterImages(db, dir.images(), FindImages(dir.images()), options);
    EXPECT_EQ(s.added_cameras, 2);
    const std::vector<ImageRow> images = db.ReadImages();
    ASSERT_EQ(images.size(), 3u);
    EXPECT_EQ(images[0].camera_id, images[1].camera_id);
    EXPECT_NE(images[0].camera_id, images[2].camera_id);
    EXPECT_EQ(db.ReadCameras()[1].params, (std::vector<double>{64, 64, 16, 12}));
  }
  {
    // One camera for images of two sizes is refused, and nothing is written.
    ColmapDatabase db = ColmapDatabase::Open((dir / "single.db").string(), true);
    CameraOptions options;
    options.mode = CameraOptions::Mode::kSingle;
    const std::string error =
        ErrorOf([&] { RegisterImages(db, dir.images(), FindImages(dir.images()), options); });
    EXPECT_NE(error.find("cannot share a camera"), std::string::npos) << error;
    EXPECT_NE(error.find("right/0.png"), std::string::npos) << error;
    EXPECT_EQ(db.CountRows("cameras"), 0);
    EXPECT_EQ(db.CountRows("images"), 0);
    const RegistrationSummary s =
        RegisterImages(db, dir.images(), {"left/0.png", "left/1.png"}, options);
    EXPECT_EQ(s.added_cameras, 1);
    EXPECT_EQ(s.added_images, 2);
  }
}

TEST(RegisterImagesTest, UserParamsAndBadOptions) {
  TempDir dir;
  WriteImage(dir / "images/0.png", 64, 48);
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  CameraOptions options;
  options.model = "SIMPLE_PINHOLE";
  options.params = {50, 30, 20};
  RegisterImages(db, dir.images(), {"0.png"}, options);
  ASSERT_EQ(db.ReadCameras().size(), 1u);
  EXPECT_EQ(db.ReadCameras()[0].params, options.params);
  EXPECT_TRUE(db.ReadCameras()[0].prior_focal_length);

  options.params = {50, 30};
  EXPECT_THROW(RegisterImages(db, dir.images(), {"0.png"}, options), std::invalid_argument);
  options = CameraOptions();
  options.model = "PINHOLE_PLUS";
  const std::string error = ErrorOf([&] { RegisterImages(db, dir.images(), {"0.png"}, options); });
  EXPECT_NE(error.find("SIMPLE_RADIAL"), std::string::npos) << error;
}

TEST(RegisterImagesTest, AnyBadFileWritesNothing) {
  TempDir dir;
  WriteImage(dir / "images/0.png", 64, 48);
  WriteImage(dir / "images/1.png", 64, 48);
  std::ofstream(dir / "images/2.jpg").close();                 // zero-size
  std::ofstream(dir / "images/3.jpg") << "not a jpeg at all";  // undecodable
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  std::string error = ErrorOf([&] {
    RegisterImages(db, dir.images(), {"0.png", "1.png", "2.jpg", "3.jpg", "4.png"},
                   CameraOptions());
  });
  EXPECT_NE(error.find("2.jpg' is empty"), std::string::npos) << error;
  EXPECT_NE(error.find("3.jpg' cannot be decoded"), std::string::npos) << error;
  EXPECT_NE(error.find("4.png' does not exist"), std::string::npos) << error;
  EXPECT_EQ(db.CountRows("cameras"), 0);
  EXPECT_EQ(db.CountRows("images"), 0);

  // Images the database lists must be on disk.
  RegisterImages(db, dir.images(), {"0.png", "1.png"}, CameraOptions());
  fs::remove(dir / "images/1.png");
  error = ErrorOf([&] { RegisterImages(db, dir.images(), {"0.png"}, CameraOptions()); });
  EXPECT_NE(error.find("missing from"), std::string::npos) << error;
  EXPECT_NE(error.find("'1.png'"), std::string::npos) << error;
  EXPECT_EQ(db.CountRows("images"), 2);
}

// A failure in the middle of writing (here: a name the schema refuses) leaves nothing behind.
TEST(RegisterImagesTest, WritesInOneTransaction) {
  TempDir dir;
  WriteImage(dir / "images/0.png", 64, 48);
  WriteImage(dir / "images/1.png", 64, 48);
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  // A trigger makes the second image insert fail after the first camera and image are written.
  db.Execute(
      "CREATE TEMP TRIGGER refuse BEFORE INSERT ON images WHEN NEW.name = '1.png' "
      "BEGIN SELECT RAISE(ABORT, 'refused by test'); END");
  EXPECT_THROW(RegisterImages(db, dir.images(), {"0.png", "1.png"}, CameraOptions()),
               DatabaseError);
  EXPECT_EQ(db.CountRows("cameras"), 0);
  EXPECT_EQ(db.CountRows("images"), 0);
}

}  // namespace
}  // namespace loflat

namespace loflat {
namespace {

TEST(ScanImagesTest, FolderLinksAreCountedNotFollowedFileLinksAreImages) {
  TempDir dir;
  WriteImage(dir / "images/a.png", 8, 8);
  WriteImage(dir / "images/sub/b.png", 8, 8);
  WriteImage(dir / "elsewhere/c.png", 8, 8);
  fs::create_directory_symlink("..", dir / "images/sub/up");          // a loop through the parent
  fs::create_directory_symlink(".", dir / "images/loop");             // a loop onto itself
  fs::create_directory_symlink(dir / "images", dir / "images/self");  // absolute, same loop
  fs::create_directory_symlink(dir / "elsewhere", dir / "images/other");
  fs::create_symlink(dir / "elsewhere/c.png", dir / "images/c_link.png");
  fs::create_symlink(dir / "nowhere.png", dir / "images/dangling.png");
  const ImageScan scan = ScanImages(dir.images());
  EXPECT_EQ(scan.names, (std::vector<std::string>{"a.png", "c_link.png", "sub/b.png"}));
  EXPECT_EQ(scan.skipped_directory_links, 4);
}

TEST(ScanImagesTest, AFileIsNotADirectory) {
  TempDir dir;
  WriteImage(dir / "images/a.png", 8, 8);
  const std::string error = ErrorOf([&] { ScanImages((dir / "images/a.png").string()); });
  EXPECT_NE(error.find("a.png' is not a directory"), std::string::npos) << error;
}

TEST(ReadImageSizeTest, TruncatedJpegIsRefusedByName) {
  TempDir dir;
  WriteImage(dir / "whole.jpg", 320, 240);
  std::ifstream in(dir / "whole.jpg", std::ios::binary);
  std::vector<char> bytes(3072);
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  std::ofstream(dir / "images/cut.jpg", std::ios::binary).write(bytes.data(), in.gcount());
  const std::string error = ErrorOf([&] { ReadImageSize((dir / "images/cut.jpg").string()); });
  EXPECT_NE(error.find("cut.jpg"), std::string::npos) << error;
  EXPECT_NE(error.find("truncated"), std::string::npos) << error;
}

TEST(PlanRegistrationTest, WritesNothingAndDropsUnusableImagesOnlyWhenAsked) {
  TempDir dir;
  WriteImage(dir / "images/0.png", 64, 48);
  WriteImage(dir / "images/1.png", 64, 48);
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  RegisterImages(db, dir.images(), {"0.png", "1.png"}, CameraOptions());
  fs::remove(dir / "images/1.png");
  WriteImage(dir / "images/2.png", 32, 24);
  std::vector<camera_t> camera_ids;
  for (const CameraRow& camera : db.ReadCameras()) camera_ids.push_back(camera.camera_id);
  const std::vector<ImageRow> listed = db.ReadImages();

  const std::string error = ErrorOf([&] {
    PlanRegistration(listed, camera_ids, dir.images(), {"0.png", "2.png"}, CameraOptions(), false,
                     db.path());
  });
  EXPECT_NE(error.find("'1.png'"), std::string::npos) << error;
  EXPECT_NE(error.find("--overwrite"), std::string::npos) << error;

  // A camera that is gone is a fault too; dropping takes both images out and adds 2.png.
  std::vector<ImageRow> damaged = listed;
  damaged[0].camera_id = 999;
  const std::vector<ImageRow> cameraless = {damaged[0]};
  EXPECT_NE(ErrorOf([&] {
              PlanRegistration(cameraless, camera_ids, dir.images(), {}, CameraOptions(), false);
            }).find("'0.png' (camera_id 999)"),
            std::string::npos);
  const RegistrationPlan plan = PlanRegistration(damaged, camera_ids, dir.images(),
                                                 {"0.png", "2.png"}, CameraOptions(), true);
  ASSERT_EQ(plan.dropped.size(), 2u);
  EXPECT_TRUE(plan.kept.empty());
  ASSERT_EQ(plan.added.size(), 2u);
  EXPECT_EQ(plan.added[0].name, "0.png");
  EXPECT_EQ(plan.sizes.size(), 2u);
  EXPECT_EQ(db.ReadImages().size(), 2u);  // planning wrote nothing

  const RegistrationSummary summary = ApplyRegistration(db, plan);
  EXPECT_EQ(summary.dropped_images, 2);
  EXPECT_EQ(summary.added_images, 2);
  std::vector<std::string> names;
  for (const ImageRow& image : db.ReadImages()) names.push_back(image.name);
  EXPECT_EQ(names, (std::vector<std::string>{"0.png", "2.png"}));
}

}  // namespace
}  // namespace loflat
