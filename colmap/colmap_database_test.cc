#include "colmap/colmap_database.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>
#include <sstream>

#include "colmap/camera_models.h"
#include "colmap/sqlite_statement.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

bool HaveColmap() {
  return std::system("command -v colmap > /dev/null 2>&1") == 0;
}

int RunQuiet(const std::string& command, const fs::path& log) {
  return std::system((command + " > '" + log.string() + "' 2>&1").c_str());
}

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    for (char& c : name) c = std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
    path_ = fs::temp_directory_path() / ("loflat_db_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

std::string FileBytes(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::ostringstream out;
  out << file.rdbuf();
  return out.str();
}

// A raw connection, independent of ColmapDatabase, for checking what is really stored.
class RawDb {
 public:
  explicit RawDb(const fs::path& path) {
    EXPECT_EQ(
        sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr),
        SQLITE_OK);
  }
  ~RawDb() { sqlite3_close_v2(db_); }
  sqlite3* get() { return db_; }
  int64_t Int(const std::string& sql) {
    SqliteStatement stmt(db_, sql);
    EXPECT_TRUE(stmt.Step()) << sql;
    return stmt.ColumnInt64(0);
  }
  std::string Text(const std::string& sql) {
    SqliteStatement stmt(db_, sql);
    EXPECT_TRUE(stmt.Step()) << sql;
    return stmt.ColumnText(0);
  }
  std::vector<uint8_t> Blob(const std::string& sql) {
    SqliteStatement stmt(db_, sql);
    EXPECT_TRUE(stmt.Step()) << sql;
    return stmt.ColumnBlob(0);
  }
  // All rows of a query, columns joined by '|'.
  std::vector<std::string> Rows(const std::string& sql) {
    std::vector<std::string> rows;
    SqliteStatement stmt(db_, sql);
    while (stmt.Step()) {
      std::string row;
      for (int c = 0; c < stmt.ColumnCount(); ++c) row += (c ? "|" : "") + stmt.ColumnText(c);
      rows.push_back(row);
    }
    return rows;
  }

 private:
  sqlite3* db_ = nullptr;
};

template <typename T>
std::vector<T> BlobAs(const std::vector<uint8_t>& blob) {
  std::vector<T> values(blob.size() / sizeof(T));
  std::memcpy(values.data(), blob.data(), values.size() * sizeof(T));
  return values;
}

// Whitespace-insensitive SQL: runs of blanks become one space, none around punctuation.
std::string NormaliseSql(const std::string& sql) {
  std::string s = std::regex_replace(sql, std::regex("\\s+"), " ");
  s = std::regex_replace(s, std::regex(" ?([(),]) ?"), "$1");
  return std::regex_replace(s, std::regex("^ | $"), "");
}

CameraRow SimpleRadial(int64_t w, int64_t h, double f) {
  CameraRow camera;
  camera.model_id = CameraModelByName("SIMPLE_RADIAL").id;
  camera.width = w;
  camera.height = h;
  camera.params = {f, w / 2.0, h / 2.0, 0.0};
  return camera;
}

// Three images on two cameras, with keypoints.
void FillSmall(ColmapDatabase& db) {
  const camera_t c1 = db.AddCamera(SimpleRadial(640, 480, 768));
  const camera_t c2 = db.AddCamera(SimpleRadial(320, 200, 384));
  ASSERT_EQ(db.AddImage({0, "a.png", c1}), 1u);
  ASSERT_EQ(db.AddImage({0, "sub/b.png", c1}), 2u);
  ASSERT_EQ(db.AddImage({0, "c.png", c2}), 3u);
  for (image_t id = 1; id <= 3; ++id) {
    Keypoints2D kps;
    for (int i = 0; i < 10; ++i) kps.push_back({0.5f + i + id * 0.25f, 100.5f - i});
    db.WriteKeypoints(id, kps);
  }
}

// ---------------------------------------------------------------------------------------------

TEST(PairIdTest, FormulaAndInverseOnHandValues) {
  EXPECT_EQ(PairId(1, 2), 2147483649u);
  EXPECT_EQ(PairId(2, 1), 2147483649u);
  EXPECT_EQ(PairId(5, 2), 4294967299u);
  EXPECT_EQ(PairId(2147483646, 2147483645), 4611686011984936961u);
  EXPECT_EQ(ImagesOfPair(4294967299u), std::make_pair(image_t{2}, image_t{5}));
  EXPECT_EQ(ImagesOfPair(4611686011984936961u),
            std::make_pair(image_t{2147483645}, image_t{2147483646}));
  std::mt19937 rng(7);
  std::uniform_int_distribution<uint32_t> id(1, 2147483646);
  for (int i = 0; i < 1000; ++i) {
    const image_t a = id(rng), b = id(rng);
    if (a == b) continue;
    EXPECT_EQ(ImagesOfPair(PairId(a, b)), std::make_pair(std::min(a, b), std::max(a, b)));
  }
}

TEST(ColmapDatabaseTest, SchemaIsThatOfColmapDatabaseCreator) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  TempDir dir;
  const fs::path theirs = dir / "colmap.db";
  ASSERT_EQ(RunQuiet("colmap database_creator --database_path '" + theirs.string() + "'",
                     dir / "log.txt"),
            0)
      << FileBytes(dir / "log.txt");
  const fs::path ours = dir / "ours.db";
  { ColmapDatabase db = ColmapDatabase::Open(ours.string(), true); }

  RawDb a(theirs), b(ours);
  const std::string master = "SELECT type, name, tbl_name, sql FROM sqlite_master ORDER BY name";
  std::vector<std::string> rows_a = a.Rows(master), rows_b = b.Rows(master);
  ASSERT_EQ(rows_a.size(), rows_b.size());
  for (size_t i = 0; i < rows_a.size(); ++i) {
    EXPECT_EQ(NormaliseSql(rows_a[i]), NormaliseSql(rows_b[i]));
  }
  EXPECT_EQ(rows_a.size(), 9u);  // 6 tables, sqlite_sequence, the UNIQUE autoindex, index_name
  for (const char* pragma :
       {"user_version", "journal_mode", "auto_vacuum", "page_size", "encoding", "application_id"}) {
    EXPECT_EQ(a.Text(std::string("PRAGMA ") + pragma), b.Text(std::string("PRAGMA ") + pragma))
        << pragma;
  }
  EXPECT_EQ(b.Int("PRAGMA user_version"), 3800);
  for (const char* table :
       {"cameras", "images", "keypoints", "descriptors", "matches", "two_view_geometries"}) {
    for (const std::string pragma : {"table_info", "foreign_key_list", "index_list"}) {
      const std::string sql = "PRAGMA " + pragma + "(" + table + ")";
      EXPECT_EQ(a.Rows(sql), b.Rows(sql)) << sql;
    }
  }
}

// Round trip of every table, on a database made by `colmap database_creator` and on ours.
class RoundTripTest : public ::testing::TestWithParam<bool> {};

TEST_P(RoundTripTest, EveryTable) {
  const bool made_by_colmap = GetParam();
  if (made_by_colmap && !HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  TempDir dir;
  const fs::path path = dir / "db.db";
  if (made_by_colmap) {
    ASSERT_EQ(RunQuiet("colmap database_creator --database_path '" + path.string() + "'",
                       dir / "log.txt"),
              0);
  }
  std::vector<CameraRow> cameras;
  Keypoints2D kps_a, kps_b;
  IndexPairs matches = {{0, 1}, {2, 0}, {4, 3}};
  TwoViewGeometryRow geometry;
  geometry.inliers = {{0, 1}, {4, 3}};
  geometry.config = kTwoViewCalibrated;
  for (int i = 0; i < 9; ++i) {
    geometry.F[i] = 0.1 * (i + 1);
    geometry.E[i] = -0.2 * (i + 1);
    geometry.H[i] = (i % 4 == 0) ? 1.0 + i : 0.01 * i;
  }
  const double n = std::sqrt(0.9 * 0.9 + 0.1 * 0.1 + 0.2 * 0.2 + 0.3 * 0.3);
  geometry.qvec = {0.9 / n, 0.1 / n, 0.2 / n, 0.3 / n};
  geometry.tvec = {1.0, -2.0, 0.5};
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), !made_by_colmap);
    for (const CameraModelInfo& model : CameraModels()) {
      CameraRow camera;
      camera.model_id = model.id;
      camera.width = 100 + model.id;
      camera.height = 50 + model.id;
      camera.prior_focal_length = model.id % 2 == 1;
      for (size_t p = 0; p < model.num_params(); ++p) camera.params.push_back(p + model.id / 7.0);
      camera.camera_id = db.AddCamera(camera);
      cameras.push_back(camera);
    }
    EXPECT_EQ(db.AddImage({0, "x/one.jpg", cameras[0].camera_id}), 1u);
    EXPECT_EQ(db.AddImage({7, "two.jpg", cameras[3].camera_id}), 7u);
    for (int i = 0; i < 5; ++i) {
      kps_a.push_back({10.25f * i, 3.5f + i});
      kps_b.push_back({1.0f / (i + 1), 7.0f * i});
    }
    db.WriteKeypoints(1, kps_a);
    db.WriteKeypoints(7, kps_b);
    // Descriptors: this layer never writes them, but reads counts and deletes them.
    db.Execute(
        "INSERT INTO descriptors(image_id, rows, cols, data) VALUES(1, 5, 128, "
        "zeroblob(640))");
    db.WriteMatches(7, 1, matches);
    db.WriteTwoViewGeometry(1, 7, geometry);
  }
  ColmapDatabase db = ColmapDatabase::Open(path.string(), false);
  const std::vector<CameraRow> read = db.ReadCameras();
  ASSERT_EQ(read.size(), cameras.size());
  for (size_t i = 0; i < read.size(); ++i) {
    EXPECT_EQ(read[i].camera_id, cameras[i].camera_id);
    EXPECT_EQ(read[i].model_id, cameras[i].model_id);
    EXPECT_EQ(read[i].width, cameras[i].width);
    EXPECT_EQ(read[i].height, cameras[i].height);
    EXPECT_EQ(read[i].params, cameras[i].params);
    EXPECT_EQ(read[i].prior_focal_length, cameras[i].prior_focal_length);
  }
  const std::vector<ImageRow> images = db.ReadImages();
  ASSERT_EQ(images.size(), 2u);
  EXPECT_EQ(images[0].image_id, 1u);
  EXPECT_EQ(images[0].name, "x/one.jpg");
  EXPECT_EQ(images[0].camera_id, cameras[0].camera_id);
  EXPECT_EQ(images[1].image_id, 7u);
  EXPECT_EQ(images[1].camera_id, cameras[3].camera_id);
  EXPECT_EQ(db.ReadKeypoints(1), kps_a);
  EXPECT_EQ(db.ReadKeypoints(7), kps_b);
  EXPECT_EQ(db.NumKeypoints(7), 5);
  EXPECT_EQ(db.NumKeypoints(8), -1);
  EXPECT_EQ(db.NumDescriptors(1), 5);
  EXPECT_EQ(db.NumDescriptors(7), -1);
  EXPECT_EQ(db.ReadMatches(7, 1), matches);
  EXPECT_TRUE(db.HasMatches(1, 7));
  const std::optional<TwoViewGeometryRow> g = db.ReadTwoViewGeometry(1, 7);
  ASSERT_TRUE(g.has_value());
  EXPECT_EQ(g->inliers, geometry.inliers);
  EXPECT_EQ(g->config, geometry.config);
  EXPECT_EQ(g->F, geometry.F);
  EXPECT_EQ(g->E, geometry.E);
  EXPECT_EQ(g->H, geometry.H);
  EXPECT_EQ(g->qvec, geometry.qvec);
  EXPECT_EQ(g->tvec, geometry.tvec);
  EXPECT_EQ(db.PairIdsWithMatches(), std::vector<uint64_t>{PairId(1, 7)});
  EXPECT_EQ(db.PairIdsWithTwoViewGeometry(), std::vector<uint64_t>{PairId(1, 7)});
  EXPECT_EQ(db.CountRows("cameras"), 11);
  EXPECT_EQ(db.CountRows("descriptors"), 1);
  EXPECT_THROW(db.CountRows("sqlite_master"), DatabaseError);

  db.DeleteDescriptors(1);
  db.DeleteKeypoints(7);
  db.DeleteMatches(1, 7);
  db.DeleteTwoViewGeometry(7, 1);
  EXPECT_EQ(db.NumDescriptors(1), -1);
  EXPECT_TRUE(db.ReadKeypoints(7).empty());
  EXPECT_FALSE(db.HasMatches(7, 1));
  EXPECT_FALSE(db.HasTwoViewGeometry(1, 7));
  EXPECT_FALSE(db.ReadTwoViewGeometry(1, 7).has_value());
}

INSTANTIATE_TEST_SUITE_P(Creators, RoundTripTest, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "Colmap" : "Ours"; });

TEST(ColmapDatabaseTest, BlobLayoutsInRawRows) {
  TempDir dir;
  const fs::path path = dir / "db.db";
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
    FillSmall(db);
    db.WriteMatches(1, 2, {{3, 4}, {5, 6}});
    TwoViewGeometryRow g;
    g.inliers = {{3, 4}};
    g.config = kTwoViewUncalibrated;
    for (int i = 0; i < 9; ++i) g.F[i] = i + 1;
    g.qvec = {1, 0, 0, 0};
    g.tvec = {7, 8, 9};
    db.WriteTwoViewGeometry(1, 2, g);
  }
  RawDb raw(path);
  // Keypoints: rows = N, cols = 2, float32 x, y.
  EXPECT_EQ(raw.Int("SELECT rows FROM keypoints WHERE image_id = 2"), 10);
  EXPECT_EQ(raw.Int("SELECT cols FROM keypoints WHERE image_id = 2"), 2);
  EXPECT_EQ(raw.Text("SELECT typeof(data) FROM keypoints WHERE image_id = 2"), "blob");
  const auto kps = BlobAs<float>(raw.Blob("SELECT data FROM keypoints WHERE image_id = 2"));
  ASSERT_EQ(kps.size(), 20u);
  EXPECT_EQ(kps[0], 0.5f + 0.5f);  // x of keypoint 0 of image 2
  EXPECT_EQ(kps[1], 100.5f);
  EXPECT_EQ(kps[6], 3.5f + 0.5f);  // x of keypoint 3
  // Cameras: float64 params.
  const auto params = BlobAs<double>(raw.Blob("SELECT params FROM cameras WHERE camera_id = 2"));
  EXPECT_EQ(params, (std::vector<double>{384, 160, 100, 0}));
  EXPECT_EQ(raw.Int("SELECT model FROM cameras WHERE camera_id = 2"), 2);
  // Matches: uint32 N x 2 under pair_id.
  const std::string where = " WHERE pair_id = " + std::to_string(PairId(1, 2));
  EXPECT_EQ(raw.Int("SELECT rows FROM matches" + where), 2);
  EXPECT_EQ(raw.Int("SELECT cols FROM matches" + where), 2);
  EXPECT_EQ(BlobAs<uint32_t>(raw.Blob("SELECT data FROM matches" + where)),
            (std::vector<uint32_t>{3, 4, 5, 6}));
  // Two-view geometry: 72-byte row-major F, 32-byte qvec, 24-byte tvec.
  EXPECT_EQ(raw.Int("SELECT length(F) FROM two_view_geometries" + where), 72);
  EXPECT_EQ(raw.Int("SELECT length(E) FROM two_view_geometries" + where), 72);
  EXPECT_EQ(raw.Int("SELECT length(H) FROM two_view_geometries" + where), 72);
  EXPECT_EQ(raw.Int("SELECT length(qvec) FROM two_view_geometries" + where), 32);
  EXPECT_EQ(raw.Int("SELECT length(tvec) FROM two_view_geometries" + where), 24);
  EXPECT_EQ(raw.Int("SELECT config FROM two_view_geometries" + where), 3);
  EXPECT_EQ(BlobAs<double>(raw.Blob("SELECT F FROM two_view_geometries" + where)),
            (std::vector<double>{1, 2, 3, 4, 5, 6, 7, 8, 9}));
  EXPECT_EQ(BlobAs<double>(raw.Blob("SELECT tvec FROM two_view_geometries" + where)),
            (std::vector<double>{7, 8, 9}));
  EXPECT_EQ(BlobAs<uint32_t>(raw.Blob("SELECT data FROM two_view_geometries" + where)),
            (std::vector<uint32_t>{3, 4}));
}

TEST(ColmapDatabaseTest, MatchesAreStoredWithTheSmallerImageFirst) {
  TempDir dir;
  const fs::path path = dir / "db.db";
  const IndexPairs ab = {{0, 1}, {2, 3}, {9, 8}};
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
    FillSmall(db);
    db.WriteMatches(3, 2, ab);
    EXPECT_EQ(db.ReadMatches(3, 2), ab);
    EXPECT_EQ(db.ReadMatches(2, 3), (IndexPairs{{1, 0}, {3, 2}, {8, 9}}));
  }
  RawDb raw(path);
  EXPECT_EQ(raw.Int("SELECT pair_id FROM matches"), static_cast<int64_t>(PairId(2, 3)));
  EXPECT_EQ(BlobAs<uint32_t>(raw.Blob("SELECT data FROM matches")),
            (std::vector<uint32_t>{1, 0, 3, 2, 8, 9}));
}

// Independent reference: rotation matrix of a unit quaternion (w, x, y, z).
std::array<double, 9> RotationOf(const std::array<double, 4>& q) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  return {
      w * w + x * x - y * y - z * z, 2 * (x * y - w * z),           2 * (x * z + w * y),
      2 * (x * y + w * z),           w * w - x * x + y * y - z * z, 2 * (y * z - w * x),
      2 * (x * z - w * y),           2 * (y * z + w * x),           w * w - x * x - y * y + z * z};
}

std::array<double, 9> Multiply(const std::array<double, 9>& a, const std::array<double, 9>& b) {
  std::array<double, 9> c{};
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k)
      for (int col = 0; col < 3; ++col) c[r * 3 + col] += a[r * 3 + k] * b[k * 3 + col];
  return c;
}

TEST(ColmapDatabaseTest, SwappedTwoViewGeometryIsInvertedConsistently) {
  TempDir dir;
  const fs::path path = dir / "db.db";
  TwoViewGeometryRow g;  // for (a, b) = (3, 1)
  g.inliers = {{0, 5}, {7, 2}};
  g.config = kTwoViewCalibrated;
  g.F = {0.1, -0.3, 0.2, 0.5, 0.05, -0.7, 0.3, 0.9, 0.01};
  g.E = {0, -1, 0.2, 1, 0, -0.4, -0.2, 0.4, 0};
  g.H = {1.1, 0.02, 5, -0.03, 0.95, -2, 1e-4, -2e-4, 1};
  const double n = std::sqrt(0.8 * 0.8 + 0.2 * 0.2 + 0.5 * 0.5 + 0.1 * 0.1);
  g.qvec = {0.8 / n, 0.2 / n, -0.5 / n, 0.1 / n};
  g.tvec = {0.3, -1.2, 2.0};
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
    FillSmall(db);
    db.WriteTwoViewGeometry(3, 1, g);
    const std::optional<TwoViewGeometryRow> back = db.ReadTwoViewGeometry(3, 1);
    ASSERT_TRUE(back.has_value());
    EXPECT_EQ(back->inliers, g.inliers);
    for (int i = 0; i < 9; ++i) {
      EXPECT_DOUBLE_EQ(back->F[i], g.F[i]);
      EXPECT_DOUBLE_EQ(back->E[i], g.E[i]);
      EXPECT_NEAR(back->H[i], g.H[i], 1e-12);
    }
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(back->qvec[i], g.qvec[i], 1e-15);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(back->tvec[i], g.tvec[i], 1e-12);
  }
  RawDb raw(path);
  EXPECT_EQ(raw.Int("SELECT pair_id FROM two_view_geometries"), static_cast<int64_t>(PairId(1, 3)));
  EXPECT_EQ(BlobAs<uint32_t>(raw.Blob("SELECT data FROM two_view_geometries")),
            (std::vector<uint32_t>{5, 0, 2, 7}));
  const auto f = BlobAs<double>(raw.Blob("SELECT F FROM two_view_geometries"));
  const auto h = BlobAs<double>(raw.Blob("SELECT H FROM two_view_geometries"));
  const auto q = BlobAs<double>(raw.Blob("SELECT qvec FROM two_view_geometries"));
  const auto t = BlobAs<double>(raw.Blob("SELECT tvec FROM two_view_geometries"));
  ASSERT_EQ(f.size(), 9u);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EXPECT_DOUBLE_EQ(f[r * 3 + c], g.F[c * 3 + r]);  // F^T
  std::array<double, 9> h_stored{};
  std::copy(h.begin(), h.end(), h_stored.begin());
  const std::array<double, 9> identity = Multiply(h_stored, g.H);  // H^-1 H
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(identity[i], i % 4 == 0 ? 1.0 : 0.0, 1e-12);
  // The stored rotation undoes the given one.
  const std::array<double, 9> r = RotationOf(g.qvec);
  const std::array<double, 9> r_stored = RotationOf({q[0], q[1], q[2], q[3]});
  const std::array<double, 9> rr = Multiply(r_stored, r);
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(rr[i], i % 4 == 0 ? 1.0 : 0.0, 1e-12);
  // x_1 = R x_3 + t, x_3 = R' x_1 + t'  =>  t' = -R' t.
  for (int i = 0; i < 3; ++i) {
    const double expected = -(r_stored[i * 3] * g.tvec[0] + r_stored[i * 3 + 1] * g.tvec[1] +
                              r_stored[i * 3 + 2] * g.tvec[2]);
    EXPECT_NEAR(t[i], expected, 1e-12);
  }
}

TEST(ColmapDatabaseTest, GeometryWithoutInliersHasEmptyBlobs) {
  TempDir dir;
  const fs::path path = dir / "db.db";
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
    FillSmall(db);
    TwoViewGeometryRow g;
    g.config = kTwoViewDegenerate;
    g.F[0] = 5;
    db.WriteTwoViewGeometry(2, 1, g);
    const auto back = db.ReadTwoViewGeometry(1, 2);
    ASSERT_TRUE(back.has_value());
    EXPECT_TRUE(back->inliers.empty());
    EXPECT_EQ(back->config, kTwoViewDegenerate);
    EXPECT_EQ(back->F, (std::array<double, 9>{}));
    EXPECT_EQ(back->qvec, (std::array<double, 4>{1, 0, 0, 0}));
    db.WriteMatches(1, 3, {});
    EXPECT_TRUE(db.HasMatches(3, 1));
    EXPECT_TRUE(db.ReadMatches(3, 1).empty());
  }
  RawDb raw(path);
  EXPECT_EQ(raw.Rows("SELECT rows, cols, length(data), length(F), length(E), length(H), "
                     "length(qvec), length(tvec) FROM two_view_geometries"),
            std::vector<std::string>{"0|2|0|0|0|0|0|0"});
}

TEST(ColmapDatabaseTest, IndicesAreCheckedAgainstKeypointCounts) {
  TempDir dir;
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  FillSmall(db);  // 10 keypoints per image
  try {
    db.WriteMatches(1, 2, {{0, 0}, {9, 10}});
    FAIL() << "out-of-range index accepted";
  } catch (const DatabaseError& e) {
    EXPECT_NE(std::string(e.what()).find("(9, 10) is out of range"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("image 2 has 10"), std::string::npos) << e.what();
  }
  TwoViewGeometryRow g;
  g.inliers = {{10, 0}};
  EXPECT_THROW(db.WriteTwoViewGeometry(1, 3, g), DatabaseError);
  EXPECT_THROW(db.WriteMatches(1, 1, {}), DatabaseError);
  EXPECT_THROW(db.WriteMatches(1, 9, {}), DatabaseError);  // no image 9
  EXPECT_EQ(db.CountRows("matches"), 0);
  db.DeleteKeypoints(2);  // without a keypoints row, indices cannot be checked
  db.WriteMatches(1, 2, {{9, 1000}});
  EXPECT_EQ(db.ReadMatches(1, 2), (IndexPairs{{9, 1000}}));
}

TEST(ColmapDatabaseTest, CameraParameterCountIsChecked) {
  TempDir dir;
  const fs::path path = dir / "db.db";
  ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
  CameraRow camera = SimpleRadial(640, 480, 500);
  camera.params.pop_back();
  try {
    db.AddCamera(camera);
    FAIL() << "3 parameters accepted for SIMPLE_RADIAL";
  } catch (const DatabaseError& e) {
    EXPECT_NE(std::string(e.what()).find("SIMPLE_RADIAL takes 4 parameters"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos);
  }
  camera = SimpleRadial(640, 480, 500);
  camera.model_id = 11;
  EXPECT_THROW(db.AddCamera(camera), DatabaseError);
  camera = SimpleRadial(0, 480, 500);
  EXPECT_THROW(db.AddCamera(camera), DatabaseError);
  EXPECT_EQ(db.CountRows("cameras"), 0);
  EXPECT_THROW(db.AddImage({0, "x.png", 1}), DatabaseError);  // no camera 1
  // A row written by someone else with the wrong blob size is reported when read.
  db.Execute("INSERT INTO cameras VALUES(5, 2, 640, 480, zeroblob(24), 0)");
  EXPECT_THROW(db.ReadCameras(), DatabaseError);
}

TEST(ColmapDatabaseTest, DuplicateImageNameIsRefused) {
  TempDir dir;
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  FillSmall(db);
  EXPECT_THROW(db.AddImage({0, "a.png", 1}), DatabaseError);
  EXPECT_EQ(db.CountRows("images"), 3);
}

TEST(ColmapDatabaseTest, TransactionRollsBackUnlessCommitted) {
  TempDir dir;
  const fs::path path = dir / "db.db";
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
    {
      ColmapDatabase::Transaction transaction = db.BeginTransaction();
      FillSmall(db);
      db.WriteMatches(1, 2, {{1, 1}});
      EXPECT_THROW(db.BeginTransaction(), DatabaseError);  // no nesting
      EXPECT_EQ(db.CountRows("images"), 3);
    }  // destroyed without Commit
    for (const char* table : {"cameras", "images", "keypoints", "matches"}) {
      EXPECT_EQ(db.CountRows(table), 0) << table;
    }
    ColmapDatabase::Transaction transaction = db.BeginTransaction();
    FillSmall(db);
    transaction.Commit();
    EXPECT_THROW(transaction.Commit(), DatabaseError);
  }
  EXPECT_EQ(ColmapDatabase::Open(path.string(), false).CountRows("keypoints"), 3);
}

TEST(ColmapDatabaseTest, MovedDatabaseStaysUsable) {
  TempDir dir;
  ColmapDatabase a = ColmapDatabase::Open((dir / "db.db").string(), true);
  ColmapDatabase b = std::move(a);
  FillSmall(b);
  ColmapDatabase c = ColmapDatabase::Open((dir / "other.db").string(), true);
  c = std::move(b);
  EXPECT_EQ(c.CountRows("images"), 3);
  EXPECT_EQ(c.path(), (dir / "db.db").string());
}

// --- refusals ---

std::string OpenError(const fs::path& path, bool create) {
  try {
    ColmapDatabase::Open(path.string(), create);
  } catch (const DatabaseError& e) {
    return e.what();
  }
  return "";
}

TEST(ColmapDatabaseTest, RefusesATextFileAndLeavesItAlone) {
  TempDir dir;
  const fs::path path = dir / "notes.db";
  std::ofstream(path) << "this is not a database, but it is long enough to look like one......"
                         "..............................................................\n";
  const std::string before = FileBytes(path);
  const std::string error = OpenError(path, true);
  EXPECT_NE(error.find("is not a SQLite database"), std::string::npos) << error;
  EXPECT_NE(error.find(path.string()), std::string::npos) << error;
  EXPECT_EQ(FileBytes(path), before);
}

TEST(ColmapDatabaseTest, RefusesNewerColmapSchemasAndLeavesThemAlone) {
  TempDir dir;
  // Ours plus a rigs table that no COLMAP release writes.
  const fs::path rigs = dir / "rigs.db";
  { ColmapDatabase::Open(rigs.string(), true); }
  {
    RawDb raw(rigs);
    SqliteExec(raw.get(), "CREATE TABLE rigs (rig_id INTEGER PRIMARY KEY NOT NULL)");
    SqliteExec(raw.get(), "PRAGMA journal_mode = DELETE");
  }
  std::string before = FileBytes(rigs);
  std::string error = OpenError(rigs, true);
  EXPECT_NE(error.find("table rigs has columns (rig_id)"), std::string::npos) << error;
  EXPECT_NE(error.find("newer COLMAP"), std::string::npos) << error;
  EXPECT_EQ(FileBytes(rigs), before);

  // images without the prior_* columns (as 3.10+ write it) but without 3.10's pose_priors.
  const fs::path images = dir / "images.db";
  {
    RawDb raw(images);
    SqliteExec(raw.get(),
               "CREATE TABLE cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, model "
               "INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB, "
               "prior_focal_length INTEGER NOT NULL);"
               "CREATE TABLE images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, name "
               "TEXT NOT NULL UNIQUE, camera_id INTEGER NOT NULL);"
               "CREATE TABLE keypoints (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT "
               "NULL, cols INTEGER NOT NULL, data BLOB);"
               "CREATE TABLE descriptors (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT "
               "NULL, cols INTEGER NOT NULL, data BLOB);"
               "CREATE TABLE matches (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT "
               "NULL, cols INTEGER NOT NULL, data BLOB);"
               "CREATE TABLE two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL, rows "
               "INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL, F "
               "BLOB, E BLOB, H BLOB, qvec BLOB, tvec BLOB)");
  }
  before = FileBytes(images);
  error = OpenError(images, true);
  EXPECT_NE(error.find("prior_qw"), std::string::npos) << error;
  EXPECT_EQ(FileBytes(images), before);

  // An SQLite file of another application.
  const fs::path other = dir / "other.db";
  {
    RawDb raw(other);
    SqliteExec(raw.get(), "CREATE TABLE cameras (x INTEGER); CREATE TABLE songs (title TEXT)");
  }
  before = FileBytes(other);
  error = OpenError(other, true);
  EXPECT_NE(error.find("missing table(s) images, keypoints"), std::string::npos) << error;
  EXPECT_EQ(FileBytes(other), before);
}

TEST(ColmapDatabaseTest, RefusesALockedDatabase) {
  TempDir dir;
  const fs::path path = dir / "db.db";
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
    FillSmall(db);
  }
  RawDb writer(path);
  SqliteExec(writer.get(), "BEGIN IMMEDIATE; DELETE FROM matches;");
  const std::string error = OpenError(path, false);
  EXPECT_NE(error.find("is locked by another process"), std::string::npos) << error;
  EXPECT_NE(error.find(path.string()), std::string::npos) << error;
  SqliteExec(writer.get(), "ROLLBACK");
  ColmapDatabase db = ColmapDatabase::Open(path.string(), false);
  EXPECT_EQ(db.CountRows("images"), 3);
  // And a transaction of ours is refused while another connection writes.
  SqliteExec(writer.get(), "BEGIN IMMEDIATE");
  EXPECT_THROW(db.BeginTransaction(), DatabaseError);
  SqliteExec(writer.get(), "ROLLBACK");
}

TEST(ColmapDatabaseTest, MissingEmptyAndTablelessFiles) {
  TempDir dir;
  EXPECT_NE(OpenError(dir / "none.db", false).find("does not exist"), std::string::npos);
  EXPECT_NE(OpenError(dir / "no_folder/x.db", true).find("does not exist"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "none.db"));
  const fs::path empty = dir / "empty.db";
  std::ofstream(empty).close();
  EXPECT_NE(OpenError(empty, false).find("is empty"), std::string::npos);
  EXPECT_EQ(ColmapDatabase::Open(empty.string(), true).CountRows("images"), 0);
  const fs::path tableless = dir / "tableless.db";
  {
    RawDb raw(tableless);
    SqliteExec(raw.get(), "PRAGMA user_version = 1; VACUUM");
  }
  ColmapDatabase db = ColmapDatabase::Open(tableless.string(), true);
  FillSmall(db);
  EXPECT_EQ(db.CountRows("keypoints"), 3);
}

// Like COLMAP, a database gets WAL mode, the two_view_geometries columns of COLMAP 3.5 and its
// release's user_version, but only at the first write: opening and reading (as a run that is then
// refused does) leave a file byte for byte as it was.
TEST(ColmapDatabaseTest, OpeningChangesNothingUntilTheFirstWrite) {
  TempDir dir;
  const fs::path path = dir / "old.db";
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
    FillSmall(db);
  }
  {
    RawDb raw(path);
    // Rebuild two_view_geometries as COLMAP < 3.5 had it (no F/E/H/qvec/tvec), out of WAL mode.
    SqliteExec(raw.get(),
               "DROP TABLE two_view_geometries; CREATE TABLE two_view_geometries (pair_id INTEGER "
               "PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, "
               "config INTEGER NOT NULL); PRAGMA user_version = 0; PRAGMA journal_mode = DELETE");
    SqliteStatement insert(raw.get(), "INSERT INTO two_view_geometries VALUES(?, 1, 2, ?, 2)");
    const uint32_t inlier[2] = {3, 4};
    insert.BindInt64(1, static_cast<int64_t>(PairId(1, 2))).BindBlob(2, inlier, sizeof(inlier));
    insert.Run();
  }
  const std::string before = FileBytes(path);
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), false);
    EXPECT_EQ(db.ReadImages().size(), 3u);
    db.CheckRows();
    const std::optional<TwoViewGeometryRow> geometry = db.ReadTwoViewGeometry(2, 1);
    ASSERT_TRUE(geometry);
    EXPECT_EQ(geometry->inliers, (IndexPairs{{4, 3}}));
    EXPECT_EQ(geometry->config, kTwoViewCalibrated);
    EXPECT_EQ(db.schema().missing_two_view_columns.size(), 5u);
  }
  EXPECT_EQ(FileBytes(path), before);
  EXPECT_FALSE(fs::exists(path.string() + "-wal"));
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), false);
    db.BeginTransaction().Commit();
    EXPECT_TRUE(db.ReadTwoViewGeometry(1, 2));
  }
  RawDb raw(path);
  EXPECT_EQ(raw.Rows("SELECT name FROM pragma_table_info('two_view_geometries')"),
            (std::vector<std::string>{"pair_id", "rows", "cols", "data", "config", "F", "E", "H",
                                      "qvec", "tvec"}));
  EXPECT_EQ(raw.Int("PRAGMA user_version"), 3800);
  EXPECT_EQ(raw.Text("PRAGMA journal_mode"), "wal");
}

// A database written by this layer is read by the real COLMAP: matches_importer verifies our
// matches of a synthetic scene and writes two-view geometries that we read back and check.
TEST(ColmapDatabaseTest, ColmapMatchesImporterVerifiesOurMatches) {
  if (!HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  TempDir dir;
  const fs::path path = dir / "db.db";
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  // 3 cameras f = 500, 640x480, looking down +z at points in front, shifted along x.
  const int kPoints = 200;
  std::vector<std::array<double, 3>> points;
  for (int i = 0; i < kPoints; ++i) points.push_back({2 * u(rng), 1.5 * u(rng), 6 + 2 * u(rng)});
  const double kF = 500, kCx = 320, kCy = 240;
  auto project = [&](const std::array<double, 3>& p, double cam_x, double yaw) {
    const double x = p[0] - cam_x, z = p[2];
    const double xr = std::cos(yaw) * x - std::sin(yaw) * z;
    const double zr = std::sin(yaw) * x + std::cos(yaw) * z;
    return std::array<float, 2>{static_cast<float>(kF * xr / zr + kCx),
                                static_cast<float>(kF * p[1] / zr + kCy)};
  };
  const double cam_x[3] = {0.0, 0.6, 1.2}, yaw[3] = {0.0, 0.05, 0.1};
  {
    ColmapDatabase db = ColmapDatabase::Open(path.string(), true);
    ColmapDatabase::Transaction transaction = db.BeginTransaction();
    const camera_t camera = db.AddCamera(SimpleRadial(640, 480, kF));
    for (int i = 0; i < 3; ++i) {
      const image_t id = db.AddImage({0, "img" + std::to_string(i) + ".png", camera});
      Keypoints2D kps;
      // Image i stores point p at index (p + 37 i) % kPoints: a different order per image, so
      // that a mix-up of the two columns of a pair cannot go unnoticed.
      for (int p = 0; p < kPoints; ++p) {
        kps.push_back(project(points[(p + kPoints - 37 * i) % kPoints], cam_x[i], yaw[i]));
      }
      db.WriteKeypoints(id, kps);
    }
    auto index = [&](int image, int point) { return (point + 37 * image) % kPoints; };
    for (const auto& [a, b] : std::vector<std::pair<int, int>>{{2, 1}, {1, 3}, {3, 2}}) {
      IndexPairs ab;
      for (int p = 0; p < kPoints; ++p) {
        ab.push_back(
            {static_cast<uint32_t>(index(a - 1, p)), static_cast<uint32_t>(index(b - 1, p))});
      }
      db.WriteMatches(a, b, ab);
    }
    transaction.Commit();
  }
  std::ofstream(dir / "pairs.txt") << "img0.png img1.png\nimg1.png img2.png\nimg0.png img2.png\n";
  ASSERT_EQ(RunQuiet("colmap matches_importer --database_path '" + path.string() +
                         "' --match_list_path '" + (dir / "pairs.txt").string() +
                         "' --match_type pairs --SiftMatching.use_gpu 0 "
                         "--SiftMatching.num_threads 1",
                     dir / "log.txt"),
            0)
      << FileBytes(dir / "log.txt");

  ColmapDatabase db = ColmapDatabase::Open(path.string(), false);
  EXPECT_EQ(db.PairIdsWithTwoViewGeometry().size(), 3u);
  for (const auto& [a, b] : std::vector<std::pair<image_t, image_t>>{{2, 1}, {1, 3}, {3, 2}}) {
    const std::optional<TwoViewGeometryRow> g = db.ReadTwoViewGeometry(a, b);
    ASSERT_TRUE(g.has_value());
    EXPECT_GE(g->inliers.size(), static_cast<size_t>(0.95 * kPoints)) << a << "," << b;
    EXPECT_TRUE(g->config == kTwoViewCalibrated || g->config == kTwoViewUncalibrated) << g->config;
    const Keypoints2D ka = db.ReadKeypoints(a), kb = db.ReadKeypoints(b);
    // x_b^T F x_a = 0 in (a, b) orientation, normalised by the epipolar line length.
    double worst = 0;
    for (const auto& m : g->inliers) {
      const double xa[3] = {ka[m[0]][0], ka[m[0]][1], 1}, xb[3] = {kb[m[1]][0], kb[m[1]][1], 1};
      double line[3] = {0, 0, 0};
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) line[r] += g->F[r * 3 + c] * xa[c];
      const double residual = xb[0] * line[0] + xb[1] * line[1] + xb[2] * line[2];
      worst = std::max(worst, std::abs(residual) / std::hypot(line[0], line[1]));
    }
    EXPECT_LT(worst, 0.05) << "pair " << a << "," << b;
    for (const auto& m : g->inliers) {  // inliers pair keypoints of the same 3D point
      const uint32_t pa = (m[0] + kPoints * 2 - 37 * (a - 1)) % kPoints;
      const uint32_t pb = (m[1] + kPoints * 2 - 37 * (b - 1)) % kPoints;
      EXPECT_EQ(pa, pb);
    }
  }
}

}  // namespace
}  // namespace loflat

namespace loflat {
namespace {

// The message of CheckRows after `damage` (SQL) on a small sound database, "" if none.
std::string RowFaultAfter(const std::string& damage) {
  TempDir dir;
  ColmapDatabase db = ColmapDatabase::Open((dir / "db.db").string(), true);
  FillSmall(db);
  db.WriteMatches(1, 2, {{3, 4}, {5, 6}});
  TwoViewGeometryRow g;
  g.inliers = {{3, 4}};
  g.config = kTwoViewUncalibrated;
  db.WriteTwoViewGeometry(1, 2, g);
  db.Execute("PRAGMA foreign_keys = OFF; " + damage);
  try {
    db.CheckRows();
  } catch (const DatabaseError& e) {
    return e.what();
  }
  return "";
}

TEST(ColmapDatabaseTest, CheckRowsNamesTheTableAndRowAtFault) {
  EXPECT_EQ(RowFaultAfter(""), "");
  const auto expect_fault = [](const std::string& damage, const std::string& expected) {
    const std::string error = RowFaultAfter(damage);
    EXPECT_NE(error.find(expected), std::string::npos) << damage << "\n" << error;
    EXPECT_NE(error.find("damaged rows"), std::string::npos) << error;
  };
  expect_fault("UPDATE keypoints SET data = zeroblob(10) WHERE image_id = 2",
               "table keypoints, image 2 'sub/b.png': rows=10 cols=2 but the blob holds 10 bytes");
  expect_fault("UPDATE keypoints SET cols = 3 WHERE image_id = 1",
               "image 1 'a.png': rows=10 cols=3");
  expect_fault("UPDATE images SET camera_id = 999 WHERE image_id = 3",
               "table images, image 3 'c.png': camera_id 999 is not in table cameras");
  expect_fault("UPDATE matches SET rows = 99999",
               "table matches, pair 2147483649 (images 1 'a.png', "
               "2 'sub/b.png'): rows=99999 cols=2");
  expect_fault("UPDATE matches SET data = X'FFFFFF7F' || substr(data, 5)",
               "table matches, pair 2147483649 (images 1 'a.png', 2 'sub/b.png'): row 0 indexes "
               "(2147483647, 4) but the images have 10 and 10 keypoints");
  expect_fault(
      "UPDATE two_view_geometries SET data = X'0000000014000000'",
      "table two_view_geometries, pair 2147483649 (images 1 'a.png', 2 'sub/b.png'): row 0 "
      "indexes (0, 20)");
  expect_fault("UPDATE two_view_geometries SET F = zeroblob(8)", "F holds 8 bytes");
  expect_fault("DELETE FROM images WHERE image_id = 2", "names an image that table images lacks");
  expect_fault("INSERT INTO descriptors VALUES (1, 10, 128, zeroblob(100))",
               "table descriptors, image 1 'a.png': rows=10 cols=128 but the blob holds 100 bytes");
}

}  // namespace
}  // namespace loflat
