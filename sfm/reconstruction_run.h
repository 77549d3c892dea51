// One loflat_reconstruct run from checked options to W/report.{json,md}: the demo scene, the
// ground truth, each matcher's pipeline (and --refine of the loflat model), the plots and the
// report files.
#pragma once

#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "sfm/model_refinement.h"
#include "sfm/reconstruction_pipeline.h"
#include "sfm/reconstruction_report.h"

namespace loflat {

// --slurm N: the loflat matching and mapper of a large collection submitted to Slurm as a chain
// of jobs (scripts/slurm/submit_matching.sh) instead of run here.
struct SlurmSettings {
  int shards = 0;               // 0: no Slurm, everything runs here
  int cpus = 4;                 // per job (--threads, when given, sets it)
  int merge_mem_mb = 4096;      // the merge's and the mapper's --mem
  std::string mapper = "auto";  // mapper, hierarchical_mapper, auto (by image count) or none
  std::string submit_script;    // found by PrepareReconstruction (FindSlurmSubmitScript)
  std::vector<std::string> sbatch_options;  // given to every sbatch (--partition=..., --time=...)
};

struct ReconstructionRequest {
  std::string image_path;  // empty with `demo`
  std::string workspace;
  std::string gt;                     // a --gt spec; empty: no ground truth
  std::vector<std::string> matchers;  // "loflat" and/or "sift", in order
  bool demo = false;                  // render a scene with its ground truth instead
  bool refine = false;                // --refine the loflat model
  RefineSettings refine_settings;
  PipelineSettings pipeline;
  std::string render_tool;  // loflat_render_scene for `demo` (set by PrepareReconstruction)
  SlurmSettings slurm;
};

// Programs given on the command line; unset ones are looked for beside `self_exe`, then on PATH.
struct GivenTools {
  std::optional<std::string> match_tool;   // --match_tool
  std::optional<std::string> render_tool;  // --render_tool
  std::string self_exe;
};

// The program of option --`option`: `given` (which must be an executable), else
// FindSiblingTool(name, self_exe). Throws std::runtime_error naming the option otherwise.
std::string ResolveTool(const std::optional<std::string>& given, const std::string& option,
                        const std::string& name, const std::string& self_exe);

// Checks everything that can be checked before the long steps start (image folder, weights file,
// colmap) and resolves the tools the request needs (pipeline.loflat.tool, render_tool). Throws
// std::runtime_error naming the missing folder, file or program.
void PrepareReconstruction(ReconstructionRequest& request, const GivenTools& tools);

// scripts/slurm/submit_matching.sh of the source tree a build's `self_exe` (build/bin/NAME) came
// from, or `loflat_slurm_submit` on PATH; empty if neither is there.
std::string FindSlurmSubmitScript(const std::string& self_exe);

// The command that submits the request's loflat matching (workspace W/loflat: database.db,
// shards/, sparse/) with `slurm`: the submission script's options, then after "--" the
// loflat_colmap_match options of a local run (pairs, weights, preset, resize, cameras) without its
// --threads (the script sets --threads to the jobs' CPUs).
std::vector<std::string> SlurmSubmitCommand(const ReconstructionRequest& request);

// Runs SlurmSubmitCommand (its log in W/loflat/slurm_submit.log), writes the job ids it prints to
// `out` and returns its exit code. Throws std::runtime_error if it cannot be started.
int SubmitToSlurm(const ReconstructionRequest& request, std::ostream& progress, std::ostream& out);

// "loflat: 7/8 images registered, 1234 points, AUC@1 12.3 AUC@2 ..." (AUCs with ground truth).
std::string MatcherSummary(const MatcherReport& m);

// Runs a prepared request, with the steps' progress on `progress` and the report's path and the
// matchers' summaries on `out`. Returns 1 if a matcher's step failed (its report is written
// anyway), else 0. Throws std::runtime_error for folders that cannot be written, programs that
// cannot be started and ground truth that cannot be read.
int RunReconstruction(ReconstructionRequest request, std::ostream& progress, std::ostream& out);

}  // namespace loflat
