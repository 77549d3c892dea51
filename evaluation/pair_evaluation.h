// The evaluation loop of loflat_eval_pairs: each pair of a benchmark matched once, its geometry
// estimated with each robust estimator (optionally over several RANSAC runs), scored against the
// ground truth and, with depth maps, checked match by match; then the AUCs per estimator.
#pragma once

#include <cstddef>
#include <iosfwd>
#include <string>
#include <vector>

#include "common/point_match.h"
#include "evaluation/bench_matchers.h"
#include "evaluation/depth_check.h"
#include "evaluation/pair_benchmark.h"
#include "evaluation/pose_estimation.h"

namespace loflat {

// One robust estimator of the pair geometry: the spec's OpenCV RANSAC, MAGSAC++ with
// refinement (pose mode), or the RANSAC homography (homography mode).
struct Estimator {
  std::string name, description;
  PoseEstimator pose = PoseEstimator::kOpenCv;
};

// The estimators of `which` ("opencv", "magsac" or "both"); a homography benchmark has only
// its RANSAC homography.
std::vector<Estimator> BenchEstimators(const std::string& which, bool homography);

// Whether an estimator reports MAGSAC's refinement (a pose benchmark's magsac).
bool ReportsRefinement(const Estimator& estimator, bool homography);

struct EstimateResult {
  int inliers = 0;
  double error = 0;                                  // infinity for a failure
  double rotation_error = 0, translation_error = 0;  // pose mode, degrees
  bool refined = false;                              // magsac: the refinement was applied
  int refinement_points = 0;
  double unrefined_error = 0;  // magsac: the pose error before the refinement
};

struct PairResult {
  int image0 = 0, image1 = 0;
  size_t matches = 0;
  DepthCheck depth;                       // scenes with depth maps
  std::vector<EstimateResult> estimates;  // one per estimator: the matches in the matcher's order
  std::vector<std::vector<double>> run_errors;  // per estimator, runs 1.. (--ransac_runs)
};

struct EstimatorSummary {
  std::vector<double> aucs;                   // the mean over the RANSAC runs
  std::vector<std::vector<double>> run_aucs;  // per run (ransac_runs > 1)
  std::vector<double> unrefined_aucs;         // magsac: before the refinement
  int failures = 0;
  int refined = 0;              // pairs the refinement changed (magsac)
  double seconds_per_pair = 0;  // estimation only
};

struct MatcherResult {
  std::string name, description;
  std::vector<PairResult> pairs;     // in the benchmark's order
  std::vector<EstimatorSummary> by;  // one per estimator
  double mean_matches = 0;
  double seconds_per_pair = 0;  // matching incl. amortised feature extraction (image decode too)
  DepthCheck depth;             // summed over the pairs (scenes with depth maps)
};

struct EvaluationOptions {
  size_t max_pairs = static_cast<size_t>(-1);  // the first pairs of the benchmark only
  int ransac_runs = 1;
  std::string progress_label;  // the progress line's label (default: the matcher's name)
};

// Pair `p`'s geometry from `matches` by `estimator`, and its errors against the ground truth.
EstimateResult EstimatePair(const PairBenchmark& benchmark, size_t p,
                            const std::vector<PointMatch>& matches, const Estimator& estimator);

// The pairs 0..count-1 in the order to match them: ascending lower image index (stable), which
// suits the features cache (lowest index evicted first). Results stay in the benchmark's order.
std::vector<size_t> VisitOrder(const PairBenchmark& benchmark, size_t count);

// The matches in a seeded random order for RANSAC run `run` > 0 (OpenCV's RANSAC draws from a
// fixed seed, so the order alone decides its samples).
std::vector<PointMatch> RunOrder(std::vector<PointMatch> matches, int run);

// Estimator `e`'s AUCs (the mean of `ransac_runs` runs' AUCs when more than one), failures and
// refined pairs over `pairs`; seconds_per_pair is `estimate_seconds` over the pairs.
EstimatorSummary SummarizeEstimator(const std::vector<PairResult>& pairs, size_t e,
                                    const std::vector<double>& thresholds, int ransac_runs,
                                    bool unrefined_aucs, double estimate_seconds);

// Matches and scores the benchmark's first options.max_pairs pairs with `matcher`, with a
// ProgressLine (rate and ETA) on `progress`.
MatcherResult Evaluate(const PairBenchmark& benchmark, BenchMatcher& matcher,
                       const std::vector<Estimator>& estimators, const EvaluationOptions& options,
                       std::ostream& progress);

}  // namespace loflat
