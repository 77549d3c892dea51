#include "sfm/reconstruction_run.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "common/progress.h"
#include "common/subprocess.h"
#include "sfm/camera_removal.h"
#include "sfm/colmap_commands.h"
#include "sfm/ground_truth_spec.h"
#include "sfm/report_plots.h"
#include "sfm/tool_discovery.h"

namespace loflat {

namespace {

namespace fs = std::filesystem;

constexpr char kProgram[] = "loflat_reconstruct";

bool Uses(const ReconstructionRequest& request, const std::string& matcher) {
  return std::find(request.matchers.begin(), request.matchers.end(), matcher) !=
         request.matchers.end();
}

// --demo: renders 8 views with their ground truth into W/scene and points the request at them.
void RenderDemoScene(ReconstructionRequest& request, std::ostream& progress) {
  std::error_code error;
  const fs::path scene = fs::path(request.workspace) / "scene";
  fs::create_directories(scene, error);
  const StageTime render = RunStep(
      "demo", "loflat_render_scene",
      {request.render_tool, scene.string(), "--views", "8", "--size", "640x480", "--seed", "0"},
      (scene / "render.log").string(), progress);
  if (render.exit_code != 0) {
    throw std::runtime_error("rendering the demo scene failed (exit " +
                             std::to_string(render.exit_code) + "), see " +
                             (scene / "render.log").string());
  }
  request.image_path = (scene / "images").string();
  request.gt = "strecha:" + (scene / "gt").string();
}

// The ground-truth cameras whose photos are in the image folder; empty without --gt.
std::vector<SceneCamera> LoadRunGroundTruth(const ReconstructionRequest& request,
                                            std::ostream& progress) {
  if (request.gt.empty()) return {};
  const std::vector<SceneCamera> all =
      LoadGroundTruth(ParseGroundTruthSpec(request.gt), request.image_path);
  std::vector<SceneCamera> gt = CamerasWithImages(all, request.image_path);
  progress << "[" << kProgram << "] ground truth: " << gt.size() << " cameras from " << request.gt;
  if (gt.size() < all.size()) {
    progress << " (" << all.size() - gt.size() << " more without an image in " << request.image_path
             << " are left out)";
  }
  progress << "\n";
  return gt;
}

// The loflat model without the cameras its matches contradict (camera_removal.h): replaces the
// run's report entry by the cleaned model's, or says why nothing was removed.
void RemoveDoubtedIntoReport(const ReconstructionRequest& request, const PipelineRun& run,
                             const std::vector<SceneCamera>& gt, ReconstructionReport& report,
                             std::ostream& progress) {
  MatcherReport& m = report.matchers.back();
  if (m.doubted_cameras.empty() || m.model_path.empty()) return;
  const size_t registered = static_cast<size_t>(m.statistics.registered_images);
  if (!ShouldRemoveDoubted(m.doubted_cameras.size(), registered)) {
    m.warnings.push_back("no camera removed: " + std::to_string(m.doubted_cameras.size()) + " of " +
                         std::to_string(registered) +
                         " are contradicted, so the matches rather than the cameras are at fault");
    return;
  }
  const CameraRemoval removal =
      RemoveCameras(request.pipeline.colmap, m.model_path, m.doubted_cameras, run.workspace,
                    run.log_path, progress, request.pipeline.heartbeat_s);
  if (!removal.failed_step.empty()) {
    m.warnings.push_back("removing the contradicted cameras failed at " + removal.failed_step +
                         " (see " + run.log_path + "); they are still in the model");
    return;
  }
  PipelineRun cleaned_run = run;
  cleaned_run.stages.insert(cleaned_run.stages.end(), removal.stages.begin(), removal.stages.end());
  MatcherReport cleaned = MakeMatcherReport(cleaned_run, gt.empty() ? nullptr : &gt);
  cleaned.removed_cameras = removal.removed;
  cleaned.with_doubted_model = removal.kept_dir;
  std::string names;
  for (const std::string& name : removal.removed) names += (names.empty() ? "" : ", ") + name;
  cleaned.warnings.insert(cleaned.warnings.begin(),
                          "removed " + std::to_string(removal.removed.size()) +
                              " camera(s) contradicted by most of their verified matches: " +
                              names + " (the model with them: " + removal.kept_dir + ")");
  m = std::move(cleaned);
}

// --refine of the loflat run: adds the refined model's report, or a warning to the unrefined one.
void RefineIntoReport(const ReconstructionRequest& request, const PipelineRun& run,
                      const std::vector<SceneCamera>& gt, ReconstructionReport& report,
                      std::ostream& progress) {
  MatcherReport& unrefined = report.matchers.back();
  if (unrefined.model_path.empty()) {
    unrefined.warnings.push_back("--refine: no model to refine");
    return;
  }
  const RefinementRun refinement = RefineModel(request.pipeline, request.refine_settings, run,
                                               unrefined.model_path, request.image_path, progress);
  if (!refinement.failed_step.empty()) {
    unrefined.warnings.push_back("--refine failed at " + refinement.failed_step +
                                 "; the model and database are left unrefined (see " +
                                 run.log_path + ")");
    return;
  }
  MatcherReport refined = MakeRefinedReport(unrefined, refinement, gt.empty() ? nullptr : &gt);
  report.matchers.push_back(std::move(refined));
  progress << "[" << kProgram << "] " << MatcherSummary(report.matchers.back()) << "\n";
}

// Each matcher's pipeline into W/<matcher>, its report (and --refine's) appended to `report`.
void RunMatchers(const ReconstructionRequest& request, const std::vector<SceneCamera>& gt,
                 ReconstructionReport& report, std::ostream& progress) {
  for (size_t k = 0; k < request.matchers.size(); ++k) {
    const std::string& matcher = request.matchers[k];
    progress << "[" << kProgram << "] matcher " << k + 1 << "/" << request.matchers.size() << ": "
             << matcher << "\n";
    const PipelineRun run =
        RunMatcherPipeline(matcher, request.pipeline, request.image_path,
                           (fs::path(request.workspace) / matcher).string(), progress);
    report.matchers.push_back(MakeMatcherReport(run, gt.empty() ? nullptr : &gt));
    if (matcher == "loflat") RemoveDoubtedIntoReport(request, run, gt, report, progress);
    progress << "[" << kProgram << "] " << MatcherSummary(report.matchers.back()) << "\n";
    if (request.refine && matcher == "loflat") RefineIntoReport(request, run, gt, report, progress);
  }
}

// With ground truth: W/pose_error_curves.png and W/top_view_<matcher>.png, listed in the report.
void WritePlots(const std::string& workspace, const std::vector<SceneCamera>& gt,
                ReconstructionReport& report) {
  if (gt.empty()) return;
  std::vector<ErrorCurve> curves;
  for (const MatcherReport& m : report.matchers) {
    curves.push_back({m.matcher, m.evaluation.pair_errors});
  }
  WritePng(DrawErrorCurves(curves), (fs::path(workspace) / "pose_error_curves.png").string());
  report.plots.push_back("pose_error_curves.png");
  for (size_t k = 0; k < report.matchers.size(); ++k) {
    const MatcherReport& m = report.matchers[k];
    const std::string name = "top_view_" + m.matcher + ".png";
    WritePng(DrawTopView(gt, m.model, m.evaluation, m.matcher, PlotColour(static_cast<int>(k))),
             (fs::path(workspace) / name).string());
    report.plots.push_back(name);
  }
}

// The warnings and failures on `progress`, the report's path and summaries on `out`; the exit
// code.
int ReportOutcome(const ReconstructionReport& report, double seconds, std::ostream& progress,
                  std::ostream& out) {
  for (const MatcherReport& m : report.matchers) {
    for (const std::string& warning : m.warnings) {
      progress << kProgram << ": warning: " << m.matcher << ": " << warning << "\n";
    }
  }
  out << "report: " << (fs::path(report.workspace) / "report.md").string() << " ("
      << ProgressLine::FormatDuration(seconds) << ")\n";
  for (const MatcherReport& m : report.matchers) out << MatcherSummary(m) << "\n";
  int exit_code = 0;
  for (const MatcherReport& m : report.matchers) {
    if (!m.failed_step.empty()) {
      progress << kProgram << ": error: " << m.matcher << ": " << m.failed_step << " failed; see "
               << m.workspace << "/colmap.log\n";
      exit_code = 1;
    }
  }
  return exit_code;
}

}  // namespace

std::string ResolveTool(const std::optional<std::string>& given, const std::string& option,
                        const std::string& name, const std::string& self_exe) {
  if (given) {
    if (!ProgramExists(*given)) {
      throw std::runtime_error("--" + option + " '" + *given + "' is not an executable");
    }
    return *given;
  }
  const std::string found = FindSiblingTool(name, self_exe);
  if (found.empty()) {
    throw std::runtime_error(name + " not found next to " + kProgram +
                             " or on PATH; build it or pass --" + option + " PATH");
  }
  return found;
}

void PrepareReconstruction(ReconstructionRequest& request, const GivenTools& tools) {
  if (!request.demo && !fs::is_directory(request.image_path)) {
    throw std::runtime_error("image folder '" + request.image_path + "' does not exist");
  }
  if (Uses(request, "loflat")) {
    LoflatMatchSettings& loflat = request.pipeline.loflat;
    loflat.tool =
        ResolveTool(tools.match_tool, "match_tool", "loflat_colmap_match", tools.self_exe);
    if (!loflat.weights.empty() && !fs::is_regular_file(loflat.weights)) {
      throw std::runtime_error("weights file '" + loflat.weights + "' does not exist");
    }
  }
  if (request.slurm.shards > 0) {
    request.slurm.submit_script = FindSlurmSubmitScript(tools.self_exe);
    if (request.slurm.submit_script.empty()) {
      throw std::runtime_error(
          "--slurm: scripts/slurm/submit_matching.sh not found beside this tool's build (nor "
          "loflat_slurm_submit on PATH)");
    }
  }
  if (request.demo) {
    request.render_tool =
        ResolveTool(tools.render_tool, "render_tool", "loflat_render_scene", tools.self_exe);
  }
  if (!ProgramExists(request.pipeline.colmap.colmap)) {
    throw std::runtime_error("colmap not found ('" + request.pipeline.colmap.colmap +
                             "'): install COLMAP 3.8 or pass --colmap PATH");
  }
}

std::string FindSlurmSubmitScript(const std::string& self_exe) {
  const fs::path relative = fs::path("scripts") / "slurm" / "submit_matching.sh";
  if (!self_exe.empty()) {
    fs::path dir = fs::path(self_exe).parent_path();
    for (int up = 0; up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
      if (fs::is_regular_file(dir / relative)) return (dir / relative).string();
      if (dir == dir.parent_path()) break;
    }
  }
  return ProgramExists("loflat_slurm_submit") ? "loflat_slurm_submit" : "";
}

std::vector<std::string> SlurmSubmitCommand(const ReconstructionRequest& request) {
  const SlurmSettings& slurm = request.slurm;
  const fs::path workspace = fs::path(request.workspace) / "loflat";
  const std::string database = (workspace / "database.db").string();
  std::vector<std::string> argv = {slurm.submit_script,
                                   "--database",
                                   database,
                                   "--image_path",
                                   request.image_path,
                                   "--shard_dir",
                                   (workspace / "shards").string(),
                                   "--shards",
                                   std::to_string(slurm.shards),
                                   "--cpus",
                                   std::to_string(slurm.cpus),
                                   "--merge_mem_mb",
                                   std::to_string(slurm.merge_mem_mb),
                                   "--mapper",
                                   slurm.mapper,
                                   "--sparse_dir",
                                   (workspace / "sparse").string(),
                                   "--tool",
                                   request.pipeline.loflat.tool,
                                   "--colmap",
                                   request.pipeline.colmap.colmap};
  for (const std::string& option : slurm.sbatch_options) {
    argv.insert(argv.end(), {"--sbatch_option", option});
  }
  argv.push_back("--");
  // A local run's options, after its "TOOL DATABASE --image_path DIR" and without --threads.
  const std::vector<std::string> local = LoflatMatchCommand(
      request.pipeline.loflat, request.pipeline.colmap, database, request.image_path);
  for (size_t i = 4; i < local.size(); ++i) {
    if (local[i] == "--threads" && i + 1 < local.size()) {
      ++i;
      continue;
    }
    argv.push_back(local[i]);
  }
  return argv;
}

int SubmitToSlurm(const ReconstructionRequest& request, std::ostream& progress, std::ostream& out) {
  const fs::path workspace = fs::path(request.workspace) / "loflat";
  std::error_code error;
  fs::create_directories(workspace, error);
  if (!fs::is_directory(workspace)) {
    throw std::runtime_error("cannot create workspace '" + workspace.string() + "'");
  }
  const std::string log = (workspace / "slurm_submit.log").string();
  progress << "[" << kProgram << "] submitting " << request.slurm.shards
           << " shard(s) to Slurm: " << CommandString(SlurmSubmitCommand(request)) << "\n";
  const ProcessResult result = RunProcess(SlurmSubmitCommand(request), log);
  std::istringstream lines(result.output);
  std::string line;
  while (std::getline(lines, line)) {
    const bool job_line = line.rfind("shards ", 0) == 0 || line.rfind("merge ", 0) == 0 ||
                          line.rfind("mapper ", 0) == 0;
    (job_line ? out : progress) << line << "\n";
  }
  if (result.exit_code != 0) {
    progress << kProgram << ": error: the Slurm submission failed (exit " << result.exit_code
             << "); see " << log << "\n";
  }
  return result.exit_code;
}

std::string MatcherSummary(const MatcherReport& m) {
  std::string text = m.matcher + ": " + std::to_string(m.statistics.registered_images) + "/" +
                     std::to_string(m.total_images) + " images registered, " +
                     std::to_string(m.statistics.points) + " points";
  if (m.has_ground_truth && !m.evaluation.auc.empty()) {
    for (size_t k = 0; k < m.evaluation.auc.size(); ++k) {
      char cell[48];
      std::snprintf(cell, sizeof(cell), "%sAUC@%g %.1f", k == 0 ? ", " : " ",
                    m.evaluation.auc_thresholds[k], 100.0 * m.evaluation.auc[k]);
      text += cell;
    }
  }
  return text;
}

int RunReconstruction(ReconstructionRequest request, std::ostream& progress, std::ostream& out) {
  const auto start = std::chrono::steady_clock::now();
  std::error_code error;
  fs::create_directories(request.workspace, error);
  if (!fs::is_directory(request.workspace)) {
    throw std::runtime_error("cannot create workspace '" + request.workspace + "'");
  }
  if (request.demo) RenderDemoScene(request, progress);
  const std::vector<SceneCamera> gt = LoadRunGroundTruth(request, progress);

  ReconstructionReport report;
  report.image_path = request.image_path;
  report.workspace = request.workspace;
  report.gt_spec = request.gt;
  report.gt_images = static_cast<int>(gt.size());
  RunMatchers(request, gt, report, progress);
  WritePlots(request.workspace, gt, report);
  WriteReportFiles(report, request.workspace);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return ReportOutcome(report, seconds, progress, out);
}

}  // namespace loflat
