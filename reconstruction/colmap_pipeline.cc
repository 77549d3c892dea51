#include "reconstruction/colmap_pipeline.h"

#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <ostream>
#include <stdexcept>

#include "common/progress.h"
#include "common/subprocess.h"
#include "reconstruction/colmap_model.h"
#include "reconstruction/track_refinement.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

std::string Bool(bool value) {
  return value ? "1" : "0";
}

void AddThreads(std::vector<std::string>& argv, const std::string& option, int threads) {
  argv.push_back(option);
  argv.push_back(std::to_string(threads));
}

std::streamoff FileSize(const std::string& path) {
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  return error ? 0 : static_cast<std::streamoff>(size);
}

// Last non-empty line written to a log file after byte `from`, at most 100 characters.
std::string LastLogLine(const std::string& path, std::streamoff from) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "";
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  const std::streamoff start = std::max(from, size > 4096 ? size - 4096 : std::streamoff{0});
  if (start >= size) return "";
  in.seekg(start);
  std::string tail((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!tail.empty() && (tail.back() == '\n' || tail.back() == '\r' || tail.back() == ' ')) {
    tail.pop_back();
  }
  const size_t newline = tail.find_last_of("\r\n");
  std::string line = newline == std::string::npos ? tail : tail.substr(newline + 1);
  if (line.size() > 100) line = line.substr(0, 97) + "...";
  return line;
}

void CreateDirectories(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error || !fs::is_directory(dir)) {
    throw std::runtime_error("cannot create folder '" + dir.string() + "'" +
                             (error ? ": " + error.message() : std::string()));
  }
}

bool StartsWith(const std::string& text, const std::string& prefix) {
  return text.rfind(prefix, 0) == 0;
}

}  // namespace

std::vector<std::string> FeatureExtractorCommand(const ColmapSettings& settings,
                                                 const std::string& database_path,
                                                 const std::string& image_path) {
  std::vector<std::string> argv = {settings.colmap,
                                   "feature_extractor",
                                   "--database_path",
                                   database_path,
                                   "--image_path",
                                   image_path,
                                   "--ImageReader.camera_model",
                                   settings.camera_model,
                                   "--ImageReader.single_camera",
                                   Bool(settings.single_camera),
                                   "--SiftExtraction.use_gpu",
                                   "0"};
  AddThreads(argv, "--SiftExtraction.num_threads", settings.threads);
  return argv;
}

std::vector<std::string> SiftMatcherCommand(const ColmapSettings& settings,
                                            const std::string& database_path,
                                            const std::string& pairs_spec) {
  std::vector<std::string> argv = {settings.colmap};
  if (pairs_spec.empty() || pairs_spec == "auto" || pairs_spec == "exhaustive") {
    argv.push_back("exhaustive_matcher");
  } else if (pairs_spec == "sequential" || StartsWith(pairs_spec, "sequential:")) {
    std::string overlap = "10";
    if (pairs_spec.size() > 11) {
      overlap = pairs_spec.substr(11);
      size_t used = 0;
      int value = 0;
      try {
        value = std::stoi(overlap, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != overlap.size() || value < 1) {
        throw std::invalid_argument("--pairs: sequential:K needs a positive K, not '" + pairs_spec +
                                    "'");
      }
    }
    argv.insert(argv.end(), {"sequential_matcher", "--SequentialMatching.overlap", overlap});
  } else if (StartsWith(pairs_spec, "file:") && pairs_spec.size() > 5) {
    argv.insert(argv.end(), {"matches_importer", "--match_list_path", pairs_spec.substr(5),
                             "--match_type", "pairs"});
  } else {
    throw std::invalid_argument("--pairs '" + pairs_spec +
                                "' has no SIFT equivalent (use auto, exhaustive, sequential[:K] "
                                "or file:PATH)");
  }
  argv.insert(argv.end(), {"--database_path", database_path, "--SiftMatching.use_gpu", "0"});
  AddThreads(argv, "--SiftMatching.num_threads", settings.threads);
  return argv;
}

std::vector<std::string> DenseMapperOptions() {
  return {
      "--Mapper.tri_ignore_two_view_tracks", "0", "--Mapper.ba_local_max_num_iterations",  "40",
      "--Mapper.ba_local_max_refinements",   "3", "--Mapper.ba_global_max_num_iterations", "100"};
}

std::vector<std::string> MapperCommand(const ColmapSettings& settings, MatchKind kind,
                                       const std::string& database_path,
                                       const std::string& image_path,
                                       const std::string& output_path) {
  std::vector<std::string> argv = {settings.colmap, "mapper",   "--database_path", database_path,
                                   "--image_path",  image_path, "--output_path",   output_path};
  AddThreads(argv, "--Mapper.num_threads", settings.threads);
  // COLMAP discards every model with fewer than min(images, 10) registered images, so a
  // 10-image collection with one image that does not register ends with no model at all
  // (measured on sacre_coeur); the report takes the largest model anyway.
  argv.insert(argv.end(), {"--Mapper.min_model_size", "3"});
  if (kind == MatchKind::kDense) {
    const std::vector<std::string> dense = DenseMapperOptions();
    argv.insert(argv.end(), dense.begin(), dense.end());
  }
  return argv;
}

std::vector<std::string> PointTriangulatorCommand(const ColmapSettings& settings, MatchKind kind,
                                                  const std::string& database_path,
                                                  const std::string& image_path,
                                                  const std::string& input_path,
                                                  const std::string& output_path,
                                                  bool clear_points) {
  std::vector<std::string> argv = {settings.colmap, "point_triangulator", "--database_path",
                                   database_path,   "--image_path",       image_path,
                                   "--input_path",  input_path,           "--output_path",
                                   output_path,     "--clear_points",     Bool(clear_points)};
  AddThreads(argv, "--Mapper.num_threads", settings.threads);
  if (kind == MatchKind::kDense) {
    const std::vector<std::string> dense = DenseMapperOptions();
    argv.insert(argv.end(), dense.begin(), dense.end());
  }
  return argv;
}

std::vector<std::string> BundleAdjusterCommand(const ColmapSettings& settings,
                                               const std::string& input_path,
                                               const std::string& output_path) {
  return {settings.colmap,
          "bundle_adjuster",
          "--input_path",
          input_path,
          "--output_path",
          output_path,
          "--BundleAdjustment.refine_focal_length",
          "1",
          "--BundleAdjustment.refine_principal_point",
          "0",
          "--BundleAdjustment.refine_extra_params",
          "1",
          "--BundleAdjustment.refine_extrinsics",
          "1"};
}

std::vector<std::string> LoflatMatchCommand(const LoflatMatchSettings& matcher,
                                            const ColmapSettings& settings,
                                            const std::string& database_path,
                                            const std::string& image_path) {
  std::vector<std::string> argv = {matcher.tool, database_path,    "--image_path",
                                   image_path,   "--camera_model", settings.camera_model};
  if (settings.single_camera) argv.push_back("--single_camera");
  if (!matcher.pairs.empty()) argv.insert(argv.end(), {"--pairs", matcher.pairs});
  if (!matcher.weights.empty()) argv.insert(argv.end(), {"--weights", matcher.weights});
  if (!matcher.config.empty()) argv.insert(argv.end(), {"--config", matcher.config});
  if (matcher.resize > 0) argv.insert(argv.end(), {"--resize", std::to_string(matcher.resize)});
  if (!matcher.refine_matches) argv.push_back("--no_refine");
  // The matcher's own default (0) is all cores, COLMAP's is -1.
  if (settings.threads > 0) AddThreads(argv, "--threads", settings.threads);
  return argv;
}

std::string SelfExecutable() {
  std::error_code error;
  const fs::path self = fs::read_symlink("/proc/self/exe", error);
  return error ? std::string() : self.string();
}

std::string FindSiblingTool(const std::string& name, const std::string& subdir,
                            const std::string& self_exe) {
  if (!self_exe.empty()) {
    const fs::path dir = fs::path(self_exe).parent_path();
    for (const fs::path& candidate : {dir.parent_path() / subdir / name, dir / name}) {
      if (ProgramExists(candidate.string())) return candidate.lexically_normal().string();
    }
  }
  return ProgramExists(name) ? name : std::string();
}

GroundTruthSpec ParseGroundTruthSpec(const std::string& spec) {
  const size_t colon = spec.find(':');
  GroundTruthSpec parsed;
  if (colon != std::string::npos) {
    parsed.kind = spec.substr(0, colon);
    parsed.path = spec.substr(colon + 1);
  }
  if ((parsed.kind != "strecha" && parsed.kind != "middlebury" && parsed.kind != "colmap") ||
      parsed.path.empty()) {
    throw std::invalid_argument(
        "--gt must be strecha:GT_DIR, middlebury:PAR_FILE or "
        "colmap:MODEL_DIR, not '" +
        spec + "'");
  }
  return parsed;
}

std::vector<SceneCamera> LoadGroundTruth(const GroundTruthSpec& spec,
                                         const std::string& image_path) {
  std::vector<SceneCamera> cameras;
  if (spec.kind == "strecha") {
    cameras = ReadStrechaCameras(image_path, spec.path);
  } else if (spec.kind == "middlebury") {
    cameras = ReadMiddleburyCameras(spec.path);
  } else if (spec.kind == "colmap") {
    if (!fs::is_directory(spec.path)) {
      throw std::runtime_error("ground-truth model folder '" + spec.path + "' does not exist");
    }
    cameras = SceneCamerasFromModel(ReadColmapModel(spec.path));
  } else {
    throw std::invalid_argument("unknown ground-truth kind '" + spec.kind + "'");
  }
  if (cameras.empty()) {
    throw std::runtime_error("ground truth '" + spec.path + "' holds no camera");
  }
  return cameras;
}

std::vector<SceneCamera> CamerasWithImages(const std::vector<SceneCamera>& cameras,
                                           const std::string& image_path) {
  const std::vector<SceneCamera> kept = CamerasWithImageFiles(WithImageDir(cameras, image_path));
  if (kept.empty() && !cameras.empty()) {
    throw std::runtime_error("none of the " + std::to_string(cameras.size()) +
                             " ground-truth cameras has its image in '" + image_path + "'");
  }
  return kept;
}

StageTime RunStep(const std::string& label, const std::string& name,
                  const std::vector<std::string>& argv, const std::string& log_path,
                  std::ostream& progress, double heartbeat_s) {
  using Clock = std::chrono::steady_clock;
  progress << "[" << label << "] " << name << " ...  (log: " << log_path << ")" << std::endl;
  if (!ProgramExists(argv.at(0))) {
    throw std::runtime_error("cannot run '" + argv[0] + "' for " + name + ": not found");
  }
  // Heartbeats quote only this step's output (the log is shared by the steps).
  const std::streamoff log_start = FileSize(log_path);
  const Clock::time_point start = Clock::now();
  std::future<ProcessResult> running =
      std::async(std::launch::async, [&argv, &log_path] { return RunProcess(argv, log_path); });
  const auto interval = std::chrono::duration<double>(heartbeat_s > 0 ? heartbeat_s : 1e9);
  while (running.wait_for(interval) != std::future_status::ready) {
    const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    const std::string last = LastLogLine(log_path, log_start);
    progress << "[" << label << "] " << name << "  " << ProgressLine::FormatDuration(elapsed)
             << " elapsed" << (last.empty() ? "" : "  | " + last) << std::endl;
  }
  const ProcessResult result = running.get();  // rethrows a failed start
  StageTime stage;
  stage.name = name;
  stage.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  stage.exit_code = result.exit_code;
  progress << "[" << label << "] " << name << " "
           << (result.exit_code == 0 ? "done"
                                     : "failed (exit " + std::to_string(result.exit_code) + ")")
           << " in " << ProgressLine::FormatDuration(stage.seconds) << std::endl;
  return stage;
}

namespace {

// One integer from a read-only query; -1 if the query fails (e.g. no such table).
int QueryCount(const std::string& database_path, const char* sql) {
  sqlite3* db = nullptr;
  // Read-only: COLMAP owns the database; nothing here should switch its journal or schema.
  const int rc = sqlite3_open_v2(database_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
  if (rc != SQLITE_OK) {
    if (db != nullptr) sqlite3_close(db);
    throw std::runtime_error("cannot open database '" + database_path + "'");
  }
  sqlite3_stmt* statement = nullptr;
  int count = -1;
  if (sqlite3_prepare_v2(db, sql, -1, &statement, nullptr) == SQLITE_OK &&
      sqlite3_step(statement) == SQLITE_ROW) {
    count = sqlite3_column_int(statement, 0);
  }
  sqlite3_finalize(statement);
  sqlite3_close(db);
  return count;
}

}  // namespace

int CountDatabaseImages(const std::string& database_path) {
  if (!fs::is_regular_file(database_path)) return 0;
  const int count = QueryCount(database_path, "SELECT COUNT(*) FROM images");
  if (count < 0) {
    throw std::runtime_error("database '" + database_path + "' has no readable images table");
  }
  return count;
}

int CountVerifiedPairs(const std::string& database_path) {
  if (!fs::is_regular_file(database_path)) return 0;
  const int count =
      QueryCount(database_path, "SELECT COUNT(*) FROM two_view_geometries WHERE rows > 0");
  return count < 0 ? 0 : count;
}

PipelineRun RunMatcherPipeline(const std::string& matcher, const PipelineSettings& settings,
                               const std::string& image_path, const std::string& workspace,
                               std::ostream& progress) {
  if (matcher != "loflat" && matcher != "sift") {
    throw std::invalid_argument("unknown matcher '" + matcher + "' (loflat or sift)");
  }
  PipelineRun run;
  run.matcher = matcher;
  run.workspace = workspace;
  CreateDirectories(workspace);
  run.database_path = (fs::path(workspace) / "database.db").string();
  run.sparse_dir = (fs::path(workspace) / "sparse").string();
  run.log_path = (fs::path(workspace) / "colmap.log").string();

  std::vector<std::pair<std::string, std::vector<std::string>>> matching_steps;
  if (matcher == "sift") {
    matching_steps.emplace_back(
        "feature_extractor",
        FeatureExtractorCommand(settings.colmap, run.database_path, image_path));
    matching_steps.emplace_back(
        "sift_matcher",
        SiftMatcherCommand(settings.colmap, run.database_path, settings.sift_pairs));
  } else {
    matching_steps.emplace_back(
        "loflat_colmap_match",
        LoflatMatchCommand(settings.loflat, settings.colmap, run.database_path, image_path));
  }
  for (const auto& [name, argv] : matching_steps) {
    run.stages.push_back(
        RunStep(matcher, name, argv, run.log_path, progress, settings.heartbeat_s));
    if (run.stages.back().exit_code != 0) {
      run.failed_step = name;
      run.database_images = CountDatabaseImages(run.database_path);
      run.verified_pairs = CountVerifiedPairs(run.database_path);
      return run;
    }
  }
  run.database_images = CountDatabaseImages(run.database_path);
  run.verified_pairs = CountVerifiedPairs(run.database_path);

  // A stale sparse/ from an earlier run would be mistaken for this run's models.
  std::error_code error;
  fs::remove_all(run.sparse_dir, error);
  if (error) {
    throw std::runtime_error("cannot clear '" + run.sparse_dir + "': " + error.message());
  }
  CreateDirectories(run.sparse_dir);
  const MatchKind kind = matcher == "sift" ? MatchKind::kSift : MatchKind::kDense;
  run.stages.push_back(
      RunStep(matcher, "mapper",
              MapperCommand(settings.colmap, kind, run.database_path, image_path, run.sparse_dir),
              run.log_path, progress, settings.heartbeat_s));
  run.mapper_exit_code = run.stages.back().exit_code;
  run.model_dirs = ListModels(run.sparse_dir);
  return run;
}

}  // namespace loflat

namespace loflat {

int AutoRefineRadius(const ColmapModel& model, int matching_resize) {
  if (matching_resize <= 0) throw std::invalid_argument("matching_resize must be positive");
  uint64_t side = 0;
  for (const auto& entry : model.cameras) {
    side = std::max({side, entry.second.width, entry.second.height});
  }
  const double scale = static_cast<double>(side) / matching_resize;
  return static_cast<int>(std::clamp<long>(std::lround(1.5 * scale), 2, 16));
}

RefinementRun RefineModel(const PipelineSettings& settings, const RefineSettings& refine_in,
                          const PipelineRun& run, const std::string& model_dir,
                          const std::string& image_path, std::ostream& progress) {
  using Clock = std::chrono::steady_clock;
  RefineSettings refine = refine_in;
  RefinementRun result;
  result.model_dir = model_dir;
  result.clear_points = refine.clear_points;
  const std::string label = run.matcher;
  const fs::path work = fs::path(run.workspace) / "refine";
  std::error_code error;
  fs::remove_all(work, error);
  const fs::path input = work / "input", triangulated = work / "triangulated",
                 adjusted = work / "adjusted";
  for (const fs::path& dir : {input, triangulated, adjusted}) CreateDirectories(dir);

  // 1. Move the observations (in this process: no colmap step).
  progress << "[" << label << "] track_refinement of " << model_dir << " ..." << std::endl;
  const Clock::time_point start = Clock::now();
  ColmapModel unrefined;
  TrackRefinementResult refined;
  try {
    unrefined = ReadColmapModel(model_dir);
    if (refine.auto_radius_resize > 0) {
      refine.tracks.search_radius = AutoRefineRadius(unrefined, refine.auto_radius_resize);
    }
    progress << "[" << label << "] search radius " << refine.tracks.search_radius << " px"
             << std::endl;
    const std::map<uint32_t, cv::Mat> images = LoadModelImagesGrey(unrefined, image_path);
    refined = RefineTracks(unrefined, images, refine.tracks, &progress);
    WriteColmapModelBinary(refined.model, input.string());
    result.keypoint_rows_rewritten =
        WriteUpdatesToDatabase(run.database_path, unrefined, refined.updates);
  } catch (const std::exception& e) {
    result.stages.push_back(
        {"track_refinement", std::chrono::duration<double>(Clock::now() - start).count(), 1});
    result.failed_step = std::string("track_refinement: ") + e.what();
    progress << "[" << label << "] track_refinement failed: " << e.what() << std::endl;
    fs::remove_all(work, error);
    return result;
  }
  result.tracks = refined.stats;
  result.stages.push_back(
      {"track_refinement", std::chrono::duration<double>(Clock::now() - start).count(), 0});
  progress << "[" << label << "] track_refinement done in "
           << ProgressLine::FormatDuration(result.stages.back().seconds) << ": "
           << DescribeRefinement(refined.stats) << std::endl;

  // 2. Re-triangulate and adjust with the stock CLI; undo the database on failure.
  const MatchKind kind = run.matcher == "sift" ? MatchKind::kSift : MatchKind::kDense;
  const std::vector<std::pair<std::string, std::vector<std::string>>> steps = {
      {"point_triangulator",
       PointTriangulatorCommand(settings.colmap, kind, run.database_path, image_path,
                                input.string(), triangulated.string(), refine.clear_points)},
      {"bundle_adjuster",
       BundleAdjusterCommand(settings.colmap, triangulated.string(), adjusted.string())}};
  for (const auto& [name, argv] : steps) {
    result.stages.push_back(
        RunStep(label, name, argv, run.log_path, progress, settings.heartbeat_s));
    if (result.stages.back().exit_code != 0) {
      result.failed_step = name;
      WriteUpdatesToDatabase(run.database_path, unrefined, refined.updates, /*revert=*/true);
      fs::remove_all(work, error);
      return result;
    }
  }

  // 3. The refined model takes the mapper's folder; the mapper's model stays beside it.
  result.unrefined_dir = model_dir + "_unrefined";
  fs::remove_all(result.unrefined_dir, error);
  fs::rename(model_dir, result.unrefined_dir, error);
  if (!error) fs::rename(adjusted, model_dir, error);
  if (error) {
    throw std::runtime_error("cannot move the refined model into '" + model_dir +
                             "': " + error.message());
  }
  fs::remove_all(work, error);
  return result;
}

}  // namespace loflat
