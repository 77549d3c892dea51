#include "evaluation/depth_check.h"

#include <Eigen/Dense>
#include <cmath>
#include <filesystem>
#include <opencv2/hdf.hpp>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

namespace loflat {
namespace {

// The "depth" dataset of an HDF5 file as CV_32F.
cv::Mat ReadHdf5Depth(const std::string& path) {
  cv::Mat depth;
  try {
    const cv::Ptr<cv::hdf::HDF5> file = cv::hdf::open(path);
    if (!file->hlexists("depth")) {
      file->close();
      throw std::runtime_error("'" + path + "' has no HDF5 dataset 'depth'");
    }
    file->dsread(depth, "depth");
    file->close();
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot read the HDF5 dataset 'depth' of '" + path + "': " + e.what());
  }
  return depth;
}

}  // namespace

cv::Mat ReadDepthMap(const std::string& path, double scale) {
  if (!std::filesystem::is_regular_file(path)) {
    throw std::runtime_error("depth map '" + path + "' does not exist");
  }
  const bool hdf5 = std::filesystem::path(path).extension() == ".h5";
  const cv::Mat raw = hdf5 ? ReadHdf5Depth(path) : cv::imread(path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw std::runtime_error("cannot read depth map '" + path + "'");
  if (raw.channels() != 1 || raw.dims != 2) {
    throw std::runtime_error("depth map '" + path + "' is not a single-channel 2-D map");
  }
  cv::Mat depth;
  raw.convertTo(depth, CV_32F, scale);
  depth.forEach<float>([](float& d, const int*) {
    if (!std::isfinite(d) || d < 0) d = 0;
  });
  return depth;
}

DepthView LoadDepthView(const Eigen::Matrix3d& K, const std::string& depth_path, double scale,
                        cv::Size image_size) {
  DepthView view;
  view.K = K;
  view.depth = ReadDepthMap(depth_path, scale);
  view.image_size = image_size;
  // The map's width predicted from its height and the image's aspect ratio.
  const double expected_cols =
      static_cast<double>(view.depth.rows) * image_size.width / image_size.height;
  if (image_size.width <= 0 || image_size.height <= 0 ||
      std::abs(expected_cols - view.depth.cols) > 1.0) {
    throw std::runtime_error("depth map '" + depth_path + "' (" + std::to_string(view.depth.cols) +
                             "x" + std::to_string(view.depth.rows) + ") does not fit its image (" +
                             std::to_string(image_size.width) + "x" +
                             std::to_string(image_size.height) + ")");
  }
  return view;
}

double DepthAt(const DepthView& view, double x, double y) {
  const double sx = static_cast<double>(view.depth.cols) / view.image_size.width;
  const double sy = static_cast<double>(view.depth.rows) / view.image_size.height;
  const double u = std::round((x + 0.5) * sx - 0.5), v = std::round((y + 0.5) * sy - 0.5);
  if (!(u >= 0 && v >= 0 && u < view.depth.cols && v < view.depth.rows)) return 0.0;
  return view.depth.at<float>(static_cast<int>(v), static_cast<int>(u));
}

DepthCheck& DepthCheck::operator+=(const DepthCheck& other) {
  matches += other.matches;
  no_depth += other.no_depth;
  occluded += other.occluded;
  checked += other.checked;
  unverified += other.unverified;
  within += other.within;
  return *this;
}

DepthCheck CheckMatchesWithDepth(const std::vector<PointMatch>& matches, const DepthView& view0,
                                 const DepthView& view1, const RelativePose& T_0to1,
                                 const DepthCheckOptions& options) {
  const Eigen::Matrix3d K0_inv = view0.K.inverse();
  DepthCheck check;
  for (const PointMatch& m : matches) {
    ++check.matches;
    const double z0 = DepthAt(view0, m.x0, m.y0);
    if (z0 <= 0) {
      ++check.no_depth;
      continue;
    }
    const Eigen::Vector3d X0 = z0 * (K0_inv * Eigen::Vector3d(m.x0, m.y0, 1.0));
    const Eigen::Vector3d X1 = T_0to1.R * X0 + T_0to1.t;
    if (X1.z() <= 0) {
      ++check.checked;
      ++check.unverified;
      continue;
    }
    const Eigen::Vector3d p = view1.K * X1;
    const Eigen::Vector2d projected = p.head<2>() / p.z();
    const double z1 = DepthAt(view1, projected.x(), projected.y());
    if (z1 > 0 && std::abs(X1.z() - z1) >= options.max_relative_depth_difference * z1) {
      ++check.occluded;
      continue;
    }
    ++check.checked;
    check.unverified += z1 <= 0;
    const double error = (projected - Eigen::Vector2d(m.x1, m.y1)).norm();
    check.within += error <= options.max_error_px;
  }
  return check;
}

}  // namespace loflat
