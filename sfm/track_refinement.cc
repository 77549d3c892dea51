#include "sfm/track_refinement.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <opencv2/core/utility.hpp>
#include <opencv2/flann.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <ostream>
#include <stdexcept>
#include <tuple>

#include "colmap/camera_models.h"
#include "colmap/colmap_database.h"
#include "common/patch_ncc.h"
#include "common/progress.h"

namespace loflat {
namespace {

constexpr double kPi = 3.14159265358979323846;

// What happened to one non-reference observation.
enum class Outcome { kMoved, kLowTexture, kLowNcc, kSearchEdge, kOutside, kGeometry };

struct ObservationOutcome {
  uint32_t track_index = 0;
  Outcome outcome = Outcome::kGeometry;
  Eigen::Vector2d after = Eigen::Vector2d::Zero();
  double ncc = 0.0;
};

struct PointOutcome {
  bool refined = false;  // had a track of >= 2
  bool normal_from_neighbours = false;
  std::vector<ObservationOutcome> observations;
};

// A registered image with what the warp needs.
struct View {
  const ModelCamera* camera = nullptr;
  const ModelImage* image = nullptr;
  const cv::Mat* grey = nullptr;
  Eigen::Matrix3d R;
  Eigen::Vector3d t, centre;
  double fx = 1, fy = 1, cx = 0, cy = 0;  // pinhole part, to start the undistortion

  bool Project(const Eigen::Vector3d& world, Eigen::Vector2d* pixel) const {
    const Eigen::Vector3d cam = R * world + t;
    if (cam.z() <= 1e-12) return false;
    *pixel = ProjectToPixel(*camera, cam);
    return std::isfinite(pixel->x()) && std::isfinite(pixel->y());
  }

  // World direction of the ray through `pixel`: the camera model is inverted by Newton
  // iterations (numeric Jacobian) started at the pinhole solution.
  bool Ray(const Eigen::Vector2d& pixel, Eigen::Vector3d* direction) const {
    Eigen::Vector2d uv((pixel.x() - cx) / fx, (pixel.y() - cy) / fy);
    const auto project = [this](const Eigen::Vector2d& p) {
      return ProjectToPixel(*camera, Eigen::Vector3d(p.x(), p.y(), 1.0));
    };
    for (int iteration = 0; iteration < 20; ++iteration) {
      const Eigen::Vector2d residual = project(uv) - pixel;
      if (residual.norm() < 1e-9) break;
      constexpr double h = 1e-7;
      Eigen::Matrix2d J;
      J.col(0) =
          (project(uv + Eigen::Vector2d(h, 0)) - project(uv - Eigen::Vector2d(h, 0))) / (2 * h);
      J.col(1) =
          (project(uv + Eigen::Vector2d(0, h)) - project(uv - Eigen::Vector2d(0, h))) / (2 * h);
      if (std::abs(J.determinant()) < 1e-12) return false;
      uv -= J.inverse() * residual;
      if (!uv.allFinite()) return false;
    }
    if ((project(uv) - pixel).norm() > 1e-6) return false;
    *direction = R.transpose() * Eigen::Vector3d(uv.x(), uv.y(), 1.0);
    return true;
  }
};

// Bicubic sample at COLMAP pixel coordinates (pixel centres at +0.5); false outside the image.
inline bool Sample(const cv::Mat& grey, double x, double y, float* value) {
  return SampleCubic(grey, x - 0.5, y - 0.5, value);
}

// Searches `target` for the template around `start` (COLMAP coordinates); see the header for
// the rules.
ObservationOutcome SearchTarget(const cv::Mat& target, const NccTemplate& tpl,
                                const Eigen::Vector2d& start, const TrackRefinementOptions& o,
                                std::vector<float>& scratch) {
  const Eigen::Vector2d half(0.5, 0.5);
  const NccSearchResult found =
      SearchNccPeak(target, tpl, start - half, {o.search_radius, o.subpixel_iterations}, scratch);
  ObservationOutcome out;
  switch (found.status) {
    case NccSearchStatus::kOutside:
      out.outcome = Outcome::kOutside;
      return out;
    case NccSearchStatus::kSearchEdge:
      out.outcome = Outcome::kSearchEdge;
      return out;
    case NccSearchStatus::kNoPeak:
      out.outcome = Outcome::kGeometry;
      return out;
    case NccSearchStatus::kFound:
      break;
  }
  out.ncc = found.ncc;
  out.after = found.position + half;
  out.outcome = found.ncc < o.min_ncc ? Outcome::kLowNcc : Outcome::kMoved;
  return out;
}

void CheckOptions(const TrackRefinementOptions& o) {
  const auto fail = [](const std::string& what) {
    throw std::invalid_argument("RefineTracks: " + what);
  };
  if (o.patch_size < 3 || o.patch_size % 2 == 0) fail("patch_size must be odd and >= 3");
  if (o.search_radius < 2) fail("search_radius must be >= 2");
  if (o.subpixel_iterations < 0) fail("subpixel_iterations must be >= 0");
  if (!(o.min_ncc > -1.0 && o.min_ncc <= 1.0)) fail("min_ncc must be in (-1, 1]");
  if (!(o.min_patch_std >= 0.0)) fail("min_patch_std must be >= 0");
  if (o.normal_neighbours < 3) fail("normal_neighbours must be >= 3");
  if (!(o.max_view_angle_deg > 0.0 && o.max_view_angle_deg < 90.0)) {
    fail("max_view_angle_deg must be in (0, 90)");
  }
}

// Normals by PCA of the k nearest 3D points (the point itself included); zero where the
// neighbourhood is not a plane.
std::vector<Eigen::Vector3d> NeighbourNormals(const std::vector<Eigen::Vector3d>& xyz,
                                              const TrackRefinementOptions& o) {
  std::vector<Eigen::Vector3d> normals(xyz.size(), Eigen::Vector3d::Zero());
  const int k = o.normal_neighbours + 1;
  if (static_cast<int>(xyz.size()) < k) return normals;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : xyz) mean += p;
  mean /= static_cast<double>(xyz.size());
  cv::Mat data(static_cast<int>(xyz.size()), 3, CV_32F);
  for (size_t i = 0; i < xyz.size(); ++i) {
    for (int c = 0; c < 3; ++c) data.at<float>(static_cast<int>(i), c) = float(xyz[i][c] - mean[c]);
  }
  cv::flann::Index index(data, cv::flann::KDTreeIndexParams(4));
  cv::Mat indices, distances;
  index.knnSearch(data, indices, distances, k, cv::flann::SearchParams(64));
  for (size_t i = 0; i < xyz.size(); ++i) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    int count = 0;
    for (int j = 0; j < k; ++j) {
      const int n = indices.at<int>(static_cast<int>(i), j);
      if (n < 0 || n >= static_cast<int>(xyz.size())) continue;
      centroid += xyz[n];
      ++count;
    }
    if (count < 4) continue;
    centroid /= count;
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    for (int j = 0; j < k; ++j) {
      const int n = indices.at<int>(static_cast<int>(i), j);
      if (n < 0 || n >= static_cast<int>(xyz.size())) continue;
      const Eigen::Vector3d d = xyz[n] - centroid;
      covariance += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(covariance);
    const Eigen::Vector3d lambda = solver.eigenvalues();  // ascending
    // A plane: thin in one direction, extended in two (not a line, not a blob).
    if (lambda[1] > 1e-2 * lambda[2] && lambda[2] > 0.0 &&
        lambda[0] < o.max_planarity_ratio * lambda[1]) {
      normals[i] = solver.eigenvectors().col(0).normalized();
    }
  }
  return normals;
}

// The observations of one track: their views, observed pixels and reprojection errors (infinite
// where the point does not project).
struct TrackObservations {
  std::vector<const View*> views;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<double> errors;
};

TrackObservations ObserveTrack(const ModelPoint3D& point, const std::map<uint32_t, View>& views) {
  const size_t n_obs = point.track.size();
  TrackObservations obs;
  obs.views.resize(n_obs);
  obs.pixels.resize(n_obs);
  obs.errors.assign(n_obs, std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < n_obs; ++i) {
    const View& view = views.at(point.track[i].first);
    obs.views[i] = &view;
    obs.pixels[i] = view.image->points2D.at(point.track[i].second);
    Eigen::Vector2d projected;
    if (view.Project(point.xyz, &projected)) obs.errors[i] = (projected - obs.pixels[i]).norm();
  }
  return obs;
}

// Every observation but the reference gets `outcome`.
PointOutcome RejectAll(PointOutcome result, size_t n_obs, Outcome outcome, size_t reference) {
  for (size_t i = 0; i < n_obs; ++i) {
    if (i != reference) result.observations.push_back({static_cast<uint32_t>(i), outcome});
  }
  return result;
}

// The reference patch on the plane: the reference's pixel grid cast to the plane, and its
// normalised samples.
struct ReferencePatch {
  std::vector<Eigen::Vector3d> plane_points;
  std::vector<float> samples;
};

// Builds the patch around `pixel` of `ref` on the plane through `xyz` with `normal`; returns the
// outcome that rejects the point if it cannot (geometry, outside the image, low texture).
std::optional<Outcome> BuildReferencePatch(const View& ref, const Eigen::Vector2d& pixel,
                                           const Eigen::Vector3d& normal,
                                           const Eigen::Vector3d& xyz,
                                           const TrackRefinementOptions& o, ReferencePatch* patch) {
  const int half = o.patch_size / 2;
  const size_t n = static_cast<size_t>(o.patch_size * o.patch_size);
  patch->plane_points.resize(n);
  patch->samples.resize(n);
  size_t s = 0;
  for (int dy = -half; dy <= half; ++dy) {
    for (int dx = -half; dx <= half; ++dx, ++s) {
      const Eigen::Vector2d grid_pixel = pixel + Eigen::Vector2d(dx, dy);
      Eigen::Vector3d ray;
      if (!ref.Ray(grid_pixel, &ray)) return Outcome::kGeometry;
      const double denominator = normal.dot(ray);
      const double depth = normal.dot(xyz - ref.centre) / denominator;
      if (!(std::abs(denominator) > 1e-12) || !(depth > 0.0)) return Outcome::kGeometry;
      patch->plane_points[s] = ref.centre + depth * ray;
      if (!Sample(*ref.grey, grid_pixel.x(), grid_pixel.y(), &patch->samples[s])) {
        return Outcome::kOutside;
      }
    }
  }
  if (!NormalizeReference(patch->samples, o.min_patch_std)) return Outcome::kLowTexture;
  return std::nullopt;
}

// Warps the reference patch into `target` (the plane points projected around the patch centre's
// projection) and searches for it near the observed pixel.
ObservationOutcome MatchTarget(const View& target, const Eigen::Vector2d& observed,
                               uint32_t track_index, const Eigen::Vector3d& normal,
                               const Eigen::Vector3d& xyz, double cos_max,
                               const ReferencePatch& patch, NccTemplate& tpl,
                               const TrackRefinementOptions& o, std::vector<float>& scratch) {
  const size_t n = patch.plane_points.size();
  ObservationOutcome out;
  out.track_index = track_index;
  Eigen::Vector2d centre_pixel;
  bool ok = normal.dot((target.centre - xyz).normalized()) >= cos_max &&
            target.Project(patch.plane_points[n / 2], &centre_pixel);
  for (size_t k = 0; k < n && ok; ++k) {
    Eigen::Vector2d pixel;
    ok = target.Project(patch.plane_points[k], &pixel);
    tpl.offsets[k] = pixel - centre_pixel;
  }
  if (!ok) {
    out.outcome = Outcome::kGeometry;
    return out;
  }
  out = SearchTarget(*target.grey, tpl, observed, o, scratch);
  out.track_index = track_index;
  return out;
}

// Refines one track: the best-reprojected observation (or, with a neighbour normal, the one
// viewing the plane most squarely among those within reference_tie_px) is the reference; the
// others are searched for its plane-warped patch.
PointOutcome RefinePoint(const ModelPoint3D& point, const Eigen::Vector3d& pca_normal,
                         const std::map<uint32_t, View>& views, const TrackRefinementOptions& o,
                         std::vector<float>& scratch) {
  PointOutcome result;
  if (point.track.size() < 2) return result;
  result.refined = true;
  const double cos_max = std::cos(o.max_view_angle_deg * kPi / 180.0);
  const size_t n_obs = point.track.size();
  const TrackObservations obs = ObserveTrack(point, views);
  const size_t first_best = static_cast<size_t>(
      std::min_element(obs.errors.begin(), obs.errors.end()) - obs.errors.begin());
  if (!std::isfinite(obs.errors[first_best])) {
    return RejectAll(result, n_obs, Outcome::kGeometry, first_best);
  }

  const auto view_direction = [&](size_t i) {
    return (obs.views[i]->centre - point.xyz).normalized();
  };
  Eigen::Vector3d normal = pca_normal;
  size_t reference = first_best;
  if (normal.squaredNorm() > 0.5) {
    result.normal_from_neighbours = true;
    double best_cos = -1.0;
    for (size_t i = 0; i < n_obs; ++i) {
      if (obs.errors[i] > obs.errors[first_best] + o.reference_tie_px) continue;
      const double c = std::abs(normal.dot(view_direction(i)));
      if (c > best_cos) best_cos = c, reference = i;
    }
  } else {
    normal = view_direction(reference);
  }
  if (normal.dot(view_direction(reference)) < 0.0) normal = -normal;
  if (normal.dot(view_direction(reference)) < cos_max) {
    return RejectAll(result, n_obs, Outcome::kGeometry, reference);
  }

  ReferencePatch patch;
  if (const std::optional<Outcome> rejected = BuildReferencePatch(
          *obs.views[reference], obs.pixels[reference], normal, point.xyz, o, &patch)) {
    return RejectAll(result, n_obs, *rejected, reference);
  }
  NccTemplate tpl;
  tpl.reference = &patch.samples;
  tpl.offsets.resize(patch.samples.size());
  for (size_t i = 0; i < n_obs; ++i) {
    if (i == reference) continue;
    result.observations.push_back(MatchTarget(*obs.views[i], obs.pixels[i],
                                              static_cast<uint32_t>(i), normal, point.xyz, cos_max,
                                              patch, tpl, o, scratch));
  }
  return result;
}

// The view of `image_id` (`im`), checked: its camera exists, can be projected with, and has an
// 8-bit grey image of its size.
View MakeView(const ColmapModel& model, const std::map<uint32_t, cv::Mat>& grey_images,
              uint32_t image_id, const ModelImage& im) {
  const auto camera = model.cameras.find(im.camera_id);
  if (camera == model.cameras.end()) {
    throw std::invalid_argument("RefineTracks: image '" + im.name + "' has no camera " +
                                std::to_string(im.camera_id));
  }
  if (!CanProjectWithCameraModel(camera->second.model_id)) {
    throw std::invalid_argument("RefineTracks: camera model " + camera->second.model_name +
                                " of image '" + im.name + "' is not supported");
  }
  const auto grey = grey_images.find(image_id);
  if (grey == grey_images.end() || grey->second.type() != CV_8UC1 ||
      static_cast<uint64_t>(grey->second.cols) != camera->second.width ||
      static_cast<uint64_t>(grey->second.rows) != camera->second.height) {
    throw std::invalid_argument(
        "RefineTracks: no 8-bit grey image of camera size " + std::to_string(camera->second.width) +
        "x" + std::to_string(camera->second.height) + " for image '" + im.name + "'");
  }
  View view;
  view.camera = &camera->second;
  view.image = &im;
  view.grey = &grey->second;
  view.R = im.R();
  view.t = im.t;
  view.centre = im.Centre();
  const CameraModelInfo& info = CameraModelById(camera->second.model_id);
  view.fx = camera->second.params.at(info.focal_length_idxs.front());
  view.fy = camera->second.params.at(info.focal_length_idxs.back());
  view.cx = camera->second.params.at(info.principal_point_idxs.at(0));
  view.cy = camera->second.params.at(info.principal_point_idxs.at(1));
  return view;
}

// Views of the images that observe a track of >= 2; throws std::invalid_argument for a track
// that names an image or point2D the model lacks.
std::map<uint32_t, View> MakeViews(const ColmapModel& model,
                                   const std::map<uint32_t, cv::Mat>& grey_images) {
  std::map<uint32_t, View> views;
  for (const auto& [id, point] : model.points) {
    if (point.track.size() < 2) continue;
    for (const auto& [image_id, point2D_idx] : point.track) {
      const auto image = model.images.find(image_id);
      if (image == model.images.end() || point2D_idx >= image->second.points2D.size()) {
        throw std::invalid_argument("RefineTracks: point " + std::to_string(id) +
                                    " observes image " + std::to_string(image_id) +
                                    " or its point2D " + std::to_string(point2D_idx) +
                                    ", which the model lacks");
      }
      if (views.count(image_id)) continue;
      views.emplace(image_id, MakeView(model, grey_images, image_id, image->second));
    }
  }
  return views;
}

// RefinePoint on every point, in parallel chunks with a progress line.
std::vector<PointOutcome> RefineAllPoints(const std::vector<const ModelPoint3D*>& points,
                                          const std::vector<Eigen::Vector3d>& normals,
                                          const std::map<uint32_t, View>& views,
                                          const TrackRefinementOptions& options,
                                          ProgressLine* line) {
  std::vector<PointOutcome> outcomes(points.size());
  constexpr size_t kChunk = 4096;
  for (size_t begin = 0; begin < points.size(); begin += kChunk) {
    const size_t end = std::min(points.size(), begin + kChunk);
    cv::parallel_for_(
        cv::Range(static_cast<int>(begin), static_cast<int>(end)), [&](const cv::Range& range) {
          std::vector<float> scratch;
          for (int i = range.start; i < range.end; ++i) {
            outcomes[i] = RefinePoint(*points[i], normals[i], views, options, scratch);
          }
        });
    if (line != nullptr) line->Update(static_cast<int64_t>(end));
  }
  return outcomes;
}

void CountRejection(Outcome outcome, TrackRefinementStats& stats) {
  switch (outcome) {
    case Outcome::kMoved:
      break;
    case Outcome::kLowTexture:
      ++stats.rejected_low_texture;
      break;
    case Outcome::kLowNcc:
      ++stats.rejected_low_ncc;
      break;
    case Outcome::kSearchEdge:
      ++stats.rejected_search_edge;
      break;
    case Outcome::kOutside:
      ++stats.rejected_outside;
      break;
    case Outcome::kGeometry:
      ++stats.rejected_geometry;
      break;
  }
}

// Moves the observations of `result.model` as the outcomes say, records the updates and counts
// everything in result.stats; returns the shifts of the moved observations.
std::vector<double> ApplyOutcomes(const std::vector<const ModelPoint3D*>& points,
                                  const std::vector<PointOutcome>& outcomes,
                                  TrackRefinementResult& result) {
  TrackRefinementStats& stats = result.stats;
  std::vector<double> shifts;
  for (size_t p = 0; p < points.size(); ++p) {
    const PointOutcome& outcome = outcomes[p];
    if (!outcome.refined) continue;
    ++stats.references;
    ++(outcome.normal_from_neighbours ? stats.normals_from_neighbours : stats.normals_from_camera);
    stats.observations += static_cast<int64_t>(points[p]->track.size());
    bool moved = false;
    for (const ObservationOutcome& obs : outcome.observations) {
      CountRejection(obs.outcome, stats);
      if (obs.outcome != Outcome::kMoved) continue;
      const auto& [image_id, point2D_idx] = points[p]->track[obs.track_index];
      Eigen::Vector2d& position = result.model.images.at(image_id).points2D.at(point2D_idx);
      result.updates.push_back({image_id, point2D_idx, position, obs.after, obs.ncc});
      shifts.push_back((obs.after - position).norm());
      position = obs.after;
      moved = true;
      ++stats.observations_moved;
    }
    stats.points_refined += moved ? 1 : 0;
  }
  return shifts;
}

// Mean and median (the upper middle element) of the shifts.
void SummariseShifts(std::vector<double> shifts, TrackRefinementStats& stats) {
  if (shifts.empty()) return;
  double sum = 0.0;
  for (const double s : shifts) sum += s;
  stats.mean_shift_px = sum / static_cast<double>(shifts.size());
  std::nth_element(shifts.begin(), shifts.begin() + shifts.size() / 2, shifts.end());
  stats.median_shift_px = shifts[shifts.size() / 2];
}

}  // namespace

TrackRefinementResult RefineTracks(const ColmapModel& model,
                                   const std::map<uint32_t, cv::Mat>& grey_images,
                                   const TrackRefinementOptions& options, std::ostream* progress) {
  CheckOptions(options);
  const auto start = std::chrono::steady_clock::now();
  TrackRefinementResult result;
  result.model = model;
  result.stats.points = static_cast<int64_t>(model.points.size());
  const std::map<uint32_t, View> views = MakeViews(model, grey_images);

  std::vector<const ModelPoint3D*> points;
  std::vector<Eigen::Vector3d> xyz;
  points.reserve(model.points.size());
  for (const auto& [id, point] : model.points) {
    points.push_back(&point);
    xyz.push_back(point.xyz);
  }
  const std::vector<Eigen::Vector3d> normals = NeighbourNormals(xyz, options);

  std::unique_ptr<ProgressLine> line;
  if (progress != nullptr) {
    line = std::make_unique<ProgressLine>("[refine] tracks", static_cast<int64_t>(points.size()),
                                          "points", *progress);
  }
  const std::vector<PointOutcome> outcomes =
      RefineAllPoints(points, normals, views, options, line.get());
  SummariseShifts(ApplyOutcomes(points, outcomes, result), result.stats);
  std::sort(result.updates.begin(), result.updates.end(),
            [](const ObservationUpdate& a, const ObservationUpdate& b) {
              return std::tie(a.image_id, a.point2D_idx) < std::tie(b.image_id, b.point2D_idx);
            });
  result.stats.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (line) line->Finish(DescribeRefinement(result.stats));
  return result;
}

std::map<uint32_t, cv::Mat> LoadModelImagesGrey(const ColmapModel& model,
                                                const std::string& image_path) {
  std::map<uint32_t, cv::Mat> images;
  for (const auto& [id, image] : model.images) {
    const std::string path = (std::filesystem::path(image_path) / image.name).string();
    if (!std::filesystem::is_regular_file(path)) {
      throw std::runtime_error("image '" + path + "' of the model does not exist");
    }
    // As COLMAP and loflat_colmap_match read it: without applying the EXIF orientation.
    cv::Mat grey = cv::imread(path, cv::IMREAD_GRAYSCALE | cv::IMREAD_IGNORE_ORIENTATION);
    if (grey.empty()) throw std::runtime_error("cannot decode image '" + path + "'");
    const ModelCamera& camera = model.cameras.at(image.camera_id);
    if (static_cast<uint64_t>(grey.cols) != camera.width ||
        static_cast<uint64_t>(grey.rows) != camera.height) {
      throw std::runtime_error("image '" + path + "' is " + std::to_string(grey.cols) + "x" +
                               std::to_string(grey.rows) + ", its camera " +
                               std::to_string(camera.width) + "x" + std::to_string(camera.height));
    }
    images.emplace(id, std::move(grey));
  }
  return images;
}

int WriteUpdatesToDatabase(const std::string& database_path, const ColmapModel& model,
                           const std::vector<ObservationUpdate>& updates, bool revert) {
  std::map<uint32_t, std::vector<const ObservationUpdate*>> by_image;
  for (const ObservationUpdate& update : updates) by_image[update.image_id].push_back(&update);
  ColmapDatabase db = ColmapDatabase::Open(database_path, /*create_if_missing=*/false);
  ColmapDatabase::Transaction transaction = db.BeginTransaction();
  for (const auto& [image_id, image_updates] : by_image) {
    const auto image = model.images.find(image_id);
    const std::string name = image == model.images.end() ? "?" : image->second.name;
    const auto fail = [&](const std::string& what) {
      throw std::runtime_error("database '" + database_path + "', image " +
                               std::to_string(image_id) + " ('" + name + "'): " + what);
    };
    if (image == model.images.end()) fail("not in the model");
    Keypoints2D keypoints = db.ReadKeypoints(image_id);
    if (keypoints.size() != image->second.points2D.size()) {
      fail("its keypoints row has " + std::to_string(keypoints.size()) + " keypoints, the model " +
           std::to_string(image->second.points2D.size()) + " points2D");
    }
    for (const ObservationUpdate* update : image_updates) {
      const Eigen::Vector2d& from = revert ? update->after : update->before;
      const Eigen::Vector2d& to = revert ? update->before : update->after;
      std::array<float, 2>& kp = keypoints.at(update->point2D_idx);
      if (std::abs(kp[0] - from.x()) > 1e-3 || std::abs(kp[1] - from.y()) > 1e-3) {
        fail("keypoint " + std::to_string(update->point2D_idx) + " is not where the model says");
      }
      kp = {static_cast<float>(to.x()), static_cast<float>(to.y())};
    }
    db.WriteKeypoints(image_id, keypoints);
  }
  transaction.Commit();
  return static_cast<int>(by_image.size());
}

std::string DescribeRefinement(const TrackRefinementStats& s) {
  char text[512];
  std::snprintf(
      text, sizeof(text),
      "moved %lld/%lld observations of %lld/%lld points (mean %.3f px, median %.3f "
      "px); kept: low texture %lld, low NCC %lld, search edge %lld, outside %lld, "
      "geometry %lld; normals %lld PCA / %lld camera",
      static_cast<long long>(s.observations_moved),
      static_cast<long long>(s.observations - s.references),
      static_cast<long long>(s.points_refined), static_cast<long long>(s.references),
      s.mean_shift_px, s.median_shift_px, static_cast<long long>(s.rejected_low_texture),
      static_cast<long long>(s.rejected_low_ncc), static_cast<long long>(s.rejected_search_edge),
      static_cast<long long>(s.rejected_outside), static_cast<long long>(s.rejected_geometry),
      static_cast<long long>(s.normals_from_neighbours),
      static_cast<long long>(s.normals_from_camera));
  return text;
}

}  // namespace loflat
