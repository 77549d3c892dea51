// loflat_eval_pairs: the MegaDepth-1500 two-view benchmark (LOFLAT_SPEC.md section 4), and the
// same protocol on the calibrated scenes and the graf homography sequence, LoFLAT against the
// OpenCV SIFT reference on identical resized pixels. Relative poses come from the spec's OpenCV
// RANSAC (the headline figures) and, reported separately, from MAGSAC++ with a Sampson refinement;
// scenes with depth maps also report the share of matches within 3 px of the depth-projected truth.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>
#include <opencv2/core/utility.hpp>
#include <random>
#include <sstream>

#include "common/command_line.h"
#include "common/memory_budget.h"
#include "matcher/model_loading.h"
#include "matcher/pair_matcher.h"
#include "matcher/threads.h"
#include "reconstruction/feature_cache.h"
#include "reconstruction/megadepth_pairs.h"
#include "reconstruction/pair_benchmark.h"
#include "reconstruction/pose_estimation.h"
#include "reconstruction/pose_metrics.h"
#include "reconstruction/scene_cameras.h"
#include "reconstruction/sift_matcher.h"

namespace loflat {
namespace {

using Clock = std::chrono::steady_clock;
constexpr char kProgram[] = "loflat_eval_pairs";

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// One matcher behind a common face: matches of pair (i, j), in original pixels.
class BenchMatcher {
 public:
  virtual ~BenchMatcher() = default;
  virtual std::string name() const = 0;
  virtual std::string description() const = 0;
  virtual std::vector<PointMatch> Match(int i, int j) = 0;
};

class SiftBench : public BenchMatcher {
 public:
  SiftBench(const PairBenchmark& benchmark, int resize, size_t cache_images)
      : matcher_(SiftMatcherOptions{resize}), cache_(cache_images, [&benchmark, this](int index) {
          const std::string& path = benchmark.image_paths[index];
          return matcher_.Extract(ReadGreyImage(path), path);
        }) {}
  std::string name() const override { return "sift"; }
  std::string description() const override {
    return "OpenCV SIFT (default parameters), ratio 0.8, mutual check";
  }
  std::vector<PointMatch> Match(int i, int j) override {
    const SiftFeatures& a = cache_.Get(i, j);
    const SiftFeatures& b = cache_.Get(j, i);
    return matcher_.Match(a, b);
  }

 private:
  SiftMatcher matcher_;
  FeatureCache<SiftFeatures> cache_;
};

class LoflatBench : public BenchMatcher {
 public:
  LoflatBench(const PairBenchmark& benchmark, LoadedModel loaded, PairMatcherOptions options,
              size_t cache_images, int64_t memory_budget)
      : memory_budget_(memory_budget),
        paths_(benchmark.image_paths),
        description_("LoFLAT '" + loaded.model->config().name + "', " +
                     (loaded.weights_path.empty() ? "random weights" : loaded.weights_path) +
                     (options.refine_matches ? ", NCC-refined ends" : ", fine-stage ends")),
        matcher_(loaded.model, options),
        cache_(cache_images, [&benchmark, this](int index) {
          const std::string& path = benchmark.image_paths[index];
          return matcher_.Extract(ReadGreyImage(path), path);
        }) {}
  std::string name() const override { return "loflat"; }
  std::string description() const override { return description_; }
  std::vector<PointMatch> Match(int i, int j) override {
    const ImageFeatures& a = cache_.Get(i, j);
    const ImageFeatures& b = cache_.Get(j, i);
    CheckMemoryBudget(a, b, i, j);
    return matcher_.Match(a, b);
  }

 private:
  // Refuses a pair whose estimated peak (from its padded coarse grid) exceeds the budget.
  void CheckMemoryBudget(const ImageFeatures& a, const ImageFeatures& b, int i, int j) {
    int64_t weight_bytes = 0;
    for (const torch::Tensor& p : matcher_.model()->parameters()) {
      weight_bytes += p.numel() * static_cast<int64_t>(sizeof(float));
    }
    const PairMemoryModel model =
        MemoryModelOf(matcher_.model()->config(), weight_bytes, matcher_.fast_path() != nullptr,
                      torch::get_num_threads());
    const auto bytes_at = [&](int resize) {
      try {
        const cv::Size sa = ModelInputSize(a.transform.original, resize);
        const cv::Size sb = ModelInputSize(b.transform.original, resize);
        return EstimatePairPeakBytes(model, std::max(sa.height, sb.height) / 8,
                                     std::max(sa.width, sb.width) / 8);
      } catch (const std::invalid_argument&) {  // an image too small at this size
        return std::numeric_limits<int64_t>::max();
      }
    };
    const int resize = matcher_.options().resize_longer_side;
    const int64_t need = bytes_at(resize);
    if (need <= memory_budget_) return;
    const bool a_larger = a.transform.model.area() >= b.transform.model.area();
    const int fits = LargestFittingResize(
        bytes_at, resize > 0 ? resize : std::max(a.transform.model.width, a.transform.model.height),
        memory_budget_);
    throw std::runtime_error("matching image '" + (a_larger ? paths_[i] : paths_[j]) +
                             "' would need about " + FormatBytes(need) +
                             " (estimated pair peak), over the budget of " +
                             FormatBytes(memory_budget_) + " (--max_memory_mb); " +
                             (fits > 0 ? "--resize " + std::to_string(fits) + " would fit"
                                       : std::string("no --resize fits")));
  }

  int64_t memory_budget_;
  std::vector<std::string> paths_;
  std::string description_;
  PairMatcher matcher_;
  FeatureCache<ImageFeatures> cache_;
};

// One robust estimator of the pair geometry: the spec's OpenCV RANSAC, MAGSAC++ with
// refinement (pose mode), or the RANSAC homography (homography mode).
struct Estimator {
  std::string name, description;
  PoseEstimator pose = PoseEstimator::kOpenCv;
};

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
  std::vector<std::vector<double>> run_aucs;  // per run (--ransac_runs > 1)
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

class Progress {
 public:
  Progress(std::string label, size_t total)
      : label_(std::move(label)), total_(total), start_(Clock::now()), tty_(isatty(2)) {}

  void Update(size_t done) {
    const double elapsed = SecondsSince(start_);
    if (!tty_ && done != total_ && elapsed - last_print_ < 10.0) return;
    last_print_ = elapsed;
    const double rate = done / std::max(elapsed, 1e-9);
    std::ostringstream line;
    line << kProgram << ": [" << label_ << "] " << done << "/" << total_ << " pairs, " << std::fixed
         << std::setprecision(2) << rate << " pairs/s, ETA " << std::setprecision(0)
         << (total_ - done) / std::max(rate, 1e-9) << " s";
    std::cerr << (tty_ ? "\r" : "") << line.str() << (tty_ && done != total_ ? "" : "\n")
              << std::flush;
  }

 private:
  std::string label_;
  size_t total_;
  Clock::time_point start_;
  bool tty_;
  double last_print_ = -1e9;
};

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

// The feature caches evict the lowest image index first, which suits pairs visited in ascending
// order of their lower index: the scenes' all-pairs lists are; MegaDepth's (by scene file) is
// not. Only the visiting order changes; results stay in the benchmark's order.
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

// Run `run` > 0 of a pair's estimation sees its matches in a seeded random order. OpenCV's
// RANSAC draws its samples from a fixed seed, so the order alone decides them: one run per pair
// makes a small benchmark's AUC hinge on single draws (graf, 5 pairs: a change of 0.2 matches
// per pair moved AUC@3 from 28 to 17 px-AUC points), and the mean over runs is what a matcher
// is worth there.
std::vector<PointMatch> RunOrder(std::vector<PointMatch> matches, int run) {
  std::mt19937 rng(static_cast<unsigned>(run));
  std::shuffle(matches.begin(), matches.end(), rng);
  return matches;
}

MatcherResult Evaluate(const PairBenchmark& benchmark, BenchMatcher& matcher,
                       const std::vector<Estimator>& estimators, size_t max_pairs,
                       int ransac_runs) {
  MatcherResult result;
  result.name = matcher.name();
  result.description = matcher.description();
  const size_t count = std::min(max_pairs, benchmark.pairs.size());
  Progress progress(matcher.name(), count);
  double match_seconds = 0, matches_total = 0;
  std::vector<double> estimate_seconds(estimators.size(), 0.0);
  result.pairs.resize(count);
  size_t done = 0;
  for (const size_t p : VisitOrder(benchmark, count)) {
    const auto [i, j] = benchmark.pairs[p];
    const auto start = Clock::now();
    const std::vector<PointMatch> matches = matcher.Match(i, j);
    match_seconds += SecondsSince(start);
    PairResult& pair = result.pairs[p];
    pair.image0 = i;
    pair.image1 = j;
    pair.matches = matches.size();
    if (HasDepth(benchmark)) {
      pair.depth = CheckPairWithDepth(benchmark, p, matches);
      result.depth += pair.depth;
    }
    pair.run_errors.resize(estimators.size());
    for (size_t e = 0; e < estimators.size(); ++e) {
      const auto estimate_start = Clock::now();
      pair.estimates.push_back(EstimatePair(benchmark, p, matches, estimators[e]));
      estimate_seconds[e] += SecondsSince(estimate_start);
      for (int run = 1; run < ransac_runs; ++run) {
        pair.run_errors[e].push_back(
            EstimatePair(benchmark, p, RunOrder(matches, run), estimators[e]).error);
      }
    }
    matches_total += pair.matches;
    progress.Update(++done);
  }
  for (size_t e = 0; e < estimators.size(); ++e) {
    EstimatorSummary summary;
    std::vector<double> errors, unrefined;
    for (const PairResult& pair : result.pairs) {
      errors.push_back(pair.estimates[e].error);
      unrefined.push_back(pair.estimates[e].unrefined_error);
      summary.failures += !std::isfinite(pair.estimates[e].error);
      summary.refined += pair.estimates[e].refined;
    }
    summary.aucs = ErrorAuc(errors, benchmark.thresholds);
    if (ransac_runs > 1) {
      summary.run_aucs.push_back(summary.aucs);
      for (int run = 1; run < ransac_runs; ++run) {
        std::vector<double> run_errors;
        for (const PairResult& pair : result.pairs) {
          run_errors.push_back(pair.run_errors[e][run - 1]);
        }
        summary.run_aucs.push_back(ErrorAuc(run_errors, benchmark.thresholds));
      }
      for (size_t t = 0; t < summary.aucs.size(); ++t) {
        double sum = 0;
        for (const auto& aucs : summary.run_aucs) sum += aucs[t];
        summary.aucs[t] = sum / ransac_runs;
      }
    }
    if (estimators[e].pose == PoseEstimator::kMagsac && !benchmark.homography) {
      summary.unrefined_aucs = ErrorAuc(unrefined, benchmark.thresholds);
    }
    summary.seconds_per_pair = count > 0 ? estimate_seconds[e] / count : 0.0;
    result.by.push_back(summary);
  }
  result.mean_matches = count > 0 ? matches_total / count : 0.0;
  result.seconds_per_pair = count > 0 ? match_seconds / count : 0.0;
  return result;
}

// The depth check per matcher: the share of the checked matches within 3 px, and per pair the
// matches without depth in image 0, occluded in image 1, checked, and unverifiable.
void PrintDepthTable(const std::vector<MatcherResult>& results, size_t pairs) {
  const DepthCheckOptions options;
  std::cout << "depth check: image-0 ends with depth, projected into image 1 (occluded: depth 1 "
            << "differs by >= " << 100 * options.max_relative_depth_difference << "%)\n"
            << std::left << std::setw(8) << "matcher" << std::right << std::setw(10) << "<3px %"
            << std::setw(14) << "matches/pair" << std::setw(10) << "no depth" << std::setw(10)
            << "occluded" << std::setw(9) << "checked" << std::setw(12) << "unverified"
            << "  (per pair)\n";
  const double n = std::max<size_t>(pairs, 1);
  for (const MatcherResult& r : results) {
    const DepthCheck& d = r.depth;
    std::cout << std::left << std::setw(8) << r.name << std::right << std::fixed
              << std::setprecision(1) << std::setw(10) << 100 * d.Share() << std::setw(14)
              << d.matches / n << std::setw(10) << d.no_depth / n << std::setw(10) << d.occluded / n
              << std::setw(9) << d.checked / n << std::setw(12) << d.unverified / n << "\n";
  }
}

void PrintTable(const PairBenchmark& benchmark, const std::vector<MatcherResult>& results,
                const std::vector<Estimator>& estimators, int resize, int ransac_runs) {
  const size_t pairs = results.empty() ? 0 : results[0].pairs.size();
  std::cout << benchmark.name << ": " << benchmark.image_paths.size() << " images, " << pairs
            << " pairs, longer side " << resize << " px, "
            << (benchmark.homography ? "AUC of the mean corner error (px)"
                                     : "AUC of max(R, t) error (deg)")
            << (ransac_runs > 1 ? ", mean of " + std::to_string(ransac_runs) + " RANSAC runs" : "")
            << "\n";
  std::ostringstream header;
  header << std::left << std::setw(8) << "matcher" << std::setw(11) << "estimator";
  for (const double t : benchmark.thresholds) {
    std::ostringstream name;
    name << "AUC@" << t;
    header << std::right << std::setw(9) << name.str();
  }
  header << std::setw(14) << "matches/pair" << std::setw(10) << "failures" << std::setw(9)
         << "s/pair" << std::setw(9) << "est. ms";
  std::cout << header.str() << "\n";
  for (const MatcherResult& r : results) {
    for (size_t e = 0; e < estimators.size(); ++e) {
      const EstimatorSummary& by = r.by[e];
      std::cout << std::left << std::setw(8) << r.name << std::setw(11) << estimators[e].name
                << std::right << std::fixed;
      for (const double auc : by.aucs) {
        std::cout << std::setw(9) << std::setprecision(1) << 100 * auc;
      }
      std::cout << std::setw(14) << std::setprecision(1) << r.mean_matches << std::setw(10)
                << by.failures << std::setw(9) << std::setprecision(3) << r.seconds_per_pair
                << std::setw(9) << std::setprecision(1) << 1000 * by.seconds_per_pair << "\n";
    }
  }
  if (HasDepth(benchmark)) PrintDepthTable(results, pairs);
  for (const MatcherResult& r : results) {
    std::cout << "  " << r.name << ": " << r.description << "\n";
  }
  for (const Estimator& e : estimators)
    std::cout << "  " << e.name << ": " << e.description << "\n";
}

// JSON has no infinity: failures are null.
nlohmann::json Number(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

nlohmann::json EstimateJson(const PairBenchmark& benchmark, const Estimator& estimator,
                            const EstimateResult& r) {
  nlohmann::json json = {{"inliers", r.inliers}, {"error", Number(r.error)}};
  if (!benchmark.homography) {
    json["rotation_error"] = Number(r.rotation_error);
    json["translation_error"] = Number(r.translation_error);
  }
  if (estimator.pose == PoseEstimator::kMagsac && !benchmark.homography) {
    json["refined"] = r.refined;
    json["refinement_points"] = r.refinement_points;
    json["unrefined_error"] = Number(r.unrefined_error);
  }
  return json;
}

nlohmann::json DepthJson(const DepthCheck& d) {
  const DepthCheckOptions options;
  return {{"max_error_px", options.max_error_px},
          {"max_relative_depth_difference", options.max_relative_depth_difference},
          {"matches", d.matches},
          {"no_depth", d.no_depth},
          {"occluded", d.occluded},
          {"checked", d.checked},
          {"unverified", d.unverified},
          {"within", d.within},
          {"share_within_percent", 100 * d.Share()}};
}

nlohmann::json AucJson(const PairBenchmark& benchmark, const std::vector<double>& aucs) {
  nlohmann::json json;
  for (size_t k = 0; k < aucs.size(); ++k) {
    std::ostringstream key;
    key << "auc@" << benchmark.thresholds[k];
    json[key.str()] = 100 * aucs[k];
  }
  return json;
}

// The matcher-level keys ("auc_percent", "failures", per-pair "inliers", "error", ...) hold the
// first estimator's figures (opencv unless only magsac ran); "estimators" holds each one's.
nlohmann::json ReportJson(const PairBenchmark& benchmark, const std::vector<MatcherResult>& results,
                          const std::vector<Estimator>& estimators, int resize) {
  nlohmann::json report;
  report["benchmark"] = benchmark.name;
  report["mode"] = benchmark.homography ? "homography" : "relative_pose";
  report["resize_longer_side"] = resize;
  report["images"] = benchmark.image_paths;
  report["thresholds"] = benchmark.thresholds;
  report["unit"] = benchmark.unit;
  if (!benchmark.pair_labels.empty()) {
    report["duplicate_pairs_removed"] = benchmark.duplicate_pairs_removed;
  }
  for (const Estimator& e : estimators) {
    report["estimators"].push_back({{"name", e.name}, {"description", e.description}});
  }
  for (const MatcherResult& r : results) {
    nlohmann::json m;
    m["name"] = r.name;
    m["description"] = r.description;
    m["estimator"] = estimators[0].name;
    m["auc_percent"] = AucJson(benchmark, r.by[0].aucs);
    m["pairs"] = r.pairs.size();
    m["mean_matches"] = r.mean_matches;
    m["failures"] = r.by[0].failures;
    m["seconds_per_pair"] = r.seconds_per_pair;
    if (HasDepth(benchmark)) m["depth_check"] = DepthJson(r.depth);
    for (size_t e = 0; e < estimators.size(); ++e) {
      nlohmann::json by = {{"auc_percent", AucJson(benchmark, r.by[e].aucs)},
                           {"failures", r.by[e].failures},
                           {"estimation_seconds_per_pair", r.by[e].seconds_per_pair}};
      for (const auto& aucs : r.by[e].run_aucs) {
        by["run_auc_percent"].push_back(AucJson(benchmark, aucs));
      }
      if (estimators[e].pose == PoseEstimator::kMagsac && !benchmark.homography) {
        by["refined_pairs"] = r.by[e].refined;
        by["unrefined_auc_percent"] = AucJson(benchmark, r.by[e].unrefined_aucs);
      }
      m["estimators"][estimators[e].name] = by;
    }
    for (size_t p = 0; p < r.pairs.size(); ++p) {
      const PairResult& pair = r.pairs[p];
      nlohmann::json json = {
          {"image0", pair.image0}, {"image1", pair.image1}, {"matches", pair.matches}};
      if (!benchmark.pair_labels.empty()) json["label"] = benchmark.pair_labels[p];
      if (HasDepth(benchmark)) json["depth_check"] = DepthJson(pair.depth);
      json.update(EstimateJson(benchmark, estimators[0], pair.estimates[0]));
      for (size_t e = 0; e < estimators.size(); ++e) {
        json["estimators"][estimators[e].name] =
            EstimateJson(benchmark, estimators[e], pair.estimates[e]);
      }
      m["per_pair"].push_back(json);
    }
    report["matchers"].push_back(m);
  }
  return report;
}

std::vector<Estimator> Estimators(const std::string& which, bool homography) {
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

int Run(const CommandLine& cl) {
  if (!cl.positional().empty())
    throw UsageError("unexpected argument '" + cl.positional()[0] + "'");
  if (cl.Has("scene") + cl.Has("homography") + cl.Has("megadepth") != 1) {
    throw UsageError("give exactly one of --scene, --homography and --megadepth");
  }
  if (cl.Has("megadepth") != cl.Has("root")) {
    throw UsageError(cl.Has("root") ? "--root is for --megadepth only"
                                    : "--megadepth needs --root MEGADEPTH_ROOT (the folder "
                                      "that holds Undistorted_SfM/)");
  }
  const std::string which = cl.Get("matcher", "both");
  if (which != "loflat" && which != "sift" && which != "both") {
    throw UsageError("--matcher must be loflat, sift or both, got '" + which + "'");
  }
  const std::string estimator = cl.Get("estimator", "opencv");
  if (estimator != "opencv" && estimator != "magsac" && estimator != "both") {
    throw UsageError("--estimator must be opencv, magsac or both, got '" + estimator + "'");
  }
  if (cl.Has("homography") && estimator != "opencv") {
    throw UsageError("--estimator is for relative pose benchmarks (--scene, --megadepth)");
  }
  const int resize = cl.GetInt("resize", 840, 0, 8192);
  const double threshold = cl.GetDouble("threshold", -1.0, 0.0, 1.0);
  const int max_pairs = cl.GetInt("max_pairs", 1 << 30, 1, 1 << 30);
  const int ransac_runs = cl.GetInt("ransac_runs", 1, 1, 1000);
  const int cache_images = cl.GetInt("cache_images", 50, 2, 100000);
  const int64_t memory_budget = cl.Has("max_memory_mb")
                                    ? int64_t{cl.GetInt("max_memory_mb", 0, 64, 1 << 30)} << 20
                                    : DefaultMemoryBudgetBytes();
  const int threads = ConfigureTorchThreads(cl.GetInt("threads", 0, 0, 1024));
  cv::setNumThreads(threads);

  PairBenchmark benchmark;
  if (cl.Has("scene")) {
    SceneSpec spec;
    try {
      spec = ParseSceneSpec(cl.Get("scene"));
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    benchmark = LoadSceneBenchmark(spec);
    if (benchmark.cameras_without_image > 0) {
      std::cerr << kProgram << ": note: " << benchmark.cameras_without_image << " cameras of '"
                << spec.gt_path << "' have no image file"
                << (spec.kind == "bundler" ? " or were not reconstructed (f = 0)" : "")
                << "; using the " << benchmark.cameras.size() << " that do\n";
    }
  } else if (cl.Has("megadepth")) {
    benchmark = LoadMegaDepthBenchmark(cl.Get("megadepth"), cl.Get("root"));
    if (benchmark.duplicate_pairs_removed > 0) {
      std::cerr << kProgram << ": note: removed " << benchmark.duplicate_pairs_removed
                << " rows of '" << cl.Get("megadepth") << "' that repeat a pair (spec 4.4)\n";
    }
  } else {
    benchmark = LoadHomographyBenchmark(cl.Get("homography"));
  }
  const std::vector<Estimator> estimators = Estimators(estimator, benchmark.homography);
  std::vector<std::unique_ptr<BenchMatcher>> matchers;
  if (which != "sift") {
    LoadedModel loaded = LoadModel(cl.Get("weights"), cl.Get("config"));
    if (loaded.weights_path.empty()) {
      std::cerr << kProgram << ": warning: no trained weights given or shipped (models/DEFAULT); "
                << "using randomly initialised '" << loaded.model->config().name
                << "' weights: the LoFLAT figures are not meaningful\n";
    }
    PairMatcherOptions options;
    options.resize_longer_side = resize;
    options.threshold = threshold;
    options.refine_matches = !cl.Has("no_refine");
    matchers.push_back(std::make_unique<LoflatBench>(
        benchmark, std::move(loaded), options, static_cast<size_t>(cache_images), memory_budget));
  }
  if (which != "loflat") {
    matchers.push_back(
        std::make_unique<SiftBench>(benchmark, resize, static_cast<size_t>(cache_images)));
  }

  std::vector<MatcherResult> results;
  for (const auto& matcher : matchers) {
    results.push_back(
        Evaluate(benchmark, *matcher, estimators, static_cast<size_t>(max_pairs), ransac_runs));
  }
  PrintTable(benchmark, results, estimators, resize, ransac_runs);
  if (cl.Has("report")) {
    const std::string path = cl.Get("report");
    std::ofstream out(path);
    if (!out) throw std::runtime_error("cannot write report '" + path + "'");
    out << ReportJson(benchmark, results, estimators, resize).dump(2) << "\n";
    if (!out.flush()) throw std::runtime_error("failed writing report '" + path + "'");
  }
  return 0;
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      loflat::kProgram,
      "(--megadepth PAIRS.tsv --root MEGADEPTH_ROOT | --scene SPEC | --homography DIR) [options]",
      {OptionSpec{"megadepth", "PAIRS.tsv",
                  "MegaDepth-1500 pair list (../shared/data/megadepth1500/pairs.tsv): its pairs, "
                  "relative pose AUC"},
       OptionSpec{"root", "DIR", "with --megadepth: the MegaDepth root holding Undistorted_SfM/"},
       OptionSpec{"scene", "SPEC",
                  "calibrated scene, all image pairs i < j, relative pose AUC: "
                  "strecha:IMAGES_DIR:GT_DIR (.camera files), middlebury:PAR_FILE, "
                  "bundler:IMAGES_DIR:BUNDLE_FILE (bundle.out v0.3, camera k = k-th image by "
                  "name, f = 0 skipped, radial k1 k2 undone before estimation), "
                  "rgbd:DIR:FX,FY,CX,CY (pose.txt camera-to-world tx ty tz qx qy qz qw, "
                  "color/k.png, depth/k.pgm in mm) or megadepth_pair:DIR (cameras.txt: name "
                  "K(9) T(16) world-to-camera, depth <stem>.h5); rgbd and megadepth_pair also "
                  "report the share of matches within 3 px of the depth-projected truth"},
       OptionSpec{"homography", "DIR", "img1..imgN + H1to<k>p: pairs 1->k, corner-error AUC"},
       OptionSpec{"matcher", "NAME", "loflat, sift or both (default both)"},
       OptionSpec{"estimator", "NAME",
                  "relative pose: opencv (spec 4.3 RANSAC, default), magsac (MAGSAC++ and "
                  "Sampson refinement) or both"},
       OptionSpec{"weights", "PATH", "LoFLAT weights (default: the shipped models/DEFAULT)"},
       OptionSpec{"config", "NAME", "LoFLAT preset: loflat, loflat-s, loftr (default: weights')"},
       OptionSpec{"resize", "N", "longer image side for both matchers, 0 keeps (default 840)"},
       OptionSpec{"threshold", "T", "LoFLAT coarse confidence threshold (default: model's)"},
       OptionSpec{"no_refine", "",
                  "LoFLAT: keep the fine stage's positions (no photometric refinement)"},
       OptionSpec{"max_pairs", "N", "evaluate only the first N pairs"},
       OptionSpec{"ransac_runs", "N",
                  "estimate each pair N times, runs after the first on the matches in a "
                  "seeded random order (OpenCV's RANSAC samples from a fixed seed); AUCs are "
                  "the mean over runs (default 1)"},
       OptionSpec{"report", "FILE.json", "also write the figures and per-pair errors as JSON"},
       OptionSpec{"cache_images", "N",
                  "per-image features kept in memory (default 50; LoFLAT "
                  "at 840 px takes about 70 MB each)"},
       OptionSpec{"threads", "N", "threads for LibTorch and OpenCV (default: all cores)"},
       OptionSpec{"max_memory_mb", "MB",
                  "refuse a LoFLAT pair whose estimated peak exceeds this (default: 75% of "
                  "memory)"}});
  return loflat::RunTool(loflat::kProgram, cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    return loflat::Run(cl);
  });
}
