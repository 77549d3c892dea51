// One matcher's pipeline of loflat_reconstruct: matching (loflat_colmap_match, or COLMAP's SIFT
// feature extraction and matching) and the mapper, run as processes in the matcher's workspace.
// Nothing here links LibTorch: the LoFLAT matcher runs as its own process.
#pragma once

#include <filesystem>
#include <iosfwd>
#include <string>
#include <vector>

#include "sfm/colmap_commands.h"
#include "sfm/step_runner.h"

namespace loflat {

// Creates `dir` and its parents; throws std::runtime_error naming it if that fails.
void CreateWorkspaceFolder(const std::filesystem::path& dir);

// What one matcher's pipeline left in its workspace.
struct PipelineRun {
  std::string matcher;    // "loflat" or "sift"
  std::string workspace;  // W/<matcher>
  std::string database_path, sparse_dir, log_path;
  std::vector<StageTime> stages;
  int database_images = 0;  // images the database lists after matching
  int verified_pairs = 0;   // two_view_geometries rows with inliers: what the mapper can use
  std::vector<std::string> model_dirs;  // sparse/0, sparse/1, ... after the mapper
  // A step before the mapper that failed (the run stops there); empty if none.
  std::string failed_step;
  int mapper_exit_code = 0;  // nonzero e.g. when COLMAP finds no initial pair
};

struct PipelineSettings {
  ColmapSettings colmap;
  LoflatMatchSettings loflat;
  std::string sift_pairs = "auto";
  double heartbeat_s = 15.0;
};

// Runs `matcher` ("loflat": loflat_colmap_match then the dense mapper; "sift": feature
// extraction, SIFT matching and the default mapper) on `image_path`, in `workspace`
// (database.db, sparse/N, colmap.log; a previous sparse/ is replaced, the database is reused
// so that interrupted matching resumes). Failed programs are recorded, not thrown; throws
// std::runtime_error for folders that cannot be created and programs that cannot be started,
// std::invalid_argument for an unknown matcher.
PipelineRun RunMatcherPipeline(const std::string& matcher, const PipelineSettings& settings,
                               const std::string& image_path, const std::string& workspace,
                               std::ostream& progress);

}  // namespace loflat
