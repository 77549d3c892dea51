// loflat_colmap_match DATABASE.db --image_path DIR: LoFLAT matches into a COLMAP 3.8 database,
// ready for `colmap mapper`.
#include <filesystem>
#include <iostream>
#include <sstream>

#include "common/command_line.h"
#include "matcher/threads.h"
#include "plugin/camera_models.h"
#include "plugin/colmap_database.h"
#include "plugin/colmap_matching.h"
#include "plugin/image_registration.h"
#include "plugin/loflat_match_source.h"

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

}  // namespace

int main(int argc, char** argv) {
  using namespace loflat;
  CommandLine cl(
      "loflat_colmap_match", "DATABASE.db --image_path DIR [options]",
      {
          {"database_path", "PATH", "the COLMAP database (created if missing; or give it first)"},
          {"image_path", "DIR", "the images (searched recursively, by extension)"},
          {"pairs", "SPEC",
           "auto (default: exhaustive up to 60 images, else retrieval:30), exhaustive, "
           "sequential[:K], file:PATH (lines 'name1 name2'), retrieval[:K]"},
          {"weights", "FILE", "LoFLAT weights (default: the shipped models/DEFAULT)"},
          {"config", "NAME", "model preset (default: the weights' own)"},
          {"resize", "N", "longer image side for matching (default 840)"},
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
          {"overwrite", "", "replace keypoints and matches this tool did not write"},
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
    if (cl.Has("camera_params")) cameras.params = ParseParams(cl.Get("camera_params"));
    if (cl.Has("single_camera")) cameras.mode = CameraOptions::Mode::kSingle;
    if (cl.Has("single_camera_per_folder")) cameras.mode = CameraOptions::Mode::kPerFolder;

    ColmapMatchOptions options;
    options.pairs = cl.Get("pairs", "auto");
    if (options.pairs != "auto") {
      try {
        ParsePairsSpec(options.pairs);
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
    if (!std::filesystem::is_directory(image_path)) {
      throw std::runtime_error("image folder '" + image_path + "' does not exist");
    }

    // Everything that can fail on the inputs is checked before the database is touched.
    const int threads = ConfigureTorchThreads(options.threads);
    const std::vector<std::string> found = FindImages(image_path);
    LoflatMatchSource source({}, source_options);
    std::cerr << "loflat_colmap_match: weights " << source.weights_description() << ", " << threads
              << " threads, resize " << source_options.resize_longer_side << "\n";
    if (source.weights_description().rfind("random", 0) == 0) {
      std::cerr << "loflat_colmap_match: warning: no trained weights found; the matches of a "
                   "randomly initialised model are meaningless\n";
    }

    ColmapDatabase database = ColmapDatabase::Open(database_path, /*create_if_missing=*/true);
    const RegistrationSummary registered = RegisterImages(database, image_path, found, cameras);
    std::cerr << "loflat_colmap_match: " << database_path << ": " << registered.existing_images
              << " images already listed, " << registered.added_images << " added with "
              << registered.added_cameras << " new camera(s)\n";
    const std::vector<ImageRow> images = database.ReadImages();
    std::vector<std::string> paths;
    for (const ImageRow& image : images) {
      paths.push_back((std::filesystem::path(image_path) / image.name).string());
    }
    source.SetImagePaths(paths);
    const ColmapMatchSummary summary =
        MatchIntoDatabase(database, images, source, options, std::cerr);
    std::cout << FormatSummary(summary) << std::endl;
    return 0;
  });
}
