#include "inference/match_refinement.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <opencv2/core/utility.hpp>
#include <stdexcept>
#include <unordered_map>

#include "common/patch_ncc.h"

namespace loflat {
namespace {

enum class Outcome { kMoved, kNoWarp, kLowTexture, kNotFound, kLowNcc };

// Image-0 ends bucketed in square cells of the neighbour radius: the neighbours of a point are
// in its cell and the eight around it.
class NeighbourGrid {
 public:
  NeighbourGrid(const std::vector<Eigen::Vector2d>& points, double radius)
      : points_(points), cell_(radius), radius2_(radius * radius) {
    for (size_t k = 0; k < points.size(); ++k) cells_[Key(points[k])].push_back(k);
  }

  void Within(const Eigen::Vector2d& p, std::vector<size_t>& out) const {
    out.clear();
    const int64_t cx = Coordinate(p.x()), cy = Coordinate(p.y());
    for (int64_t y = cy - 1; y <= cy + 1; ++y) {
      for (int64_t x = cx - 1; x <= cx + 1; ++x) {
        const auto it = cells_.find(Pack(x, y));
        if (it == cells_.end()) continue;
        for (const size_t k : it->second) {
          if ((points_[k] - p).squaredNorm() <= radius2_) out.push_back(k);
        }
      }
    }
  }

 private:
  int64_t Coordinate(double v) const { return static_cast<int64_t>(std::floor(v / cell_)); }
  static uint64_t Pack(int64_t x, int64_t y) {
    return (static_cast<uint64_t>(y) << 32) ^ (static_cast<uint64_t>(x) & 0xffffffffu);
  }
  uint64_t Key(const Eigen::Vector2d& p) const {
    return Pack(Coordinate(p.x()), Coordinate(p.y()));
  }

  const std::vector<Eigen::Vector2d>& points_;
  double cell_, radius2_;
  std::unordered_map<uint64_t, std::vector<size_t>> cells_;
};

// Least-squares x1 = A (x0 - p0) + b over `members`; false if they are too few or (nearly)
// collinear, so that A is not determined.
bool FitAffine(const std::vector<Eigen::Vector2d>& points0,
               const std::vector<Eigen::Vector2d>& points1, const std::vector<size_t>& members,
               const Eigen::Vector2d& p0, int min_members, Eigen::Matrix2d* A, Eigen::Vector2d* b) {
  if (static_cast<int>(members.size()) < min_members) return false;
  Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 3, 2> rhs = Eigen::Matrix<double, 3, 2>::Zero();
  for (const size_t k : members) {
    const Eigen::Vector3d row((points0[k] - p0).x(), (points0[k] - p0).y(), 1.0);
    normal += row * row.transpose();
    rhs += row * points1[k].transpose();
  }
  // The spread of the image-0 ends must span both directions: the smaller eigenvalue of their
  // covariance at least one pixel squared.
  const double n = static_cast<double>(members.size());
  const Eigen::Vector2d mean = normal.block<2, 1>(0, 2) / n;
  const Eigen::Matrix2d covariance = normal.block<2, 2>(0, 0) / n - mean * mean.transpose();
  if (Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(covariance).eigenvalues()(0) < 1.0) {
    return false;
  }
  const Eigen::Matrix<double, 3, 2> solution = normal.ldlt().solve(rhs);
  if (!solution.allFinite()) return false;
  *A = solution.block<2, 2>(0, 0).transpose();
  *b = solution.row(2).transpose();
  return true;
}

struct MatchOutcome {
  Outcome outcome = Outcome::kNoWarp;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
};

class Refiner {
 public:
  Refiner(const cv::Mat& image0, const cv::Mat& image1, const std::vector<Eigen::Vector2d>& points0,
          const std::vector<Eigen::Vector2d>& points1, const MatchRefinementOptions& options)
      : image0_(image0),
        image1_(image1),
        points0_(points0),
        points1_(points1),
        options_(options),
        grid_(points0, options.neighbour_radius) {
    const int half = options.patch_size / 2;
    for (int dy = -half; dy <= half; ++dy) {
      for (int dx = -half; dx <= half; ++dx) patch_.emplace_back(dx, dy);
    }
  }

  // Per-thread buffers are the caller's, so that matches can be refined in parallel.
  MatchOutcome Refine(size_t k, int search_radius, std::vector<size_t>& members,
                      std::vector<float>& reference, std::vector<float>& scratch) const {
    MatchOutcome out;
    const Eigen::Vector2d& p0 = points0_[k];
    Eigen::Matrix2d A;
    Eigen::Vector2d b;
    if (!Warp(p0, members, &A, &b)) return out;

    reference.resize(patch_.size());
    for (size_t i = 0; i < patch_.size(); ++i) {
      if (!SampleCubic(image0_, p0.x() + patch_[i].x(), p0.y() + patch_[i].y(), &reference[i])) {
        out.outcome = Outcome::kNotFound;
        return out;
      }
    }
    if (!NormalizeReference(reference, options_.min_patch_std)) {
      out.outcome = Outcome::kLowTexture;
      return out;
    }
    NccTemplate tpl;
    tpl.reference = &reference;
    tpl.offsets.reserve(patch_.size());
    for (const auto& u : patch_) tpl.offsets.push_back(A * u);
    const Eigen::Vector2d start = options_.start_from_fit ? b : points1_[k];
    const NccSearchResult found =
        SearchNccPeak(image1_, tpl, start, {search_radius, options_.subpixel_iterations}, scratch);
    if (found.status != NccSearchStatus::kFound) {
      out.outcome = Outcome::kNotFound;
    } else if (found.ncc < options_.min_ncc) {
      out.outcome = Outcome::kLowNcc;
    } else {
      out.outcome = Outcome::kMoved;
      out.position = found.position;
    }
    return out;
  }

 private:
  bool Warp(const Eigen::Vector2d& p0, std::vector<size_t>& members, Eigen::Matrix2d* A,
            Eigen::Vector2d* b) const {
    grid_.Within(p0, members);
    if (!FitAffine(points0_, points1_, members, p0, options_.min_neighbours, A, b)) return false;
    // One refit without the gross outliers of the first (wrong matches among the neighbours).
    const size_t before = members.size();
    const double max_r2 = options_.max_fit_residual * options_.max_fit_residual;
    members.erase(std::remove_if(members.begin(), members.end(),
                                 [&](size_t m) {
                                   const Eigen::Vector2d r =
                                       *A * (points0_[m] - p0) + *b - points1_[m];
                                   return r.squaredNorm() > max_r2;
                                 }),
                  members.end());
    if (members.size() != before &&
        !FitAffine(points0_, points1_, members, p0, options_.min_neighbours, A, b)) {
      return false;
    }
    const double det = A->determinant(), s2 = options_.max_scale_change * options_.max_scale_change;
    return det > 1.0 / s2 && det < s2;  // also rejects mirrored warps
  }

  const cv::Mat& image0_;
  const cv::Mat& image1_;
  const std::vector<Eigen::Vector2d>& points0_;
  const std::vector<Eigen::Vector2d>& points1_;
  const MatchRefinementOptions& options_;
  NeighbourGrid grid_;
  std::vector<Eigen::Vector2d> patch_;
};

}  // namespace

void CheckMatchRefinementOptions(const MatchRefinementOptions& o) {
  const auto fail = [](const std::string& what) {
    throw std::invalid_argument("match refinement: " + what);
  };
  if (o.patch_size < 3 || o.patch_size % 2 == 0 || o.patch_size > 63) {
    fail("patch_size must be odd, in [3, 63]");
  }
  if (o.search_radius < 1 || o.search_radius > 16) fail("search_radius must be in [1, 16]");
  if (o.later_search_radius < 1 || o.later_search_radius > 16) {
    fail("later_search_radius must be in [1, 16]");
  }
  if (o.subpixel_iterations < 0 || o.subpixel_iterations > 8) {
    fail("subpixel_iterations must be in [0, 8]");
  }
  if (!(o.min_ncc >= -1.0 && o.min_ncc <= 1.0)) fail("min_ncc must be in [-1, 1]");
  if (!(o.min_patch_std >= 0.0)) fail("min_patch_std must be >= 0");
  if (!(o.neighbour_radius > 0.0 && std::isfinite(o.neighbour_radius))) {
    fail("neighbour_radius must be positive");
  }
  if (o.min_neighbours < 3) fail("min_neighbours must be >= 3 (an affine map has 6 unknowns)");
  if (!(o.max_fit_residual > 0.0)) fail("max_fit_residual must be positive");
  if (!(o.max_scale_change >= 1.0)) fail("max_scale_change must be >= 1");
  if (o.passes < 1 || o.passes > 10) fail("passes must be in [1, 10]");
}

MatchRefinementStats RefineMatches(const cv::Mat& image0, const cv::Mat& image1,
                                   const std::vector<Eigen::Vector2d>& points0,
                                   std::vector<Eigen::Vector2d>& points1,
                                   const MatchRefinementOptions& options) {
  CheckMatchRefinementOptions(options);
  if (points0.size() != points1.size()) {
    throw std::invalid_argument("RefineMatches: " + std::to_string(points0.size()) +
                                " image-0 points but " + std::to_string(points1.size()) +
                                " image-1 points");
  }
  for (const cv::Mat* image : {&image0, &image1}) {
    if (image->type() != CV_8UC1 && image->type() != CV_32FC1) {
      throw std::invalid_argument("RefineMatches: images must be CV_8UC1 or CV_32FC1");
    }
  }
  const auto start = std::chrono::steady_clock::now();
  MatchRefinementStats stats;
  stats.matches = static_cast<int64_t>(points0.size());
  const std::vector<Eigen::Vector2d> original = points1;
  std::vector<bool> moved(points0.size(), false);
  std::vector<MatchOutcome> outcomes(points0.size());
  // The neighbour grid is over the image-0 ends, which no pass moves: built once. The refiner
  // reads points1, which changes only between passes.
  const Refiner refiner(image0, image1, points0, points1, options);
  for (int pass = 0; pass < options.passes; ++pass) {
    // Each match reads only the positions of the previous pass, so the result does not depend
    // on the order or the number of threads.
    const int radius = pass == 0 ? options.search_radius : options.later_search_radius;
    cv::parallel_for_(cv::Range(0, static_cast<int>(points0.size())), [&](const cv::Range& range) {
      std::vector<size_t> members;
      std::vector<float> reference, scratch;
      for (int k = range.start; k < range.end; ++k) {
        outcomes[k] = refiner.Refine(static_cast<size_t>(k), radius, members, reference, scratch);
      }
    });
    for (size_t k = 0; k < outcomes.size(); ++k) {
      if (outcomes[k].outcome == Outcome::kMoved) {
        points1[k] = outcomes[k].position;
        moved[k] = true;
      }
    }
  }
  double shift = 0.0;
  for (size_t k = 0; k < outcomes.size(); ++k) {
    if (moved[k]) {
      ++stats.moved;
      shift += (points1[k] - original[k]).norm();
      continue;
    }
    switch (outcomes[k].outcome) {
      case Outcome::kMoved:
        break;
      case Outcome::kNoWarp:
        ++stats.no_warp;
        break;
      case Outcome::kLowTexture:
        ++stats.low_texture;
        break;
      case Outcome::kNotFound:
        ++stats.not_found;
        break;
      case Outcome::kLowNcc:
        ++stats.low_ncc;
        break;
    }
  }
  stats.mean_shift = stats.moved > 0 ? shift / static_cast<double>(stats.moved) : 0.0;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

std::string DescribeMatchRefinementOptions(const MatchRefinementOptions& o) {
  char line[320];
  std::snprintf(line, sizeof(line),
                "patch %d, radius %d then %d, %d subpixel, min NCC %g, min std %g, neighbours "
                "%g px >= %d within %g px, scale <= %g, start %s, %d passes",
                o.patch_size, o.search_radius, o.later_search_radius, o.subpixel_iterations,
                o.min_ncc, o.min_patch_std, o.neighbour_radius, o.min_neighbours,
                o.max_fit_residual, o.max_scale_change, o.start_from_fit ? "fit" : "end", o.passes);
  return line;
}

std::string DescribeMatchRefinement(const MatchRefinementStats& s) {
  char line[256];
  std::snprintf(line, sizeof(line),
                "moved %lld/%lld (mean %.2f px) in %.2f s; kept: %lld no warp, %lld flat, %lld not "
                "found, %lld low NCC",
                static_cast<long long>(s.moved), static_cast<long long>(s.matches), s.mean_shift,
                s.seconds, static_cast<long long>(s.no_warp), static_cast<long long>(s.low_texture),
                static_cast<long long>(s.not_found), static_cast<long long>(s.low_ncc));
  return line;
}

}  // namespace loflat
