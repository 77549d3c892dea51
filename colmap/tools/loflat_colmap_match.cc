// loflat_colmap_match DATABASE.db --image_path DIR: LoFLAT matches into a COLMAP database,
// ready for `colmap mapper`. The run itself is colmap/colmap_match_run.h; this file parses the
// options and gives the run the LoFLAT matcher.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <memory>
#include <set>
#include <sstream>

#include "colmap/camera_models.h"
#include "colmap/colmap_match_run.h"
#include "colmap/content_digest.h"
#include "colmap/database_schema_release.h"
#include "colmap/loflat_match_source.h"
#include "colmap/pair_selection.h"
#include "colmap/planned_options.h"
#include "colmap/sharded_match_run.h"
#include "common/command_line.h"
#include "common/memory_budget.h"
#include "inference/image_preprocess.h"
#include "inference/threads.h"

namespace {

std::vector<double> ParseParams(const std::string& text) {
  std::vector<double> params;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    try {
      size_t used = 0;
      params.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw loflat::UsageError("--camera_params must be comma-separated numbers, not '" + text +
                               "'");
    }
  }
  return params;
}

// Turns "--camera_params" into numbers and checks their count against the model (usage errors).
std::vector<double> ParseCameraParams(const std::string& text, const std::string& model_name) {
  const std::vector<double> params = ParseParams(text);
  const loflat::CameraModelInfo& model = loflat::CameraModelByName(model_name);
  if (params.size() != model.num_params()) {
    throw loflat::UsageError("--camera_params: model " + model.name + " takes " +
                             std::to_string(model.num_params()) + " (" + model.ParamsInfo() +
                             "), got " + std::to_string(params.size()));
  }
  return params;
}

// The LoFLAT matcher as the run sees it.
class LoflatBackend : public loflat::MatchingBackend {
 public:
  explicit LoflatBackend(const loflat::LoflatSourceOptions& options) : source_({}, options) {}

  loflat::PairMatchSource& source() override { return source_; }
  cv::Size ModelSize(const cv::Size& original) const override {
    return source_.ModelSize(original);
  }
  cv::Size ModelSizeAt(const cv::Size& original, int resize) const override {
    return loflat::ModelInputSize(original, std::min(resize, source_.ResizeFor(original)));
  }
  loflat::PairMemoryModel MemoryModel() const override { return source_.MemoryModel(); }
  void DeclareImageSizes(const std::vector<cv::Size>& sizes) override {
    source_.DeclareImageSizes(sizes);
  }
  void SetImagePaths(std::vector<std::string> paths) override {
    source_.SetImagePaths(std::move(paths));
  }
  const std::string& weights_description() const { return source_.weights_description(); }

 private:
  loflat::LoflatMatchSource source_;
};

// What the options ask for: the run and the matcher.
struct ToolOptions {
  loflat::ColmapMatchRequest request;
  loflat::LoflatSourceOptions source;
};

std::string DatabasePath(const loflat::CommandLine& cl) {
  std::string database_path = cl.Get("database_path");
  if (cl.positional().size() > 1 || (cl.positional().size() == 1 && !database_path.empty())) {
    throw loflat::UsageError("expected one database");
  }
  if (cl.positional().size() == 1) database_path = cl.positional()[0];
  if (database_path.empty()) throw loflat::UsageError("no database given");
  return database_path;
}

loflat::CameraOptions ParseCameraOptions(const loflat::CommandLine& cl) {
  using loflat::CameraOptions;
  if (cl.Has("single_camera") && cl.Has("single_camera_per_folder")) {
    throw loflat::UsageError("--single_camera and --single_camera_per_folder exclude each other");
  }
  CameraOptions cameras;
  cameras.model = cl.Get("camera_model", "SIMPLE_RADIAL");
  try {
    loflat::CameraModelByName(cameras.model);
  } catch (const std::invalid_argument& e) {
    throw loflat::UsageError(std::string("--camera_model: ") + e.what());
  }
  if (cl.Has("camera_params")) {
    cameras.params = ParseCameraParams(cl.Get("camera_params"), cameras.model);
  }
  if (cl.Has("single_camera")) cameras.mode = CameraOptions::Mode::kSingle;
  if (cl.Has("single_camera_per_folder")) cameras.mode = CameraOptions::Mode::kPerFolder;
  return cameras;
}

// The list file of --pairs file:PATH (empty for other specs); a bad spec is a usage error.
std::string PairFile(const std::string& pairs) {
  if (pairs == "auto") return "";
  try {
    const loflat::PairsSpec spec = loflat::ParsePairsSpec(pairs);
    return spec.kind == loflat::PairsSpec::Kind::kFile ? spec.path : "";
  } catch (const std::exception& e) {
    throw loflat::UsageError(std::string("--pairs: ") + e.what());
  }
}

loflat::ColmapMatchOptions ParseMatchOptions(const loflat::CommandLine& cl,
                                             const std::string& image_path) {
  loflat::ColmapMatchOptions options;
  options.pairs = cl.Get("pairs", "auto");
  options.cell_px = cl.GetDouble("cell", 0.0, 0.0, 64.0);
  try {
    options.verify = loflat::ParseVerifyMode(cl.Get("verify", "builtin"));
  } catch (const std::invalid_argument& e) {
    throw loflat::UsageError(e.what());
  }
  options.verification.max_error_px = cl.GetDouble("max_error", 4.0, 0.1, 100.0);
  options.verification.min_num_inliers = cl.GetInt("min_num_inliers", 15, 5, 100000);
  options.verification.min_inlier_share = cl.GetDouble("min_inlier_share", 0.5, 0.0, 1.0);
  options.threads = cl.GetInt("threads", 0, 0, 1024);
  options.batch_pairs = cl.GetInt("batch_pairs", 8, 1, 100000);
  options.overwrite = cl.Has("overwrite");
  options.image_path = image_path;
  return options;
}

loflat::LoflatSourceOptions ParseSourceOptions(const loflat::CommandLine& cl) {
  loflat::LoflatSourceOptions source;
  source.weights = cl.Get("weights");
  source.config = cl.Get("config");
  source.resize_longer_side = cl.GetInt("resize", 840, 32, 8192);
  source.threshold = cl.Has("threshold") ? cl.GetDouble("threshold", 0.2, 0.0, 1.0) : -1.0;
  if (cl.Has("bidirectional") && cl.Has("no_bidirectional")) {
    throw loflat::UsageError("--bidirectional and --no_bidirectional contradict each other");
  }
  source.bidirectional = !cl.Has("no_bidirectional");
  source.anchor_stride = cl.GetInt("anchor_stride", 2, 1, 16);
  source.refine_matches = !cl.Has("no_refine");
  source.turn_search = !cl.Has("no_turn_search");
  source.cache_bytes = int64_t{cl.GetInt("cache_mb", 3072, 64, 1 << 20)} << 20;
  return source;
}

// The digest of the weights a backend loaded ("none" for a randomly initialised model).
std::string WeightsDigest(const LoflatBackend& backend) {
  const std::string& weights = backend.weights_description();
  return weights.rfind("random", 0) == 0 ? "none" : loflat::FileDigestHex(weights);
}

// --shard K --plan DIR, or --merge DIR: the plan's options, refusing a command line that asks
// for other ones (colmap/sharded_match_run.h).
int RunShardOrMerge(const loflat::CommandLine& cl) {
  using namespace loflat;
  const bool merge = cl.Has("merge");
  const std::string dir = merge ? cl.Get("merge") : cl.Get("plan");
  if (dir.empty())
    throw UsageError(merge ? "--merge needs the shard folder" : "--shard needs --plan DIR");
  if (merge && cl.Has("shard")) throw UsageError("--merge and --shard exclude each other");
  const MatchPlan plan = ReadPlan(dir);
  const std::string image_path = cl.Get("image_path", plan.image_path);
  LoflatSourceOptions source = ParseSourceOptions(cl);
  ColmapMatchOptions matching = ParseMatchOptions(cl, image_path);
  std::set<std::string> given;
  for (const auto& entry : plan.options) {
    if (cl.Has(entry.first)) given.insert(entry.first);
  }
  try {
    CheckAgainstPlan(plan.options, RecordOptions(source, matching), given, PlanPath(dir));
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  ApplyRecordedOptions(plan.options, PlanPath(dir), &source, &matching);
  if (merge) {
    if (cl.positional().size() > 1) throw UsageError("expected at most one database");
    const std::string database =
        cl.positional().empty() ? cl.Get("database_path", plan.database_path) : cl.positional()[0];
    const ColmapMatchSummary summary =
        RunShardMerge(plan, dir, database, cl.Has("wait"),
                      cl.GetInt("busy_timeout_s", 60, 0, 86400) * 1000, matching, std::cerr);
    std::cout << FormatSummary(summary) << std::endl;
    return 0;
  }
  if (!cl.positional().empty()) throw UsageError("a shard run reads no database");
  const int shard = cl.GetInt("shard", 0, 0, 1 << 20);
  const int threads = ConfigureTorchThreads(matching.threads);
  LoflatBackend backend(source);
  std::cerr << "loflat_colmap_match: shard " << shard << " of " << plan.num_shards << ", weights "
            << backend.weights_description() << ", " << threads << " threads\n";
  const ShardRunSummary summary =
      RunMatchShard(plan, dir, shard, image_path, backend, WeightsDigest(backend), std::cerr);
  std::cout << FormatShardSummary(summary) << std::endl;
  return 0;
}

ToolOptions ParseOptions(const loflat::CommandLine& cl) {
  ToolOptions o;
  loflat::ColmapMatchRequest& r = o.request;
  r.database_path = DatabasePath(cl);
  r.image_path = cl.Get("image_path");
  if (r.image_path.empty()) throw loflat::UsageError("--image_path is required");
  r.cameras = ParseCameraOptions(cl);
  r.pair_file = PairFile(cl.Get("pairs", "auto"));
  r.matching = ParseMatchOptions(cl, r.image_path);
  r.memory_budget_bytes = cl.Has("max_memory_mb")
                              ? int64_t{cl.GetInt("max_memory_mb", 0, 64, 1 << 30)} << 20
                              : loflat::DefaultMemoryBudgetBytes();
  r.busy_timeout_ms = cl.GetInt("busy_timeout_s", 60, 0, 86400) * 1000;
  r.wait = cl.Has("wait");
  r.colmap_version = cl.Get("colmap_version");
  if (!r.colmap_version.empty()) {
    const auto release = loflat::ParseColmapRelease(r.colmap_version);
    if (!release || !loflat::IsSupportedRelease(*release)) {
      throw loflat::UsageError("--colmap_version '" + r.colmap_version +
                               "' is not a supported COLMAP release (3.8 to 3.13, e.g. 3.8, 3.9, "
                               "3.12)");
    }
  }
  o.source = ParseSourceOptions(cl);
  r.resize_longer_side = o.source.resize_longer_side;
  r.cache_bytes = o.source.cache_bytes;
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace loflat;
  CommandLine cl(
      "loflat_colmap_match", "DATABASE.db --image_path DIR [options]",
      {
          {"database_path", "PATH", "the COLMAP database (created if missing; or give it first)"},
          {"image_path", "DIR",
           "the images (searched recursively, by extension; links to folders are skipped)"},
          {"pairs", "SPEC",
           "auto (default: exhaustive up to 60 images, else retrieval:30), exhaustive, "
           "sequential[:K], file:PATH (lines 'name1 name2'), retrieval[:K]"},
          {"weights", "FILE", "LoFLAT weights (default: the shipped models/DEFAULT)"},
          {"config", "NAME", "model preset (default: the weights' own)"},
          {"resize", "N",
           "longer image side for matching (default 840; at most 2x an image's own)"},
          {"threshold", "T", "coarse match confidence threshold (default: the model's, 0.2)"},
          {"camera_model", "M", "COLMAP camera model of new cameras (default SIMPLE_RADIAL)"},
          {"camera_params", "LIST", "comma-separated parameters for new cameras (model order)"},
          {"single_camera", "", "one camera for all new images"},
          {"single_camera_per_folder", "", "one camera per folder of new images"},
          {"cell", "PX", "keypoint merging cell in image pixels (default: 2 matching pixels)"},
          {"bidirectional", "",
           "match both orders of each pair and take the union, so that tracks span every image "
           "that sees a point (the default)"},
          {"no_bidirectional", "",
           "match each pair in one order only: half the matching time, short tracks (map with "
           "--Mapper.tri_ignore_two_view_tracks 0)"},
          {"anchor_stride", "N",
           "keep the matches found at every N-th coarse cell (x and y) of the image they were "
           "found from: N^2 fewer 3D points, each seen by as many images (default 2; 1 keeps "
           "all)"},
          {"no_refine", "", "keep the fine stage's positions (no photometric refinement)"},
          {"no_turn_search", "",
           "never match a pair again with its second image turned (by default a pair with few "
           "matches is retried at 90, 180 and 270 degrees and the best turn kept, for sideways "
           "or upside-down photos)"},
          {"verify", "MODE", "builtin (OpenCV MAGSAC++, default) or colmap (matches_importer)"},
          {"max_error", "PX", "verification inlier threshold in pixels (default 4, as COLMAP)"},
          {"min_num_inliers", "N", "fewest inliers for a verified pair (default 15)"},
          {"min_inlier_share", "S",
           "builtin verification: a pair whose geometry explains fewer than this share of its "
           "matches is rejected; 0 accepts any with min_num_inliers, as COLMAP (default 0.5)"},
          {"threads", "N", "CPU threads (default: all cores)"},
          {"cache_mb", "MB", "memory for cached per-image features (default 3072)"},
          {"batch_pairs", "N", "pairs per database transaction (default 8)"},
          {"max_memory_mb", "MB",
           "refuse a run whose estimated peak exceeds this (default: 75% of physical memory)"},
          {"busy_timeout_s", "S", "wait this long for SQLite's write lock (default 60)"},
          {"wait", "", "wait for another run on the same database instead of refusing"},
          {"colmap_version", "V",
           "COLMAP release whose schema a new database gets, 3.8 to 3.13 (default: the "
           "installed colmap's, else 3.8); an existing database keeps its own"},
          {"plan", "DIR",
           "sharded matching: with --shards N, register the images and write the plan of N "
           "shards into DIR (nothing is matched); with --shard K, match shard K of DIR's plan"},
          {"shards", "N", "the number of shards of --plan"},
          {"shard", "K", "match only shard K of --plan DIR into DIR (reads no database)"},
          {"merge", "DIR",
           "merge the shards of DIR's plan into its database (keypoints, verification; "
           "resumable)"},
          {"overwrite", "",
           "replace keypoints and matches this tool did not write, damaged rows, and drop listed "
           "images that are missing or lack their camera"},
      });
  return RunTool("loflat_colmap_match", cl, [&]() {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    if (cl.Has("shard") || cl.Has("merge")) return RunShardOrMerge(cl);
    if (cl.Has("shards") && !cl.Has("plan")) throw UsageError("--shards needs --plan DIR");
    const ToolOptions o = ParseOptions(cl);
    if (!o.source.weights.empty() && !std::filesystem::exists(o.source.weights)) {
      throw std::runtime_error("weights file '" + o.source.weights + "' does not exist");
    }
    const int threads = ConfigureTorchThreads(o.request.matching.threads);
    const LoflatBackend* made = nullptr;
    const auto make_matcher = [&]() -> std::unique_ptr<MatchingBackend> {
      auto backend = std::make_unique<LoflatBackend>(o.source);
      made = backend.get();
      std::cerr << "loflat_colmap_match: weights " << backend->weights_description() << ", "
                << threads << " threads, resize " << o.source.resize_longer_side << " (at most "
                << o.source.max_upscale << "x an image's own size)\n";
      if (backend->weights_description().rfind("random", 0) == 0) {
        std::cerr << "loflat_colmap_match: warning: no trained weights found; the matches of a "
                     "randomly initialised model are meaningless\n";
      }
      return backend;
    };
    if (cl.Has("plan")) {
      const ShardPlanRequest plan{o.request, o.source, cl.Get("plan"),
                                  cl.GetInt("shards", 1, 1, 1 << 20)};
      const ShardPlanSummary summary = RunMatchPlan(
          plan, make_matcher, [&]() { return WeightsDigest(*made); }, std::cerr);
      std::cout << FormatPlanSummary(summary) << std::endl;
      return 0;
    }
    const ColmapMatchSummary summary = RunColmapMatch(o.request, make_matcher, std::cerr);
    std::cout << FormatSummary(summary) << std::endl;
    return 0;
  });
}
