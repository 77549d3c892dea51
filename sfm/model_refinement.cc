#include "sfm/model_refinement.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <ostream>
#include <stdexcept>
#include <utility>

#include "common/progress.h"

namespace loflat {

namespace fs = std::filesystem;

int AutoRefineRadius(const ColmapModel& model, int matching_resize) {
  if (matching_resize <= 0) throw std::invalid_argument("matching_resize must be positive");
  uint64_t side = 0;
  for (const auto& entry : model.cameras) {
    side = std::max({side, entry.second.width, entry.second.height});
  }
  const double scale = static_cast<double>(side) / matching_resize;
  return static_cast<int>(std::clamp<long>(std::lround(1.5 * scale), 2, 16));
}

namespace {

using Clock = std::chrono::steady_clock;

// The folders of one refinement under W/refine/ (removed when the refinement ends).
struct RefineFolders {
  fs::path work, input, triangulated, adjusted;
};

RefineFolders MakeRefineFolders(const std::string& workspace) {
  RefineFolders folders;
  folders.work = fs::path(workspace) / "refine";
  std::error_code error;
  fs::remove_all(folders.work, error);
  folders.input = folders.work / "input";
  folders.triangulated = folders.work / "triangulated";
  folders.adjusted = folders.work / "adjusted";
  for (const fs::path& dir : {folders.input, folders.triangulated, folders.adjusted}) {
    CreateWorkspaceFolder(dir);
  }
  return folders;
}

void RemoveFolder(const fs::path& dir) {
  std::error_code error;
  fs::remove_all(dir, error);
}

// The observations moved in this process (no colmap step).
struct MovedTracks {
  ColmapModel unrefined;
  TrackRefinementResult refined;
};

// Step 1: reads the mapper's model, refines its tracks, writes the refined model to `input` and
// the moved keypoints into the database. Records the step (and its failure) in `result`; returns
// false on failure.
bool MoveObservations(RefineSettings& refine, const PipelineRun& run, const std::string& model_dir,
                      const std::string& image_path, const fs::path& input, RefinementRun& result,
                      MovedTracks& moved, std::ostream& progress) {
  const std::string& label = run.matcher;
  progress << "[" << label << "] track_refinement of " << model_dir << " ..." << std::endl;
  const Clock::time_point start = Clock::now();
  try {
    moved.unrefined = ReadColmapModel(model_dir);
    if (refine.auto_radius_resize > 0) {
      refine.tracks.search_radius = AutoRefineRadius(moved.unrefined, refine.auto_radius_resize);
    }
    progress << "[" << label << "] search radius " << refine.tracks.search_radius << " px"
             << std::endl;
    const std::map<uint32_t, cv::Mat> images = LoadModelImagesGrey(moved.unrefined, image_path);
    moved.refined = RefineTracks(moved.unrefined, images, refine.tracks, &progress);
    WriteColmapModelBinary(moved.refined.model, input.string());
    result.keypoint_rows_rewritten =
        WriteUpdatesToDatabase(run.database_path, moved.unrefined, moved.refined.updates);
  } catch (const std::exception& e) {
    result.stages.push_back(
        {"track_refinement", std::chrono::duration<double>(Clock::now() - start).count(), 1});
    result.failed_step = std::string("track_refinement: ") + e.what();
    progress << "[" << label << "] track_refinement failed: " << e.what() << std::endl;
    return false;
  }
  result.tracks = moved.refined.stats;
  result.stages.push_back(
      {"track_refinement", std::chrono::duration<double>(Clock::now() - start).count(), 0});
  progress << "[" << label << "] track_refinement done in "
           << ProgressLine::FormatDuration(result.stages.back().seconds) << ": "
           << DescribeRefinement(moved.refined.stats) << std::endl;
  return true;
}

// Step 2: re-triangulates and adjusts with the stock CLI; on failure undoes the database rows,
// records the failed step and returns false.
bool TriangulateAndAdjust(const PipelineSettings& settings, const RefineSettings& refine,
                          const PipelineRun& run, const std::string& image_path,
                          const RefineFolders& folders, const MovedTracks& moved,
                          RefinementRun& result, std::ostream& progress) {
  const MatchKind kind = MatchKindOf(run.matcher, settings.loflat);
  const std::vector<std::pair<std::string, std::vector<std::string>>> steps = {
      {"point_triangulator",
       PointTriangulatorCommand(settings.colmap, kind, run.database_path, image_path,
                                folders.input.string(), folders.triangulated.string(),
                                refine.clear_points)},
      {"bundle_adjuster", BundleAdjusterCommand(settings.colmap, folders.triangulated.string(),
                                                folders.adjusted.string())}};
  for (const auto& [name, argv] : steps) {
    result.stages.push_back(
        RunStep(run.matcher, name, argv, run.log_path, progress, settings.heartbeat_s));
    if (result.stages.back().exit_code != 0) {
      result.failed_step = name;
      WriteUpdatesToDatabase(run.database_path, moved.unrefined, moved.refined.updates,
                             /*revert=*/true);
      return false;
    }
  }
  return true;
}

// Step 3: the refined model takes the mapper's folder; the mapper's model stays beside it.
void SwapInRefinedModel(const fs::path& adjusted, const std::string& model_dir,
                        RefinementRun& result) {
  result.unrefined_dir = model_dir + "_unrefined";
  std::error_code error;
  fs::remove_all(result.unrefined_dir, error);
  fs::rename(model_dir, result.unrefined_dir, error);
  if (!error) fs::rename(adjusted, model_dir, error);
  if (error) {
    throw std::runtime_error("cannot move the refined model into '" + model_dir +
                             "': " + error.message());
  }
}

}  // namespace

RefinementRun RefineModel(const PipelineSettings& settings, const RefineSettings& refine_in,
                          const PipelineRun& run, const std::string& model_dir,
                          const std::string& image_path, std::ostream& progress) {
  RefineSettings refine = refine_in;
  RefinementRun result;
  result.model_dir = model_dir;
  result.clear_points = refine.clear_points;
  const RefineFolders folders = MakeRefineFolders(run.workspace);
  MovedTracks moved;
  if (!MoveObservations(refine, run, model_dir, image_path, folders.input, result, moved,
                        progress) ||
      !TriangulateAndAdjust(settings, refine, run, image_path, folders, moved, result, progress)) {
    RemoveFolder(folders.work);
    return result;
  }
  SwapInRefinedModel(folders.adjusted, model_dir, result);
  RemoveFolder(folders.work);
  return result;
}

}  // namespace loflat
