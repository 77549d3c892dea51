// The COLMAP database schemas of the releases 3.8 to 3.13, told apart by their tables and
// columns (each release's Database::Create*Table and UpdateSchema, src/base/database.cc@3.8,
// src/colmap/scene/database.cc@3.9-3.12, src/colmap/scene/database_sqlite.cc@3.13):
//   3.8, 3.9:   cameras, images (with prior_qw..prior_tz), keypoints, descriptors, matches,
//               two_view_geometries;
//   3.10:       images without the prior columns, and pose_priors(image_id, position,
//               coordinate_system);
//   3.11:       pose_priors gains position_covariance;
//   3.12, 3.13: rigs, rig_sensors, frames and frame_data, whose rows the mapper reads for every
//               image once a database has any.
// A database that an older release made and a newer one opened keeps the older images table
// (releases add tables and columns, never drop them), so images may keep its prior columns in
// any of them.
#pragma once

#include <map>
#include <string>
#include <vector>

struct sqlite3;

namespace loflat {

// The schemas, each named by the first release that writes it.
enum class DatabaseSchema { kColmap38, kColmap310, kColmap311, kColmap312 };

// "COLMAP 3.8-3.9", "COLMAP 3.10", "COLMAP 3.11", "COLMAP 3.12-3.13".
std::string SchemaName(DatabaseSchema schema);

// Whether the schema has the rig and frame tables (3.12+).
bool HasRigsAndFrames(DatabaseSchema schema);

// The highest PRAGMA user_version a release from 3.8 to 3.13 writes (3.9+ write 3900); a higher
// one is that of a newer COLMAP, which migrates tables on opening.
constexpr int kNewestKnownUserVersion = 3900;

// The two_view_geometries columns that COLMAP < 3.5 lacked and every later release adds.
const std::vector<std::string>& TwoViewColumnsAddedIn35();

// Table name -> column names in order: what a database holds (every table, COLMAP's or not).
using TableColumnMap = std::map<std::string, std::vector<std::string>>;

// The tables of `db` (from sqlite_master) with their columns.
TableColumnMap ReadTableColumns(sqlite3* db);

struct DetectedSchema {
  DatabaseSchema schema = DatabaseSchema::kColmap38;
  // Whether images has the prior_qw..prior_tz columns (3.8/3.9 databases, and those they grew
  // into when a newer COLMAP opened them).
  bool images_have_priors = true;
  // two_view_geometries columns missing from a database of COLMAP < 3.5, to be added before the
  // first write (as every COLMAP release does on opening).
  std::vector<std::string> missing_two_view_columns;
};

// The schema of a database with `tables` and `user_version`. Throws std::runtime_error with a
// message that names what was found (the tables, the columns of the table at fault, the
// user_version) when no release from 3.8 to 3.13 writes it: a COLMAP table is missing, a COLMAP
// table has other columns, only some of the rig/frame tables exist, or user_version is above
// kNewestKnownUserVersion. Tables COLMAP does not write are allowed and ignored.
DetectedSchema DetectSchema(const TableColumnMap& tables, int user_version);

// The COLMAP tables of a schema, in the order the release creates them.
std::vector<std::string> SchemaTables(DatabaseSchema schema);

// The statements that create the schema's tables and indices in an empty database, as that
// release's database_creator does (same columns, types, constraints and index names).
std::vector<std::string> CreateSchemaSql(DatabaseSchema schema);

}  // namespace loflat
