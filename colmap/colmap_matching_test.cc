// The database pipeline with planted matches (a sphere seen by cameras on an arc; matches as
// LoFTR makes them: image a on the 8-px grid, image b sub-pixel with noise, a few outliers), up
// to a model built by the real `colmap mapper`.
#include "colmap/colmap_matching.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <regex>
#include <sstream>

#include "colmap/colmap_match_run.h"
#include "colmap/image_registration.h"
#include "colmap/sqlite_statement.h"
#include "common/subprocess.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

constexpr int kWidth = 640, kHeight = 480;
constexpr double kFocal = 700.0, kRadius = 2.0;

struct Camera {
  Eigen::Matrix3d R;
  Eigen::Vector3d C;
  Eigen::Vector2d Project(const Eigen::Vector3d& X) const {
    const Eigen::Vector3d x = R * (X - C);
    // Pixel centres at integers: the principal point of a 640 x 480 image is (319.5, 239.5).
    return {kFocal * x.x() / x.z() + (kWidth - 1) / 2.0,
            kFocal * x.y() / x.z() + (kHeight - 1) / 2.0};
  }
};

Camera ArcCamera(double angle_deg) {
  const double a = angle_deg * M_PI / 180.0;
  Camera camera;
  camera.C = Eigen::Vector3d(6.0 * std::sin(a), -0.5, -6.0 * std::cos(a));
  const Eigen::Vector3d forward = (-camera.C).normalized();
  const Eigen::Vector3d right = Eigen::Vector3d::UnitY().cross(forward).normalized();
  camera.R.row(0) = right.transpose();
  camera.R.row(1) = forward.cross(right).transpose();
  camera.R.row(2) = forward.transpose();
  return camera;
}

// First intersection of the pixel's ray with the sphere, if any.
std::optional<Eigen::Vector3d> RayHit(const Camera& camera, double u, double v) {
  const Eigen::Vector3d d =
      (camera.R.transpose() *
       Eigen::Vector3d((u - (kWidth - 1) / 2.0) / kFocal, (v - (kHeight - 1) / 2.0) / kFocal, 1.0))
          .normalized();
  const double b = camera.C.dot(d), c = camera.C.squaredNorm() - kRadius * kRadius;
  const double disc = b * b - c;
  if (disc < 0) return std::nullopt;
  const double s = -b - std::sqrt(disc);
  if (s <= 0) return std::nullopt;
  return camera.C + s * d;
}

class PlantedSource : public PairMatchSource {
 public:
  explicit PlantedSource(std::vector<Camera> cameras) : cameras_(std::move(cameras)) {}
  std::vector<PointMatch> Match(int a, int b) override {
    ++calls_;
    std::mt19937 rng(static_cast<uint32_t>(1000 * a + b));
    std::normal_distribution<float> noise(0.0f, 0.3f);
    std::uniform_real_distribution<float> conf(0.3f, 1.0f), ux(0, kWidth - 1), uy(0, kHeight - 1);
    std::vector<PointMatch> matches;
    for (int v = 4; v < kHeight; v += 8) {
      for (int u = 4; u < kWidth; u += 8) {
        const auto X = RayHit(cameras_[a], u, v);
        if (!X) continue;
        // Visible in b: the surface faces b.
        if (X->dot(cameras_[b].C - *X) <= 0) continue;
        const Eigen::Vector2d p = cameras_[b].Project(*X);
        if (p.x() < 0 || p.y() < 0 || p.x() > kWidth - 1 || p.y() > kHeight - 1) continue;
        matches.push_back({static_cast<float>(u), static_cast<float>(v),
                           static_cast<float>(p.x()) + noise(rng),
                           static_cast<float>(p.y()) + noise(rng), conf(rng)});
      }
    }
    const size_t outliers = matches.size() / 50;
    for (size_t i = 0; i < outliers; ++i) {
      matches.push_back({ux(rng), uy(rng), ux(rng), uy(rng), conf(rng)});
    }
    return matches;
  }
  double PixelScale(int) override { return 1.0; }
  std::vector<float> GlobalDescriptor(int index) override {
    const Eigen::Vector3d d = cameras_.at(index).C.normalized();
    return {static_cast<float>(d.x()), static_cast<float>(d.y()), static_cast<float>(d.z())};
  }
  std::string Fingerprint() const override { return fingerprint; }
  double ImageSeconds() const override { return 0; }
  double PairSeconds() const override { return 0; }

  std::string fingerprint = "planted sphere v1";
  int calls_ = 0;

 private:
  std::vector<Camera> cameras_;
};

class ColmapMatchingTest : public testing::Test {
 protected:
  void SetUp() override {
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / (std::string("loflat_colmap_matching_") + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "images");
    cv::Mat texture(kHeight, kWidth, CV_8UC1);
    cv::randu(texture, 0, 255);
    for (int i = 0; i < kViews; ++i) {
      cameras_.push_back(ArcCamera(-30.0 + 60.0 * i / (kViews - 1)));
      char name[32];
      std::snprintf(name, sizeof(name), "view_%02d.png", i);
      cv::imwrite((dir_ / "images" / name).string(), texture);
    }
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string DatabasePath(const std::string& name = "database.db") const {
    return (dir_ / name).string();
  }

  // A database with the images registered (SIMPLE_PINHOLE, focal 1.2 * 640: 10% off).
  ColmapDatabase NewDatabase(const std::string& name = "database.db") const {
    ColmapDatabase db = ColmapDatabase::Open(DatabasePath(name), true);
    CameraOptions cameras;
    cameras.model = "SIMPLE_PINHOLE";
    cameras.mode = CameraOptions::Mode::kSingle;
    const std::string images = (dir_ / "images").string();
    RegisterImages(db, images, FindImages(images), cameras);
    return db;
  }

  ColmapMatchOptions Options() const {
    ColmapMatchOptions options;
    options.pairs = "exhaustive";
    options.batch_pairs = 4;
    options.image_path = (dir_ / "images").string();
    return options;
  }

  static constexpr int kViews = 6;
  fs::path dir_;
  std::vector<Camera> cameras_;
  std::ostringstream log_;
};

// Every row of every table, as text, for comparing two databases.
std::string DumpDatabase(ColmapDatabase& db) {
  std::ostringstream dump;
  for (const std::string table : {"cameras", "images", "keypoints", "matches",
                                  "two_view_geometries", "loflat_pairs", "loflat_keypoint_cells"}) {
    SqliteStatement rows(db.handle(), "SELECT * FROM " + table + " ORDER BY 1");
    while (rows.Step()) {
      dump << table << ":";
      for (int c = 0; c < rows.ColumnCount(); ++c) {
        const std::vector<uint8_t> bytes = rows.ColumnBlob(c);
        dump << " " << std::hash<std::string>{}(std::string(bytes.begin(), bytes.end()));
      }
      dump << "\n";
    }
  }
  return dump.str();
}

TEST_F(ColmapMatchingTest, WritesTracksThatSpanImages) {
  ColmapDatabase db = NewDatabase();
  PlantedSource source(cameras_);
  const std::vector<ImageRow> images = db.ReadImages();
  const ColmapMatchSummary summary = MatchIntoDatabase(db, images, source, Options(), log_);
  EXPECT_EQ(summary.pairs_total, kViews * (kViews - 1) / 2);
  EXPECT_EQ(summary.pairs_matched_now, summary.pairs_total);
  EXPECT_EQ(db.CountRows("matches"), summary.pairs_total);
  EXPECT_EQ(summary.verified_pairs, summary.pairs_total);
  // Image 0's grid points are shared by all its pairs: its keypoints are far fewer than the sum
  // of its pairs' matches.
  int64_t matches_of_0 = 0;
  for (int j = 1; j < kViews; ++j) {
    matches_of_0 +=
        static_cast<int64_t>(db.ReadMatches(images[0].image_id, images[j].image_id).size());
  }
  EXPECT_LT(db.NumKeypoints(images[0].image_id), matches_of_0 / 3);
  // Inliers exclude the planted outliers: a verified match's ends agree with the sphere.
  const auto geometry = db.ReadTwoViewGeometry(images[0].image_id, images[1].image_id);
  ASSERT_TRUE(geometry.has_value());
  const Keypoints2D k0 = db.ReadKeypoints(images[0].image_id);
  const Keypoints2D k1 = db.ReadKeypoints(images[1].image_id);
  int consistent = 0;
  for (const auto& [i0, i1] : geometry->inliers) {
    const auto X = RayHit(cameras_[0], k0[i0][0] - 0.5, k0[i0][1] - 0.5);
    if (!X) continue;
    const Eigen::Vector2d p = cameras_[1].Project(*X);
    consistent += (p - Eigen::Vector2d(k1[i1][0] - 0.5, k1[i1][1] - 0.5)).norm() < 3.0;
  }
  EXPECT_GT(consistent, 0.97 * geometry->inliers.size());
}

TEST_F(ColmapMatchingTest, InterruptedRunResumesToTheSameDatabase) {
  {
    ColmapDatabase straight = NewDatabase("straight.db");
    PlantedSource source(cameras_);
    MatchIntoDatabase(straight, straight.ReadImages(), source, Options(), log_);
  }
  ColmapDatabase db = NewDatabase("resumed.db");
  const std::vector<ImageRow> images = db.ReadImages();
  ColmapMatchOptions options = Options();
  options.after_batch = [](int64_t batches) {
    if (batches == 2) throw std::runtime_error("simulated kill");
  };
  PlantedSource first(cameras_);
  EXPECT_THROW(MatchIntoDatabase(db, images, first, options, log_), std::runtime_error);
  EXPECT_EQ(first.calls_, 8);
  SqliteStatement done(db.handle(), "SELECT count(*) FROM loflat_pairs");
  ASSERT_TRUE(done.Step());
  EXPECT_EQ(done.ColumnInt64(0), 8);

  PlantedSource second(cameras_);
  const ColmapMatchSummary summary = MatchIntoDatabase(db, images, second, Options(), log_);
  EXPECT_EQ(summary.pairs_from_earlier_run, 8);
  EXPECT_EQ(second.calls_, kViews * (kViews - 1) / 2 - 8);  // done pairs are not matched again
  ColmapDatabase straight = ColmapDatabase::Open(DatabasePath("straight.db"), false);
  EXPECT_EQ(DumpDatabase(db), DumpDatabase(straight));
}

TEST_F(ColmapMatchingTest, RefusesForeignKeypointsAndOtherSettingsUnlessOverwrite) {
  ColmapDatabase db = NewDatabase();
  const std::vector<ImageRow> images = db.ReadImages();
  db.WriteKeypoints(images[2].image_id, {{10.f, 20.f}, {30.f, 40.f}});
  PlantedSource source(cameras_);
  try {
    MatchIntoDatabase(db, images, source, Options(), log_);
    FAIL() << "expected a refusal";
  } catch (const DatabaseError& e) {
    EXPECT_NE(std::string(e.what()).find("--overwrite"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(images[2].name), std::string::npos) << e.what();
  }
  EXPECT_EQ(source.calls_, 0);
  EXPECT_EQ(db.NumKeypoints(images[2].image_id), 2);  // untouched
  EXPECT_EQ(db.CountRows("matches"), 0);

  ColmapMatchOptions overwrite = Options();
  overwrite.overwrite = true;
  MatchIntoDatabase(db, images, source, overwrite, log_);
  EXPECT_GT(db.NumKeypoints(images[2].image_id), 2);

  // A rerun with other settings would mix matches of two matchers: refused.
  PlantedSource other(cameras_);
  other.fingerprint = "planted sphere v2";
  EXPECT_THROW(MatchIntoDatabase(db, images, other, Options(), log_), DatabaseError);
  // The same settings: everything is already done.
  PlantedSource same(cameras_);
  const ColmapMatchSummary again = MatchIntoDatabase(db, images, same, Options(), log_);
  EXPECT_EQ(same.calls_, 0);
  EXPECT_EQ(again.pairs_from_earlier_run, again.pairs_total);
}

TEST_F(ColmapMatchingTest, SequentialAndRetrievalPairs) {
  ColmapDatabase db = NewDatabase();
  const std::vector<ImageRow> images = db.ReadImages();
  PlantedSource source(cameras_);
  ColmapMatchOptions options = Options();
  options.pairs = "retrieval:2";
  const ColmapMatchSummary summary = MatchIntoDatabase(db, images, source, options, log_);
  // Each view's two nearest on the arc (12 degrees apart): 0-1 0-2 | 1-2 | 2-3 | 3-4 | 3-5 4-5.
  EXPECT_EQ(summary.pairs_total, 7);
  EXPECT_TRUE(db.HasMatches(images[0].image_id, images[1].image_id));
  EXPECT_FALSE(db.HasMatches(images[0].image_id, images[5].image_id));
}

TEST_F(ColmapMatchingTest, OrderedPairsAreMatchedAsGivenInsteadOfThePairsSpec) {
  ColmapDatabase selected = NewDatabase("selected.db");
  PlantedSource source(cameras_);
  ColmapMatchOptions options = Options();
  options.pairs = "retrieval:2";
  const std::vector<ImagePair> pairs =
      SelectMatchPairs(options.pairs, selected.ReadImages(), source, log_);
  EXPECT_EQ(pairs.size(), 7u);
  MatchIntoDatabase(selected, selected.ReadImages(), source, options, log_);

  // The same pairs given explicitly (under a spec that would select others) give the same rows.
  ColmapDatabase given = NewDatabase("given.db");
  options.pairs = "exhaustive";
  options.ordered_pairs = pairs;
  PlantedSource replay(cameras_);
  EXPECT_EQ(MatchIntoDatabase(given, given.ReadImages(), replay, options, log_).pairs_total, 7);
  EXPECT_EQ(replay.calls_, 7);
  EXPECT_EQ(DumpDatabase(given), DumpDatabase(selected));

  // A pair that is not one of the database's images is refused before anything is written.
  ColmapDatabase bad = NewDatabase("bad.db");
  options.ordered_pairs = std::vector<ImagePair>{{0, 1}, {2, kViews}};
  EXPECT_THROW(MatchIntoDatabase(bad, bad.ReadImages(), replay, options, log_),
               std::invalid_argument);
  EXPECT_EQ(bad.CountRows("matches"), 0);
}

// The planted matches behind RunColmapMatch: model inputs are the images themselves. What the
// run tells it is recorded in the test's `declared` and `paths` (the run owns the backend).
class PlantedBackend : public MatchingBackend {
 public:
  PlantedBackend(std::vector<Camera> cameras, std::vector<cv::Size>* declared,
                 std::vector<std::string>* paths)
      : source_(std::move(cameras)), declared_(declared), paths_(paths) {}
  PairMatchSource& source() override { return source_; }
  cv::Size ModelSize(const cv::Size& original) const override { return original; }
  cv::Size ModelSizeAt(const cv::Size& original, int) const override { return original; }
  PairMemoryModel MemoryModel() const override { return {}; }
  void DeclareImageSizes(const std::vector<cv::Size>& sizes) override { *declared_ = sizes; }
  void SetImagePaths(std::vector<std::string> paths) override { *paths_ = std::move(paths); }

 private:
  PlantedSource source_;
  std::vector<cv::Size>* declared_;
  std::vector<std::string>* paths_;
};

class ColmapMatchRunTest : public ColmapMatchingTest {
 protected:
  ColmapMatchRequest Request() const {
    ColmapMatchRequest request;
    request.database_path = DatabasePath("run.db");
    request.image_path = (dir_ / "images").string();
    request.cameras.model = "SIMPLE_PINHOLE";
    request.cameras.mode = CameraOptions::Mode::kSingle;
    request.matching = Options();
    request.memory_budget_bytes = int64_t{1} << 40;
    return request;
  }
  // Makes PlantedBackends, counting them.
  MatchingBackendFactory Factory() {
    return [this]() -> std::unique_ptr<MatchingBackend> {
      ++backends_made_;
      return std::make_unique<PlantedBackend>(cameras_, &declared_, &paths_);
    };
  }
  int backends_made_ = 0;
  std::vector<cv::Size> declared_;
  std::vector<std::string> paths_;
};

TEST_F(ColmapMatchRunTest, RegistersTheFolderAndMatchesAsTheDatabasePipeline) {
  {
    ColmapDatabase reference = NewDatabase("reference.db");
    PlantedSource source(cameras_);
    MatchIntoDatabase(reference, reference.ReadImages(), source, Options(), log_);
  }
  std::ostringstream log;
  const ColmapMatchSummary summary = RunColmapMatch(Request(), Factory(), log);
  EXPECT_EQ(backends_made_, 1);
  EXPECT_EQ(summary.images, kViews);
  EXPECT_EQ(summary.pairs_total, kViews * (kViews - 1) / 2);
  EXPECT_EQ(summary.pairs_matched_now, summary.pairs_total);
  EXPECT_NE(log.str().find("run.db: 0 images already listed, 6 added with 1 new camera(s)\n"),
            std::string::npos)
      << log.str();
  EXPECT_EQ(declared_, std::vector<cv::Size>(kViews, cv::Size(kWidth, kHeight)));
  ASSERT_EQ(paths_.size(), static_cast<size_t>(kViews));
  EXPECT_EQ(paths_[4], (dir_ / "images" / "view_04.png").string());
  {
    ColmapDatabase run = ColmapDatabase::Open(DatabasePath("run.db"), false);
    ColmapDatabase reference = ColmapDatabase::Open(DatabasePath("reference.db"), false);
    EXPECT_EQ(DumpDatabase(run), DumpDatabase(reference));
  }
  // A second run finds everything done.
  std::ostringstream again_log;
  const ColmapMatchSummary again = RunColmapMatch(Request(), Factory(), again_log);
  EXPECT_EQ(again.pairs_from_earlier_run, again.pairs_total);
  EXPECT_EQ(again.pairs_matched_now, 0);
  EXPECT_NE(again_log.str().find("6 images already listed, 0 added"), std::string::npos)
      << again_log.str();
}

TEST_F(ColmapMatchRunTest, RefusedRunsCreateNoDatabase) {
  ColmapMatchRequest request = Request();
  request.image_path = (dir_ / "no_such_folder").string();
  EXPECT_THROW(RunColmapMatch(request, Factory(), log_), std::runtime_error);

  request = Request();
  request.pair_file = (dir_ / "pairs.txt").string();
  std::ofstream(request.pair_file) << "view_00.png missing.png\n";
  EXPECT_THROW(RunColmapMatch(request, Factory(), log_), std::runtime_error);
  EXPECT_EQ(backends_made_, 0);  // refused before the matcher is made

  request = Request();
  request.memory_budget_bytes = 1;
  try {
    RunColmapMatch(request, Factory(), log_);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("Nothing was written"), std::string::npos) << e.what();
  }
  EXPECT_EQ(backends_made_, 1);
  for (const char* suffix : {"", "-wal", "-shm"}) {
    EXPECT_FALSE(fs::exists(DatabasePath("run.db") + suffix)) << suffix;
  }
}

std::string AnalyzerField(const std::string& output, const std::string& field) {
  const std::regex pattern(field + ":\\s*([0-9.]+)");
  std::smatch match;
  return std::regex_search(output, match, pattern) ? match[1].str() : "";
}

class ColmapMapperTest : public ColmapMatchingTest,
                         public testing::WithParamInterface<VerifyMode> {};

TEST_P(ColmapMapperTest, MapperRegistersEveryImage) {
  if (!ProgramExists("colmap")) GTEST_SKIP() << "colmap is not installed";
  ColmapDatabase db = NewDatabase();
  PlantedSource source(cameras_);
  ColmapMatchOptions options = Options();
  options.verify = GetParam();
  options.threads = 2;
  MatchIntoDatabase(db, db.ReadImages(), source, options, log_);
  EXPECT_EQ(db.CountRows("two_view_geometries"), kViews * (kViews - 1) / 2);
  const fs::path sparse = dir_ / "sparse";
  fs::create_directories(sparse);
  const ProcessResult mapper = RunProcess(
      {"colmap", "mapper", "--database_path", DatabasePath(), "--image_path",
       (dir_ / "images").string(), "--output_path", sparse.string(), "--Mapper.num_threads", "2"});
  ASSERT_EQ(mapper.exit_code, 0) << mapper.output.substr(
      mapper.output.size() > 4000 ? mapper.output.size() - 4000 : 0);
  const ProcessResult analyzer =
      RunProcess({"colmap", "model_analyzer", "--path", (sparse / "0").string()});
  ASSERT_EQ(analyzer.exit_code, 0) << analyzer.output;
  EXPECT_EQ(AnalyzerField(analyzer.output, "Registered images"), std::to_string(kViews))
      << analyzer.output;
  EXPECT_GT(std::stod(AnalyzerField(analyzer.output, "Mean track length")), 2.5) << analyzer.output;
  EXPECT_LT(std::stod(AnalyzerField(analyzer.output, "Mean reprojection error")), 1.0)
      << analyzer.output;
}

INSTANTIATE_TEST_SUITE_P(Verification, ColmapMapperTest,
                         testing::Values(VerifyMode::kBuiltin, VerifyMode::kColmap),
                         [](const auto& info) {
                           return info.param == VerifyMode::kBuiltin ? "builtin" : "colmap";
                         });

}  // namespace
}  // namespace loflat
