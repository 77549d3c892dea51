#include "colmap/database_schema.h"

#include <algorithm>
#include <stdexcept>

#include "colmap/sqlite_statement.h"

namespace loflat {

namespace {

using Columns = std::vector<std::string>;

// --- the tables, as each release creates them ---

const char kCamerasSql[] =
    "CREATE TABLE cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, model INTEGER NOT "
    "NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB, prior_focal_length "
    "INTEGER NOT NULL)";
const char kImagesWithPriorsSql[] =
    "CREATE TABLE images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, name TEXT NOT NULL "
    "UNIQUE, camera_id INTEGER NOT NULL, prior_qw REAL, prior_qx REAL, prior_qy REAL, prior_qz "
    "REAL, prior_tx REAL, prior_ty REAL, prior_tz REAL, CONSTRAINT image_id_check CHECK(image_id "
    ">= 0 and image_id < 2147483647), FOREIGN KEY(camera_id) REFERENCES cameras(camera_id))";
const char kImagesSql[] =
    "CREATE TABLE images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, name TEXT NOT NULL "
    "UNIQUE, camera_id INTEGER NOT NULL, CONSTRAINT image_id_check CHECK(image_id >= 0 and "
    "image_id < 2147483647), FOREIGN KEY(camera_id) REFERENCES cameras(camera_id))";
const char kImageNameIndexSql[] = "CREATE UNIQUE INDEX index_name ON images(name)";
const char kPosePriors310Sql[] =
    "CREATE TABLE pose_priors (image_id INTEGER PRIMARY KEY NOT NULL, position BLOB, "
    "coordinate_system INTEGER NOT NULL, FOREIGN KEY(image_id) REFERENCES images(image_id) ON "
    "DELETE CASCADE)";
const char kPosePriors311Sql[] =
    "CREATE TABLE pose_priors (image_id INTEGER PRIMARY KEY NOT NULL, position BLOB, "
    "coordinate_system INTEGER NOT NULL, position_covariance BLOB, FOREIGN KEY(image_id) "
    "REFERENCES images(image_id) ON DELETE CASCADE)";
const char kKeypointsSql[] =
    "CREATE TABLE keypoints (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols "
    "INTEGER NOT NULL, data BLOB, FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE "
    "CASCADE)";
const char kDescriptorsSql[] =
    "CREATE TABLE descriptors (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols "
    "INTEGER NOT NULL, data BLOB, FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE "
    "CASCADE)";
const char kMatchesSql[] =
    "CREATE TABLE matches (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols "
    "INTEGER NOT NULL, data BLOB)";
const char kTwoViewGeometriesSql[] =
    "CREATE TABLE two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT "
    "NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL, F BLOB, E BLOB, H BLOB, qvec "
    "BLOB, tvec BLOB)";
const char kRigsSql[] =
    "CREATE TABLE rigs (rig_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, ref_sensor_id INTEGER "
    "NOT NULL, ref_sensor_type INTEGER NOT NULL)";
const char kRigsIndexSql[] =
    "CREATE UNIQUE INDEX rig_ref_sensor_assignment ON rigs(ref_sensor_id, ref_sensor_type)";
const char kRigSensorsSql[] =
    "CREATE TABLE rig_sensors (rig_id INTEGER NOT NULL, sensor_id INTEGER NOT NULL, sensor_type "
    "INTEGER NOT NULL, sensor_from_rig BLOB, FOREIGN KEY(rig_id) REFERENCES rigs(rig_id) ON DELETE "
    "CASCADE)";
const char kRigSensorsIndexSql[] =
    "CREATE UNIQUE INDEX rig_sensor_assignment ON rig_sensors(sensor_id, sensor_type)";
const char kFramesSql[] =
    "CREATE TABLE frames (frame_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, rig_id INTEGER NOT "
    "NULL, FOREIGN KEY(rig_id) REFERENCES rigs(rig_id) ON DELETE CASCADE)";
const char kFrameDataSql[] =
    "CREATE TABLE frame_data (frame_id INTEGER NOT NULL, data_id INTEGER NOT NULL, sensor_id "
    "INTEGER NOT NULL, sensor_type INTEGER NOT NULL, FOREIGN KEY(frame_id) REFERENCES "
    "frames(frame_id) ON DELETE CASCADE)";
const char kFrameDataIndexSql[] =
    "CREATE UNIQUE INDEX frame_sensor_assignment ON frame_data(data_id, sensor_type)";

// --- the columns that releases 3.8 to 3.13 give each COLMAP table ---

const Columns kImageColumns = {"image_id", "name", "camera_id"};
const Columns kImagePriorColumns = {"prior_qw", "prior_qx", "prior_qy", "prior_qz",
                                    "prior_tx", "prior_ty", "prior_tz"};
const Columns kPosePriorColumns310 = {"image_id", "position", "coordinate_system"};
const Columns kPosePriorColumns311 = {"image_id", "position", "coordinate_system",
                                      "position_covariance"};
const Columns kTwoViewColumns = {"pair_id", "rows", "cols", "data", "config",
                                 "F",       "E",    "H",    "qvec", "tvec"};
constexpr size_t kTwoViewColumnsBefore35 = 5;

const std::vector<std::pair<std::string, Columns>>& FixedTables() {
  static const std::vector<std::pair<std::string, Columns>> tables = {
      {"cameras", {"camera_id", "model", "width", "height", "params", "prior_focal_length"}},
      {"keypoints", {"image_id", "rows", "cols", "data"}},
      {"descriptors", {"image_id", "rows", "cols", "data"}},
      {"matches", {"pair_id", "rows", "cols", "data"}},
      {"rigs", {"rig_id", "ref_sensor_id", "ref_sensor_type"}},
      {"rig_sensors", {"rig_id", "sensor_id", "sensor_type", "sensor_from_rig"}},
      {"frames", {"frame_id", "rig_id"}},
      {"frame_data", {"frame_id", "data_id", "sensor_id", "sensor_type"}},
  };
  return tables;
}

const Columns kRigTables = {"rigs", "rig_sensors", "frames", "frame_data"};
const Columns kCoreTables = {"cameras",     "images",  "keypoints",
                             "descriptors", "matches", "two_view_geometries"};

std::string Join(const Columns& names) {
  std::string joined;
  for (const std::string& name : names) joined += (joined.empty() ? "" : ", ") + name;
  return joined;
}

Columns Concat(const Columns& a, const Columns& b) {
  Columns all = a;
  all.insert(all.end(), b.begin(), b.end());
  return all;
}

// "found tables cameras, images, ..." for every message of a refusal.
std::string FoundTables(const TableColumnMap& tables) {
  Columns names;
  for (const auto& entry : tables) names.push_back(entry.first);
  return "found tables: " + (names.empty() ? std::string("none") : Join(names));
}

[[noreturn]] void Refuse(const std::string& what, const TableColumnMap& tables) {
  throw std::runtime_error("has a schema that no COLMAP release from 3.8 to 3.13 writes: " + what +
                           " (" + FoundTables(tables) +
                           "). A newer COLMAP, or another program, made it; this tool reads and "
                           "writes the schemas of COLMAP 3.8 to 3.13");
}

void CheckColumns(const TableColumnMap& tables, const std::string& table,
                  const std::vector<Columns>& accepted) {
  const auto found = tables.find(table);
  if (found == tables.end()) return;
  if (std::find(accepted.begin(), accepted.end(), found->second) != accepted.end()) return;
  std::string expected;
  for (const Columns& columns : accepted) {
    expected += (expected.empty() ? "(" : " or (") + Join(columns) + ")";
  }
  Refuse("table " + table + " has columns (" + Join(found->second) + "), COLMAP 3.8-3.13 write " +
             expected,
         tables);
}

bool IsPrefixOf(const Columns& prefix, const Columns& full) {
  return prefix.size() <= full.size() && std::equal(prefix.begin(), prefix.end(), full.begin());
}

}  // namespace

std::string SchemaName(DatabaseSchema schema) {
  switch (schema) {
    case DatabaseSchema::kColmap38:
      return "COLMAP 3.8-3.9";
    case DatabaseSchema::kColmap310:
      return "COLMAP 3.10";
    case DatabaseSchema::kColmap311:
      return "COLMAP 3.11";
    case DatabaseSchema::kColmap312:
      return "COLMAP 3.12-3.13";
  }
  return "COLMAP ?";
}

bool HasRigsAndFrames(DatabaseSchema schema) {
  return schema == DatabaseSchema::kColmap312;
}

const std::vector<std::string>& TwoViewColumnsAddedIn35() {
  static const Columns added(kTwoViewColumns.begin() + kTwoViewColumnsBefore35,
                             kTwoViewColumns.end());
  return added;
}

TableColumnMap ReadTableColumns(sqlite3* db) {
  TableColumnMap tables;
  SqliteStatement names(db, "SELECT name FROM sqlite_master WHERE type = 'table'");
  while (names.Step()) tables[names.ColumnText(0)];
  for (auto& [table, columns] : tables) {
    SqliteStatement info(db, "SELECT name FROM pragma_table_info(?) ORDER BY cid");
    info.BindText(1, table);
    while (info.Step()) columns.push_back(info.ColumnText(0));
  }
  return tables;
}

DetectedSchema DetectSchema(const TableColumnMap& tables, int user_version) {
  Columns missing;
  for (const std::string& table : kCoreTables) {
    if (tables.count(table) == 0) missing.push_back(table);
  }
  if (!missing.empty()) {
    throw std::runtime_error("is not a COLMAP database: missing table(s) " + Join(missing) + " (" +
                             FoundTables(tables) + ")");
  }
  if (user_version > kNewestKnownUserVersion) {
    Refuse("PRAGMA user_version is " + std::to_string(user_version) + ", above the " +
               std::to_string(kNewestKnownUserVersion) + " of COLMAP 3.9-3.13",
           tables);
  }
  for (const auto& [table, columns] : FixedTables()) CheckColumns(tables, table, {columns});
  CheckColumns(tables, "images", {Concat(kImageColumns, kImagePriorColumns), kImageColumns});
  CheckColumns(tables, "pose_priors", {kPosePriorColumns310, kPosePriorColumns311});

  DetectedSchema detected;
  const Columns& two_view = tables.at("two_view_geometries");
  if (two_view.size() < kTwoViewColumnsBefore35 || !IsPrefixOf(two_view, kTwoViewColumns)) {
    Refuse("table two_view_geometries has columns (" + Join(two_view) +
               "), COLMAP 3.8-3.13 write (" + Join(kTwoViewColumns) + ")",
           tables);
  }
  detected.missing_two_view_columns.assign(kTwoViewColumns.begin() + two_view.size(),
                                           kTwoViewColumns.end());
  detected.images_have_priors = tables.at("images").size() > kImageColumns.size();

  Columns rig_tables, no_rig_tables;
  for (const std::string& table : kRigTables) {
    (tables.count(table) > 0 ? rig_tables : no_rig_tables).push_back(table);
  }
  const auto pose_priors = tables.find("pose_priors");
  if (!rig_tables.empty()) {
    if (!no_rig_tables.empty()) {
      Refuse("it has the rig/frame table(s) " + Join(rig_tables) + " but not " +
                 Join(no_rig_tables) + ", which COLMAP 3.12-3.13 create together",
             tables);
    }
    if (pose_priors == tables.end() || pose_priors->second != kPosePriorColumns311) {
      Refuse("it has the rig/frame tables of COLMAP 3.12-3.13 but not their pose_priors table (" +
                 Join(kPosePriorColumns311) + ")",
             tables);
    }
    detected.schema = DatabaseSchema::kColmap312;
  } else if (pose_priors != tables.end()) {
    detected.schema = pose_priors->second == kPosePriorColumns311 ? DatabaseSchema::kColmap311
                                                                  : DatabaseSchema::kColmap310;
  } else if (detected.images_have_priors) {
    detected.schema = DatabaseSchema::kColmap38;
  } else {
    Refuse(
        "table images has no prior_qw..prior_tz columns (as COLMAP 3.10+ write it) but there "
        "is no pose_priors table (which COLMAP 3.10+ create with it)",
        tables);
  }
  return detected;
}

std::vector<std::string> SchemaTables(DatabaseSchema schema) {
  Columns tables;
  if (HasRigsAndFrames(schema))
    tables = {"rigs", "rig_sensors", "cameras", "frames", "frame_data"};
  else
    tables = {"cameras"};
  tables.push_back("images");
  if (schema != DatabaseSchema::kColmap38) tables.push_back("pose_priors");
  for (const char* table : {"keypoints", "descriptors", "matches", "two_view_geometries"}) {
    tables.push_back(table);
  }
  return tables;
}

std::vector<std::string> CreateSchemaSql(DatabaseSchema schema) {
  std::vector<std::string> sql;
  if (HasRigsAndFrames(schema)) {
    sql = {kRigsSql,    kRigsIndexSql, kRigSensorsSql, kRigSensorsIndexSql,
           kCamerasSql, kFramesSql,    kFrameDataSql,  kFrameDataIndexSql};
  } else {
    sql = {kCamerasSql};
  }
  sql.push_back(schema == DatabaseSchema::kColmap38 ? kImagesWithPriorsSql : kImagesSql);
  sql.push_back(kImageNameIndexSql);
  if (schema == DatabaseSchema::kColmap310) sql.push_back(kPosePriors310Sql);
  if (schema == DatabaseSchema::kColmap311 || schema == DatabaseSchema::kColmap312) {
    sql.push_back(kPosePriors311Sql);
  }
  for (const char* table : {kKeypointsSql, kDescriptorsSql, kMatchesSql, kTwoViewGeometriesSql}) {
    sql.push_back(table);
  }
  return sql;
}

}  // namespace loflat
