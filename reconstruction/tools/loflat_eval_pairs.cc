// loflat_eval_pairs: the MegaDepth-style two-view benchmark (LOFLAT_SPEC.md section 4) on the
// calibrated scenes and the graf homography sequence, LoFLAT against the OpenCV SIFT reference on
// identical resized pixels.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <sstream>

#include "common/command_line.h"
#include "matcher/model_loading.h"
#include "matcher/pair_matcher.h"
#include "matcher/threads.h"
#include "reconstruction/feature_cache.h"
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
              size_t cache_images)
      : description_("LoFLAT '" + loaded.model->config().name + "', " +
                     (loaded.weights_path.empty() ? "random weights" : loaded.weights_path)),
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
    return matcher_.Match(a, b);
  }

 private:
  std::string description_;
  PairMatcher matcher_;
  FeatureCache<ImageFeatures> cache_;
};

struct PairResult {
  int image0 = 0, image1 = 0;
  size_t matches = 0;
  int inliers = 0;
  double error = 0;                                  // infinity for a failure
  double rotation_error = 0, translation_error = 0;  // pose mode, degrees
};

struct MatcherResult {
  std::string name, description;
  std::vector<PairResult> pairs;
  std::vector<double> aucs;
  double mean_matches = 0;
  int failures = 0;
  double seconds_per_pair = 0;  // matching incl. amortised feature extraction (image decode too)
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

MatcherResult Evaluate(const PairBenchmark& benchmark, BenchMatcher& matcher, size_t max_pairs) {
  MatcherResult result;
  result.name = matcher.name();
  result.description = matcher.description();
  const size_t count = std::min(max_pairs, benchmark.pairs.size());
  Progress progress(matcher.name(), count);
  double match_seconds = 0, matches_total = 0;
  std::vector<double> errors;
  for (size_t p = 0; p < count; ++p) {
    const auto [i, j] = benchmark.pairs[p];
    const auto start = Clock::now();
    const std::vector<PointMatch> matches = matcher.Match(i, j);
    match_seconds += SecondsSince(start);
    PairResult pair;
    pair.image0 = i;
    pair.image1 = j;
    pair.matches = matches.size();
    if (benchmark.homography) {
      const HomographyEstimate estimate = EstimateHomography(matches);
      pair.inliers = estimate.inliers;
      pair.error = estimate.success ? MeanCornerError(estimate.H_0to1, benchmark.H_gt[p],
                                                      benchmark.first_image_size)
                                    : std::numeric_limits<double>::infinity();
    } else {
      const SceneCamera &c0 = benchmark.cameras[i], &c1 = benchmark.cameras[j];
      const PoseEstimate estimate = EstimateRelativePose(matches, c0.K, c1.K);
      pair.inliers = estimate.inliers;
      const RelativePose gt = RelativeGroundTruthPose(c0, c1);
      constexpr double kInf = std::numeric_limits<double>::infinity();
      pair.rotation_error = estimate.success ? RotationErrorDeg(estimate.pose.R, gt.R) : kInf;
      pair.translation_error = estimate.success ? TranslationErrorDeg(estimate.pose.t, gt.t) : kInf;
      pair.error = estimate.success ? PoseErrorDeg(estimate.pose, gt) : kInf;
    }
    result.failures += !std::isfinite(pair.error);
    matches_total += pair.matches;
    errors.push_back(pair.error);
    result.pairs.push_back(pair);
    progress.Update(p + 1);
  }
  result.aucs = ErrorAuc(errors, benchmark.thresholds);
  result.mean_matches = count > 0 ? matches_total / count : 0.0;
  result.seconds_per_pair = count > 0 ? match_seconds / count : 0.0;
  return result;
}

void PrintTable(const PairBenchmark& benchmark, const std::vector<MatcherResult>& results,
                int resize) {
  const size_t pairs = results.empty() ? 0 : results[0].pairs.size();
  std::cout << benchmark.name << ": " << benchmark.image_paths.size() << " images, " << pairs
            << " pairs, longer side " << resize << " px, "
            << (benchmark.homography
                    ? "homography RANSAC 3 px, AUC of the mean corner error (px)"
                    : "essential matrix RANSAC 0.5 px / focal, AUC of max(R, t) error (deg)")
            << "\n";
  std::ostringstream header;
  header << std::left << std::setw(8) << "matcher";
  for (const double t : benchmark.thresholds) {
    std::ostringstream name;
    name << "AUC@" << t;
    header << std::right << std::setw(9) << name.str();
  }
  header << std::setw(14) << "matches/pair" << std::setw(10) << "failures" << std::setw(9)
         << "s/pair";
  std::cout << header.str() << "\n";
  for (const MatcherResult& r : results) {
    std::cout << std::left << std::setw(8) << r.name << std::right << std::fixed;
    for (const double auc : r.aucs) std::cout << std::setw(9) << std::setprecision(1) << 100 * auc;
    std::cout << std::setw(14) << std::setprecision(1) << r.mean_matches << std::setw(10)
              << r.failures << std::setw(9) << std::setprecision(3) << r.seconds_per_pair << "\n";
  }
  for (const MatcherResult& r : results)
    std::cout << "  " << r.name << ": " << r.description << "\n";
}

nlohmann::json ReportJson(const PairBenchmark& benchmark, const std::vector<MatcherResult>& results,
                          int resize) {
  nlohmann::json report;
  report["benchmark"] = benchmark.name;
  report["mode"] = benchmark.homography ? "homography" : "relative_pose";
  report["resize_longer_side"] = resize;
  report["images"] = benchmark.image_paths;
  report["thresholds"] = benchmark.thresholds;
  report["unit"] = benchmark.unit;
  for (const MatcherResult& r : results) {
    nlohmann::json m;
    m["name"] = r.name;
    m["description"] = r.description;
    for (size_t k = 0; k < r.aucs.size(); ++k) {
      std::ostringstream key;
      key << "auc@" << benchmark.thresholds[k];
      m["auc_percent"][key.str()] = 100 * r.aucs[k];
    }
    m["pairs"] = r.pairs.size();
    m["mean_matches"] = r.mean_matches;
    m["failures"] = r.failures;
    m["seconds_per_pair"] = r.seconds_per_pair;
    for (const PairResult& p : r.pairs) {
      nlohmann::json pair = {{"image0", p.image0},
                             {"image1", p.image1},
                             {"matches", p.matches},
                             {"inliers", p.inliers}};
      // JSON has no infinity: failures are null.
      const auto number = [](double v) {
        return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
      };
      pair["error"] = number(p.error);
      if (!benchmark.homography) {
        pair["rotation_error"] = number(p.rotation_error);
        pair["translation_error"] = number(p.translation_error);
      }
      m["per_pair"].push_back(pair);
    }
    report["matchers"].push_back(m);
  }
  return report;
}

int Run(const CommandLine& cl) {
  if (!cl.positional().empty())
    throw UsageError("unexpected argument '" + cl.positional()[0] + "'");
  if (cl.Has("scene") == cl.Has("homography")) {
    throw UsageError("give exactly one of --scene and --homography");
  }
  const std::string which = cl.Get("matcher", "both");
  if (which != "loflat" && which != "sift" && which != "both") {
    throw UsageError("--matcher must be loflat, sift or both, got '" + which + "'");
  }
  const int resize = cl.GetInt("resize", 840, 0, 8192);
  const double threshold = cl.GetDouble("threshold", -1.0, 0.0, 1.0);
  const int max_pairs = cl.GetInt("max_pairs", 1 << 30, 1, 1 << 30);
  const int cache_images = cl.GetInt("cache_images", 50, 2, 100000);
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
                << spec.gt_path << "' have no image file; using the " << benchmark.cameras.size()
                << " that do\n";
    }
  } else {
    benchmark = LoadHomographyBenchmark(cl.Get("homography"));
  }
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
    matchers.push_back(std::make_unique<LoflatBench>(benchmark, std::move(loaded), options,
                                                     static_cast<size_t>(cache_images)));
  }
  if (which != "loflat") {
    matchers.push_back(
        std::make_unique<SiftBench>(benchmark, resize, static_cast<size_t>(cache_images)));
  }

  std::vector<MatcherResult> results;
  for (const auto& matcher : matchers) {
    results.push_back(Evaluate(benchmark, *matcher, static_cast<size_t>(max_pairs)));
  }
  PrintTable(benchmark, results, resize);
  if (cl.Has("report")) {
    const std::string path = cl.Get("report");
    std::ofstream out(path);
    if (!out) throw std::runtime_error("cannot write report '" + path + "'");
    out << ReportJson(benchmark, results, resize).dump(2) << "\n";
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
      "(--scene strecha:IMAGES_DIR:GT_DIR | --scene middlebury:PAR_FILE | --homography DIR) "
      "[options]",
      {OptionSpec{"scene", "SPEC", "calibrated scene: all image pairs i < j, relative pose AUC"},
       OptionSpec{"homography", "DIR", "img1..imgN + H1to<k>p: pairs 1->k, corner-error AUC"},
       OptionSpec{"matcher", "NAME", "loflat, sift or both (default both)"},
       OptionSpec{"weights", "PATH", "LoFLAT weights (default: the shipped models/DEFAULT)"},
       OptionSpec{"config", "NAME", "LoFLAT preset: loflat, loflat-s, loftr (default: weights')"},
       OptionSpec{"resize", "N", "longer image side for both matchers, 0 keeps (default 840)"},
       OptionSpec{"threshold", "T", "LoFLAT coarse confidence threshold (default: model's)"},
       OptionSpec{"max_pairs", "N", "evaluate only the first N pairs"},
       OptionSpec{"report", "FILE.json", "also write the figures and per-pair errors as JSON"},
       OptionSpec{"cache_images", "N",
                  "per-image features kept in memory (default 50; LoFLAT "
                  "at 840 px takes about 70 MB each)"},
       OptionSpec{"threads", "N", "threads for LibTorch and OpenCV (default: all cores)"}});
  return loflat::RunTool(loflat::kProgram, cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    return loflat::Run(cl);
  });
}
