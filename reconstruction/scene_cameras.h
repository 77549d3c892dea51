// Ground-truth cameras of calibrated multi-view scenes: Strecha `.camera` folders (fountain-P11,
// Herz-Jesus-P8) and Middlebury `*_par.txt` files (templeRing).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace loflat {

// A pinhole camera with x_cam = R x_world + t (world-to-camera) and pixel ~ K x_cam.
struct SceneCamera {
  std::string name;        // image file name, e.g. "0000.jpg"
  std::string image_path;  // where the image is expected (it may be absent: callers check)
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  int width = 0, height = 0;  // 0 when the format does not record the image size (Middlebury)
};

// Parses one Strecha `.camera` file: 26 numbers = K (3x3 row-major), 3 distortion coefficients,
// R camera-to-world (3x3 row-major), camera centre C, width, height. Returns the camera with
// world-to-camera R^T and t = -R^T C. `image_path` is stored as given. Throws
// std::runtime_error naming the file (and the line, for bad numbers) on malformed input.
SceneCamera ReadStrechaCamera(const std::string& camera_file, const std::string& image_path);

// All `<image>.camera` files of `gt_dir`, sorted by name; image paths are `image_dir/<image>`.
// Throws std::runtime_error if the folder is missing or holds no `.camera` file.
std::vector<SceneCamera> ReadStrechaCameras(const std::string& image_dir,
                                            const std::string& gt_dir);

// Parses a Middlebury parameter file: a count line, then one `name k11..k33 r11..r33 t1 t2 t3`
// line per image, P = K [R t]. Image paths are the file's folder / name. Throws
// std::runtime_error naming the file and line on malformed input or a wrong count.
std::vector<SceneCamera> ReadMiddleburyCameras(const std::string& par_file);

// The cameras whose image_path is a regular file, in their order (ground truth often covers
// more images than a run is given).
std::vector<SceneCamera> CamerasWithImageFiles(const std::vector<SceneCamera>& cameras);

// The cameras with image_path = image_dir / name: where a run's images are, whatever folder the
// ground truth named.
std::vector<SceneCamera> WithImageDir(std::vector<SceneCamera> cameras,
                                      const std::string& image_dir);

}  // namespace loflat
