#include "colmap/match_side_tables.h"

#include <stdexcept>
#include <vector>

#include "colmap/sqlite_statement.h"

namespace loflat {

namespace {

bool TableExists(ColmapDatabase& db, const std::string& table) {
  SqliteStatement statement(db.handle(),
                            "SELECT count(*) FROM sqlite_master WHERE type='table' AND name=?");
  statement.BindText(1, table);
  statement.Step();
  return statement.ColumnInt64(0) > 0;
}

}  // namespace

void CreateSideTables(ColmapDatabase& db) {
  db.Execute(
      "CREATE TABLE IF NOT EXISTS loflat_settings (key TEXT PRIMARY KEY NOT NULL, value TEXT);"
      "CREATE TABLE IF NOT EXISTS loflat_pairs (pair_id INTEGER PRIMARY KEY NOT NULL, "
      "matches INTEGER NOT NULL, inliers INTEGER NOT NULL);"
      "CREATE TABLE IF NOT EXISTS loflat_keypoint_cells (image_id INTEGER PRIMARY KEY NOT NULL, "
      "data BLOB NOT NULL);");
}

std::map<std::string, std::string> ReadSettings(ColmapDatabase& db) {
  std::map<std::string, std::string> settings;
  if (!TableExists(db, "loflat_settings")) return settings;
  SqliteStatement statement(db.handle(), "SELECT key, value FROM loflat_settings");
  while (statement.Step()) settings[statement.ColumnText(0)] = statement.ColumnText(1);
  return settings;
}

void WriteSetting(ColmapDatabase& db, const std::string& key, const std::string& value) {
  SqliteStatement statement(db.handle(),
                            "INSERT OR REPLACE INTO loflat_settings (key, value) VALUES (?, ?)");
  statement.BindText(1, key);
  statement.BindText(2, value);
  statement.Run();
}

std::set<uint64_t> ReadDonePairs(ColmapDatabase& db) {
  std::set<uint64_t> done;
  if (!TableExists(db, "loflat_pairs")) return done;
  SqliteStatement statement(db.handle(), "SELECT pair_id FROM loflat_pairs");
  while (statement.Step()) done.insert(static_cast<uint64_t>(statement.ColumnInt64(0)));
  return done;
}

void WritePairRecord(ColmapDatabase& db, image_t a, image_t b, int64_t matches, int64_t inliers) {
  SqliteStatement statement(
      db.handle(),
      "INSERT OR REPLACE INTO loflat_pairs (pair_id, matches, inliers) VALUES (?, ?, ?)");
  statement.BindInt64(1, static_cast<int64_t>(PairId(a, b)));
  statement.BindInt64(2, matches);
  statement.BindInt64(3, inliers);
  statement.Run();
}

PairRecordTotals ReadPairRecordTotals(ColmapDatabase& db) {
  SqliteStatement statement(db.handle(), "SELECT count(*), sum(matches) FROM loflat_pairs");
  statement.Step();
  return {statement.ColumnInt64(0), statement.ColumnInt64(1)};
}

std::set<image_t> ImagesWithMergerState(ColmapDatabase& db) {
  std::set<image_t> images;
  if (!TableExists(db, "loflat_keypoint_cells")) return images;
  SqliteStatement statement(db.handle(), "SELECT image_id FROM loflat_keypoint_cells");
  while (statement.Step()) images.insert(static_cast<image_t>(statement.ColumnInt64(0)));
  return images;
}

void RestoreMerger(ColmapDatabase& db, KeypointMerger& merger) {
  SqliteStatement statement(db.handle(), "SELECT image_id, data FROM loflat_keypoint_cells");
  while (statement.Step()) {
    const auto image = static_cast<image_t>(statement.ColumnInt64(0));
    try {
      merger.RestoreImage(image, statement.ColumnBlob(1));
    } catch (const std::exception& e) {
      throw DatabaseError("database '" + db.path() + "': keypoint state of image " +
                          std::to_string(image) + " is corrupt (" + e.what() +
                          "); rerun with --overwrite");
    }
  }
}

void WriteMergerState(ColmapDatabase& db, const KeypointMerger& merger, image_t image) {
  SqliteStatement statement(
      db.handle(), "INSERT OR REPLACE INTO loflat_keypoint_cells (image_id, data) VALUES (?, ?)");
  statement.BindInt64(1, image);
  const std::vector<uint8_t> blob = merger.SerializeImage(image);
  statement.BindBlob(2, blob.data(), blob.size());
  statement.Run();
}

}  // namespace loflat
