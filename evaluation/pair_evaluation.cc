#include "evaluation/pair_evaluation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>

#include "common/progress.h"
#include "common/stopwatch.h"
#include "evaluation/pose_metrics.h"
#include "evaluation/scene_cameras.h"

namespace loflat {

std::vector<Estimator> BenchEstimators(const std::string& which, bool homography) {
  std::ostringstream confidence;
  confidence << kRansacConfidence;
  const std::string confidence_text = confidence.str();
  if (homography)
    return {{"ransac", "cv::findHomography RANSAC 3 px, confidence " + confidence_text,
             PoseEstimator::kOpenCv}};
  std::vector<Estimator> estimators;
  if (which != "magsac") {
    estimators.push_back({PoseEstimatorName(PoseEstimator::kOpenCv),
                          "cv::findEssentialMat RANSAC 0.5 px / focal, confidence " +
                              confidence_text + ", recoverPose (spec 4.3)",
                          PoseEstimator::kOpenCv});
  }
  if (which != "opencv") {
    estimators.push_back({PoseEstimatorName(PoseEstimator::kMagsac),
                          "cv::USAC_MAGSAC (same threshold and confidence), recoverPose, then "
                          "Ceres refinement of (R, t) on the Sampson error (Cauchy loss at the "
                          "threshold) of the matches within 3 thresholds",
                          PoseEstimator::kMagsac});
  }
  return estimators;
}

bool ReportsRefinement(const Estimator& estimator, bool homography) {
  return estimator.pose == PoseEstimator::kMagsac && !homography;
}

EstimateResult EstimatePair(const PairBenchmark& benchmark, size_t p,
                            const std::vector<PointMatch>& matches, const Estimator& estimator) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  EstimateResult result;
  if (benchmark.homography) {
    const HomographyEstimate estimate = EstimateHomography(matches);
    result.inliers = estimate.inliers;
    result.error = estimate.success ? MeanCornerError(estimate.H_0to1, benchmark.H_gt[p],
                                                      benchmark.first_image_size)
                                    : kInf;
    return result;
  }
  const auto [i, j] = benchmark.pairs[p];
  const SceneCamera &c0 = benchmark.cameras[i], &c1 = benchmark.cameras[j];
  EssentialOptions options;
  options.estimator = estimator.pose;
  const PoseEstimate estimate =
      EstimateRelativePose(UndistortedMatches(matches, c0, c1), c0.K, c1.K, options);
  result.inliers = estimate.inliers;
  result.refined = estimate.refined;
  result.refinement_points = estimate.refinement_points;
  const RelativePose gt = RelativeGroundTruthPose(c0, c1);
  result.rotation_error = estimate.success ? RotationErrorDeg(estimate.pose.R, gt.R) : kInf;
  result.translation_error = estimate.success ? TranslationErrorDeg(estimate.pose.t, gt.t) : kInf;
  result.error = estimate.success ? PoseErrorDeg(estimate.pose, gt) : kInf;
  result.unrefined_error = estimate.success ? PoseErrorDeg(estimate.unrefined_pose, gt) : kInf;
  return result;
}

// The scenes' all-pairs lists come in ascending order of their lower index already; MegaDepth's
// (by scene file) does not.
std::vector<size_t> VisitOrder(const PairBenchmark& benchmark, size_t count) {
  std::vector<size_t> order(count);
  std::iota(order.begin(), order.end(), size_t{0});
  const auto lower = [&benchmark](size_t p) {
    return std::min(benchmark.pairs[p].first, benchmark.pairs[p].second);
  };
  std::stable_sort(order.begin(), order.end(),
                   [&lower](size_t a, size_t b) { return lower(a) < lower(b); });
  return order;
}

// One run per pair makes a small benchmark's AUC hinge on single draws (graf, 5 pairs: a change
// of 0.2 matches per pair moved AUC@3 from 28 to 17 px-AUC points), and the mean over runs is
// what a matcher is worth there.
std::vector<PointMatch> RunOrder(std::vector<PointMatch> matches, int run) {
  std::mt19937 rng(static_cast<unsigned>(run));
  std::shuffle(matches.begin(), matches.end(), rng);
  return matches;
}

EstimatorSummary SummarizeEstimator(const std::vector<PairResult>& pairs, size_t e,
                                    const std::vector<double>& thresholds, int ransac_runs,
                                    bool unrefined_aucs, double estimate_seconds) {
  EstimatorSummary summary;
  std::vector<double> errors, unrefined;
  for (const PairResult& pair : pairs) {
    errors.push_back(pair.estimates[e].error);
    unrefined.push_back(pair.estimates[e].unrefined_error);
    summary.failures += !std::isfinite(pair.estimates[e].error);
    summary.refined += pair.estimates[e].refined;
  }
  summary.aucs = ErrorAuc(errors, thresholds);
  if (ransac_runs > 1) {
    summary.run_aucs.push_back(summary.aucs);
    for (int run = 1; run < ransac_runs; ++run) {
      std::vector<double> run_errors;
      for (const PairResult& pair : pairs) run_errors.push_back(pair.run_errors[e][run - 1]);
      summary.run_aucs.push_back(ErrorAuc(run_errors, thresholds));
    }
    for (size_t t = 0; t < summary.aucs.size(); ++t) {
      double sum = 0;
      for (const auto& aucs : summary.run_aucs) sum += aucs[t];
      summary.aucs[t] = sum / ransac_runs;
    }
  }
  if (unrefined_aucs) summary.unrefined_aucs = ErrorAuc(unrefined, thresholds);
  summary.seconds_per_pair = pairs.empty() ? 0.0 : estimate_seconds / pairs.size();
  return summary;
}

namespace {

// Pair `p`'s matches scored by every estimator; adds the matching and per-estimator estimation
// seconds.
PairResult EvaluatePair(const PairBenchmark& benchmark, size_t p, BenchMatcher& matcher,
                        const std::vector<Estimator>& estimators, int ransac_runs,
                        double* match_seconds, std::vector<double>* estimate_seconds) {
  const auto [i, j] = benchmark.pairs[p];
  const auto start = SteadyClock::now();
  const std::vector<PointMatch> matches = matcher.Match(i, j);
  *match_seconds += SecondsSince(start);
  PairResult pair;
  pair.image0 = i;
  pair.image1 = j;
  pair.matches = matches.size();
  if (HasDepth(benchmark)) pair.depth = CheckPairWithDepth(benchmark, p, matches);
  pair.run_errors.resize(estimators.size());
  for (size_t e = 0; e < estimators.size(); ++e) {
    const auto estimate_start = SteadyClock::now();
    pair.estimates.push_back(EstimatePair(benchmark, p, matches, estimators[e]));
    (*estimate_seconds)[e] += SecondsSince(estimate_start);
    for (int run = 1; run < ransac_runs; ++run) {
      pair.run_errors[e].push_back(
          EstimatePair(benchmark, p, RunOrder(matches, run), estimators[e]).error);
    }
  }
  return pair;
}

}  // namespace

MatcherResult Evaluate(const PairBenchmark& benchmark, BenchMatcher& matcher,
                       const std::vector<Estimator>& estimators, const EvaluationOptions& options,
                       std::ostream& progress_out) {
  MatcherResult result;
  result.name = matcher.name();
  result.description = matcher.description();
  const size_t count = std::min(options.max_pairs, benchmark.pairs.size());
  ProgressLine progress(options.progress_label.empty() ? matcher.name() : options.progress_label,
                        static_cast<int64_t>(count), "pairs", progress_out);
  double match_seconds = 0, matches_total = 0;
  std::vector<double> estimate_seconds(estimators.size(), 0.0);
  result.pairs.resize(count);
  int64_t done = 0;
  for (const size_t p : VisitOrder(benchmark, count)) {
    PairResult& pair = result.pairs[p];
    pair = EvaluatePair(benchmark, p, matcher, estimators, options.ransac_runs, &match_seconds,
                        &estimate_seconds);
    result.depth += pair.depth;
    matches_total += pair.matches;
    progress.Update(++done);
  }
  progress.Finish();
  for (size_t e = 0; e < estimators.size(); ++e) {
    result.by.push_back(SummarizeEstimator(
        result.pairs, e, benchmark.thresholds, options.ransac_runs,
        ReportsRefinement(estimators[e], benchmark.homography), estimate_seconds[e]));
  }
  result.mean_matches = count > 0 ? matches_total / count : 0.0;
  result.seconds_per_pair = count > 0 ? match_seconds / count : 0.0;
  return result;
}

}  // namespace loflat
