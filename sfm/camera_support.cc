#include "sfm/camera_support.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include "colmap/colmap_database.h"

namespace loflat {
namespace {

Eigen::Vector2d Project(const ModelCamera& camera, const Eigen::Vector2d& n) {
  return ProjectToPixel(camera, Eigen::Vector3d(n.x(), n.y(), 1.0));
}

// d pixel / d normalised at n, by central differences.
Eigen::Matrix2d ProjectionJacobian(const ModelCamera& camera, const Eigen::Vector2d& n) {
  constexpr double kStep = 1e-6;
  Eigen::Matrix2d J;
  for (int axis = 0; axis < 2; ++axis) {
    Eigen::Vector2d step = Eigen::Vector2d::Zero();
    step[axis] = kStep;
    J.col(axis) = (Project(camera, n + step) - Project(camera, n - step)) / (2 * kStep);
  }
  return J;
}

double MeanFocal(const ModelCamera& camera) {
  const Eigen::Matrix2d J = ProjectionJacobian(camera, Eigen::Vector2d::Zero());
  return 0.5 * (J(0, 0) + J(1, 1));
}

const ModelCamera& CameraOf(const ColmapModel& model, const ModelImage& image) {
  const auto found = model.cameras.find(image.camera_id);
  if (found == model.cameras.end()) {
    throw std::invalid_argument("image '" + image.name + "' names camera " +
                                std::to_string(image.camera_id) + ", which the model lacks");
  }
  return found->second;
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

}  // namespace

Eigen::Vector2d PixelToNormalized(const ModelCamera& camera, const Eigen::Vector2d& pixel) {
  Eigen::Vector2d n = Eigen::Vector2d::Zero();
  const Eigen::Matrix2d J0 = ProjectionJacobian(camera, n);
  n = J0.inverse() * (pixel - Project(camera, n));  // the pinhole part's inverse
  for (int iteration = 0; iteration < 20; ++iteration) {
    const Eigen::Vector2d residual = pixel - Project(camera, n);
    if (residual.norm() < 1e-9) break;
    n += ProjectionJacobian(camera, n).inverse() * residual;
  }
  return n;
}

double SampsonDistancePx(const ColmapModel& model, const ModelImage& a, const ModelImage& b,
                         const Eigen::Vector2d& pixel_a, const Eigen::Vector2d& pixel_b) {
  const ModelCamera& camera_a = CameraOf(model, a);
  const ModelCamera& camera_b = CameraOf(model, b);
  // x_b = R x_a + t for the pose of b relative to a.
  const Eigen::Matrix3d R = b.R() * a.R().transpose();
  const Eigen::Vector3d t = b.t - R * a.t;
  const Eigen::Matrix3d E = Skew(t.normalized()) * R;
  const Eigen::Vector3d xa = PixelToNormalized(camera_a, pixel_a).homogeneous();
  const Eigen::Vector3d xb = PixelToNormalized(camera_b, pixel_b).homogeneous();
  const Eigen::Vector3d Exa = E * xa, Etxb = E.transpose() * xb;
  const double e = xb.dot(Exa);
  const double denominator =
      Exa.x() * Exa.x() + Exa.y() * Exa.y() + Etxb.x() * Etxb.x() + Etxb.y() * Etxb.y();
  const double normalised = denominator > 0 ? std::abs(e) / std::sqrt(denominator) : 0.0;
  return normalised * 0.5 * (MeanFocal(camera_a) + MeanFocal(camera_b));
}

std::vector<CameraSupport> MeasureCameraSupport(const ColmapModel& model,
                                                const std::vector<PairPoints>& pairs,
                                                const CameraSupportOptions& options) {
  std::map<uint32_t, CameraSupport> support;
  for (const auto& [id, image] : model.images) {
    CameraSupport& s = support[id];
    s.image_id = id;
    s.name = image.name;
  }
  for (const PairPoints& pair : pairs) {
    const auto a = model.images.find(pair.image_a), b = model.images.find(pair.image_b);
    if (a == model.images.end() || b == model.images.end() || pair.a.empty()) continue;
    int64_t agreeing = 0;
    for (size_t m = 0; m < pair.a.size(); ++m) {
      if (SampsonDistancePx(model, a->second, b->second, pair.a[m], pair.b[m]) <=
          options.max_error_px) {
        ++agreeing;
      }
    }
    const int64_t count = static_cast<int64_t>(pair.a.size());
    const bool pair_agrees = 2 * agreeing >= count;
    for (const uint32_t id : {pair.image_a, pair.image_b}) {
      CameraSupport& s = support[id];
      ++s.pairs;
      s.agreeing_pairs += pair_agrees ? 1 : 0;
      s.matches += count;
      s.agreeing_matches += agreeing;
    }
  }
  std::vector<CameraSupport> out;
  for (const auto& entry : support) out.push_back(entry.second);
  return out;
}

std::vector<uint32_t> DoubtedCameras(const std::vector<CameraSupport>& support,
                                     const CameraSupportOptions& options) {
  std::vector<uint32_t> doubted;
  for (const CameraSupport& s : support) {
    if (s.pairs >= 2 && s.agreeing_matches < options.min_agreeing_matches * s.matches) {
      doubted.push_back(s.image_id);
    }
  }
  return doubted;
}

std::vector<PairPoints> ReadVerifiedPairPoints(const std::string& database_path,
                                               const ColmapModel& model) {
  ColmapDatabase db = ColmapDatabase::Open(database_path, /*create_if_missing=*/false);
  std::map<std::string, image_t> database_ids;
  for (const ImageRow& row : db.ReadImages()) database_ids[row.name] = row.image_id;
  struct Registered {
    uint32_t model_id;
    image_t database_id;
    Keypoints2D keypoints;
  };
  std::vector<Registered> registered;
  for (const auto& [id, image] : model.images) {
    const auto found = database_ids.find(image.name);
    if (found == database_ids.end()) {
      throw std::runtime_error("database '" + database_path + "' has no image '" + image.name +
                               "' of the model");
    }
    registered.push_back({id, found->second, db.ReadKeypoints(found->second)});
  }
  std::vector<PairPoints> pairs;
  for (size_t i = 0; i < registered.size(); ++i) {
    for (size_t j = i + 1; j < registered.size(); ++j) {
      const Registered &a = registered[i], &b = registered[j];
      const std::optional<TwoViewGeometryRow> geometry =
          db.ReadTwoViewGeometry(a.database_id, b.database_id);
      if (!geometry || geometry->inliers.empty()) continue;
      PairPoints pair{a.model_id, b.model_id, {}, {}};
      for (const auto& [ka, kb] : geometry->inliers) {
        if (ka >= a.keypoints.size() || kb >= b.keypoints.size()) {
          throw std::runtime_error(
              "database '" + database_path + "': a match of '" + model.images.at(a.model_id).name +
              "' and '" + model.images.at(b.model_id).name + "' names a keypoint it does not have");
        }
        pair.a.emplace_back(a.keypoints[ka][0], a.keypoints[ka][1]);
        pair.b.emplace_back(b.keypoints[kb][0], b.keypoints[kb][1]);
      }
      pairs.push_back(std::move(pair));
    }
  }
  return pairs;
}

}  // namespace loflat
