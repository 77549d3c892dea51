// loflat_reconstruct: photos to a scored sparse model in one command, with LoFLAT matches, with
// COLMAP's own SIFT pipeline, or both side by side (issue 6). Leaves a normal COLMAP workspace
// per matcher (W/<matcher>/database.db, W/<matcher>/sparse/N) and W/report.{json,md}, W/*.png.
//
// The matcher is a separate process (loflat_colmap_match): this tool links Ceres through the
// model scoring, and nothing that links Ceres may link LibTorch.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "common/command_line.h"
#include "common/progress.h"
#include "common/subprocess.h"
#include "reconstruction/colmap_pipeline.h"
#include "reconstruction/reconstruction_report.h"
#include "reconstruction/report_plots.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

constexpr char kProgram[] = "loflat_reconstruct";

struct Options {
  std::string image_path, workspace, gt;
  std::vector<std::string> matchers;
  bool demo = false;
  bool refine = false;
  RefineSettings refine_settings;
  PipelineSettings pipeline;
  std::string render_tool;
};

std::string Resolve(const CommandLine& cl, const std::string& option, const std::string& name,
                    const std::string& subdir) {
  if (cl.Has(option)) {
    const std::string given = cl.Get(option);
    if (!ProgramExists(given)) {
      throw std::runtime_error("--" + option + " '" + given + "' is not an executable");
    }
    return given;
  }
  const std::string found = FindSiblingTool(name, subdir, SelfExecutable());
  if (found.empty()) {
    throw std::runtime_error(name + " not found next to " + kProgram + " (../" + subdir +
                             "/) or on PATH; build it or pass --" + option + " PATH");
  }
  return found;
}

Options ParseOptions(const CommandLine& cl) {
  Options o;
  o.demo = cl.Has("demo");
  o.image_path = cl.Get("image_path");
  o.workspace = cl.Get("workspace");
  if (o.workspace.empty()) throw UsageError("--workspace is required");
  if (o.demo == !o.image_path.empty()) {
    throw UsageError("give exactly one of --image_path DIR and --demo");
  }
  if (o.demo && cl.Has("gt")) throw UsageError("--demo brings its own ground truth; drop --gt");
  if (!cl.positional().empty()) {
    throw UsageError("unexpected argument '" + cl.positional()[0] + "'");
  }
  const std::string matcher = cl.Get("matcher", "loflat");
  if (matcher == "both") {
    o.matchers = {"loflat", "sift"};
  } else if (matcher == "loflat" || matcher == "sift") {
    o.matchers = {matcher};
  } else {
    throw UsageError("--matcher must be loflat, sift or both, not '" + matcher + "'");
  }
  o.gt = cl.Get("gt");
  if (!o.gt.empty()) {
    try {
      ParseGroundTruthSpec(o.gt);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
  }

  ColmapSettings& colmap = o.pipeline.colmap;
  colmap.colmap = cl.Get("colmap", "colmap");
  colmap.threads = cl.GetInt("threads", -1, 1, 1024);
  colmap.camera_model = cl.Get("camera_model", "SIMPLE_RADIAL");
  try {
    CameraModelNumParams(CameraModelId(colmap.camera_model));
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--camera_model: ") + e.what());
  }
  colmap.single_camera = cl.Has("single_camera");

  LoflatMatchSettings& loflat = o.pipeline.loflat;
  loflat.pairs = cl.Get("pairs");
  loflat.weights = cl.Get("weights");
  loflat.config = cl.Get("config");
  loflat.resize = cl.GetInt("resize", 0, 32, 8192);
  loflat.refine_matches = !cl.Has("no_match_refinement");
  o.pipeline.sift_pairs = loflat.pairs.empty() ? "auto" : loflat.pairs;
  o.refine = cl.Has("refine");
  o.refine_settings.clear_points = cl.Has("refine_clear_points");
  o.refine_settings.tracks.min_ncc = cl.GetDouble("refine_min_ncc", 0.8, -0.99, 1.0);
  o.refine_settings.tracks.search_radius = cl.GetInt("refine_radius", 2, 2, 16);
  // Without --refine_radius it follows the matching downscale (AutoRefineRadius); 840 is
  // loflat_colmap_match's default --resize.
  if (!cl.Has("refine_radius")) {
    o.refine_settings.auto_radius_resize = loflat.resize > 0 ? loflat.resize : 840;
  }
  const bool refine_option_given =
      cl.Has("refine_clear_points") || cl.Has("refine_min_ncc") || cl.Has("refine_radius");
  if (!o.refine && refine_option_given) throw UsageError("--refine_* options need --refine");
  if (o.refine && std::find(o.matchers.begin(), o.matchers.end(), "loflat") == o.matchers.end()) {
    throw UsageError("--refine refines the loflat model; use --matcher loflat or both");
  }
  if (std::find(o.matchers.begin(), o.matchers.end(), "sift") != o.matchers.end()) {
    try {
      SiftMatcherCommand(colmap, "database.db", o.pipeline.sift_pairs);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
  }
  return o;
}

// Checks everything that can be checked before the long steps start.
void CheckInputs(const CommandLine& cl, Options& o) {
  if (!o.demo && !fs::is_directory(o.image_path)) {
    throw std::runtime_error("image folder '" + o.image_path + "' does not exist");
  }
  const bool loflat = std::find(o.matchers.begin(), o.matchers.end(), "loflat") != o.matchers.end();
  if (loflat) {
    o.pipeline.loflat.tool = Resolve(cl, "match_tool", "loflat_colmap_match", "plugin");
    if (!o.pipeline.loflat.weights.empty() && !fs::is_regular_file(o.pipeline.loflat.weights)) {
      throw std::runtime_error("weights file '" + o.pipeline.loflat.weights + "' does not exist");
    }
  }
  if (o.demo) o.render_tool = Resolve(cl, "render_tool", "loflat_render_scene", "matcher");
  if (!ProgramExists(o.pipeline.colmap.colmap)) {
    throw std::runtime_error("colmap not found ('" + o.pipeline.colmap.colmap +
                             "'): install COLMAP 3.8 or pass --colmap PATH");
  }
}

bool Any(const std::vector<MatcherReport>& reports, bool (*test)(const MatcherReport&)) {
  for (const MatcherReport& m : reports) {
    if (test(m)) return true;
  }
  return false;
}

std::string Summary(const MatcherReport& m) {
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

int Run(const CommandLine& cl) {
  Options o = ParseOptions(cl);
  CheckInputs(cl, o);
  const auto start = std::chrono::steady_clock::now();
  std::error_code error;
  fs::create_directories(o.workspace, error);
  if (!fs::is_directory(o.workspace)) {
    throw std::runtime_error("cannot create workspace '" + o.workspace + "'");
  }

  if (o.demo) {
    const fs::path scene = fs::path(o.workspace) / "scene";
    fs::create_directories(scene, error);
    const StageTime render =
        RunStep("demo", "loflat_render_scene",
                {o.render_tool, scene.string(), "--views", "8", "--size", "640x480", "--seed", "0"},
                (scene / "render.log").string(), std::cerr);
    if (render.exit_code != 0) {
      throw std::runtime_error("rendering the demo scene failed (exit " +
                               std::to_string(render.exit_code) + "), see " +
                               (scene / "render.log").string());
    }
    o.image_path = (scene / "images").string();
    o.gt = "strecha:" + (scene / "gt").string();
  }

  std::vector<SceneCamera> gt;
  if (!o.gt.empty()) {
    const std::vector<SceneCamera> all = LoadGroundTruth(ParseGroundTruthSpec(o.gt), o.image_path);
    gt = CamerasWithImages(all, o.image_path);
    std::cerr << "[" << kProgram << "] ground truth: " << gt.size() << " cameras from " << o.gt;
    if (gt.size() < all.size()) {
      std::cerr << " (" << all.size() - gt.size() << " more without an image in " << o.image_path
                << " are left out)";
    }
    std::cerr << "\n";
  }

  ReconstructionReport report;
  report.image_path = o.image_path;
  report.workspace = o.workspace;
  report.gt_spec = o.gt;
  report.gt_images = static_cast<int>(gt.size());
  for (size_t k = 0; k < o.matchers.size(); ++k) {
    const std::string& matcher = o.matchers[k];
    std::cerr << "[" << kProgram << "] matcher " << k + 1 << "/" << o.matchers.size() << ": "
              << matcher << "\n";
    const PipelineRun run = RunMatcherPipeline(
        matcher, o.pipeline, o.image_path, (fs::path(o.workspace) / matcher).string(), std::cerr);
    report.matchers.push_back(MakeMatcherReport(run, gt.empty() ? nullptr : &gt));
    std::cerr << "[" << kProgram << "] " << Summary(report.matchers.back()) << "\n";
    if (o.refine && matcher == "loflat") {
      MatcherReport& unrefined = report.matchers.back();
      if (unrefined.model_path.empty()) {
        unrefined.warnings.push_back("--refine: no model to refine");
        continue;
      }
      const RefinementRun refinement = RefineModel(o.pipeline, o.refine_settings, run,
                                                   unrefined.model_path, o.image_path, std::cerr);
      if (!refinement.failed_step.empty()) {
        unrefined.warnings.push_back("--refine failed at " + refinement.failed_step +
                                     "; the model and database are left unrefined (see " +
                                     run.log_path + ")");
        continue;
      }
      MatcherReport refined = MakeRefinedReport(unrefined, refinement, gt.empty() ? nullptr : &gt);
      report.matchers.push_back(std::move(refined));
      std::cerr << "[" << kProgram << "] " << Summary(report.matchers.back()) << "\n";
    }
  }

  if (!gt.empty()) {
    std::vector<ErrorCurve> curves;
    for (const MatcherReport& m : report.matchers) {
      curves.push_back({m.matcher, m.evaluation.pair_errors});
    }
    WritePng(DrawErrorCurves(curves), (fs::path(o.workspace) / "pose_error_curves.png").string());
    report.plots.push_back("pose_error_curves.png");
    for (size_t k = 0; k < report.matchers.size(); ++k) {
      const MatcherReport& m = report.matchers[k];
      const std::string name = "top_view_" + m.matcher + ".png";
      WritePng(DrawTopView(gt, m.model, m.evaluation, m.matcher, PlotColour(static_cast<int>(k))),
               (fs::path(o.workspace) / name).string());
      report.plots.push_back(name);
    }
  }
  WriteReportFiles(report, o.workspace);

  for (const MatcherReport& m : report.matchers) {
    for (const std::string& warning : m.warnings) {
      std::cerr << kProgram << ": warning: " << m.matcher << ": " << warning << "\n";
    }
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::cout << "report: " << (fs::path(o.workspace) / "report.md").string() << " ("
            << ProgressLine::FormatDuration(seconds) << ")\n";
  for (const MatcherReport& m : report.matchers) std::cout << Summary(m) << "\n";
  if (Any(report.matchers, [](const MatcherReport& m) { return !m.failed_step.empty(); })) {
    for (const MatcherReport& m : report.matchers) {
      if (!m.failed_step.empty()) {
        std::cerr << kProgram << ": error: " << m.matcher << ": " << m.failed_step
                  << " failed; see " << m.workspace << "/colmap.log\n";
      }
    }
    return 1;
  }
  return 0;
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      loflat::kProgram,
      "--image_path DIR --workspace W [options]\n       loflat_reconstruct --demo --workspace W "
      "[options]",
      {
          OptionSpec{"image_path", "DIR", "the photos"},
          OptionSpec{"workspace", "W", "output: W/<matcher>/{database.db,sparse/N}, W/report.*"},
          OptionSpec{"demo", "",
                     "render a synthetic 8-view scene into W/scene and reconstruct it with "
                     "its ground truth (instead of --image_path)"},
          OptionSpec{"matcher", "M", "loflat (default), sift or both"},
          OptionSpec{"gt", "SPEC",
                     "ground truth: strecha:GT_DIR, middlebury:PAR_FILE or colmap:MODEL_DIR"},
          OptionSpec{"pairs", "SPEC",
                     "pairs to match (loflat_colmap_match's spec; SIFT: auto/exhaustive, "
                     "sequential[:K], file:PATH)"},
          OptionSpec{"weights", "FILE", "LoFLAT weights (default: the shipped models/DEFAULT)"},
          OptionSpec{"config", "NAME", "LoFLAT model preset (default: the weights' own)"},
          OptionSpec{"resize", "N", "LoFLAT matching resolution, longer side (default 840)"},
          OptionSpec{
              "no_match_refinement", "",
              "LoFLAT: keep the fine stage's match positions (loflat_colmap_match --no_refine)"},
          OptionSpec{"refine", "",
                     "after the loflat mapper: photometric track refinement of the largest "
                     "model, point_triangulator and bundle_adjuster (refined model in "
                     "sparse/N, the mapper's in sparse/N_unrefined; both in the report)"},
          OptionSpec{"refine_clear_points", "",
                     "re-triangulate from scratch (point_triangulator --clear_points 1) instead "
                     "of keeping the refined tracks"},
          OptionSpec{"refine_min_ncc", "X", "NCC needed to move an observation (default 0.8)"},
          OptionSpec{
              "refine_radius", "R",
              "search radius in pixels (default: max(2, round(1.5 x photo side / --resize)))"},
          OptionSpec{"camera_model", "M", "COLMAP camera model (default SIMPLE_RADIAL)"},
          OptionSpec{"single_camera", "", "one camera for all images"},
          OptionSpec{"threads", "N", "CPU threads for every step (default: all cores)"},
          OptionSpec{"colmap", "PATH", "the colmap executable (default: colmap on PATH)"},
          OptionSpec{"match_tool", "PATH",
                     "loflat_colmap_match (default: beside this tool's build, else PATH)"},
          OptionSpec{"render_tool", "PATH",
                     "loflat_render_scene for --demo (default: beside this tool, else PATH)"},
      });
  return loflat::RunTool(loflat::kProgram, cl, [&]() {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    return loflat::Run(cl);
  });
}
