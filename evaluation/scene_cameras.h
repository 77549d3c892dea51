// Ground-truth cameras of calibrated multi-view scenes: Strecha `.camera` folders (fountain-P11,
// Herz-Jesus-P8), Middlebury `*_par.txt` files (templeRing), Bundler `bundle.out` files (kermit),
// RGB-D sequences with `pose.txt` (rgbd_room) and MegaDepth-style `cameras.txt` (megadepth_pair).
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace loflat {

// A pinhole camera with x_cam = R x_world + t (world-to-camera) and pixel ~ K x_cam, optionally
// with Bundler's radial distortion and a depth map of the view.
struct SceneCamera {
  std::string name;        // image file name, e.g. "0000.jpg"
  std::string image_path;  // where the image is expected (it may be absent: callers check)
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  int width = 0, height = 0;  // 0 when the format does not record the image size (Middlebury)
  // Radial distortion (Bundler's model): with n = ((x - cx) / fx, (y - cy) / fy) the pinhole
  // coordinates, the image shows the point at n (1 + k1 |n|^2 + k2 |n|^4). Zero: undistorted.
  double k1 = 0, k2 = 0;
  // Depth map of the view ("" = none): z along the optical axis, `depth_scale` metres per stored
  // unit, 0 = unknown (depth_check.h reads it).
  std::string depth_path;
  double depth_scale = 1.0;
};

// Where a pinhole pixel (pixel centres at integers) appears in the camera's distorted image.
Eigen::Vector2d DistortPixel(const SceneCamera& camera, const Eigen::Vector2d& pixel);

// The pinhole pixel of a distorted image pixel: inverts DistortPixel by Newton's method on the
// radius. Throws std::runtime_error where the model is not invertible (the radius function
// stops increasing before the point).
Eigen::Vector2d UndistortPixel(const SceneCamera& camera, const Eigen::Vector2d& pixel);

// One image of a Bundler scene with its size (the principal point is the image centre).
struct BundlerImage {
  std::string path;
  int width = 0, height = 0;
};

struct BundlerCameras {
  std::vector<SceneCamera> cameras;          // the reconstructed ones (f != 0), in file order
  std::vector<std::string> unreconstructed;  // image paths of the cameras with f = 0
};

// Parses a Bundler v0.3 `bundle.out`: a `# Bundle file v0.3` line, `num_cameras num_points`,
// then per camera `f k1 k2`, three rows of R (world-to-camera) and t; camera k is images[k].
// Bundler's camera looks down -z with y up and its image origin is the image centre with y up;
// the cameras are returned in OpenCV's convention: R = diag(1, -1, -1) R_bundler, the same for
// t, K = [f 0 (w - 1) / 2; 0 f (h - 1) / 2; 0 0 1], k1 and k2 as given. Throws
// std::runtime_error naming the file and line on malformed input or a camera count other than
// images.size().
BundlerCameras ReadBundlerCameras(const std::string& bundle_file,
                                  const std::vector<BundlerImage>& images);

// The images of a Bundler scene folder (jpg, jpeg, png, ppm, sorted by name: Bundler's camera
// order), with their sizes. Throws std::runtime_error naming the folder or an unreadable image.
std::vector<BundlerImage> ListBundlerImages(const std::string& images_dir);

// Width and height of an image file; throws std::runtime_error naming it if it cannot be read.
cv::Size ImageFileSize(const std::string& path);

// Pinhole intrinsics without skew.
struct PinholeIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
};

// An RGB-D sequence folder: `pose.txt` with one `tx ty tz qx qy qz qw` line per frame
// (camera-to-world: translation = camera centre, unit quaternion = camera-to-world rotation);
// frame k (from 1) is `color/k.png` with depth `depth/k.pgm` (16-bit millimetres, 0 = none).
// Returns world-to-camera cameras named "k.png". Throws std::runtime_error naming the file and
// line on malformed input (wrong field count, bad numbers, quaternion norm off 1 by more than
// 1e-3) or bad intrinsics.
std::vector<SceneCamera> ReadRgbdCameras(const std::string& dir,
                                         const PinholeIntrinsics& intrinsics);

// A MegaDepth-style `cameras.txt`: `#` comment lines, then per image `name K(9, row-major)
// T(16, row-major, world-to-camera)`; image and depth (`<stem>.h5`, metres) lie beside it.
// Throws std::runtime_error naming the file and line on malformed input (field count, bad
// numbers, T's last row not 0 0 0 1, R not a rotation, K not intrinsic).
std::vector<SceneCamera> ReadMegaDepthCameras(const std::string& cameras_file);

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
