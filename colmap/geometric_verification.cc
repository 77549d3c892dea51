#include "colmap/geometric_verification.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <stdexcept>
#include <string>

namespace loflat {
namespace {

using Mat3 = Eigen::Matrix3d;
using Points = std::vector<Eigen::Vector2d>;

struct ModelFit {
  bool success = false;
  Mat3 model = Mat3::Zero();
  std::vector<char> inlier_mask;
  size_t num_inliers = 0;
};

// COLMAP's RANSAC cap on trials from the a-priori inlier ratio (optim/ransac.h@3.8, 3x multiplier).
int CapIterations(const VerificationOptions& options, int sample_size) {
  const double ratio = static_cast<size_t>(options.min_inlier_ratio * 100000) / 100000.0;
  const double nom = 1.0 - options.confidence;
  const double denom = 1.0 - std::pow(ratio, sample_size);
  if (nom <= 0.0 || denom >= 1.0) return options.max_iterations;
  if (denom <= 0.0) return 1;
  const double trials = std::ceil(std::log(nom) / std::log(denom) * 3.0);
  return static_cast<int>(std::clamp(trials, 1.0, static_cast<double>(options.max_iterations)));
}

cv::UsacParams MagsacParams(const VerificationOptions& options, double threshold, int sample_size,
                            bool homography) {
  cv::UsacParams params;  // the settings of the cv::USAC_MAGSAC flag, with our seed and limits
  params.confidence = options.confidence;
  params.isParallel = false;
  params.loMethod = cv::LOCAL_OPTIM_SIGMA;
  params.loSampleSize = homography ? 75 : 50;
  params.loIterations = homography ? 15 : 10;
  params.maxIterations = CapIterations(options, sample_size);
  params.neighborsSearch = cv::NEIGH_GRID;
  params.randomGeneratorState = options.random_seed;
  params.sampler = cv::SAMPLING_UNIFORM;
  params.score = cv::SCORE_METHOD_MAGSAC;
  params.threshold = threshold;
  return params;
}

cv::Mat ToCv(const Points& points) {
  cv::Mat m(static_cast<int>(points.size()), 2, CV_64F);
  for (size_t i = 0; i < points.size(); ++i) {
    m.at<double>(static_cast<int>(i), 0) = points[i].x();
    m.at<double>(static_cast<int>(i), 1) = points[i].y();
  }
  return m;
}

// A 3x3 model from OpenCV, or nothing (empty result, several stacked solutions, non-finite).
bool FromCv(const cv::Mat& m, Mat3* out) {
  if (m.rows != 3 || m.cols != 3) return false;
  cv::Mat d;
  m.convertTo(d, CV_64F);
  cv::cv2eigen(d, *out);
  return out->allFinite() && out->norm() > 0.0;
}

double SquaredSampson(const Mat3& F, const Eigen::Vector2d& p1, const Eigen::Vector2d& p2) {
  const Eigen::Vector3d x1 = p1.homogeneous(), x2 = p2.homogeneous();
  const Eigen::Vector3d Fx1 = F * x1, Ftx2 = F.transpose() * x2;
  const double e = x2.dot(Fx1);
  const double denom = Fx1.head<2>().squaredNorm() + Ftx2.head<2>().squaredNorm();
  return denom > 0.0 ? e * e / denom : std::numeric_limits<double>::infinity();
}

double SquaredTransfer(const Mat3& H, const Eigen::Vector2d& p1, const Eigen::Vector2d& p2) {
  const Eigen::Vector3d q = H * p1.homogeneous();
  if (q.z() == 0.0) return std::numeric_limits<double>::infinity();
  return (q.hnormalized() - p2).squaredNorm();
}

// Inliers of `fit.model` by COLMAP's residual (squared, against threshold^2).
template <typename Residual>
void CountInliers(const Points& p1, const Points& p2, double threshold, Residual residual,
                  ModelFit* fit) {
  const double max_sq = threshold * threshold;
  fit->inlier_mask.assign(p1.size(), 0);
  fit->num_inliers = 0;
  for (size_t i = 0; i < p1.size(); ++i) {
    if (residual(fit->model, p1[i], p2[i]) <= max_sq) {
      fit->inlier_mask[i] = 1;
      ++fit->num_inliers;
    }
  }
}

// Hartley-normalised 8-point fit with per-point weights on the algebraic error, rank 2 enforced.
bool WeightedEightPoint(const Points& p1, const Points& p2, const std::vector<double>& w, Mat3* F) {
  auto normaliser = [&](const Points& p) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    double total = 0;
    for (size_t i = 0; i < p.size(); ++i) mean += w[i] * p[i], total += w[i];
    mean /= total;
    double spread = 0;
    for (size_t i = 0; i < p.size(); ++i) spread += w[i] * (p[i] - mean).norm();
    const double scale = std::sqrt(2.0) * total / std::max(spread, 1e-12);
    Mat3 T;
    T << scale, 0, -scale * mean.x(), 0, scale, -scale * mean.y(), 0, 0, 1;
    return T;
  };
  const Mat3 T1 = normaliser(p1), T2 = normaliser(p2);
  // Normal equations (9 x 9): the smallest eigenvector is the least-squares null vector.
  Eigen::Matrix<double, 9, 9> AtA = Eigen::Matrix<double, 9, 9>::Zero();
  for (size_t i = 0; i < p1.size(); ++i) {
    const Eigen::Vector3d a = T1 * p1[i].homogeneous(), b = T2 * p2[i].homogeneous();
    Eigen::Matrix<double, 9, 1> row;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) row[3 * r + c] = b[r] * a[c];
    }
    AtA += w[i] * row * row.transpose();
  }
  const Eigen::JacobiSVD<Eigen::Matrix<double, 9, 9>> svd(AtA, Eigen::ComputeFullV);
  const Eigen::Matrix<double, 9, 1> f = svd.matrixV().col(8);
  Mat3 Fn;
  Fn << f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8];
  Eigen::JacobiSVD<Mat3> rank2(Fn, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d sv = rank2.singularValues();
  sv[2] = 0;
  *F = T2.transpose() * rank2.matrixU() * sv.asDiagonal() * rank2.matrixV().transpose() * T1;
  return F->allFinite() && F->norm() > 0;
}

// Approximates the Sampson-error optimum from `F`: iteratively reweighted 8-point on `p1, p2`
// (weights 1 / Sampson denominator, times a Cauchy weight on the residual so that the outliers
// that fall inside the threshold pull less).
Mat3 SampsonIrls(const Points& p1, const Points& p2, Mat3 F, double threshold) {
  const double c2 = 0.25 * threshold * threshold;
  std::vector<double> w(p1.size());
  for (int iteration = 0; iteration < 5; ++iteration) {
    for (size_t i = 0; i < p1.size(); ++i) {
      const Eigen::Vector3d x1 = p1[i].homogeneous(), x2 = p2[i].homogeneous();
      const Eigen::Vector3d Fx1 = F * x1, Ftx2 = F.transpose() * x2;
      const double denom = Fx1.head<2>().squaredNorm() + Ftx2.head<2>().squaredNorm();
      const double e = x2.dot(Fx1);
      const double sampson_sq = denom > 0 ? e * e / denom : 0;
      w[i] = (denom > 0 ? 1.0 / denom : 0.0) / (1.0 + sampson_sq / c2);
    }
    // Scale-free weights: normalise to mean 1 so the normaliser stays well-conditioned.
    double mean = 0;
    for (const double v : w) mean += v;
    mean /= w.size();
    if (!(mean > 0)) break;
    for (double& v : w) v /= mean;
    Mat3 next;
    if (!WeightedEightPoint(p1, p2, w, &next)) break;
    F = next;
  }
  return F;
}

enum class Kind { kFundamental, kHomography, kEssential };

ModelFit Fit(Kind kind, const Points& p1, const Points& p2, double threshold,
             const VerificationOptions& options) {
  ModelFit fit;
  const int min_points = kind == Kind::kFundamental ? 8 : kind == Kind::kEssential ? 5 : 4;
  if (p1.size() < static_cast<size_t>(min_points)) return fit;
  const cv::Mat a = ToCv(p1), b = ToCv(p2);
  cv::Mat mask, model;
  try {
    switch (kind) {
      case Kind::kFundamental:
        model = cv::findFundamentalMat(a, b, mask, MagsacParams(options, threshold, 7, false));
        break;
      case Kind::kHomography:
        model = cv::findHomography(a, b, mask, MagsacParams(options, threshold, 4, true));
        break;
      case Kind::kEssential: {
        const cv::Mat eye = cv::Mat::eye(3, 3, CV_64F);
        model = cv::findEssentialMat(a, b, eye, eye, cv::noArray(), cv::noArray(), mask,
                                     MagsacParams(options, threshold, 5, false));
        break;
      }
    }
  } catch (const cv::Exception&) {
    return fit;  // degenerate input (e.g. all points identical): no model, as a failed RANSAC
  }
  if (!FromCv(model, &fit.model)) return fit;
  fit.success = true;
  auto count = [&](ModelFit* f) {
    if (kind == Kind::kHomography) {
      CountInliers(p1, p2, threshold, SquaredTransfer, f);
    } else {
      CountInliers(p1, p2, threshold, SquaredSampson, f);
    }
  };
  count(&fit);
  if (kind == Kind::kEssential) return fit;

  // Final least-squares fit on the inliers, as COLMAP's LO-RANSAC ends with its non-minimal
  // estimator (8-point F, here reweighted towards the Sampson error; DLT H); kept when its MSAC
  // score is no worse. MAGSAC++'s own model is
  // sigma-weighted and drifts more with the outliers that fall within the threshold, which
  // matters for the panoramic test below (a tolerance of 1e-3 on K^-1 H K).
  std::vector<cv::Point2d> in1, in2;
  for (size_t i = 0; i < p1.size(); ++i) {
    if (!fit.inlier_mask[i]) continue;
    in1.emplace_back(p1[i].x(), p1[i].y());
    in2.emplace_back(p2[i].x(), p2[i].y());
  }
  if (in1.size() < 8) return fit;
  ModelFit refit;
  if (kind == Kind::kHomography) {
    try {
      if (!FromCv(cv::findHomography(in1, in2, 0), &refit.model)) return fit;
    } catch (const cv::Exception&) {
      return fit;
    }
  } else {
    Points q1, q2;
    for (size_t i = 0; i < p1.size(); ++i) {
      if (fit.inlier_mask[i]) q1.push_back(p1[i]), q2.push_back(p2[i]);
    }
    refit.model = SampsonIrls(q1, q2, fit.model, threshold);
  }
  refit.success = true;
  count(&refit);
  // MSAC score (truncated squared residuals): a better fit may lose a borderline point.
  auto msac = [&](const Mat3& m) {
    double cost = 0;
    for (size_t i = 0; i < p1.size(); ++i) {
      const double r = kind == Kind::kHomography ? SquaredTransfer(m, p1[i], p2[i])
                                                 : SquaredSampson(m, p1[i], p2[i]);
      cost += std::min(r, threshold * threshold);
    }
    return cost;
  };
  return msac(refit.model) <= msac(fit.model) ? refit : fit;
}

Mat3 CalibrationMatrix(const PinholeIntrinsics& cam) {
  Mat3 K;
  K << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1;
  return K;
}

Eigen::Vector2d Normalise(const PinholeIntrinsics& cam, const Eigen::Vector2d& p) {
  return {(p.x() - cam.cx) / cam.fx, (p.y() - cam.cy) / cam.fy};
}

// Panoramic or planar. First COLMAP's test (DecomposeHomographyMatrix, base/homography_matrix.cc
// @3.8): the calibrated homography is a rotation up to scale, |H'^T H' - I|_inf < 1e-3. Pixel
// noise alone breaks that tolerance on narrow fields of view, so a pair also counts as panoramic
// when one rotation (orthogonal Procrustes on the bearing vectors of H's inliers) explains more
// than max_h_inlier_ratio of H's inliers within max_error: no parallax left to triangulate from.
bool IsPanoramic(const Mat3& H, const ModelFit& h_fit, const Points& p1, const Points& p2,
                 const PinholeIntrinsics& cam_a, const PinholeIntrinsics& cam_b,
                 const VerificationOptions& options) {
  const Mat3 Ka = CalibrationMatrix(cam_a), Kb = CalibrationMatrix(cam_b);
  Mat3 Hn = Kb.inverse() * H * Ka;
  const Eigen::JacobiSVD<Mat3> svd(Hn);
  if (!(svd.singularValues()[1] > 0.0)) return false;
  Hn /= svd.singularValues()[1];
  if (Hn.determinant() < 0) Hn = -Hn;
  if ((Hn.transpose() * Hn - Mat3::Identity()).lpNorm<Eigen::Infinity>() < 1e-3) return true;
  if (h_fit.num_inliers == 0) return false;

  Mat3 cross = Mat3::Zero();
  for (size_t i = 0; i < p1.size(); ++i) {
    if (!h_fit.inlier_mask[i]) continue;
    const Eigen::Vector3d fa = (Ka.inverse() * p1[i].homogeneous()).normalized();
    const Eigen::Vector3d fb = (Kb.inverse() * p2[i].homogeneous()).normalized();
    cross += fb * fa.transpose();
  }
  const Eigen::JacobiSVD<Mat3> procrustes(cross, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  D(2, 2) = (procrustes.matrixU() * procrustes.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  const Mat3 R = procrustes.matrixU() * D * procrustes.matrixV().transpose();
  const Mat3 H_rotation = Kb * R * Ka.inverse();
  const double max_sq = options.max_error_px * options.max_error_px;
  size_t explained = 0;
  for (size_t i = 0; i < p1.size(); ++i) {
    explained += h_fit.inlier_mask[i] && SquaredTransfer(H_rotation, p1[i], p2[i]) <= max_sq;
  }
  return static_cast<double>(explained) / h_fit.num_inliers > options.max_h_inlier_ratio;
}

struct Pose {
  bool valid = false;
  Mat3 R = Mat3::Identity();  // x_b = R x_a + t
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
};

Mat3 Skew(const Eigen::Vector3d& v) {
  Mat3 m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Pose of an essential matrix by cv::recoverPose (cheirality) on the masked correspondences.
Pose RecoverPose(const Mat3& E, const Points& n1, const Points& n2, const std::vector<char>& mask) {
  std::vector<cv::Point2d> in1, in2;
  for (size_t i = 0; i < n1.size(); ++i) {
    if (!mask[i]) continue;
    in1.emplace_back(n1[i].x(), n1[i].y());
    in2.emplace_back(n2[i].x(), n2[i].y());
  }
  Pose pose;
  if (in1.size() < 5) return pose;
  cv::Mat E_cv, R_cv, t_cv;
  cv::eigen2cv(E, E_cv);
  try {
    if (cv::recoverPose(E_cv, in1, in2, cv::Mat::eye(3, 3, CV_64F), R_cv, t_cv) == 0) return pose;
  } catch (const cv::Exception&) {
    return pose;  // degenerate inlier set
  }
  cv::cv2eigen(R_cv, pose.R);
  cv::cv2eigen(t_cv, pose.t);
  pose.valid = pose.R.allFinite() && pose.t.allFinite() && pose.t.norm() > 0;
  if (pose.valid) pose.t.normalize();
  return pose;
}

// Levenberg-Marquardt on the Sampson errors of the masked correspondences over (R, unit t), to
// polish MAGSAC++'s essential matrix: OpenCV 4.6's USAC has no final polishing for E, and its
// sigma-weighted model is noticeably less accurate than the F refit (COLMAP's LO-RANSAC ends with
// a non-minimal fit instead). Numerical Jacobian: 5 parameters, a few hundred residuals.
Pose RefinePose(const Points& n1, const Points& n2, const std::vector<char>& mask, Pose pose) {
  std::vector<size_t> rows;
  for (size_t i = 0; i < n1.size(); ++i) {
    if (mask[i]) rows.push_back(i);
  }
  if (rows.size() < 6) return pose;
  auto residuals = [&](const Mat3& R, const Eigen::Vector3d& t) {
    const Mat3 E = Skew(t) * R;
    Eigen::VectorXd r(rows.size());
    for (size_t k = 0; k < rows.size(); ++k) {
      const Eigen::Vector3d x1 = n1[rows[k]].homogeneous(), x2 = n2[rows[k]].homogeneous();
      const Eigen::Vector3d Ex1 = E * x1, Etx2 = E.transpose() * x2;
      const double denom = Ex1.head<2>().squaredNorm() + Etx2.head<2>().squaredNorm();
      r[k] = denom > 0 ? x2.dot(Ex1) / std::sqrt(denom) : 0.0;
    }
    return r;
  };
  auto apply = [](const Pose& p, const Eigen::Matrix<double, 5, 1>& d) {
    // Rotation: left increment exp([w]); translation: step in the tangent plane of the sphere.
    Eigen::Vector3d b1 = p.t.unitOrthogonal(), b2 = p.t.cross(b1);
    Pose q = p;
    const Eigen::Vector3d w = d.head<3>();
    if (w.norm() > 0) q.R = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix() * p.R;
    q.t = (p.t + d[3] * b1 + d[4] * b2).normalized();
    return q;
  };
  Eigen::VectorXd r = residuals(pose.R, pose.t);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  for (int iteration = 0; iteration < 30; ++iteration) {
    Eigen::MatrixXd J(rows.size(), 5);
    for (int j = 0; j < 5; ++j) {
      Eigen::Matrix<double, 5, 1> d = Eigen::Matrix<double, 5, 1>::Zero();
      d[j] = 1e-7;
      const Pose q = apply(pose, d);
      J.col(j) = (residuals(q.R, q.t) - r) / 1e-7;
    }
    const Eigen::Matrix<double, 5, 5> JtJ = J.transpose() * J;
    const Eigen::Matrix<double, 5, 1> Jtr = J.transpose() * r;
    bool improved = false;
    while (lambda < 1e8) {
      Eigen::Matrix<double, 5, 5> A = JtJ;
      A.diagonal() *= 1.0 + lambda;
      const Eigen::Matrix<double, 5, 1> step = A.ldlt().solve(-Jtr);
      const Pose q = apply(pose, step);
      const Eigen::VectorXd rq = residuals(q.R, q.t);
      if (rq.allFinite() && rq.squaredNorm() < cost) {
        const double gain = cost - rq.squaredNorm();
        pose = q;
        r = rq;
        cost = rq.squaredNorm();
        lambda = std::max(lambda / 10, 1e-9);
        improved = gain > 1e-12 * cost;
        break;
      }
      lambda *= 10;
    }
    if (!improved) break;
  }
  return pose;
}

bool InBox(const Eigen::Vector2d& p, double minx, double maxx, double miny, double maxy) {
  return p.x() >= minx && p.x() <= maxx && p.y() >= miny && p.y() <= maxy;
}

// COLMAP's DetectWatermark: most inliers in the border band of both images, and most of them
// explained by one 2D translation. The 1-point translation RANSAC is replaced by trying up to
// 256 evenly spread inliers as hypotheses, then one refit on the mean (deterministic, at least as
// thorough as 3.8's 18 random trials at ratio 0.7).
bool DetectWatermark(const Points& p1, const Points& p2, const std::vector<char>& mask,
                     size_t num_inliers, const PinholeIntrinsics& cam_a,
                     const PinholeIntrinsics& cam_b, const VerificationOptions& options) {
  if (num_inliers == 0) return false;
  auto box = [&](const PinholeIntrinsics& cam, double* minx, double* maxx, double* miny,
                 double* maxy) {
    const double w = cam.width > 0 ? cam.width : 2.0 * cam.cx;
    const double h = cam.height > 0 ? cam.height : 2.0 * cam.cy;
    *minx = *miny = options.watermark_border_size * std::sqrt(w * w + h * h);
    *maxx = w - *minx;
    *maxy = h - *miny;
  };
  double ax0, ax1, ay0, ay1, bx0, bx1, by0, by1;
  box(cam_a, &ax0, &ax1, &ay0, &ay1);
  box(cam_b, &bx0, &bx1, &by0, &by1);

  Points in1, in2;
  size_t in_border = 0;
  for (size_t i = 0; i < mask.size(); ++i) {
    if (!mask[i]) continue;
    in1.push_back(p1[i]);
    in2.push_back(p2[i]);
    if (!InBox(p1[i], ax0, ax1, ay0, ay1) && !InBox(p2[i], bx0, bx1, by0, by1)) ++in_border;
  }
  if (static_cast<double>(in_border) / num_inliers < options.watermark_min_inlier_ratio) {
    return false;
  }

  const double max_sq = options.max_error_px * options.max_error_px;
  auto support = [&](const Eigen::Vector2d& t) {
    size_t count = 0;
    for (size_t i = 0; i < in1.size(); ++i) count += (in2[i] - in1[i] - t).squaredNorm() <= max_sq;
    return count;
  };
  size_t best = 0;
  Eigen::Vector2d best_t = Eigen::Vector2d::Zero();
  const size_t step = std::max<size_t>(1, in1.size() / 256);
  for (size_t i = 0; i < in1.size(); i += step) {
    const Eigen::Vector2d t = in2[i] - in1[i];
    const size_t s = support(t);
    if (s > best) best = s, best_t = t;
  }
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  size_t n = 0;
  for (size_t i = 0; i < in1.size(); ++i) {
    if ((in2[i] - in1[i] - best_t).squaredNorm() <= max_sq) mean += in2[i] - in1[i], ++n;
  }
  if (n > 0) best = std::max(best, support(mean / static_cast<double>(n)));
  return static_cast<double>(best) / num_inliers >= options.watermark_min_inlier_ratio;
}

std::array<double, 9> RowMajor(const Mat3& m) {
  std::array<double, 9> out;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out[3 * r + c] = m(r, c);
  }
  return out;
}

void CheckInputs(const std::vector<std::array<float, 2>>& points_a,
                 const std::vector<std::array<float, 2>>& points_b, const PinholeIntrinsics& cam_a,
                 const PinholeIntrinsics& cam_b, const VerificationOptions& o) {
  auto fail = [](const std::string& why) { throw std::invalid_argument("VerifyTwoView: " + why); };
  if (points_a.size() != points_b.size()) {
    fail(std::to_string(points_a.size()) + " points in a, " + std::to_string(points_b.size()) +
         " in b");
  }
  if (!(o.max_error_px > 0) || !(o.confidence > 0 && o.confidence < 1) || o.max_iterations < 1 ||
      o.min_num_inliers < 0 || !(o.min_inlier_ratio >= 0 && o.min_inlier_ratio <= 1) ||
      !(o.min_inlier_share >= 0 && o.min_inlier_share <= 1) ||
      !(o.max_h_inlier_ratio >= 0 && o.max_h_inlier_ratio <= 1) ||
      !(o.min_e_f_inlier_ratio >= 0 && o.min_e_f_inlier_ratio <= 1) ||
      !(o.watermark_min_inlier_ratio >= 0 && o.watermark_min_inlier_ratio <= 1) ||
      !(o.watermark_border_size >= 0 && o.watermark_border_size <= 1)) {
    fail("invalid options");
  }
  for (const PinholeIntrinsics* cam : {&cam_a, &cam_b}) {
    if (!(cam->fx > 0) || !(cam->fy > 0) || !std::isfinite(cam->fx) || !std::isfinite(cam->fy) ||
        !std::isfinite(cam->cx) || !std::isfinite(cam->cy)) {
      fail("invalid intrinsics");
    }
  }
  for (size_t i = 0; i < points_a.size(); ++i) {
    if (!std::isfinite(points_a[i][0]) || !std::isfinite(points_a[i][1]) ||
        !std::isfinite(points_b[i][0]) || !std::isfinite(points_b[i][1])) {
      fail("point " + std::to_string(i) + " is not finite");
    }
  }
}

// The essential matrix of a calibrated pair and the relative pose it gives (if recovered).
struct EssentialFit {
  ModelFit E;
  Pose pose;
};

// MSAC score (truncated squared Sampson error) of `model` on normalised points.
double MsacCost(const Mat3& model, const Points& n1, const Points& n2, double threshold) {
  double cost = 0;
  for (size_t i = 0; i < n1.size(); ++i) {
    cost += std::min(SquaredSampson(model, n1[i], n2[i]), threshold * threshold);
  }
  return cost;
}

// E on the normalised points at `threshold`; a recovered pose is polished (RefinePose) and the
// polished E kept when its MSAC cost is not higher (a better fit may lose a borderline point).
EssentialFit FitEssential(const Points& n1, const Points& n2, double threshold,
                          const VerificationOptions& options) {
  EssentialFit fit;
  fit.E = Fit(Kind::kEssential, n1, n2, threshold, options);
  if (!fit.E.success) return fit;
  fit.pose = RecoverPose(fit.E.model, n1, n2, fit.E.inlier_mask);
  if (!fit.pose.valid) return fit;
  const Pose refined = RefinePose(n1, n2, fit.E.inlier_mask, fit.pose);
  ModelFit polished;
  polished.success = true;
  polished.model = Skew(refined.t) * refined.R;
  CountInliers(n1, n2, threshold, SquaredSampson, &polished);
  if (MsacCost(polished.model, n1, n2, threshold) <= MsacCost(fit.E.model, n1, n2, threshold)) {
    fit.E = std::move(polished);
    fit.pose = refined;
  }
  return fit;
}

// E of a pair with prior focal lengths, on points normalised by each camera, at COLMAP's
// ImageToWorldThreshold (threshold / mean focal) averaged over both views.
EssentialFit FitCalibrated(const Points& p1, const Points& p2, const PinholeIntrinsics& cam_a,
                           const PinholeIntrinsics& cam_b, const VerificationOptions& options) {
  Points n1(p1.size()), n2(p2.size());
  for (size_t i = 0; i < p1.size(); ++i) {
    n1[i] = Normalise(cam_a, p1[i]);
    n2[i] = Normalise(cam_b, p2[i]);
  }
  const double threshold = (options.max_error_px / (0.5 * (cam_a.fx + cam_a.fy)) +
                            options.max_error_px / (0.5 * (cam_b.fx + cam_b.fy))) /
                           2.0;
  return FitEssential(n1, n2, threshold, options);
}

// COLMAP's EstimateCalibrated model choice: the model whose inliers are kept, with the
// configuration in `config`; nullptr if the pair is degenerate. Ratios as COLMAP computes them
// (a zero denominator gives inf/nan, which compare false or true exactly as in 3.8).
const ModelFit* ChooseCalibrated(const ModelFit& E, const ModelFit& F, const ModelFit& H,
                                 size_t min_inliers, const VerificationOptions& options,
                                 int* config) {
  const double e_f = static_cast<double>(E.num_inliers) / F.num_inliers;
  const double h_f = static_cast<double>(H.num_inliers) / F.num_inliers;
  const double h_e = static_cast<double>(H.num_inliers) / E.num_inliers;
  const ModelFit* best = nullptr;
  if (E.success && e_f > options.min_e_f_inlier_ratio && E.num_inliers >= min_inliers) {
    best = E.num_inliers >= F.num_inliers ? &E : &F;
    if (h_e > options.max_h_inlier_ratio) {
      *config = kPlanarOrPanoramic;
      if (H.num_inliers > best->num_inliers) best = &H;
    } else {
      *config = kCalibrated;
    }
  } else if (F.success && F.num_inliers >= min_inliers) {
    best = &F;
    if (h_f > options.max_h_inlier_ratio) {
      *config = kPlanarOrPanoramic;
      if (H.num_inliers > best->num_inliers) best = &H;
    } else {
      *config = kUncalibrated;
    }
  } else if (H.success && H.num_inliers >= min_inliers) {
    best = &H;
    *config = kPlanarOrPanoramic;
  }
  return best;
}

// COLMAP's EstimateUncalibrated model choice (the F inliers are kept even when H is chosen), as
// ChooseCalibrated.
const ModelFit* ChooseUncalibrated(const ModelFit& F, const ModelFit& H, size_t min_inliers,
                                   const VerificationOptions& options, int* config) {
  if (!F.success || F.num_inliers < min_inliers) {
    // 3.8 would keep F's few inliers here when H alone has enough; that leaves a pair below
    // min_num_inliers, which COLMAP writes as empty anyway. Use H's instead when it can.
    if (H.success && H.num_inliers >= min_inliers) {
      *config = kPlanarOrPanoramic;
      return &H;
    }
    return nullptr;
  }
  const double h_f = static_cast<double>(H.num_inliers) / F.num_inliers;
  *config = h_f > options.max_h_inlier_ratio ? kPlanarOrPanoramic : kUncalibrated;
  return &F;
}

// The last word on the configuration: a watermark overrides, planar-or-panoramic is decided by
// H, and a calibrated pair gets its relative pose.
void FinishConfiguration(const ModelFit& best, const ModelFit& H, const Pose& pose,
                         const Points& p1, const Points& p2, const PinholeIntrinsics& cam_a,
                         const PinholeIntrinsics& cam_b, const VerificationOptions& options,
                         VerifiedGeometry& out) {
  if (options.detect_watermark &&
      DetectWatermark(p1, p2, best.inlier_mask, best.num_inliers, cam_a, cam_b, options)) {
    out.config = kWatermark;
  }
  if (out.config == kPlanarOrPanoramic) {
    out.config = IsPanoramic(H.model, H, p1, p2, cam_a, cam_b, options) ? kPanoramic : kPlanar;
  } else if (out.config == kCalibrated && pose.valid) {
    Eigen::Quaterniond q(pose.R);
    q.normalize();
    if (q.w() < 0) q.coeffs() *= -1.0;
    out.qvec = {q.w(), q.x(), q.y(), q.z()};
    out.tvec = {pose.t.x(), pose.t.y(), pose.t.z()};
  }
}

}  // namespace

VerifiedGeometry VerifyTwoView(const std::vector<std::array<float, 2>>& points_a,
                               const std::vector<std::array<float, 2>>& points_b,
                               const PinholeIntrinsics& cam_a, const PinholeIntrinsics& cam_b,
                               const VerificationOptions& options) {
  CheckInputs(points_a, points_b, cam_a, cam_b, options);
  VerifiedGeometry out;
  const size_t n = points_a.size();
  const size_t min_inliers = static_cast<size_t>(options.min_num_inliers);
  if (n < min_inliers || n == 0) return out;  // UNDEFINED: COLMAP does not estimate these

  Points p1(n), p2(n);
  for (size_t i = 0; i < n; ++i) {
    p1[i] = {points_a[i][0], points_a[i][1]};
    p2[i] = {points_b[i][0], points_b[i][1]};
  }
  const bool calibrated = cam_a.prior_focal && cam_b.prior_focal;
  const ModelFit F = Fit(Kind::kFundamental, p1, p2, options.max_error_px, options);
  const ModelFit H = Fit(Kind::kHomography, p1, p2, options.max_error_px, options);
  const EssentialFit essential =
      calibrated ? FitCalibrated(p1, p2, cam_a, cam_b, options) : EssentialFit();
  const ModelFit& E = essential.E;
  out.F = RowMajor(F.model);
  out.H = RowMajor(H.model);
  out.E = RowMajor(E.model);

  if ((!E.success && !F.success && !H.success) ||
      (E.num_inliers < min_inliers && F.num_inliers < min_inliers && H.num_inliers < min_inliers)) {
    out.config = kDegenerate;
    return out;
  }
  int config = kUndefined;
  const ModelFit* best = calibrated ? ChooseCalibrated(E, F, H, min_inliers, options, &config)
                                    : ChooseUncalibrated(F, H, min_inliers, options, &config);
  if (best == nullptr ||
      static_cast<double>(best->num_inliers) < options.min_inlier_share * static_cast<double>(n)) {
    out.config = kDegenerate;
    return out;
  }
  out.config = config;
  for (size_t i = 0; i < n; ++i) {
    if (best->inlier_mask[i]) out.inlier_indices.push_back(static_cast<uint32_t>(i));
  }
  FinishConfiguration(*best, H, essential.pose, p1, p2, cam_a, cam_b, options, out);
  return out;
}

}  // namespace loflat
