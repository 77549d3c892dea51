// COLMAP 3.8 sparse models (cameras, images, points3D) in memory, with readers and writers for
// the binary and text formats (COLMAP_INTEGRATION.md section 4) and camera-model projection.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "evaluation/scene_cameras.h"

namespace loflat {

// point3D_id of a 2D point that observes no 3D point (-1 in the text format).
constexpr uint64_t kInvalidPoint3DId = std::numeric_limits<uint64_t>::max();

struct ModelCamera {
  uint32_t camera_id = 0;
  int model_id = -1;
  std::string model_name;
  uint64_t width = 0, height = 0;
  std::vector<double> params;
};

struct ModelImage {
  uint32_t image_id = 0;
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // world-to-camera, (w, x, y, z)
  Eigen::Vector3d t = Eigen::Vector3d::Zero();            // x_cam = R(q) x_world + t
  uint32_t camera_id = 0;
  std::string name;
  std::vector<Eigen::Vector2d> points2D;  // COLMAP pixels: (0, 0) is the top-left pixel's corner
  std::vector<uint64_t> point3D_ids;      // one per point2D, kInvalidPoint3DId if none

  Eigen::Matrix3d R() const { return q.normalized().toRotationMatrix(); }
  // Camera centre in world coordinates, -R^T t.
  Eigen::Vector3d Centre() const { return -(R().transpose() * t); }
};

struct ModelPoint3D {
  uint64_t id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  std::array<uint8_t, 3> rgb = {0, 0, 0};
  double error = -1.0;  // mean reprojection error in pixels; -1 when COLMAP has none
  std::vector<std::pair<uint32_t, uint32_t>> track;  // (image_id, point2D_idx)
};

struct ColmapModel {
  std::map<uint32_t, ModelCamera> cameras;
  std::map<uint32_t, ModelImage> images;  // registered images only, as COLMAP stores them
  std::map<uint64_t, ModelPoint3D> points;
};

// Camera models of COLMAP 3.8 (src/base/camera_models.h): id <-> name and parameter count.
// Throw std::invalid_argument for an unknown id or name.
std::string CameraModelName(int model_id);
int CameraModelId(const std::string& model_name);
int CameraModelNumParams(int model_id);

// Pixel of a point given in camera coordinates (x_cam, z > 0) under SIMPLE_PINHOLE, PINHOLE,
// SIMPLE_RADIAL, RADIAL or OPENCV. Throws std::invalid_argument naming other models.
bool CanProjectWithCameraModel(int model_id);
Eigen::Vector2d ProjectToPixel(const ModelCamera& camera, const Eigen::Vector3d& x_cam);

// Reads `dir`/{cameras,images,points3D}.bin if cameras.bin exists, else the .txt files.
// Throws std::runtime_error naming the file and what is wrong (missing, truncated, bad count,
// unknown camera model, wrong number of parameters, track or point ids out of range).
ColmapModel ReadColmapModel(const std::string& dir);

// Write the three files into `dir` (created if missing), as COLMAP 3.8 would. Throws
// std::runtime_error naming the file on I/O errors and std::invalid_argument for models whose
// cameras have a wrong parameter count.
void WriteColmapModelText(const ColmapModel& model, const std::string& dir);
void WriteColmapModelBinary(const ColmapModel& model, const std::string& dir);

// Numeric subfolders of `sparse_dir` holding a model (cameras.bin or cameras.txt), sorted by
// number: {"W/sparse/0", "W/sparse/1", ...}. Empty if there are none; throws if `sparse_dir`
// is not a folder.
std::vector<std::string> ListModels(const std::string& sparse_dir);

// One PINHOLE camera per scene camera (fx, fy, cx, cy from K, shifted by +0.5 px because scene
// cameras put pixel centres at integers and COLMAP at half-integers), image ids 1..N in order,
// no points. Rotations become quaternions; t is recomputed so that camera centres are kept. Throws
// std::invalid_argument if a camera has no image size or a skewed K.
ColmapModel ModelFromSceneCameras(const std::vector<SceneCamera>& cameras);

// The inverse, for ground truth given as a COLMAP model: images sorted by name, K from the
// pinhole part of the camera (distortion is dropped), pixel centres back at integers.
std::vector<SceneCamera> SceneCamerasFromModel(const ColmapModel& model);

}  // namespace loflat
