// loflat_reconstruct: photos to a scored sparse model in one command, with LoFLAT matches, with
// COLMAP's own SIFT pipeline, or both side by side. Leaves a normal COLMAP workspace per matcher
// (W/<matcher>/database.db, W/<matcher>/sparse/N) and W/report.{json,md}, W/*.png. The run itself
// is sfm/reconstruction_run.h; this file parses the options.
//
// The matcher is a separate process (loflat_colmap_match): this tool links Ceres through the
// model scoring, and nothing that links Ceres may link LibTorch.
#include <algorithm>
#include <iostream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "common/command_line.h"
#include "sfm/colmap_commands.h"
#include "sfm/colmap_model.h"
#include "sfm/ground_truth_spec.h"
#include "sfm/reconstruction_run.h"
#include "sfm/tool_discovery.h"

namespace loflat {
namespace {

constexpr char kProgram[] = "loflat_reconstruct";

// --image_path / --demo, --workspace, --gt and --matcher.
void ParseInputs(const CommandLine& cl, ReconstructionRequest& o) {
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
}

ColmapSettings ParseColmapSettings(const CommandLine& cl) {
  ColmapSettings colmap;
  colmap.colmap = cl.Get("colmap", "colmap");
  colmap.threads = cl.GetInt("threads", -1, 1, 1024);
  colmap.camera_model = cl.Get("camera_model", "SIMPLE_RADIAL");
  try {
    CameraModelNumParams(CameraModelId(colmap.camera_model));
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--camera_model: ") + e.what());
  }
  colmap.single_camera = cl.Has("single_camera");
  // The release picks the option names of every colmap call (3.13 renamed SiftExtraction.*).
  colmap.release = DetectColmapRelease(colmap.colmap, std::cerr);
  return colmap;
}

LoflatMatchSettings ParseLoflatSettings(const CommandLine& cl) {
  LoflatMatchSettings loflat;
  loflat.pairs = cl.Get("pairs");
  loflat.weights = cl.Get("weights");
  loflat.config = cl.Get("config");
  loflat.resize = cl.GetInt("resize", 0, 32, 8192);
  loflat.refine_matches = !cl.Has("no_match_refinement");
  loflat.turn_search = !cl.Has("no_turn_search");
  loflat.bidirectional = !cl.Has("no_bidirectional");
  loflat.anchor_stride = cl.GetInt("anchor_stride", 2, 1, 16);
  return loflat;
}

// --refine and its options.
void ParseRefinement(const CommandLine& cl, ReconstructionRequest& o) {
  o.refine = cl.Has("refine");
  o.refine_settings.clear_points = cl.Has("refine_clear_points");
  o.refine_settings.tracks.min_ncc = cl.GetDouble("refine_min_ncc", 0.8, -0.99, 1.0);
  o.refine_settings.tracks.search_radius = cl.GetInt("refine_radius", 2, 2, 16);
  // Without --refine_radius it follows the matching downscale (AutoRefineRadius); 840 is
  // loflat_colmap_match's default --resize.
  if (!cl.Has("refine_radius")) {
    const int resize = o.pipeline.loflat.resize;
    o.refine_settings.auto_radius_resize = resize > 0 ? resize : 840;
  }
  const bool refine_option_given =
      cl.Has("refine_clear_points") || cl.Has("refine_min_ncc") || cl.Has("refine_radius");
  if (!o.refine && refine_option_given) throw UsageError("--refine_* options need --refine");
  if (o.refine && std::find(o.matchers.begin(), o.matchers.end(), "loflat") == o.matchers.end()) {
    throw UsageError("--refine refines the loflat model; use --matcher loflat or both");
  }
}

// --slurm N and its options: only the loflat matching and mapper of photos go to Slurm.
void ParseSlurm(const CommandLine& cl, ReconstructionRequest& o) {
  SlurmSettings& slurm = o.slurm;
  const bool slurm_option_given =
      cl.Has("slurm_mapper") || cl.Has("slurm_merge_mem_mb") || cl.Has("sbatch_options");
  if (!cl.Has("slurm")) {
    if (slurm_option_given) throw UsageError("--slurm_* and --sbatch_options need --slurm N");
    return;
  }
  slurm.shards = cl.GetInt("slurm", 1, 1, 100000);
  if (o.demo || o.refine || !o.gt.empty() || o.matchers != std::vector<std::string>{"loflat"}) {
    throw UsageError(
        "--slurm submits the loflat matching and mapper of --image_path and returns; it does not "
        "combine with --demo, --gt, --refine or --matcher sift/both");
  }
  if (o.pipeline.colmap.threads > 0) slurm.cpus = o.pipeline.colmap.threads;
  slurm.merge_mem_mb = cl.GetInt("slurm_merge_mem_mb", 4096, 256, 1 << 22);
  slurm.mapper = cl.Get("slurm_mapper", "auto");
  if (slurm.mapper != "auto" && slurm.mapper != "mapper" && slurm.mapper != "hierarchical_mapper" &&
      slurm.mapper != "none") {
    throw UsageError("--slurm_mapper must be auto, mapper, hierarchical_mapper or none, not '" +
                     slurm.mapper + "'");
  }
  std::istringstream options(cl.Get("sbatch_options"));
  for (std::string option; options >> option;) slurm.sbatch_options.push_back(option);
}

ReconstructionRequest ParseOptions(const CommandLine& cl) {
  ReconstructionRequest o;
  ParseInputs(cl, o);
  o.pipeline.colmap = ParseColmapSettings(cl);
  o.pipeline.loflat = ParseLoflatSettings(cl);
  o.pipeline.sift_pairs = o.pipeline.loflat.pairs.empty() ? "auto" : o.pipeline.loflat.pairs;
  ParseRefinement(cl, o);
  ParseSlurm(cl, o);
  if (std::find(o.matchers.begin(), o.matchers.end(), "sift") != o.matchers.end()) {
    try {
      SiftMatcherCommand(o.pipeline.colmap, "database.db", o.pipeline.sift_pairs);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
  }
  return o;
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
                     "ground truth: strecha:GT_DIR, middlebury:PAR_FILE, bundler:BUNDLE_FILE or "
                     "colmap:MODEL_DIR"},
          OptionSpec{"pairs", "SPEC",
                     "pairs to match (loflat_colmap_match's spec; SIFT: auto/exhaustive, "
                     "sequential[:K], file:PATH)"},
          OptionSpec{"weights", "FILE", "LoFLAT weights (default: the shipped models/DEFAULT)"},
          OptionSpec{"config", "NAME", "LoFLAT model preset (default: the weights' own)"},
          OptionSpec{"resize", "N", "LoFLAT matching resolution, longer side (default 840)"},
          OptionSpec{
              "no_match_refinement", "",
              "LoFLAT: keep the fine stage's match positions (loflat_colmap_match --no_refine)"},
          OptionSpec{"no_turn_search", "",
                     "LoFLAT: never retry poorly matching pairs with one image turned by 90, 180 "
                     "and 270 degrees (loflat_colmap_match --no_turn_search)"},
          OptionSpec{"no_bidirectional", "",
                     "LoFLAT: match each pair in one order only, with the mapper options for its "
                     "short tracks (by default both orders: each image's anchor cells become "
                     "tracks seen by every image that matches them)"},
          OptionSpec{"anchor_stride", "N",
                     "LoFLAT: keep the matches found at every N-th coarse cell of the image they "
                     "were found from (default 2; 1 keeps all; loflat_colmap_match "
                     "--anchor_stride)"},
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
          OptionSpec{"slurm", "N",
                     "submit the loflat matching to Slurm in N shards, then the merge and "
                     "the mapper (scripts/slurm/submit_matching.sh), print the job ids and "
                     "return; the model appears in W/loflat/sparse"},
          OptionSpec{"slurm_mapper", "M",
                     "with --slurm: auto (default: hierarchical_mapper above 300 images), "
                     "mapper, hierarchical_mapper or none"},
          OptionSpec{"slurm_merge_mem_mb", "MB",
                     "with --slurm: memory of the merge and mapper jobs (default 4096)"},
          OptionSpec{"sbatch_options", "LIST",
                     "with --slurm: space-separated options for every sbatch, e.g. "
                     "'--partition=cpu --time=12:00:00'"},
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
    loflat::ReconstructionRequest request = loflat::ParseOptions(cl);
    loflat::GivenTools tools;
    if (cl.Has("match_tool")) tools.match_tool = cl.Get("match_tool");
    if (cl.Has("render_tool")) tools.render_tool = cl.Get("render_tool");
    tools.self_exe = loflat::SelfExecutable();
    loflat::PrepareReconstruction(request, tools);
    if (request.slurm.shards > 0) return loflat::SubmitToSlurm(request, std::cerr, std::cout);
    return loflat::RunReconstruction(std::move(request), std::cerr, std::cout);
  });
}
