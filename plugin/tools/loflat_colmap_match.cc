// loflat_colmap_match DATABASE.db --image_path DIR: LoFLAT matches into a COLMAP 3.8 database,
// ready for `colmap mapper`.
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <limits>
#include <optional>
#include <sstream>

#include "common/command_line.h"
#include "common/file_lock.h"
#include "common/memory_budget.h"
#include "matcher/image_preprocess.h"
#include "matcher/threads.h"
#include "plugin/camera_models.h"
#include "plugin/colmap_database.h"
#include "plugin/colmap_matching.h"
#include "plugin/image_registration.h"
#include "plugin/loflat_match_source.h"
#include "plugin/pair_selection.h"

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

// Takes the run's exclusive lock on the database file: at once, or after the other run with
// `wait`.
loflat::FileLock LockDatabase(const std::string& path, bool wait) {
  using loflat::FileLock;
  try {
    return FileLock(path, FileLock::Mode::kFailIfHeld);
  } catch (const loflat::FileLockHeld&) {
    if (!wait) {
      throw std::runtime_error("database '" + path +
                               "' is in use: another loflat_colmap_match run holds it (nothing "
                               "was changed; pass --wait to wait for it)");
    }
  }
  std::cerr << "loflat_colmap_match: waiting for the other run on '" << path << "' to finish\n";
  return FileLock(path, FileLock::Mode::kWait);
}

// Creates an empty database file for this run alone; refuses if one appeared meanwhile.
void CreateEmptyFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw std::runtime_error("cannot create database '" + path + "': " + std::strerror(errno) +
                             (errno == EEXIST ? " (another run created it meanwhile)" : ""));
  }
  ::close(fd);
}

// Every image's model input must be at least the model's minimum (e.g. 640x1 and 1x1 are not).
void CheckModelSizes(const loflat::RegistrationPlan& plan,
                     const loflat::LoflatMatchSource& source) {
  std::vector<std::string> problems;
  for (const auto& [name, size] : plan.sizes) {
    try {
      source.ModelSize(cv::Size(static_cast<int>(size.width), static_cast<int>(size.height)));
    } catch (const std::invalid_argument& e) {
      problems.push_back("image '" + name + "': " + e.what());
    }
  }
  if (problems.empty()) return;
  std::string message = std::to_string(problems.size()) + " image(s) too small for the model";
  for (size_t i = 0; i < problems.size() && i < 5; ++i) message += "; " + problems[i];
  throw std::runtime_error(message + ". Nothing was written");
}

// Peak memory of the worst pair (the images padded to the largest grid) plus the feature cache,
// at `resize`, with the image that sets the grid.
struct MemoryNeed {
  int64_t bytes = 0;
  std::string image;
  cv::Size model_size;
};

MemoryNeed MemoryAt(const loflat::RegistrationPlan& plan, const loflat::LoflatMatchSource& source,
                    const loflat::PairMemoryModel& model, int resize, int64_t cache_bytes) {
  MemoryNeed need;
  int64_t grid_h = 0, grid_w = 0, features = 0, largest = -1;
  for (const auto& [name, size] : plan.sizes) {
    const cv::Size original(static_cast<int>(size.width), static_cast<int>(size.height));
    const int limited = std::min(resize, source.ResizeFor(original));
    const cv::Size input = loflat::ModelInputSize(original, limited);
    const int64_t h = input.height / 8, w = input.width / 8;
    grid_h = std::max(grid_h, h);
    grid_w = std::max(grid_w, w);
    features += loflat::EstimateFeatureBytes(model, h, w);
    if (h * w > largest) {
      largest = h * w;
      need.image = name;
      need.model_size = input;
    }
  }
  need.bytes =
      loflat::EstimatePairPeakBytes(model, grid_h, grid_w) + std::min(cache_bytes, features);
  return need;
}

// Refuses, before anything is written, a run whose estimated peak exceeds the budget, naming the
// image that sets the grid and the --resize that would fit.
void CheckMemoryBudget(const loflat::RegistrationPlan& plan,
                       const loflat::LoflatMatchSource& source, int requested_resize,
                       int64_t cache_bytes, int64_t budget) {
  const loflat::PairMemoryModel model = source.MemoryModel();
  const MemoryNeed need = MemoryAt(plan, source, model, requested_resize, cache_bytes);
  std::cerr << "loflat_colmap_match: estimated peak memory " << loflat::FormatBytes(need.bytes)
            << " (largest model input " << need.model_size.width << "x" << need.model_size.height
            << ", '" << need.image << "'), budget " << loflat::FormatBytes(budget) << "\n";
  if (need.bytes <= budget) return;
  const int fits = loflat::LargestFittingResize(
      [&](int resize) {
        try {
          return MemoryAt(plan, source, model, resize, cache_bytes).bytes;
        } catch (const std::invalid_argument&) {  // some image too small at this size
          return std::numeric_limits<int64_t>::max();
        }
      },
      requested_resize, budget);
  throw std::runtime_error(
      "matching image '" + need.image + "' at " + std::to_string(need.model_size.width) + "x" +
      std::to_string(need.model_size.height) + " would need about " +
      loflat::FormatBytes(need.bytes) + " (pair peak and feature cache, estimated), over the " +
      "budget of " + loflat::FormatBytes(budget) + " (--max_memory_mb); " +
      (fits > 0 ? "--resize " + std::to_string(fits) + " would fit"
                : std::string("no --resize fits; lower --cache_mb or raise --max_memory_mb")) +
      ". Nothing was written");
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
          {"bidirectional", "", "match both orders of each pair and take the union"},
          {"no_refine", "", "keep the fine stage's positions (no photometric refinement)"},
          {"verify", "MODE", "builtin (OpenCV MAGSAC++, default) or colmap (matches_importer)"},
          {"max_error", "PX", "verification inlier threshold in pixels (default 4, as COLMAP)"},
          {"min_num_inliers", "N", "fewest inliers for a verified pair (default 15)"},
          {"threads", "N", "CPU threads (default: all cores)"},
          {"cache_mb", "MB", "memory for cached per-image features (default 3072)"},
          {"batch_pairs", "N", "pairs per database transaction (default 8)"},
          {"max_memory_mb", "MB",
           "refuse a run whose estimated peak exceeds this (default: 75% of physical memory)"},
          {"busy_timeout_s", "S", "wait this long for SQLite's write lock (default 60)"},
          {"wait", "", "wait for another run on the same database instead of refusing"},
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
    std::string database_path = cl.Get("database_path");
    if (cl.positional().size() > 1 || (cl.positional().size() == 1 && !database_path.empty())) {
      throw UsageError("expected one database");
    }
    if (cl.positional().size() == 1) database_path = cl.positional()[0];
    if (database_path.empty()) throw UsageError("no database given");
    const std::string image_path = cl.Get("image_path");
    if (image_path.empty()) throw UsageError("--image_path is required");
    if (cl.Has("single_camera") && cl.Has("single_camera_per_folder")) {
      throw UsageError("--single_camera and --single_camera_per_folder exclude each other");
    }

    CameraOptions cameras;
    cameras.model = cl.Get("camera_model", "SIMPLE_RADIAL");
    try {
      CameraModelByName(cameras.model);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("--camera_model: ") + e.what());
    }
    if (cl.Has("camera_params")) {
      cameras.params = ParseCameraParams(cl.Get("camera_params"), cameras.model);
    }
    if (cl.Has("single_camera")) cameras.mode = CameraOptions::Mode::kSingle;
    if (cl.Has("single_camera_per_folder")) cameras.mode = CameraOptions::Mode::kPerFolder;

    ColmapMatchOptions options;
    options.pairs = cl.Get("pairs", "auto");
    std::string pair_file;
    if (options.pairs != "auto") {
      try {
        const PairsSpec spec = ParsePairsSpec(options.pairs);
        if (spec.kind == PairsSpec::Kind::kFile) pair_file = spec.path;
      } catch (const std::exception& e) {
        throw UsageError(std::string("--pairs: ") + e.what());
      }
    }
    options.cell_px = cl.GetDouble("cell", 0.0, 0.0, 64.0);
    try {
      options.verify = ParseVerifyMode(cl.Get("verify", "builtin"));
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    options.verification.max_error_px = cl.GetDouble("max_error", 4.0, 0.1, 100.0);
    options.verification.min_num_inliers = cl.GetInt("min_num_inliers", 15, 5, 100000);
    options.threads = cl.GetInt("threads", 0, 0, 1024);
    options.batch_pairs = cl.GetInt("batch_pairs", 8, 1, 100000);
    options.overwrite = cl.Has("overwrite");
    options.image_path = image_path;
    const int64_t budget = cl.Has("max_memory_mb")
                               ? int64_t{cl.GetInt("max_memory_mb", 0, 64, 1 << 30)} << 20
                               : DefaultMemoryBudgetBytes();
    const int busy_timeout_ms = cl.GetInt("busy_timeout_s", 60, 0, 86400) * 1000;
    const bool wait = cl.Has("wait");

    LoflatSourceOptions source_options;
    source_options.weights = cl.Get("weights");
    source_options.config = cl.Get("config");
    source_options.resize_longer_side = cl.GetInt("resize", 840, 32, 8192);
    source_options.threshold =
        cl.Has("threshold") ? cl.GetDouble("threshold", 0.2, 0.0, 1.0) : -1.0;
    source_options.bidirectional = cl.Has("bidirectional");
    source_options.refine_matches = !cl.Has("no_refine");
    source_options.cache_bytes = int64_t{cl.GetInt("cache_mb", 3072, 64, 1 << 20)} << 20;
    if (!source_options.weights.empty() && !std::filesystem::exists(source_options.weights)) {
      throw std::runtime_error("weights file '" + source_options.weights + "' does not exist");
    }
    if (!std::filesystem::exists(image_path)) {
      throw std::runtime_error("image folder '" + image_path + "' does not exist");
    }
    if (!std::filesystem::is_directory(image_path)) {
      throw std::runtime_error("image folder '" + image_path + "' is not a directory");
    }

    // Everything that can fail on the inputs is checked before the database is written: nothing
    // is written, and no database created, by a refused run.
    const int threads = ConfigureTorchThreads(options.threads);
    const ImageScan scan = ScanImages(image_path);
    if (scan.skipped_directory_links > 0) {
      std::cerr << "loflat_colmap_match: skipped " << scan.skipped_directory_links
                << " symbolic link(s) to folders under '" << image_path
                << "' (not followed, as COLMAP)\n";
    }
    // A 0-byte file (what `touch` or a run killed right after creating it leaves) is a new
    // database that another run may be about to fill: lock it, then treat it as missing.
    std::error_code ec;
    const bool file_existed = std::filesystem::exists(database_path, ec);
    const bool database_existed =
        file_existed && !(std::filesystem::is_regular_file(database_path, ec) &&
                          std::filesystem::file_size(database_path, ec) == 0);
    std::optional<FileLock> lock;
    std::optional<ColmapDatabase> database;
    std::vector<ImageRow> listed;
    std::vector<camera_t> camera_ids;
    if (file_existed && !database_existed) lock.emplace(LockDatabase(database_path, wait));
    if (database_existed) {
      lock.emplace(LockDatabase(database_path, wait));
      database.emplace(ColmapDatabase::Open(database_path, false, busy_timeout_ms));
      listed = database->ReadImages();
      for (const CameraRow& camera : database->ReadCameras()) {
        camera_ids.push_back(camera.camera_id);
      }
    }
    const RegistrationPlan plan = PlanRegistration(listed, camera_ids, image_path, scan.names,
                                                   cameras, options.overwrite, database_path);
    for (const std::string& note : plan.notes) std::cerr << "loflat_colmap_match: " << note << "\n";
    std::vector<cv::Size> sizes;
    std::vector<std::string> names;
    for (const auto& [name, size] : plan.sizes) {
      names.push_back(name);
      sizes.emplace_back(static_cast<int>(size.width), static_cast<int>(size.height));
    }
    if (!pair_file.empty()) ReadPairList(pair_file, names);
    if (names.size() < 2) {
      throw std::runtime_error("image folder '" + image_path + "' gives " +
                               std::to_string(names.size()) +
                               " image(s) to match; at least 2 are needed");
    }
    if (database && !options.overwrite) database->CheckRows();
    LoflatMatchSource source({}, source_options);
    std::cerr << "loflat_colmap_match: weights " << source.weights_description() << ", " << threads
              << " threads, resize " << source_options.resize_longer_side << " (at most "
              << source_options.max_upscale << "x an image's own size)\n";
    if (source.weights_description().rfind("random", 0) == 0) {
      std::cerr << "loflat_colmap_match: warning: no trained weights found; the matches of a "
                   "randomly initialised model are meaningless\n";
    }

    CheckModelSizes(plan, source);
    source.DeclareImageSizes(sizes);
    CheckMemoryBudget(plan, source, source_options.resize_longer_side, source_options.cache_bytes,
                      budget);
    if (database) CheckExistingData(*database, plan.kept, source.Fingerprint(), options.overwrite);
    if (!database) {
      if (!lock) {
        CreateEmptyFile(database_path);
        lock.emplace(LockDatabase(database_path, wait));
      }
      database.emplace(ColmapDatabase::Open(database_path, true, busy_timeout_ms));
    }

    const RegistrationSummary registered = ApplyRegistration(*database, plan);
    std::cerr << "loflat_colmap_match: " << database_path << ": " << registered.existing_images
              << " images already listed, " << registered.added_images << " added with "
              << registered.added_cameras << " new camera(s)";
    if (registered.dropped_images > 0) {
      std::cerr << ", " << registered.dropped_images
                << " dropped (missing from the folder or without their camera)";
    }
    std::cerr << "\n";
    const std::vector<ImageRow> images = database->ReadImages();
    std::vector<std::string> paths;
    for (const ImageRow& image : images) {
      paths.push_back((std::filesystem::path(image_path) / image.name).string());
    }
    source.SetImagePaths(paths);
    const ColmapMatchSummary summary =
        MatchIntoDatabase(*database, images, source, options, std::cerr);
    std::cout << FormatSummary(summary) << std::endl;
    return 0;
  });
}
