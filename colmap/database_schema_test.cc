// The schemas of COLMAP 3.8 to 3.13 from SQL fixtures written from each release's
// Create*Table functions (colmap/testdata/schema_*.sql): detection, creation, registration of new
// images the way each release's feature_extractor does it, refusal of newer schemas, and tables
// this tool does not write left as they were.
#include "colmap/database_schema.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include "colmap/camera_models.h"
#include "colmap/colmap_database.h"
#include "colmap/database_schema_frames.h"
#include "colmap/database_schema_release.h"
#include "colmap/sqlite_statement.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

std::string ReadFile(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::ostringstream out;
  out << file.rdbuf();
  return out.str();
}

class SchemaTest : public testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fs::temp_directory_path() / ("loflat_schema_" + std::to_string(::getpid()) + "_" +
                                     testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // A database file made from colmap/testdata/schema_<name>.sql.
  std::string FromFixture(const std::string& name) {
    const fs::path sql = fs::path(LOFLAT_COLMAP_TESTDATA) / ("schema_" + name + ".sql");
    EXPECT_TRUE(fs::exists(sql)) << sql;
    const std::string path = (dir_ / (name + ".db")).string();
    sqlite3* db = nullptr;
    EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    SqliteExec(db, ReadFile(sql));
    sqlite3_close(db);
    return path;
  }

  fs::path dir_;
};

// A raw connection for looking at what is really stored.
class Raw {
 public:
  explicit Raw(const std::string& path) { sqlite3_open(path.c_str(), &db_); }
  ~Raw() { sqlite3_close(db_); }
  sqlite3* get() { return db_; }
  // Every row of a query, columns joined by '|' (blobs as hex).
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
  int64_t Int(const std::string& sql) {
    SqliteStatement stmt(db_, sql);
    EXPECT_TRUE(stmt.Step()) << sql;
    return stmt.ColumnInt64(0);
  }

 private:
  sqlite3* db_ = nullptr;
};

std::string DetectError(const std::string& path) {
  try {
    ColmapDatabase::Open(path, false);
  } catch (const DatabaseError& e) {
    return e.what();
  }
  return "";
}

// Whitespace-insensitive SQL: runs of blanks become one space, none around punctuation.
std::string NormaliseSql(const std::string& sql) {
  std::string s = std::regex_replace(sql, std::regex("\\s+"), " ");
  s = std::regex_replace(s, std::regex(" ?([(),]) ?"), "$1");
  return std::regex_replace(s, std::regex("^ | $"), "");
}

CameraRow Pinhole(int64_t w, int64_t h) {
  CameraRow camera;
  camera.model_id = CameraModelByName("PINHOLE").id;
  camera.width = w;
  camera.height = h;
  camera.params = {500, 500, w / 2.0, h / 2.0};
  return camera;
}

struct Fixture {
  const char* name;
  DatabaseSchema schema;
  bool images_have_priors;
};

const Fixture kFixtures[] = {
    {"3_8", DatabaseSchema::kColmap38, true},
    {"3_10", DatabaseSchema::kColmap310, false},
    {"3_11", DatabaseSchema::kColmap311, false},
    {"3_12", DatabaseSchema::kColmap312, false},
};

TEST_F(SchemaTest, DetectsEachReleaseFromItsTablesAndColumns) {
  for (const Fixture& fixture : kFixtures) {
    const std::string path = FromFixture(fixture.name);
    Raw raw(path);
    const DetectedSchema detected =
        DetectSchema(ReadTableColumns(raw.get()), static_cast<int>(raw.Int("PRAGMA user_version")));
    EXPECT_EQ(detected.schema, fixture.schema) << fixture.name;
    EXPECT_EQ(detected.images_have_priors, fixture.images_have_priors) << fixture.name;
    EXPECT_TRUE(detected.missing_two_view_columns.empty()) << fixture.name;
    EXPECT_EQ(ColmapDatabase::Open(path, false).schema().schema, fixture.schema) << fixture.name;
  }
  EXPECT_EQ(SchemaName(DatabaseSchema::kColmap312), "COLMAP 3.12-3.13");
}

TEST_F(SchemaTest, DatabasesThatNewerReleasesOpenedKeepTheirOldTables) {
  // A 3.8 database opened by 3.11 (pose_priors added, images keeps its prior columns), then by
  // 3.12 (rig and frame tables added).
  const std::string path = FromFixture("3_8");
  Raw raw(path);
  TableColumnMap tables = ReadTableColumns(raw.get());
  tables["pose_priors"] = {"image_id", "position", "coordinate_system", "position_covariance"};
  DetectedSchema detected = DetectSchema(tables, 3900);
  EXPECT_EQ(detected.schema, DatabaseSchema::kColmap311);
  EXPECT_TRUE(detected.images_have_priors);
  tables["rigs"] = {"rig_id", "ref_sensor_id", "ref_sensor_type"};
  tables["rig_sensors"] = {"rig_id", "sensor_id", "sensor_type", "sensor_from_rig"};
  tables["frames"] = {"frame_id", "rig_id"};
  tables["frame_data"] = {"frame_id", "data_id", "sensor_id", "sensor_type"};
  detected = DetectSchema(tables, 3900);
  EXPECT_EQ(detected.schema, DatabaseSchema::kColmap312);
  EXPECT_TRUE(detected.images_have_priors);
  // A database of COLMAP < 3.5: two_view_geometries without F/E/H/qvec/tvec, or only some.
  tables["two_view_geometries"] = {"pair_id", "rows", "cols", "data", "config"};
  EXPECT_EQ(DetectSchema(tables, 0).missing_two_view_columns,
            (std::vector<std::string>{"F", "E", "H", "qvec", "tvec"}));
  tables["two_view_geometries"] = {"pair_id", "rows", "cols", "data", "config", "F", "E"};
  EXPECT_EQ(DetectSchema(tables, 0).missing_two_view_columns,
            (std::vector<std::string>{"H", "qvec", "tvec"}));
}

TEST_F(SchemaTest, RefusesANewerColmapNamingWhatWasFoundAndLeavesItAlone) {
  const std::string path = FromFixture("4_0");
  const std::string before = ReadFile(path);
  std::string error = DetectError(path);
  EXPECT_NE(error.find(path), std::string::npos) << error;
  EXPECT_NE(error.find("user_version is 4000000"), std::string::npos) << error;
  EXPECT_NE(error.find("found tables: cameras, descriptors, frame_data, frames, images, keypoints, "
                       "matches, pose_priors, rig_sensors, rigs, sqlite_sequence, survey_notes, "
                       "two_view_geometries"),
            std::string::npos)
      << error;
  EXPECT_NE(error.find("newer COLMAP"), std::string::npos) << error;
  EXPECT_EQ(ReadFile(path), before);
  EXPECT_FALSE(fs::exists(path + "-wal"));

  // The same tables under a known user_version: the first table whose columns differ is named.
  {
    Raw raw(path);
    SqliteExec(raw.get(), "PRAGMA user_version = 3900");
  }
  const std::string before_columns = ReadFile(path);
  error = DetectError(path);
  EXPECT_NE(error.find("table descriptors has columns (image_id, type, rows, cols, data)"),
            std::string::npos)
      << error;
  EXPECT_NE(error.find("found tables: cameras"), std::string::npos) << error;
  EXPECT_EQ(ReadFile(path), before_columns);
  {
    Raw raw(path);
    SqliteExec(raw.get(),
               "DROP TABLE descriptors; CREATE TABLE descriptors (image_id INTEGER PRIMARY KEY NOT "
               "NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB)");
  }
  error = DetectError(path);
  EXPECT_NE(error.find("table pose_priors has columns (pose_prior_id, corr_data_id, "
                       "corr_sensor_id, corr_sensor_type, position, position_covariance, gravity, "
                       "coordinate_system)"),
            std::string::npos)
      << error;
}

TEST_F(SchemaTest, RefusesSchemasNoReleaseWrites) {
  const std::string path = FromFixture("3_12");
  Raw raw(path);
  TableColumnMap tables = ReadTableColumns(raw.get());
  auto refusal = [](const TableColumnMap& t) {
    try {
      DetectSchema(t, 3900);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  TableColumnMap partial = tables;
  partial.erase("frames");
  partial.erase("frame_data");
  std::string error = refusal(partial);
  EXPECT_NE(error.find("rig/frame table(s) rigs, rig_sensors but not frames, frame_data"),
            std::string::npos)
      << error;
  TableColumnMap no_priors = tables;
  no_priors.erase("pose_priors");
  error = refusal(no_priors);
  EXPECT_NE(error.find("not their pose_priors table"), std::string::npos) << error;
  TableColumnMap missing = tables;
  missing.erase("two_view_geometries");
  missing.erase("matches");
  error = refusal(missing);
  EXPECT_NE(error.find("is not a COLMAP database: missing table(s) matches, two_view_geometries"),
            std::string::npos)
      << error;
  EXPECT_NE(error.find("found tables: cameras, descriptors"), std::string::npos) << error;
  TableColumnMap renamed = tables;
  renamed["frames"] = {"frame_id", "rig", "timestamp"};
  error = refusal(renamed);
  EXPECT_NE(error.find("table frames has columns (frame_id, rig, timestamp), COLMAP 3.8-3.13 "
                       "write (frame_id, rig_id)"),
            std::string::npos)
      << error;
}

// The statements CreateSchemaSql gives, run in an empty database, make the same tables and
// indices as the fixture written independently from the release's source.
TEST_F(SchemaTest, CreatedSchemaIsTheFixturesSchema) {
  for (const Fixture& fixture : kFixtures) {
    const std::string theirs = FromFixture(fixture.name);
    const std::string ours = (dir_ / (std::string("ours_") + fixture.name + ".db")).string();
    {
      Raw raw(ours);
      for (const std::string& sql : CreateSchemaSql(fixture.schema)) SqliteExec(raw.get(), sql);
    }
    const std::string master =
        "SELECT type, name, tbl_name, sql FROM sqlite_master WHERE name NOT IN ('survey_notes') "
        "ORDER BY name";
    std::vector<std::string> a = Raw(theirs).Rows(master), b = Raw(ours).Rows(master);
    ASSERT_EQ(a.size(), b.size()) << fixture.name;
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(NormaliseSql(a[i]), NormaliseSql(b[i])) << fixture.name;
    }
    std::vector<std::string> expected_tables;
    for (const std::string& row :
         Raw(ours).Rows("SELECT name FROM sqlite_master WHERE type = 'table' AND name != "
                        "'sqlite_sequence' ORDER BY rowid")) {
      expected_tables.push_back(row);
    }
    EXPECT_EQ(SchemaTables(fixture.schema), expected_tables) << fixture.name;
  }
}

TEST_F(SchemaTest, NewDatabasesGetTheChosenReleasesSchemaAndUserVersion) {
  const struct {
    const char* release;
    DatabaseSchema schema;
    int user_version;
  } cases[] = {
      {"3.8", DatabaseSchema::kColmap38, 3800},   {"3.9", DatabaseSchema::kColmap38, 3900},
      {"3.10", DatabaseSchema::kColmap310, 3900}, {"3.11", DatabaseSchema::kColmap311, 3900},
      {"3.12", DatabaseSchema::kColmap312, 3900}, {"3.13.0", DatabaseSchema::kColmap312, 3900}};
  for (const auto& c : cases) {
    const std::string path = (dir_ / (std::string(c.release) + ".db")).string();
    {
      ColmapDatabase db = ColmapDatabase::Open(path, true, 1000, *ParseColmapRelease(c.release));
      EXPECT_EQ(db.schema().schema, c.schema) << c.release;
    }
    Raw raw(path);
    EXPECT_EQ(raw.Int("PRAGMA user_version"), c.user_version) << c.release;
    EXPECT_EQ(DetectSchema(ReadTableColumns(raw.get()), c.user_version).schema, c.schema);
    EXPECT_EQ(ColmapDatabase::Open(path, false).schema().schema, c.schema) << c.release;
  }
  EXPECT_THROW(ColmapDatabase::Open((dir_ / "x.db").string(), true, 1000, {4, 0, 0}),
               std::invalid_argument);
  EXPECT_FALSE(fs::exists(dir_ / "x.db"));
}

// Rows of every table this tool does not write, and of the rows that were there before.
std::vector<std::string> UntouchedRows(Raw& raw, DatabaseSchema schema) {
  std::vector<std::string> rows = raw.Rows("SELECT note FROM survey_notes");
  std::vector<std::string> queries = {
      "SELECT camera_id, model, width, height, hex(params), prior_focal_length FROM cameras WHERE "
      "camera_id IN (SELECT camera_id FROM images WHERE image_id <= 2)",
      "SELECT * FROM images WHERE image_id <= 2",
      "SELECT image_id, hex(data) FROM keypoints WHERE image_id <= 2"};
  if (schema != DatabaseSchema::kColmap38)
    queries.push_back("SELECT hex(position) FROM pose_priors");
  if (schema == DatabaseSchema::kColmap312) {
    queries.push_back(
        "SELECT rig_id, sensor_id, sensor_type, hex(sensor_from_rig) FROM rig_sensors");
    queries.push_back("SELECT * FROM rigs WHERE rig_id = 1");
    queries.push_back("SELECT * FROM frames WHERE frame_id = 1");
    queries.push_back("SELECT * FROM frame_data WHERE frame_id = 1");
  }
  for (const std::string& sql : queries) {
    for (const std::string& row : raw.Rows(sql)) rows.push_back(sql + ": " + row);
  }
  return rows;
}

TEST_F(SchemaTest, RegistersNewImagesAsEachReleasesFeatureExtractor) {
  for (const Fixture& fixture : kFixtures) {
    SCOPED_TRACE(fixture.name);
    const std::string path = FromFixture(fixture.name);
    std::vector<std::string> tables_before, untouched_before;
    {
      Raw raw(path);
      tables_before = raw.Rows("SELECT name FROM sqlite_master ORDER BY name");
      untouched_before = UntouchedRows(raw, fixture.schema);
    }
    image_t new_camera_image = 0, old_camera_image = 0;
    camera_t new_camera = 0;
    {
      ColmapDatabase db = ColmapDatabase::Open(path, false);
      auto transaction = db.BeginTransaction();
      new_camera = db.AddCamera(Pinhole(320, 240));
      new_camera_image = db.AddImage({0, "c.png", new_camera});
      old_camera_image = db.AddImage({0, "d.png", 1});
      db.WriteKeypoints(new_camera_image, {{1.5f, 2.5f}, {3.5f, 4.5f}});
      db.WriteKeypoints(old_camera_image, {{1.5f, 2.5f}});
      db.WriteMatches(new_camera_image, old_camera_image, {{0, 0}});
      transaction.Commit();
    }
    Raw raw(path);
    EXPECT_EQ(raw.Rows("SELECT name FROM sqlite_master ORDER BY name"), tables_before);
    EXPECT_EQ(UntouchedRows(raw, fixture.schema), untouched_before);
    EXPECT_EQ(raw.Int("SELECT count(*) FROM images"), 4);
    if (fixture.images_have_priors) {
      EXPECT_EQ(raw.Int("SELECT count(*) FROM images WHERE image_id > 2 AND prior_qw IS NULL"), 2);
    }
    if (fixture.schema != DatabaseSchema::kColmap312) continue;
    // The new camera is the reference sensor of a rig of its own; camera 1 keeps its rig.
    const int64_t new_rig = raw.Int("SELECT max(rig_id) FROM rigs");
    EXPECT_EQ(raw.Rows("SELECT rig_id, ref_sensor_id, ref_sensor_type FROM rigs ORDER BY rig_id"),
              (std::vector<std::string>{
                  "1|1|0", std::to_string(new_rig) + "|" + std::to_string(new_camera) + "|0"}));
    // One frame per new image, in its camera's rig, with the image as its only data.
    EXPECT_EQ(
        raw.Rows("SELECT f.rig_id, d.data_id, d.sensor_id, d.sensor_type FROM frames f "
                 "JOIN frame_data d USING (frame_id) WHERE f.frame_id > 1 ORDER BY "
                 "d.data_id"),
        (std::vector<std::string>{std::to_string(new_rig) + "|" + std::to_string(new_camera_image) +
                                      "|" + std::to_string(new_camera) + "|0",
                                  "1|" + std::to_string(old_camera_image) + "|1|0"}));
    EXPECT_EQ(raw.Int("SELECT count(*) FROM frames"), 3);
    EXPECT_EQ(raw.Int("SELECT count(*) FROM images WHERE image_id NOT IN (SELECT data_id FROM "
                      "frame_data WHERE sensor_type = 0)"),
              0);
  }
}

TEST_F(SchemaTest, ACameraInAnotherRigKeepsItAndEveryCameraGetsOne) {
  const std::string path = FromFixture("3_12");
  {
    ColmapDatabase db = ColmapDatabase::Open(path, false);
    // Camera 2 is a non-reference sensor of rig 1 (rig_sensors): its new image joins that rig.
    db.AddImage({0, "e.png", 2});
    // A camera without a rig (as a 3.11 database opened by 3.12 has them) gets one on its first
    // new image.
    db.Execute("INSERT INTO cameras VALUES (7, 1, 320, 240, zeroblob(32), 0)");
    EXPECT_EQ(RigOfCamera(db.handle(), 7), 0);
    db.AddImage({0, "f.png", 7});
  }
  Raw raw(path);
  EXPECT_EQ(raw.Rows("SELECT f.rig_id, d.sensor_id FROM frames f JOIN frame_data d USING "
                     "(frame_id) WHERE f.frame_id > 1 ORDER BY f.frame_id"),
            (std::vector<std::string>{"1|2", "2|7"}));
  EXPECT_EQ(raw.Rows("SELECT rig_id, ref_sensor_id FROM rigs ORDER BY rig_id"),
            (std::vector<std::string>{"1|1", "2|7"}));
}

TEST_F(SchemaTest, DeletingAnImageRemovesItFromItsFrame) {
  const std::string path = FromFixture("3_12");
  {
    ColmapDatabase db = ColmapDatabase::Open(path, false);
    db.DeleteImage(2);
  }
  {
    Raw raw(path);
    EXPECT_EQ(raw.Rows("SELECT frame_id, data_id FROM frame_data"),
              (std::vector<std::string>{"1|1"}));
    EXPECT_EQ(raw.Int("SELECT count(*) FROM frames"), 1);
  }
  {
    ColmapDatabase db = ColmapDatabase::Open(path, false);
    db.DeleteImage(1);
  }
  Raw raw(path);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM frame_data"), 0);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM frames"), 0);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM rigs"), 1);         // rigs stay with their cameras
  EXPECT_EQ(raw.Int("SELECT count(*) FROM pose_priors"), 0);  // ON DELETE CASCADE, as COLMAP
}

TEST_F(SchemaTest, AFailedRegistrationWritesNeitherImageNorFrame) {
  const std::string path = FromFixture("3_12");
  {
    ColmapDatabase db = ColmapDatabase::Open(path, false);
    // frame_data already names data_id 3, so the frame of the next image (id 3) cannot be added.
    db.Execute("INSERT INTO frames VALUES (2, 1); INSERT INTO frame_data VALUES (2, 3, 1, 0)");
    try {
      db.AddImage({0, "g.png", 1});
      ADD_FAILURE() << "the image was added without its frame";
    } catch (const DatabaseError& e) {
      EXPECT_NE(std::string(e.what()).find("adding image 'g.png'"), std::string::npos) << e.what();
    }
  }
  Raw raw(path);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM images"), 2);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM frames"), 2);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM frame_data"), 3);
}

// The frames that COLMAP 3.12-3.13's database_merger leaves in the rig of the wrong camera make
// its mapper abort: CheckRows names them, RepairFrameRigs puts them into their camera's rig.
TEST_F(SchemaTest, FramesOutsideTheirCamerasRigAreNamedAndRepaired) {
  const std::string path = FromFixture("3_12");
  ColmapDatabase db = ColmapDatabase::Open(path, false);
  db.Execute(
      "INSERT INTO cameras VALUES (3, 1, 320, 240, zeroblob(32), 0); INSERT INTO rigs VALUES (2, "
      "3, 0); INSERT INTO images(image_id, name, camera_id) VALUES (3, 'c.png', 3); INSERT INTO "
      "frames VALUES (2, 1); INSERT INTO frame_data VALUES (2, 3, 3, 0)");
  try {
    db.CheckRows();
    ADD_FAILURE() << "the misplaced frame was not found";
  } catch (const DatabaseError& e) {
    EXPECT_NE(std::string(e.what()).find(
                  "table frames, frame 2: its rig 1 does not hold camera 3 of image 3 'c.png'"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(db.RepairFrameRigs(), 1);
  EXPECT_NO_THROW(db.CheckRows());
  Raw raw(path);
  EXPECT_EQ(raw.Rows("SELECT frame_id, rig_id FROM frames ORDER BY frame_id"),
            (std::vector<std::string>{"1|1", "2|2"}));
  EXPECT_EQ(db.RepairFrameRigs(), 0);
}

// --- releases ---

TEST(ColmapReleaseTest, ReadsTheReleaseFromColmapHelp) {
  auto release = ReleaseFromHelp(
      "COLMAP 3.8 -- Structure-from-Motion and Multi-View Stereo\n"
      "              (Commit Unknown on Unknown without CUDA)\n\nUsage:\n");
  ASSERT_TRUE(release);
  EXPECT_EQ(release->ToString(), "3.8");
  release = ReleaseFromHelp("COLMAP 3.13.0 -- Structure-from-Motion and Multi-View Stereo\n");
  ASSERT_TRUE(release);
  EXPECT_EQ(release->ToString(), "3.13.0");
  EXPECT_EQ(release->MinorKey(), 3013);
  release = ReleaseFromHelp("\nCOLMAP 3.14.0.dev0 -- Structure-from-Motion\n");
  ASSERT_TRUE(release);
  EXPECT_EQ(release->ToString(), "3.14.0");
  EXPECT_FALSE(ReleaseFromHelp("colmap: command not found\n"));
  EXPECT_FALSE(ReleaseFromHelp("a\nb\nc\nCOLMAP 3.8 -- too late\n"));
  EXPECT_EQ(ParseColmapRelease("v3.12.6")->ToString(), "3.12.6");
  EXPECT_FALSE(ParseColmapRelease("3"));
  EXPECT_FALSE(ParseColmapRelease("3.12-rc"));
}

TEST(ColmapReleaseTest, SchemaAndUserVersionOfEachRelease) {
  EXPECT_EQ(SchemaOfRelease({3, 8, -1}), DatabaseSchema::kColmap38);
  EXPECT_EQ(SchemaOfRelease({3, 9, 1}), DatabaseSchema::kColmap38);
  EXPECT_EQ(SchemaOfRelease({3, 10, -1}), DatabaseSchema::kColmap310);
  EXPECT_EQ(SchemaOfRelease({3, 11, 1}), DatabaseSchema::kColmap311);
  EXPECT_EQ(SchemaOfRelease({3, 12, 6}), DatabaseSchema::kColmap312);
  EXPECT_EQ(SchemaOfRelease({3, 13, 0}), DatabaseSchema::kColmap312);
  EXPECT_EQ(UserVersionOfRelease({3, 8, -1}), 3800);
  EXPECT_EQ(UserVersionOfRelease({3, 9, -1}), 3900);
  EXPECT_EQ(UserVersionOfRelease({3, 13, 0}), 3900);
  try {
    SchemaOfRelease({4, 0, 0});
    ADD_FAILURE() << "4.0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("supported: 3.8 to 3.13"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SchemaOfRelease({3, 7, -1}), std::invalid_argument);
}

class ReleaseForNewDatabaseTest : public SchemaTest {
 protected:
  // A program that prints `first_line` for `help`, as a stand-in for a colmap binary.
  std::string FakeColmap(const std::string& first_line) {
    const fs::path script = dir_ / "colmap";
    std::ofstream(script) << "#!/bin/sh\necho '" << first_line << "'\necho\necho 'Usage:'\n";
    fs::permissions(script, fs::perms::owner_all);
    return script.string();
  }
  std::ostringstream log_;
};

TEST_F(ReleaseForNewDatabaseTest, OptionThenInstalledColmapThenOldest) {
  EXPECT_EQ(ReleaseForNewDatabase("3.12", "/nonexistent/colmap", "t: ", log_).ToString(), "3.12");
  EXPECT_NE(log_.str().find("COLMAP 3.12 (COLMAP 3.12-3.13, --colmap_version)"), std::string::npos)
      << log_.str();
  EXPECT_THROW(ReleaseForNewDatabase("3.7", "", "t: ", log_), std::invalid_argument);
  EXPECT_THROW(ReleaseForNewDatabase("latest", "", "t: ", log_), std::invalid_argument);

  log_.str("");
  EXPECT_EQ(ReleaseForNewDatabase("", "/nonexistent/colmap", "t: ", log_).ToString(), "3.8");
  EXPECT_NE(log_.str().find("version is unknown ('/nonexistent/colmap' was not found)"),
            std::string::npos)
      << log_.str();

  log_.str("");
  const std::string colmap_312 = FakeColmap("COLMAP 3.12.1 -- Structure-from-Motion");
  EXPECT_EQ(ReleaseForNewDatabase("", colmap_312, "t: ", log_).ToString(), "3.12.1");
  EXPECT_NE(log_.str().find("the installed '" + colmap_312 + "'"), std::string::npos) << log_.str();

  log_.str("");
  const std::string colmap_41 = FakeColmap("COLMAP 4.1.1 -- Structure-from-Motion");
  EXPECT_EQ(ReleaseForNewDatabase("", colmap_41, "t: ", log_).ToString(), "3.13");
  EXPECT_NE(log_.str().find("the newest supported: the installed COLMAP is 4.1.1"),
            std::string::npos)
      << log_.str();

  log_.str("");
  const std::string broken = FakeColmap("Segmentation fault");
  EXPECT_EQ(ReleaseForNewDatabase("", broken, "t: ", log_).ToString(), "3.8");
  EXPECT_NE(log_.str().find("did not print 'COLMAP <version>'"), std::string::npos) << log_.str();
}

}  // namespace
}  // namespace loflat
