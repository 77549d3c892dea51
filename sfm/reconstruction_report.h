// loflat_reconstruct's report: per matcher the figures of the chosen (largest) model, the time
// of each step and, with ground truth, the Sim3-aligned camera errors and the AUC of the
// all-pairs relative pose error; written as report.json and report.md.
#pragma once

#include <string>
#include <vector>

#include "evaluation/scene_cameras.h"
#include "sfm/camera_support.h"
#include "sfm/colmap_model.h"
#include "sfm/model_evaluation.h"
#include "sfm/model_refinement.h"
#include "sfm/model_statistics.h"
#include "sfm/reconstruction_pipeline.h"
#include "sfm/step_runner.h"

namespace loflat {

struct MatcherReport {
  std::string matcher;
  std::string workspace;
  std::string database_path;
  std::string model_path;  // the chosen model's folder; empty if the mapper left none
  int total_images = 0;    // the database's images (the GT's if the database lists none)
  int num_models = 0;
  int verified_pairs = 0;
  ModelStatistics statistics;  // all zero without a model
  std::vector<StageTime> stages;
  std::string failed_step;  // a step before the mapper that failed, or empty
  int mapper_exit_code = 0;
  std::vector<std::string> warnings;
  bool has_ground_truth = false;
  ModelEvaluation evaluation;  // against the GT, if has_ground_truth (an empty model scores 0)
  ColmapModel model;           // the chosen model, for the plots (not written to the report)
  // How the database's verified matches bear out each registered camera (camera_support.h),
  // and the cameras they contradict; empty without a model or a readable database.
  std::vector<CameraSupport> camera_support;
  std::vector<std::string> doubted_cameras;
  // The cameras removed from the mapper's model because its matches contradicted them
  // (camera_removal.h), and where the model with them was kept; empty if none were removed.
  std::vector<std::string> removed_cameras;
  std::string with_doubted_model;
  // --refine: this entry is the refined model of `refined_from` (whose entry has the model
  // before refinement); `refinement` holds the track refinement figures and the stage times.
  bool refined = false;
  std::string refined_from;
  RefinementRun refinement;
};

// Reads the largest model of `run` (if any), computes its statistics and, when `gt` is given,
// evaluates it. No model (or a failed step) is reported as 0 registered images with a warning,
// never thrown; a model that cannot be read is a std::runtime_error naming it.
MatcherReport MakeMatcherReport(const PipelineRun& run, const std::vector<SceneCamera>* gt,
                                const EvaluationOptions& options = {});

// The entry of a refined model: `unrefined`'s figures replaced by those of refine.model_dir,
// named "<matcher>+refine", with the refinement stages appended to the matcher's stages (so its
// total is the whole pipeline's time). Also points `unrefined`'s model_path at the folder the
// mapper's model was moved to. Call only for a successful refinement (empty failed_step).
MatcherReport MakeRefinedReport(MatcherReport& unrefined, const RefinementRun& refine,
                                const std::vector<SceneCamera>* gt,
                                const EvaluationOptions& options = {});

struct ReconstructionReport {
  std::string image_path;
  std::string workspace;
  std::string gt_spec;  // empty without ground truth
  int gt_images = 0;
  std::vector<MatcherReport> matchers;
  std::vector<std::string> plots;  // PNG file names, relative to the workspace
};

// report.json: one object per matcher (registered_images, total_images, models, points,
// observations, mean_track_length, mean_reprojection_error, mean_observations_per_image,
// stages [{name, seconds, exit_code}], and "ground_truth" {registered, gt_images, aligned,
// alignment_inliers, median_rotation_error_deg, median_centre_error, auc {"1": ..., ...},
// images [...]}, and for a refined entry "refinement" {refined_from, unrefined_model,
// clear_points, keypoint_rows_rewritten, observations, observations_moved, ...}). Non-finite
// numbers (unregistered images, no alignment) are null.
std::string ReportJson(const ReconstructionReport& report);

// report.md: a table with one column per matcher, the stage times, the plots.
std::string ReportMarkdown(const ReconstructionReport& report);

// Writes `dir`/report.json and `dir`/report.md. Throws std::runtime_error naming the file.
void WriteReportFiles(const ReconstructionReport& report, const std::string& dir);

}  // namespace loflat
