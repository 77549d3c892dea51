#include "sfm/report_plots.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace loflat {
namespace {

const cv::Scalar kWhite(255, 255, 255), kBlack(0, 0, 0), kGrey(170, 170, 170),
    kLightGrey(225, 225, 225), kGtGreen(40, 160, 40);

void Text(cv::Mat& image, const std::string& text, cv::Point at, cv::Scalar colour,
          double scale = 0.5) {
  cv::putText(image, text, at, cv::FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv::LINE_AA);
}

std::string Format(const char* format, double value) {
  char text[32];
  std::snprintf(text, sizeof(text), format, value);
  return text;
}

std::string Basename(const std::string& name) {
  const size_t slash = name.find_last_of('/');
  return slash == std::string::npos ? name : name.substr(slash + 1);
}

double Percentile(std::vector<double> values, double fraction) {
  const size_t k = static_cast<size_t>(fraction * static_cast<double>(values.size() - 1));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  return values[k];
}

}  // namespace

cv::Scalar PlotColour(int k) {
  static const cv::Scalar palette[] = {
      {200, 80, 30}, {30, 30, 210}, {180, 60, 180}, {20, 150, 230}, {120, 120, 20}};
  return palette[static_cast<size_t>(k) % (sizeof(palette) / sizeof(palette[0]))];
}

double RecallAt(const std::vector<double>& errors, double x) {
  if (errors.empty()) return 0.0;
  const auto recalled = std::count_if(errors.begin(), errors.end(),
                                      [x](double e) { return std::isfinite(e) && e <= x; });
  return static_cast<double>(recalled) / static_cast<double>(errors.size());
}

cv::Mat DrawErrorCurves(const std::vector<ErrorCurve>& curves, double max_error, cv::Size size) {
  if (!(max_error > 0)) throw std::invalid_argument("DrawErrorCurves: max_error must be > 0");
  cv::Mat image(size, CV_8UC3, kWhite);
  const int left = 60, right = 20, top = 30, bottom = 50;
  const cv::Rect plot(left, top, size.width - left - right, size.height - top - bottom);
  const auto to_pixel = [&](double x, double y) {
    return cv::Point(plot.x + static_cast<int>(std::lround(x / max_error * plot.width)),
                     plot.y + plot.height - static_cast<int>(std::lround(y * plot.height)));
  };
  // Grid and ticks.
  for (int k = 0; k <= 10; ++k) {
    const double y = k / 10.0;
    cv::line(image, to_pixel(0, y), to_pixel(max_error, y), kLightGrey, 1);
    if (k % 2 == 0) {
      Text(image, Format("%.1f", y), to_pixel(0, y) + cv::Point(-40, 5), kBlack, 0.4);
    }
  }
  const double step = max_error <= 5 ? 0.5 : (max_error <= 20 ? 2.0 : 5.0);
  for (double x = 0; x <= max_error + 1e-9; x += step) {
    cv::line(image, to_pixel(x, 0), to_pixel(x, 1), kLightGrey, 1);
    Text(image, Format("%g", x), to_pixel(x, 0) + cv::Point(-8, 18), kBlack, 0.4);
  }
  cv::rectangle(image, plot, kBlack, 1);
  Text(image, "relative pose error (deg)", {plot.x + plot.width / 2 - 100, size.height - 12},
       kBlack);
  Text(image, "fraction of image pairs with error <= x", {plot.x, 20}, kBlack);

  for (size_t c = 0; c < curves.size(); ++c) {
    const cv::Scalar colour = PlotColour(static_cast<int>(c));
    // A step function: sample finely enough that every step is visible.
    std::vector<cv::Point> polyline;
    const int samples = plot.width;
    for (int s = 0; s <= samples; ++s) {
      const double x = max_error * s / samples;
      polyline.push_back(to_pixel(x, RecallAt(curves[c].errors, x)));
    }
    cv::polylines(image, polyline, false, colour, 2, cv::LINE_AA);
    const cv::Point legend(
        plot.x + plot.width - 200,
        plot.y + plot.height - 20 - 22 * static_cast<int>(curves.size() - 1 - c));
    cv::line(image, legend, legend + cv::Point(30, 0), colour, 3);
    Text(image, curves[c].label, legend + cv::Point(38, 5), kBlack);
  }
  return image;
}

Eigen::Matrix3d TopViewFrame(const std::vector<SceneCamera>& gt) {
  // Photos are taken upright: the cameras' image-down axes (R^T e_y) average to world down.
  Eigen::Vector3d down = Eigen::Vector3d::Zero();
  for (const SceneCamera& camera : gt) down += camera.R.transpose() * Eigen::Vector3d::UnitY();
  const Eigen::Vector3d up = down.norm() > 1e-6 * std::max<size_t>(gt.size(), 1)
                                 ? Eigen::Vector3d(-down.normalized())
                                 : Eigen::Vector3d(-Eigen::Vector3d::UnitY());
  Eigen::Vector3d right = Eigen::Vector3d::UnitX() - up.x() * up;
  if (right.norm() < 1e-3) right = Eigen::Vector3d::UnitZ() - up.z() * up;
  right.normalize();
  Eigen::Matrix3d frame;
  frame.row(0) = right.transpose();
  frame.row(1) = up.transpose();
  frame.row(2) = up.cross(right).transpose();  // "north" in the picture, seen from above
  return frame;
}

namespace {

// What the top view shows, in the frame of TopViewFrame (whose x-z plane is the horizontal): the
// GT cameras, the Sim3-aligned model cameras that match them by name, and a subsample of the
// aligned points (none without an alignment).
struct TopViewScene {
  std::vector<Eigen::Vector3d> gt_centres, gt_dirs;
  std::vector<Eigen::Vector3d> est_centres, est_dirs;
  std::vector<bool> has_est;
  std::vector<Eigen::Vector3d> points;
};

TopViewScene PlaceInTopView(const std::vector<SceneCamera>& gt, const ColmapModel& model,
                            const ModelEvaluation& evaluation, int max_points) {
  const Eigen::Matrix3d frame = TopViewFrame(gt);
  TopViewScene scene;
  for (const SceneCamera& camera : gt) {
    scene.gt_centres.push_back(frame * -(camera.R.transpose() * camera.t));
    scene.gt_dirs.push_back(frame * camera.R.transpose() * Eigen::Vector3d::UnitZ());
  }
  scene.est_centres.resize(gt.size());
  scene.est_dirs.resize(gt.size());
  scene.has_est.assign(gt.size(), false);
  if (!evaluation.aligned) return scene;
  std::map<std::string, const ModelImage*> by_name, by_basename;
  for (const auto& [id, model_image] : model.images) {
    by_name.emplace(model_image.name, &model_image);
    by_basename.emplace(Basename(model_image.name), &model_image);
  }
  const Sim3& sim3 = evaluation.alignment.sim3;
  for (size_t i = 0; i < gt.size(); ++i) {
    const ModelImage* match = nullptr;
    if (const auto exact = by_name.find(gt[i].name); exact != by_name.end()) {
      match = exact->second;
    } else if (const auto base = by_basename.find(Basename(gt[i].name));
               base != by_basename.end()) {
      match = base->second;
    }
    if (match == nullptr) continue;
    scene.est_centres[i] = frame * sim3.Apply(match->Centre());
    scene.est_dirs[i] =
        frame * sim3.ApplyToCameraRotation(match->R()).transpose() * Eigen::Vector3d::UnitZ();
    scene.has_est[i] = true;
  }
  const size_t stride =
      std::max<size_t>(1, (model.points.size() + static_cast<size_t>(std::max(max_points, 1)) - 1) /
                              static_cast<size_t>(std::max(max_points, 1)));
  size_t k = 0;
  for (const auto& [id, point] : model.points) {
    if (k++ % stride == 0) scene.points.push_back(frame * sim3.Apply(point.xyz));
  }
  return scene;
}

// Horizontal coordinates to pixels: the GT cameras and the bulk of the points (outliers would
// squash the picture), padded by 10%, fit below the header; z grows upwards, x to the right.
class TopViewMapping {
 public:
  static constexpr int kMargin = 20, kHeader = 50;

  TopViewMapping(const TopViewScene& scene, cv::Size size) : size_(size) {
    double min_x = 1e300, max_x = -1e300, min_z = 1e300, max_z = -1e300;
    const auto extend = [&](double x, double z) {
      min_x = std::min(min_x, x), max_x = std::max(max_x, x);
      min_z = std::min(min_z, z), max_z = std::max(max_z, z);
    };
    for (const Eigen::Vector3d& c : scene.gt_centres) extend(c.x(), c.z());
    if (scene.points.size() >= 20) {
      std::vector<double> xs, zs;
      for (const Eigen::Vector3d& p : scene.points) xs.push_back(p.x()), zs.push_back(p.z());
      extend(Percentile(xs, 0.05), Percentile(zs, 0.05));
      extend(Percentile(xs, 0.95), Percentile(zs, 0.95));
    }
    if (scene.gt_centres.empty()) min_x = min_z = -1, max_x = max_z = 1;
    const double extent = std::max({max_x - min_x, max_z - min_z, 1e-9});
    const double pad = 0.1 * extent;
    min_x -= pad, max_x += pad, min_z -= pad, max_z += pad;
    scale_ = std::min((size.width - 2.0 * kMargin) / (max_x - min_x),
                      (size.height - kHeader - 2.0 * kMargin) / (max_z - min_z));
    cx_ = 0.5 * (min_x + max_x);
    cz_ = 0.5 * (min_z + max_z);
    stroke_ = 0.06 * extent;
  }

  cv::Point Pixel(const Eigen::Vector3d& p) const {
    return cv::Point(static_cast<int>(std::lround(size_.width / 2.0 + scale_ * (p.x() - cx_))),
                     static_cast<int>(std::lround(kHeader + (size_.height - kHeader) / 2.0 -
                                                  scale_ * (p.z() - cz_))));
  }
  // The length of a camera's viewing-direction stroke, in world units.
  double stroke() const { return stroke_; }

 private:
  cv::Size size_;
  double scale_ = 1, cx_ = 0, cz_ = 0, stroke_ = 0;
};

// The points, the GT-to-estimate lines and the cameras; returns the estimated cameras drawn.
int DrawTopViewScene(const TopViewScene& scene, const TopViewMapping& mapping, cv::Scalar colour,
                     cv::Mat& image) {
  // Points beyond the bounds (outside the 5-95% bulk) may map off the picture: only those on the
  // plot below the header are drawn (a rectangle of the picture's full height from the header
  // down reached past its bottom, and wrote outside the image for far points).
  const int header = TopViewMapping::kHeader;
  const cv::Rect plot_area(0, header, image.cols, image.rows - header);
  for (const Eigen::Vector3d& p : scene.points) {
    const cv::Point q = mapping.Pixel(p);
    if (q.inside(plot_area)) image.at<cv::Vec3b>(q) = cv::Vec3b(150, 150, 150);
  }
  const size_t n = scene.gt_centres.size();
  for (size_t i = 0; i < n; ++i) {
    if (scene.has_est[i]) {
      cv::line(image, mapping.Pixel(scene.gt_centres[i]), mapping.Pixel(scene.est_centres[i]),
               kGrey, 1);
    }
  }
  const auto draw_camera = [&](const Eigen::Vector3d& c, const Eigen::Vector3d& d,
                               cv::Scalar camera_colour) {
    Eigen::Vector3d flat(d.x(), 0, d.z());
    if (flat.norm() > 1e-9) flat.normalize();
    cv::line(image, mapping.Pixel(c), mapping.Pixel(c + mapping.stroke() * flat), camera_colour, 2,
             cv::LINE_AA);
    cv::circle(image, mapping.Pixel(c), 4, camera_colour, cv::FILLED, cv::LINE_AA);
  };
  for (size_t i = 0; i < n; ++i) draw_camera(scene.gt_centres[i], scene.gt_dirs[i], kGtGreen);
  int drawn = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!scene.has_est[i]) continue;
    draw_camera(scene.est_centres[i], scene.est_dirs[i], colour);
    ++drawn;
  }
  return drawn;
}

}  // namespace

cv::Mat DrawTopView(const std::vector<SceneCamera>& gt, const ColmapModel& model,
                    const ModelEvaluation& evaluation, const std::string& title, cv::Scalar colour,
                    int max_points, cv::Size size) {
  cv::Mat image(size, CV_8UC3, kWhite);
  const TopViewScene scene = PlaceInTopView(gt, model, evaluation, max_points);
  const int drawn = DrawTopViewScene(scene, TopViewMapping(scene, size), colour, image);

  const int margin = TopViewMapping::kMargin;
  Text(image, title + ": top view (horizontal plane of the GT cameras)", {margin, 20}, kBlack);
  cv::circle(image, {margin + 5, 38}, 4, kGtGreen, cv::FILLED);
  Text(image, "ground truth", {margin + 15, 43}, kBlack, 0.45);
  cv::circle(image, {margin + 135, 38}, 4, colour, cv::FILLED);
  const std::string note = evaluation.aligned
                               ? "reconstructed, Sim3-aligned (" + std::to_string(drawn) + "/" +
                                     std::to_string(gt.size()) + ")"
                               : "no alignment: " + std::to_string(evaluation.registered) + " of " +
                                     std::to_string(gt.size()) + " images registered";
  Text(image, note, {margin + 145, 43}, kBlack, 0.45);
  return image;
}

void WritePng(const cv::Mat& image, const std::string& path) {
  bool written = false;
  try {
    written = cv::imwrite(path, image);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot write '" + path + "': " + e.what());
  }
  if (!written) throw std::runtime_error("cannot write '" + path + "'");
}

}  // namespace loflat
