// The rig and frame rows that COLMAP 3.12+'s feature_extractor writes beside each camera and
// image (ImageReader and FeatureExtractor in src/colmap/controllers@3.12): every camera is the
// reference sensor of a rig of its own (rigs row, no rig_sensors row) unless a rig already holds
// it, and every image is the only data of a frame of its camera's rig (frames row, frame_data row
// with data_id = image_id, sensor_id = camera_id). COLMAP 3.12+'s mapper needs a frame for every
// image once a database has any frames. Errors are SqliteError; callers name the database.
#pragma once

#include <cstdint>
#include <vector>

struct sqlite3;

namespace loflat {

// SensorType::CAMERA in src/colmap/util/types.h@3.12 (INVALID = -1, CAMERA = 0, IMU = 1).
constexpr int kSensorTypeCamera = 0;

// The rig holding camera `camera_id` (as its reference sensor or as one of its rig_sensors), or 0.
int64_t RigOfCamera(sqlite3* db, int64_t camera_id);

// RigOfCamera, creating a rig with the camera as its reference sensor if there is none.
int64_t EnsureCameraRig(sqlite3* db, int64_t camera_id);

// Adds the frame of a new image: one frames row in its camera's rig (made if missing) and its
// frame_data row. Returns the frame_id.
int64_t AddImageFrame(sqlite3* db, int64_t image_id, int64_t camera_id);

// Removes an image from its frames (frame_data rows) and deletes frames left without data.
void DeleteImageFrames(sqlite3* db, int64_t image_id);

// An image whose frame is in a rig that does not hold the image's camera: the mapper of 3.12+
// aborts on it. COLMAP 3.12-3.13's database_merger leaves every frame of its second database so
// (it keeps their rig ids unmapped; fixed in COLMAP 4.0).
struct FrameOutsideItsRig {
  int64_t frame_id = 0;
  int64_t rig_id = 0;
  int64_t camera_id = 0;
  int64_t image_id = 0;
};
std::vector<FrameOutsideItsRig> FramesOutsideTheirRig(sqlite3* db);

// Moves each frame that FramesOutsideTheirRig lists into the rig of its cameras (made for a
// camera without one), when one rig holds all of them. Returns how many frames were moved.
int RepairFrameRigs(sqlite3* db);

}  // namespace loflat
