#include "sfm/reconstruction_pipeline.h"

#include <stdexcept>
#include <utility>

#include "sfm/colmap_model.h"
#include "sfm/database_counts.h"

namespace loflat {

namespace fs = std::filesystem;

namespace {

using Step = std::pair<std::string, std::vector<std::string>>;

// The steps that fill the database: loflat_colmap_match, or SIFT extraction and matching.
std::vector<Step> MatchingSteps(const std::string& matcher, const PipelineSettings& settings,
                                const std::string& database_path, const std::string& image_path) {
  if (matcher == "sift") {
    return {
        {"feature_extractor", FeatureExtractorCommand(settings.colmap, database_path, image_path)},
        {"sift_matcher", SiftMatcherCommand(settings.colmap, database_path, settings.sift_pairs)}};
  }
  return {{"loflat_colmap_match",
           LoflatMatchCommand(settings.loflat, settings.colmap, database_path, image_path)}};
}

// What the database holds after matching (also after a failed step).
void ReadDatabaseCounts(PipelineRun& run) {
  run.database_images = CountDatabaseImages(run.database_path);
  run.verified_pairs = CountVerifiedPairs(run.database_path);
}

// An empty sparse/: a stale one from an earlier run would be mistaken for this run's models.
void ClearSparseFolder(const std::string& sparse_dir) {
  std::error_code error;
  fs::remove_all(sparse_dir, error);
  if (error) throw std::runtime_error("cannot clear '" + sparse_dir + "': " + error.message());
  CreateWorkspaceFolder(sparse_dir);
}

}  // namespace

void CreateWorkspaceFolder(const fs::path& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error || !fs::is_directory(dir)) {
    throw std::runtime_error("cannot create folder '" + dir.string() + "'" +
                             (error ? ": " + error.message() : std::string()));
  }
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
  CreateWorkspaceFolder(workspace);
  run.database_path = (fs::path(workspace) / "database.db").string();
  run.sparse_dir = (fs::path(workspace) / "sparse").string();
  run.log_path = (fs::path(workspace) / "colmap.log").string();

  for (const auto& [name, argv] : MatchingSteps(matcher, settings, run.database_path, image_path)) {
    run.stages.push_back(
        RunStep(matcher, name, argv, run.log_path, progress, settings.heartbeat_s));
    if (run.stages.back().exit_code != 0) {
      run.failed_step = name;
      ReadDatabaseCounts(run);
      return run;
    }
  }
  ReadDatabaseCounts(run);

  ClearSparseFolder(run.sparse_dir);
  const MatchKind kind = MatchKindOf(matcher, settings.loflat);
  run.stages.push_back(
      RunStep(matcher, "mapper",
              MapperCommand(settings.colmap, kind, run.database_path, image_path, run.sparse_dir),
              run.log_path, progress, settings.heartbeat_s));
  run.mapper_exit_code = run.stages.back().exit_code;
  run.model_dirs = ListModels(run.sparse_dir);
  return run;
}

}  // namespace loflat
