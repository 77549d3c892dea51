#include "colmap/database_schema_frames.h"

#include <map>
#include <set>
#include <vector>

#include "colmap/sqlite_statement.h"

namespace loflat {

int64_t RigOfCamera(sqlite3* db, int64_t camera_id) {
  SqliteStatement ref(db,
                      "SELECT rig_id FROM rigs WHERE ref_sensor_id = ? AND ref_sensor_type = ?");
  ref.BindInt64(1, camera_id).BindInt64(2, kSensorTypeCamera);
  if (ref.Step()) return ref.ColumnInt64(0);
  SqliteStatement member(db,
                         "SELECT rig_id FROM rig_sensors WHERE sensor_id = ? AND sensor_type = ?");
  member.BindInt64(1, camera_id).BindInt64(2, kSensorTypeCamera);
  return member.Step() ? member.ColumnInt64(0) : 0;
}

int64_t EnsureCameraRig(sqlite3* db, int64_t camera_id) {
  const int64_t existing = RigOfCamera(db, camera_id);
  if (existing != 0) return existing;
  SqliteStatement insert(db,
                         "INSERT INTO rigs(rig_id, ref_sensor_id, ref_sensor_type) VALUES(NULL, ?, "
                         "?)");
  insert.BindInt64(1, camera_id).BindInt64(2, kSensorTypeCamera).Run();
  return sqlite3_last_insert_rowid(db);
}

int64_t AddImageFrame(sqlite3* db, int64_t image_id, int64_t camera_id) {
  const int64_t rig_id = EnsureCameraRig(db, camera_id);
  SqliteStatement frame(db, "INSERT INTO frames(frame_id, rig_id) VALUES(NULL, ?)");
  frame.BindInt64(1, rig_id).Run();
  const int64_t frame_id = sqlite3_last_insert_rowid(db);
  SqliteStatement data(db,
                       "INSERT INTO frame_data(frame_id, data_id, sensor_id, sensor_type) "
                       "VALUES(?, ?, ?, ?)");
  data.BindInt64(1, frame_id)
      .BindInt64(2, image_id)
      .BindInt64(3, camera_id)
      .BindInt64(4, kSensorTypeCamera)
      .Run();
  return frame_id;
}

void DeleteImageFrames(sqlite3* db, int64_t image_id) {
  std::vector<int64_t> frames;
  {
    SqliteStatement select(db,
                           "SELECT frame_id FROM frame_data WHERE data_id = ? AND sensor_type = ?");
    select.BindInt64(1, image_id).BindInt64(2, kSensorTypeCamera);
    while (select.Step()) frames.push_back(select.ColumnInt64(0));
  }
  SqliteStatement remove(db, "DELETE FROM frame_data WHERE data_id = ? AND sensor_type = ?");
  remove.BindInt64(1, image_id).BindInt64(2, kSensorTypeCamera).Run();
  for (const int64_t frame_id : frames) {
    SqliteStatement empty(db,
                          "DELETE FROM frames WHERE frame_id = ? AND NOT EXISTS (SELECT 1 FROM "
                          "frame_data WHERE frame_id = ?)");
    empty.BindInt64(1, frame_id).BindInt64(2, frame_id).Run();
  }
}

std::vector<FrameOutsideItsRig> FramesOutsideTheirRig(sqlite3* db) {
  std::vector<FrameOutsideItsRig> found;
  SqliteStatement stmt(
      db,
      "SELECT f.frame_id, f.rig_id, d.sensor_id, d.data_id FROM frames f JOIN frame_data d USING "
      "(frame_id) WHERE d.sensor_type = ? AND NOT EXISTS (SELECT 1 FROM rigs r WHERE r.rig_id = "
      "f.rig_id AND r.ref_sensor_id = d.sensor_id AND r.ref_sensor_type = d.sensor_type) AND NOT "
      "EXISTS (SELECT 1 FROM rig_sensors s WHERE s.rig_id = f.rig_id AND s.sensor_id = "
      "d.sensor_id AND s.sensor_type = d.sensor_type) ORDER BY f.frame_id, d.data_id");
  stmt.BindInt64(1, kSensorTypeCamera);
  while (stmt.Step()) {
    found.push_back(
        {stmt.ColumnInt64(0), stmt.ColumnInt64(1), stmt.ColumnInt64(2), stmt.ColumnInt64(3)});
  }
  return found;
}

int RepairFrameRigs(sqlite3* db) {
  std::set<int64_t> frames;
  for (const FrameOutsideItsRig& entry : FramesOutsideTheirRig(db)) frames.insert(entry.frame_id);
  int moved = 0;
  for (const int64_t frame_id : frames) {
    std::set<int64_t> rigs;
    SqliteStatement cameras(db,
                            "SELECT sensor_id FROM frame_data WHERE frame_id = ? AND sensor_type = "
                            "?");
    cameras.BindInt64(1, frame_id).BindInt64(2, kSensorTypeCamera);
    while (cameras.Step()) rigs.insert(EnsureCameraRig(db, cameras.ColumnInt64(0)));
    if (rigs.size() != 1) continue;  // the frame's cameras are in different rigs: left as it is
    SqliteStatement update(db, "UPDATE frames SET rig_id = ? WHERE frame_id = ?");
    update.BindInt64(1, *rigs.begin()).BindInt64(2, frame_id).Run();
    ++moved;
  }
  return moved;
}

}  // namespace loflat
