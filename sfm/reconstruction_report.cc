#include "sfm/reconstruction_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace loflat {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// nlohmann writes NaN and infinity as null; being explicit keeps that visible here.
json Number(double value) {
  return std::isfinite(value) ? json(value) : json(nullptr);
}

std::string Fixed(double value, int digits) {
  if (!std::isfinite(value)) return "n/a";
  char text[64];
  std::snprintf(text, sizeof(text), "%.*f", digits, value);
  return text;
}

std::string ThresholdKey(double threshold) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", threshold);
  return text;
}

double TotalSeconds(const MatcherReport& m) {
  double total = 0.0;
  for (const StageTime& stage : m.stages) total += stage.seconds;
  return total;
}

std::string Duration(double seconds) {
  char text[32];
  if (seconds < 60) {
    std::snprintf(text, sizeof(text), "%.1f s", seconds);
  } else {
    std::snprintf(text, sizeof(text), "%d:%02d min", static_cast<int>(seconds) / 60,
                  static_cast<int>(seconds) % 60);
  }
  return text;
}

json GroundTruthJson(const ModelEvaluation& e) {
  json auc = json::object();
  for (size_t k = 0; k < e.auc_thresholds.size() && k < e.auc.size(); ++k) {
    auc[ThresholdKey(e.auc_thresholds[k])] = e.auc[k];
  }
  json images = json::array();
  for (size_t i = 0; i < e.names.size(); ++i) {
    images.push_back({{"name", e.names[i]},
                      {"registered", static_cast<bool>(e.is_registered[i])},
                      {"rotation_error_deg", Number(e.rotation_errors[i])},
                      {"centre_error", Number(e.centre_errors[i])}});
  }
  int recalled_pairs = 0;
  for (const double error : e.pair_errors) recalled_pairs += std::isfinite(error) ? 1 : 0;
  return {
      {"gt_images", e.gt_images},
      {"registered", e.registered},
      {"aligned", e.aligned},
      {"alignment_inliers", e.aligned ? e.alignment.num_inliers : 0},
      {"alignment_scale", e.aligned ? json(e.alignment.sim3.s) : json(nullptr)},
      {"median_rotation_error_deg", Number(e.median_rotation_error)},
      {"median_centre_error", Number(e.median_centre_error)},
      {"pairs", e.pair_errors.size()},
      {"pairs_with_pose", recalled_pairs},
      {"auc", auc},
      {"images", images},
  };
}

json RefinementJson(const MatcherReport& m) {
  const TrackRefinementStats& t = m.refinement.tracks;
  return {
      {"refined_from", m.refined_from},
      {"unrefined_model", m.refinement.unrefined_dir},
      {"clear_points", m.refinement.clear_points},
      {"keypoint_rows_rewritten", m.refinement.keypoint_rows_rewritten},
      {"points", t.points},
      {"points_refined", t.points_refined},
      {"observations", t.observations},
      {"references", t.references},
      {"observations_moved", t.observations_moved},
      {"rejected_low_texture", t.rejected_low_texture},
      {"rejected_low_ncc", t.rejected_low_ncc},
      {"rejected_search_edge", t.rejected_search_edge},
      {"rejected_outside", t.rejected_outside},
      {"rejected_geometry", t.rejected_geometry},
      {"normals_from_neighbours", t.normals_from_neighbours},
      {"normals_from_camera", t.normals_from_camera},
      {"mean_shift_px", t.mean_shift_px},
      {"median_shift_px", t.median_shift_px},
      {"track_refinement_seconds", t.seconds},
  };
}

// Measures how the verified matches of `database_path` bear out m.model's cameras and warns
// about those they contradict; a database that cannot be read is a warning too.
void CheckCameraSupport(MatcherReport& m, const std::string& database_path) {
  m.camera_support.clear();
  m.doubted_cameras.clear();
  if (m.model.images.empty() || database_path.empty()) return;
  try {
    m.camera_support =
        MeasureCameraSupport(m.model, ReadVerifiedPairPoints(database_path, m.model));
  } catch (const std::exception& e) {
    m.warnings.push_back(std::string("camera check skipped: ") + e.what());
    return;
  }
  const std::vector<uint32_t> doubted = DoubtedCameras(m.camera_support);
  std::string names;
  for (const CameraSupport& s : m.camera_support) {
    if (std::find(doubted.begin(), doubted.end(), s.image_id) == doubted.end()) continue;
    m.doubted_cameras.push_back(s.name);
    const int percent =
        static_cast<int>(std::lround(100.0 * s.agreeing_matches / std::max<int64_t>(1, s.matches)));
    names += (names.empty() ? "" : ", ") + s.name + " (" + std::to_string(percent) + "% of " +
             std::to_string(s.matches) + " matches in " + std::to_string(s.pairs) + " pairs agree)";
  }
  if (!names.empty()) {
    m.warnings.push_back(std::to_string(doubted.size()) +
                         " camera(s) contradicted by most of their verified matches: " + names);
  }
}

json SupportJson(const MatcherReport& m) {
  json out = json::array();
  for (const CameraSupport& s : m.camera_support) {
    out.push_back({{"name", s.name},
                   {"pairs", s.pairs},
                   {"agreeing_pairs", s.agreeing_pairs},
                   {"matches", s.matches},
                   {"agreeing_matches", s.agreeing_matches}});
  }
  return out;
}

json MatcherJson(const MatcherReport& m) {
  const ModelStatistics& s = m.statistics;
  json out = {
      {"matcher", m.matcher},
      {"workspace", m.workspace},
      {"model", m.model_path.empty() ? json(nullptr) : json(m.model_path)},
      {"registered_images", s.registered_images},
      {"total_images", m.total_images},
      {"models", m.num_models},
      {"verified_pairs", m.verified_pairs},
      {"cameras", s.cameras},
      {"points", s.points},
      {"observations", s.observations},
      {"mean_track_length", s.mean_track_length},
      {"mean_reprojection_error", s.mean_reprojection_error},
      {"recomputed_reprojection_error", Number(s.recomputed_reprojection_error)},
      {"mean_observations_per_image", s.mean_observations_per_image},
      {"failed_step", m.failed_step.empty() ? json(nullptr) : json(m.failed_step)},
      {"mapper_exit_code", m.mapper_exit_code},
      {"warnings", m.warnings},
      {"doubted_cameras", m.doubted_cameras},
      {"removed_cameras", m.removed_cameras},
      {"with_doubted_model",
       m.with_doubted_model.empty() ? json(nullptr) : json(m.with_doubted_model)},
      {"camera_support", SupportJson(m)},
  };
  json stages = json::array();
  for (const StageTime& stage : m.stages) {
    stages.push_back(
        {{"name", stage.name}, {"seconds", stage.seconds}, {"exit_code", stage.exit_code}});
  }
  out["stages"] = stages;
  out["total_seconds"] = TotalSeconds(m);
  if (m.has_ground_truth) out["ground_truth"] = GroundTruthJson(m.evaluation);
  if (m.refined) out["refinement"] = RefinementJson(m);
  return out;
}

}  // namespace

MatcherReport MakeRefinedReport(MatcherReport& unrefined, const RefinementRun& refine,
                                const std::vector<SceneCamera>* gt,
                                const EvaluationOptions& options) {
  MatcherReport m = unrefined;
  m.matcher = unrefined.matcher + "+refine";
  m.refined = true;
  m.refined_from = unrefined.matcher;
  m.refinement = refine;
  m.stages.insert(m.stages.end(), refine.stages.begin(), refine.stages.end());
  m.warnings.clear();
  m.model = ReadColmapModel(refine.model_dir);
  m.model_path = refine.model_dir;
  m.statistics = ComputeStatistics(m.model);
  m.statistics.total_images = m.total_images;
  CheckCameraSupport(m, m.database_path);
  if (gt != nullptr) m.evaluation = EvaluateModel(m.model, *gt, options);
  if (!refine.unrefined_dir.empty()) unrefined.model_path = refine.unrefined_dir;
  return m;
}

MatcherReport MakeMatcherReport(const PipelineRun& run, const std::vector<SceneCamera>* gt,
                                const EvaluationOptions& options) {
  MatcherReport m;
  m.matcher = run.matcher;
  m.workspace = run.workspace;
  m.database_path = run.database_path;
  m.stages = run.stages;
  m.failed_step = run.failed_step;
  m.mapper_exit_code = run.mapper_exit_code;
  m.num_models = static_cast<int>(run.model_dirs.size());
  m.total_images = run.database_images;
  m.verified_pairs = run.verified_pairs;
  if (m.total_images == 0 && gt != nullptr) m.total_images = static_cast<int>(gt->size());
  if (!run.failed_step.empty()) {
    m.warnings.push_back(run.failed_step + " failed (see " + run.log_path +
                         "); reported as 0 registered images");
  } else if (run.model_dirs.empty()) {
    m.warnings.push_back("the mapper produced no model (exit " +
                         std::to_string(run.mapper_exit_code) + ", see " + run.log_path +
                         "); reported as 0 registered images");
  } else {
    m.model = ReadLargestModel(run.sparse_dir, &m.model_path);
    m.statistics = ComputeStatistics(m.model);
    if (m.num_models > 1) {
      m.warnings.push_back("the mapper made " + std::to_string(m.num_models) +
                           " models; the largest (" + m.model_path + ") is scored");
    }
  }
  m.statistics.total_images = m.total_images;
  CheckCameraSupport(m, run.database_path);
  if (gt != nullptr) {
    m.has_ground_truth = true;
    m.evaluation = EvaluateModel(m.model, *gt, options);
  }
  return m;
}

std::string ReportJson(const ReconstructionReport& report) {
  json out = {{"image_path", report.image_path},
              {"workspace", report.workspace},
              {"ground_truth", report.gt_spec.empty() ? json(nullptr) : json(report.gt_spec)},
              {"gt_images", report.gt_images},
              {"plots", report.plots}};
  json matchers = json::array();
  for (const MatcherReport& m : report.matchers) matchers.push_back(MatcherJson(m));
  out["matchers"] = matchers;
  return out.dump(2) + "\n";
}

namespace {

// The markdown comparison table: one column per matcher, rows added by Row.
class MarkdownTable {
 public:
  MarkdownTable(std::ostringstream& md, const std::vector<MatcherReport>& matchers)
      : md_(md), matchers_(matchers) {
    md_ << "| |";
    for (const MatcherReport& m : matchers_) md_ << " " << m.matcher << " |";
    md_ << "\n|---|";
    for (size_t i = 0; i < matchers_.size(); ++i) md_ << "---|";
    md_ << "\n";
  }

  // A row named `name` whose cells are cell(m) for each matcher.
  template <typename Cell>
  void Row(const std::string& name, const Cell& cell) {
    md_ << "| " << name << " |";
    for (const MatcherReport& m : matchers_) md_ << " " << cell(m) << " |";
    md_ << "\n";
  }

 private:
  std::ostringstream& md_;
  const std::vector<MatcherReport>& matchers_;
};

void ModelRows(MarkdownTable& table) {
  table.Row("registered / total images", [](const MatcherReport& m) {
    return std::to_string(m.statistics.registered_images) + " / " + std::to_string(m.total_images);
  });
  table.Row("verified image pairs",
            [](const MatcherReport& m) { return std::to_string(m.verified_pairs); });
  table.Row("models", [](const MatcherReport& m) { return std::to_string(m.num_models); });
  table.Row("cameras contradicted by their matches", [](const MatcherReport& m) {
    return m.camera_support.empty() ? std::string("n/a") : std::to_string(m.doubted_cameras.size());
  });
  table.Row("cameras removed as contradicted",
            [](const MatcherReport& m) { return std::to_string(m.removed_cameras.size()); });
  table.Row("3D points",
            [](const MatcherReport& m) { return std::to_string(m.statistics.points); });
  // Averages over no points or no images are not zeros.
  const auto mean = [](double value, bool defined, int digits) {
    return defined ? Fixed(value, digits) : std::string("n/a");
  };
  table.Row("mean track length", [&](const MatcherReport& m) {
    return mean(m.statistics.mean_track_length, m.statistics.points > 0, 2);
  });
  table.Row("mean reprojection error (px)", [&](const MatcherReport& m) {
    return mean(m.statistics.mean_reprojection_error, m.statistics.points > 0, 3);
  });
  table.Row("recomputed reprojection error (px)", [&](const MatcherReport& m) {
    return mean(m.statistics.recomputed_reprojection_error, m.statistics.points > 0, 3);
  });
  table.Row("observations per image", [&](const MatcherReport& m) {
    return mean(m.statistics.mean_observations_per_image, m.statistics.registered_images > 0, 1);
  });
}

// The ground-truth rows, if any matcher has ground truth.
void GroundTruthRows(const std::vector<MatcherReport>& matchers, MarkdownTable& table) {
  const bool any_gt = std::any_of(matchers.begin(), matchers.end(),
                                  [](const MatcherReport& m) { return m.has_ground_truth; });
  if (!any_gt) return;
  table.Row("registered GT images", [](const MatcherReport& m) {
    return m.has_ground_truth ? std::to_string(m.evaluation.registered) + " / " +
                                    std::to_string(m.evaluation.gt_images)
                              : std::string("n/a");
  });
  table.Row("median rotation error (deg)", [](const MatcherReport& m) {
    return m.has_ground_truth ? Fixed(m.evaluation.median_rotation_error, 3) : "n/a";
  });
  table.Row("median centre error (GT units)", [](const MatcherReport& m) {
    return m.has_ground_truth ? Fixed(m.evaluation.median_centre_error, 4) : "n/a";
  });
  // All matchers share the evaluation options, so the first one's thresholds name the rows.
  std::vector<double> thresholds;
  for (const MatcherReport& m : matchers) {
    if (m.has_ground_truth) thresholds = m.evaluation.auc_thresholds;
  }
  for (size_t k = 0; k < thresholds.size(); ++k) {
    table.Row("AUC@" + ThresholdKey(thresholds[k]) + " deg (%)", [k](const MatcherReport& m) {
      return m.has_ground_truth && k < m.evaluation.auc.size()
                 ? Fixed(100.0 * m.evaluation.auc[k], 1)
                 : std::string("n/a");
    });
  }
}

// Stage rows in first-seen order across matchers, the mapper (common to all) last, then the
// total.
void StageRows(const std::vector<MatcherReport>& matchers, MarkdownTable& table) {
  std::vector<std::string> stage_names;
  for (const MatcherReport& m : matchers) {
    for (const StageTime& stage : m.stages) {
      bool seen = false;
      for (const std::string& name : stage_names) seen = seen || name == stage.name;
      if (!seen) stage_names.push_back(stage.name);
    }
  }
  std::stable_partition(stage_names.begin(), stage_names.end(),
                        [](const std::string& name) { return name != "mapper"; });
  for (const std::string& name : stage_names) {
    table.Row("time: " + name, [&name](const MatcherReport& m) {
      for (const StageTime& stage : m.stages) {
        if (stage.name == name) {
          return Duration(stage.seconds) + (stage.exit_code != 0
                                                ? " (exit " + std::to_string(stage.exit_code) + ")"
                                                : std::string());
        }
      }
      return std::string("-");
    });
  }
  table.Row("time: total", [](const MatcherReport& m) { return Duration(TotalSeconds(m)); });
}

// The sections after the table: refinements, warnings, plots and the AUC note.
void Sections(const ReconstructionReport& report, std::ostringstream& md) {
  for (const MatcherReport& m : report.matchers) {
    if (!m.refined) continue;
    const TrackRefinementStats& t = m.refinement.tracks;
    md << "\n## Refinement (" << m.matcher << ")\n\n";
    md << "- photometric track refinement of `" << m.refinement.unrefined_dir << "` (kept), "
       << "re-triangulated (`point_triangulator --clear_points "
       << (m.refinement.clear_points ? 1 : 0) << "`) and bundle-adjusted into `"
       << m.refinement.model_dir << "`\n";
    md << "- " << DescribeRefinement(t) << "\n";
    md << "- database keypoint rows rewritten: " << m.refinement.keypoint_rows_rewritten
       << " images\n";
  }
  bool any_warning = false;
  for (const MatcherReport& m : report.matchers) {
    for (const std::string& warning : m.warnings) {
      if (!any_warning) md << "\n## Warnings\n\n";
      any_warning = true;
      md << "- " << m.matcher << ": " << warning << "\n";
    }
  }
  if (!report.plots.empty()) {
    md << "\n## Plots\n\n";
    for (const std::string& plot : report.plots) md << "![" << plot << "](" << plot << ")\n";
  }
  md << "\nAUC: area under the recall curve of the all-pairs relative pose error "
        "max(rotation, translation direction) up to each threshold; unregistered images count "
        "as failures. Centre errors are after a robust Sim3 alignment to the ground truth.\n";
}

}  // namespace

std::string ReportMarkdown(const ReconstructionReport& report) {
  std::ostringstream md;
  md << "# Reconstruction report\n\n";
  md << "- images: `" << report.image_path << "`\n";
  md << "- workspace: `" << report.workspace << "`\n";
  if (!report.gt_spec.empty()) {
    md << "- ground truth: `" << report.gt_spec << "` (" << report.gt_images << " cameras)\n";
  }
  md << "\n";
  MarkdownTable table(md, report.matchers);
  ModelRows(table);
  GroundTruthRows(report.matchers, table);
  StageRows(report.matchers, table);
  Sections(report, md);
  return md.str();
}

void WriteReportFiles(const ReconstructionReport& report, const std::string& dir) {
  const auto write = [&dir](const std::string& name, const std::string& text) {
    const std::string path = (fs::path(dir) / name).string();
    std::ofstream out(path);
    if (!out) throw std::runtime_error("cannot write '" + path + "'");
    out << text;
    out.close();
    if (!out) throw std::runtime_error("cannot write '" + path + "'");
  };
  write("report.json", ReportJson(report));
  write("report.md", ReportMarkdown(report));
}

}  // namespace loflat
