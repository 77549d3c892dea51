// loflat_eval_pairs: the MegaDepth-1500 two-view benchmark (LOFLAT_SPEC.md section 4), and the
// same protocol on the calibrated scenes and the graf homography sequence, LoFLAT against the
// OpenCV SIFT reference on identical resized pixels. Relative poses come from the spec's OpenCV
// RANSAC (the headline figures) and, reported separately, from MAGSAC++ with a Sampson refinement;
// scenes with depth maps also report the share of matches within 3 px of the depth-projected truth.
#include <iostream>
#include <memory>
#include <opencv2/core/utility.hpp>
#include <string>
#include <vector>

#include "common/command_line.h"
#include "common/memory_budget.h"
#include "evaluation/bench_matchers.h"
#include "evaluation/evaluation_report.h"
#include "evaluation/megadepth_pairs.h"
#include "evaluation/pair_benchmark.h"
#include "evaluation/pair_evaluation.h"
#include "inference/threads.h"
#include "model/io/model_loading.h"

namespace loflat {
namespace {

constexpr char kProgram[] = "loflat_eval_pairs";

// The benchmark of --scene, --megadepth or --homography, with notes on what its loader dropped.
PairBenchmark LoadBenchmark(const CommandLine& cl) {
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
  return benchmark;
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

  const PairBenchmark benchmark = LoadBenchmark(cl);
  const std::vector<Estimator> estimators = BenchEstimators(estimator, benchmark.homography);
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
    matchers.push_back(std::make_unique<LoflatBenchMatcher>(
        benchmark, std::move(loaded), options, static_cast<size_t>(cache_images), memory_budget));
  }
  if (which != "loflat") {
    matchers.push_back(
        std::make_unique<SiftBenchMatcher>(benchmark, resize, static_cast<size_t>(cache_images)));
  }

  std::vector<MatcherResult> results;
  for (const auto& matcher : matchers) {
    EvaluationOptions options;
    options.max_pairs = static_cast<size_t>(max_pairs);
    options.ransac_runs = ransac_runs;
    options.progress_label = std::string(kProgram) + ": [" + matcher->name() + "]";
    results.push_back(Evaluate(benchmark, *matcher, estimators, options, std::cerr));
  }
  WriteEvaluationTable(std::cout, benchmark, results, estimators, resize, ransac_runs);
  if (cl.Has("report")) {
    WriteJsonReport(cl.Get("report"), EvaluationReportJson(benchmark, results, estimators, resize));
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
