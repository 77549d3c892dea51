#include "colmap/exif.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "colmap/camera_models.h"
#include "colmap/colmap_database.h"
#include "colmap/image_registration.h"
#include "tests/shared_data.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

// Assembles a TIFF/EXIF block byte by byte, in either byte order.
class TiffWriter {
 public:
  explicit TiffWriter(bool little_endian) : le_(little_endian) {}

  struct Tag {
    uint16_t tag, type;
    uint32_t count;
    std::vector<uint8_t> value;  // already in the file's byte order
  };
  std::vector<uint8_t> U16(uint16_t v) const {
    return le_ ? std::vector<uint8_t>{uint8_t(v), uint8_t(v >> 8)}
               : std::vector<uint8_t>{uint8_t(v >> 8), uint8_t(v)};
  }
  std::vector<uint8_t> U32(uint32_t v) const {
    return le_ ? std::vector<uint8_t>{uint8_t(v), uint8_t(v >> 8), uint8_t(v >> 16),
                                      uint8_t(v >> 24)}
               : std::vector<uint8_t>{uint8_t(v >> 24), uint8_t(v >> 16), uint8_t(v >> 8),
                                      uint8_t(v)};
  }
  Tag Short(uint16_t tag, uint16_t v) const { return {tag, 3, 1, U16(v)}; }
  Tag Long(uint16_t tag, uint32_t v) const { return {tag, 4, 1, U32(v)}; }
  Tag Rational(uint16_t tag, uint32_t num, uint32_t den) const {
    std::vector<uint8_t> v = U32(num);
    const std::vector<uint8_t> d = U32(den);
    v.insert(v.end(), d.begin(), d.end());
    return {tag, 5, 1, v};
  }
  Tag Ascii(uint16_t tag, const std::string& s) const {
    std::vector<uint8_t> v(s.begin(), s.end());
    v.push_back(0);
    return {tag, 2, static_cast<uint32_t>(v.size()), v};
  }

  // Header, IFD0 (with a pointer to the Exif IFD appended), the Exif IFD, then the values.
  std::vector<uint8_t> Build(std::vector<Tag> ifd0, const std::vector<Tag>& exif) const {
    std::vector<uint8_t> out =
        le_ ? std::vector<uint8_t>{'I', 'I'} : std::vector<uint8_t>{'M', 'M'};
    Append(out, U16(42));
    Append(out, U32(8));
    const uint32_t ifd0_size = 2 + 12 * (ifd0.size() + 1) + 4;
    const uint32_t exif_offset = 8 + ifd0_size;
    ifd0.push_back(Long(0x8769, exif_offset));
    const uint32_t exif_size = 2 + 12 * exif.size() + 4;
    uint32_t data_offset = exif_offset + exif_size;
    std::vector<uint8_t> data;
    auto write_ifd = [&](const std::vector<Tag>& tags) {
      Append(out, U16(static_cast<uint16_t>(tags.size())));
      for (const Tag& t : tags) {
        Append(out, U16(t.tag));
        Append(out, U16(t.type));
        Append(out, U32(t.count));
        if (t.value.size() <= 4) {
          std::vector<uint8_t> inline_value = t.value;
          inline_value.resize(4, 0);
          Append(out, inline_value);
        } else {
          Append(out, U32(data_offset + static_cast<uint32_t>(data.size())));
          Append(data, t.value);
        }
      }
      Append(out, U32(0));  // no next IFD
    };
    write_ifd(ifd0);
    write_ifd(exif);
    Append(out, data);
    return out;
  }

 private:
  static void Append(std::vector<uint8_t>& out, const std::vector<uint8_t>& v) {
    out.insert(out.end(), v.begin(), v.end());
  }
  bool le_;
};

// A real JPEG (cv::imencode) with an APP1 Exif segment spliced in right after SOI.
std::vector<uint8_t> JpegWithExif(int width, int height, const std::vector<uint8_t>& tiff) {
  cv::Mat image(height, width, CV_8UC1);
  cv::randu(image, 0, 255);
  std::vector<uint8_t> jpeg;
  EXPECT_TRUE(cv::imencode(".jpg", image, jpeg));
  std::vector<uint8_t> app1 = {0xFF, 0xE1};
  const size_t length = 2 + 6 + tiff.size();
  app1.push_back(static_cast<uint8_t>(length >> 8));
  app1.push_back(static_cast<uint8_t>(length & 0xFF));
  for (char c : std::string("Exif")) app1.push_back(static_cast<uint8_t>(c));
  app1.push_back(0);
  app1.push_back(0);
  app1.insert(app1.end(), tiff.begin(), tiff.end());
  jpeg.insert(jpeg.begin() + 2, app1.begin(), app1.end());
  return jpeg;
}

// orientation: the IFD0 Orientation tag (0 = absent; 6 = rotate 90 degrees clockwise to view).
std::vector<uint8_t> CameraExif(bool little_endian, bool with_35mm, uint16_t orientation = 0) {
  const TiffWriter w(little_endian);
  std::vector<TiffWriter::Tag> exif = {
      w.Rational(0x920A, 9, 2),     // FocalLength 4.5 mm
      w.Rational(0xA20E, 8000, 3),  // FocalPlaneXResolution 2666.67 px per unit
      w.Short(0xA210, 2),           // ... unit: inch
      w.Long(0xA002, 1280),         // PixelXDimension (the image was resized to 640)
      w.Short(0xA003, 960)};
  if (with_35mm) exif.push_back(w.Short(0xA405, 28));  // FocalLengthIn35mmFilm
  std::vector<TiffWriter::Tag> ifd0 = {w.Ascii(0x010F, "LoflatCam"),
                                       w.Ascii(0x0110, "Model 7 Pro")};
  if (orientation != 0) ifd0.push_back(w.Short(0x0112, orientation));
  return w.Build(ifd0, exif);
}

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("loflat_exif_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  fs::path operator/(const std::string& name) const { return path_ / name; }
  std::string str() const { return path_.string(); }

 private:
  fs::path path_;
};

void WriteBytes(const fs::path& path, const std::vector<uint8_t>& bytes) {
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
}

class ExifByteOrderTest : public ::testing::TestWithParam<bool> {};

TEST_P(ExifByteOrderTest, ReadsTheFocalTagsOfAJpeg) {
  TempDir dir;
  const fs::path path = dir / "camera.jpg";
  WriteBytes(path, JpegWithExif(640, 480, CameraExif(GetParam(), true)));
  ASSERT_FALSE(cv::imread(path.string()).empty()) << "the spliced JPEG must stay valid";
  const ExifFocal exif = ReadExifFocal(path.string());
  ASSERT_TRUE(exif.focal_35mm.has_value());
  EXPECT_EQ(*exif.focal_35mm, 28.0);
  ASSERT_TRUE(exif.focal_mm.has_value());
  EXPECT_EQ(*exif.focal_mm, 4.5);
  ASSERT_TRUE(exif.focal_plane_x_resolution.has_value());
  EXPECT_DOUBLE_EQ(*exif.focal_plane_x_resolution, 8000.0 / 3.0);
  EXPECT_EQ(exif.focal_plane_unit, 2);
  EXPECT_EQ(exif.pixel_x_dimension, 1280);
  EXPECT_EQ(exif.pixel_y_dimension, 960);
  EXPECT_EQ(exif.make, "LoflatCam");
  EXPECT_EQ(exif.model, "Model 7 Pro");
  // 35 mm equivalent first: 28 / 35 * max(640, 480).
  EXPECT_DOUBLE_EQ(*FocalPixelsFromExif(exif, 640, 480), 28.0 / 35.0 * 640.0);
}

TEST_P(ExifByteOrderTest, FocalFromFocalPlaneResolutionWithout35mm) {
  TempDir dir;
  const fs::path path = dir / "camera.jpg";
  WriteBytes(path, JpegWithExif(640, 480, CameraExif(GetParam(), false)));
  const ExifFocal exif = ReadExifFocal(path.string());
  EXPECT_FALSE(exif.focal_35mm.has_value());
  // 4.5 mm * (8000/3 px per inch / 25.4 mm per inch), rescaled from 1280 to 640 pixels.
  const double expected = 4.5 * (8000.0 / 3.0) / 25.4 * (640.0 / 1280.0);
  ASSERT_TRUE(FocalPixelsFromExif(exif, 640, 480).has_value());
  EXPECT_NEAR(*FocalPixelsFromExif(exif, 640, 480), expected, 1e-9);
}

INSTANTIATE_TEST_SUITE_P(ByteOrders, ExifByteOrderTest, ::testing::Values(true, false),
                         [](const auto& info) { return info.param ? "Intel" : "Motorola"; });

TEST(ExifTest, FocalPixelsRules) {
  ExifFocal exif;
  EXPECT_FALSE(FocalPixelsFromExif(exif, 640, 480).has_value());
  exif.focal_mm = 10;
  EXPECT_FALSE(FocalPixelsFromExif(exif, 640, 480).has_value());  // no sensor information
  exif.focal_plane_x_resolution = 100;
  exif.focal_plane_unit = 3;  // cm: 10 px per mm, no PixelXDimension: no rescaling
  EXPECT_DOUBLE_EQ(*FocalPixelsFromExif(exif, 640, 480), 100.0);
  exif.focal_plane_unit = 1;  // "no unit": unusable
  EXPECT_FALSE(FocalPixelsFromExif(exif, 640, 480).has_value());
  exif.focal_35mm = 0;  // 0 means unknown in EXIF
  EXPECT_FALSE(FocalPixelsFromExif(exif, 640, 480).has_value());
  exif.focal_35mm = 50;
  EXPECT_DOUBLE_EQ(*FocalPixelsFromExif(exif, 300, 400), 50.0 / 35.0 * 400.0);
}

TEST(ExifTest, OddFilesGiveNothingAndNeverThrow) {
  TempDir dir;
  EXPECT_TRUE(ReadExifFocal((dir / "missing.jpg").string()).empty());
  WriteBytes(dir / "empty.jpg", {});
  EXPECT_TRUE(ReadExifFocal((dir / "empty.jpg").string()).empty());
  WriteBytes(dir / "text.jpg", {'h', 'e', 'l', 'l', 'o'});
  EXPECT_TRUE(ReadExifFocal((dir / "text.jpg").string()).empty());
  // A plain JPEG from OpenCV has no EXIF.
  cv::Mat image(32, 48, CV_8UC3, cv::Scalar(10, 20, 30));
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", image, jpeg);
  WriteBytes(dir / "plain.jpg", jpeg);
  EXPECT_TRUE(ReadExifFocal((dir / "plain.jpg").string()).empty());
  // Every truncation of an EXIF JPEG, and offsets pointing anywhere: no crash, no throw.
  const std::vector<uint8_t> full = JpegWithExif(64, 48, CameraExif(true, true));
  for (size_t n = 0; n < 400 && n < full.size(); n += 3) {
    WriteBytes(dir / "cut.jpg", std::vector<uint8_t>(full.begin(), full.begin() + n));
    EXPECT_NO_THROW(ReadExifFocal((dir / "cut.jpg").string()));
  }
  std::vector<uint8_t> tiff = CameraExif(false, true);
  for (size_t i = 4; i < tiff.size(); ++i) {
    std::vector<uint8_t> broken = tiff;
    broken[i] ^= 0xFF;
    EXPECT_NO_THROW(ParseExifTiff(broken.data(), broken.size()));
  }
  // A TIFF file carries its EXIF directly.
  WriteBytes(dir / "raw.tif", tiff);
  EXPECT_EQ(ReadExifFocal((dir / "raw.tif").string()).focal_35mm, 28.0);
}

// The JPEGs of ../shared/data/scenes: those without an Exif segment must give nothing.
TEST(ExifTest, SharedSceneImages) {
  const fs::path scenes = testing::SharedPath("data/scenes");
  if (scenes.empty()) GTEST_SKIP() << "no shared data";
  int with_exif = 0, without = 0;
  for (const auto& entry : fs::recursive_directory_iterator(scenes)) {
    const std::string ext = entry.path().extension().string();
    if (ext != ".jpg" && ext != ".JPG" && ext != ".jpeg") continue;
    std::ifstream file(entry.path(), std::ios::binary);
    std::string head(65536, '\0');
    file.read(head.data(), head.size());
    head.resize(file.gcount());
    const ExifFocal exif = ReadExifFocal(entry.path().string());
    if (head.find(std::string("Exif\0\0", 6)) == std::string::npos) {
      EXPECT_TRUE(exif.empty()) << entry.path();
      ++without;
    } else {
      ++with_exif;
    }
  }
  std::cout << "shared scene JPEGs: " << with_exif << " with an Exif segment, " << without
            << " without\n";
  if (with_exif == 0) GTEST_SKIP() << "no shared scene JPEG has EXIF (" << without << " checked)";
}

// --- the EXIF focal prior through RegisterImages, and against COLMAP itself ---

TEST(ExifTest, RegisterImagesUsesTheExifFocalAsAPrior) {
  TempDir dir;
  fs::create_directories(dir / "images");
  WriteBytes(dir / "images/exif.jpg", JpegWithExif(640, 480, CameraExif(false, true)));
  cv::imwrite((dir / "images/plain.png").string(), cv::Mat(300, 200, CV_8UC1, cv::Scalar(7)));
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  const RegistrationSummary summary = RegisterImages(
      db, (dir / "images").string(), FindImages((dir / "images").string()), CameraOptions());
  EXPECT_EQ(summary.added_cameras, 2);
  const std::vector<CameraRow> cameras = db.ReadCameras();
  ASSERT_EQ(cameras.size(), 2u);
  EXPECT_TRUE(cameras[0].prior_focal_length);  // exif.jpg sorts first
  EXPECT_EQ(cameras[0].params, (std::vector<double>{28.0 / 35.0 * 640, 320, 240, 0}));
  EXPECT_FALSE(cameras[1].prior_focal_length);
  EXPECT_EQ(cameras[1].params, (std::vector<double>{1.2 * 300, 100, 150, 0}));
}

// A 35 mm equivalent of 65535 (a placeholder some writers leave) is no prior: the default focal,
// and a note naming the image.
TEST(ExifTest, AbsurdExifFocalFallsBackToTheDefault) {
  TempDir dir;
  fs::create_directories(dir / "images");
  const TiffWriter w(true);
  WriteBytes(dir / "images/absurd.jpg",
             JpegWithExif(640, 480, w.Build({}, {w.Short(0xA405, 65535)})));
  WriteBytes(dir / "images/sane.jpg", JpegWithExif(640, 480, CameraExif(true, true)));
  const RegistrationPlan plan = PlanRegistration({}, {}, (dir / "images").string(),
                                                 {"absurd.jpg", "sane.jpg"}, CameraOptions());
  ASSERT_EQ(plan.cameras.size(), 2u);
  EXPECT_FALSE(plan.cameras[0].second.prior_focal_length);
  EXPECT_EQ(plan.cameras[0].second.params, (std::vector<double>{1.2 * 640, 320, 240, 0}));
  EXPECT_TRUE(plan.cameras[1].second.prior_focal_length);
  ASSERT_EQ(plan.notes.size(), 1u);
  EXPECT_NE(plan.notes[0].find("absurd.jpg"), std::string::npos) << plan.notes[0];
  EXPECT_NE(plan.notes[0].find("using the default"), std::string::npos) << plan.notes[0];
}

bool HaveColmap() {
  return std::system("command -v colmap > /dev/null 2>&1") == 0;
}

// COLMAP's feature_extractor and RegisterImages make the same cameras for the same files.
TEST(ExifTest, CamerasAgreeWithColmapFeatureExtractor) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  TempDir dir;
  fs::create_directories(dir / "images");
  // Rotated by its EXIF orientation: COLMAP keeps the stored 320x240 pixel grid, and so must we.
  WriteBytes(dir / "images/a_35mm.jpg", JpegWithExif(320, 240, CameraExif(true, true, 6)));
  ASSERT_EQ(cv::imread((dir / "images/a_35mm.jpg").string()).cols, 240) << "EXIF not applied?";
  EXPECT_EQ(ReadImageSize((dir / "images/a_35mm.jpg").string()).width, 320);
  WriteBytes(dir / "images/b_plane.jpg", JpegWithExif(320, 240, CameraExif(false, false)));
  cv::imwrite((dir / "images/c_plain.png").string(), cv::Mat(150, 200, CV_8UC1, cv::Scalar(9)));
  for (const std::string model : {"SIMPLE_RADIAL", "OPENCV", "FOV"}) {
    const fs::path theirs = dir / (model + "_colmap.db");
    const std::string command = "colmap feature_extractor --database_path '" + theirs.string() +
                                "' --image_path '" + (dir / "images").string() +
                                "' --ImageReader.camera_model " + model +
                                " --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads 1 > '" +
                                (dir / "log.txt").string() + "' 2>&1";
    ASSERT_EQ(std::system(command.c_str()), 0) << command;
    ColmapDatabase colmap_db = ColmapDatabase::Open(theirs.string(), false);
    ColmapDatabase ours = ColmapDatabase::Open((dir / (model + "_ours.db")).string(), true);
    CameraOptions options;
    options.model = model;
    RegisterImages(ours, (dir / "images").string(), FindImages((dir / "images").string()), options);
    const std::vector<ImageRow> their_images = colmap_db.ReadImages();
    const std::vector<ImageRow> our_images = ours.ReadImages();
    ASSERT_EQ(their_images.size(), 3u);
    ASSERT_EQ(our_images.size(), 3u);
    std::map<camera_t, CameraRow> their_cameras, our_cameras;
    for (const CameraRow& c : colmap_db.ReadCameras()) their_cameras[c.camera_id] = c;
    for (const CameraRow& c : ours.ReadCameras()) our_cameras[c.camera_id] = c;
    for (size_t i = 0; i < 3; ++i) {
      EXPECT_EQ(their_images[i].name, our_images[i].name);
      const CameraRow& a = their_cameras.at(their_images[i].camera_id);
      const CameraRow& b = our_cameras.at(our_images[i].camera_id);
      EXPECT_EQ(a.model_id, b.model_id);
      EXPECT_EQ(a.width, b.width);
      EXPECT_EQ(a.height, b.height);
      EXPECT_EQ(a.prior_focal_length, b.prior_focal_length) << model << " " << our_images[i].name;
      ASSERT_EQ(a.params.size(), b.params.size());
      for (size_t p = 0; p < a.params.size(); ++p) {
        EXPECT_NEAR(a.params[p], b.params[p], 1e-9 * (1 + std::abs(a.params[p])))
            << model << " " << our_images[i].name << " param " << p;
      }
    }
  }
}

}  // namespace
}  // namespace loflat
