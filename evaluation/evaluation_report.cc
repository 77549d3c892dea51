#include "evaluation/evaluation_report.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <ostream>
#include <sstream>
#include <stdexcept>

namespace loflat {
namespace {

void WriteTitle(std::ostream& out, const PairBenchmark& benchmark, size_t pairs, int resize,
                int ransac_runs) {
  out << benchmark.name << ": " << benchmark.image_paths.size() << " images, " << pairs
      << " pairs, longer side " << resize << " px, "
      << (benchmark.homography ? "AUC of the mean corner error (px)"
                               : "AUC of max(R, t) error (deg)")
      << (ransac_runs > 1 ? ", mean of " + std::to_string(ransac_runs) + " RANSAC runs" : "")
      << "\n";
}

void WriteHeader(std::ostream& out, const std::vector<double>& thresholds) {
  std::ostringstream header;
  header << std::left << std::setw(8) << "matcher" << std::setw(11) << "estimator";
  for (const double t : thresholds) {
    std::ostringstream name;
    name << "AUC@" << t;
    header << std::right << std::setw(9) << name.str();
  }
  header << std::setw(14) << "matches/pair" << std::setw(10) << "failures" << std::setw(9)
         << "s/pair" << std::setw(9) << "est. ms";
  out << header.str() << "\n";
}

void WriteRow(std::ostream& out, const MatcherResult& r, const Estimator& estimator,
              const EstimatorSummary& by) {
  out << std::left << std::setw(8) << r.name << std::setw(11) << estimator.name << std::right
      << std::fixed;
  for (const double auc : by.aucs) out << std::setw(9) << std::setprecision(1) << 100 * auc;
  out << std::setw(14) << std::setprecision(1) << r.mean_matches << std::setw(10) << by.failures
      << std::setw(9) << std::setprecision(3) << r.seconds_per_pair << std::setw(9)
      << std::setprecision(1) << 1000 * by.seconds_per_pair << "\n";
}

// JSON has no infinity: failures are null.
nlohmann::json Number(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

nlohmann::json EstimateJson(const PairBenchmark& benchmark, const Estimator& estimator,
                            const EstimateResult& r) {
  nlohmann::json json = {{"inliers", r.inliers}, {"error", Number(r.error)}};
  if (!benchmark.homography) {
    json["rotation_error"] = Number(r.rotation_error);
    json["translation_error"] = Number(r.translation_error);
  }
  if (ReportsRefinement(estimator, benchmark.homography)) {
    json["refined"] = r.refined;
    json["refinement_points"] = r.refinement_points;
    json["unrefined_error"] = Number(r.unrefined_error);
  }
  return json;
}

nlohmann::json DepthJson(const DepthCheck& d) {
  const DepthCheckOptions options;
  return {{"max_error_px", options.max_error_px},
          {"max_relative_depth_difference", options.max_relative_depth_difference},
          {"matches", d.matches},
          {"no_depth", d.no_depth},
          {"occluded", d.occluded},
          {"checked", d.checked},
          {"unverified", d.unverified},
          {"within", d.within},
          {"share_within_percent", 100 * d.Share()}};
}

nlohmann::json AucJson(const PairBenchmark& benchmark, const std::vector<double>& aucs) {
  nlohmann::json json;
  for (size_t k = 0; k < aucs.size(); ++k) {
    std::ostringstream key;
    key << "auc@" << benchmark.thresholds[k];
    json[key.str()] = 100 * aucs[k];
  }
  return json;
}

nlohmann::json EstimatorSummaryJson(const PairBenchmark& benchmark, const Estimator& estimator,
                                    const EstimatorSummary& by) {
  nlohmann::json json = {{"auc_percent", AucJson(benchmark, by.aucs)},
                         {"failures", by.failures},
                         {"estimation_seconds_per_pair", by.seconds_per_pair}};
  for (const auto& aucs : by.run_aucs) json["run_auc_percent"].push_back(AucJson(benchmark, aucs));
  if (ReportsRefinement(estimator, benchmark.homography)) {
    json["refined_pairs"] = by.refined;
    json["unrefined_auc_percent"] = AucJson(benchmark, by.unrefined_aucs);
  }
  return json;
}

nlohmann::json PairJson(const PairBenchmark& benchmark, const std::vector<Estimator>& estimators,
                        const PairResult& pair, size_t p) {
  nlohmann::json json = {
      {"image0", pair.image0}, {"image1", pair.image1}, {"matches", pair.matches}};
  if (!benchmark.pair_labels.empty()) json["label"] = benchmark.pair_labels[p];
  if (HasDepth(benchmark)) json["depth_check"] = DepthJson(pair.depth);
  json.update(EstimateJson(benchmark, estimators[0], pair.estimates[0]));
  for (size_t e = 0; e < estimators.size(); ++e) {
    json["estimators"][estimators[e].name] =
        EstimateJson(benchmark, estimators[e], pair.estimates[e]);
  }
  return json;
}

nlohmann::json MatcherJson(const PairBenchmark& benchmark, const std::vector<Estimator>& estimators,
                           const MatcherResult& r) {
  nlohmann::json m;
  m["name"] = r.name;
  m["description"] = r.description;
  m["estimator"] = estimators[0].name;
  m["auc_percent"] = AucJson(benchmark, r.by[0].aucs);
  m["pairs"] = r.pairs.size();
  m["mean_matches"] = r.mean_matches;
  m["failures"] = r.by[0].failures;
  m["seconds_per_pair"] = r.seconds_per_pair;
  if (HasDepth(benchmark)) m["depth_check"] = DepthJson(r.depth);
  for (size_t e = 0; e < estimators.size(); ++e) {
    m["estimators"][estimators[e].name] = EstimatorSummaryJson(benchmark, estimators[e], r.by[e]);
  }
  for (size_t p = 0; p < r.pairs.size(); ++p) {
    m["per_pair"].push_back(PairJson(benchmark, estimators, r.pairs[p], p));
  }
  return m;
}

}  // namespace

void WriteDepthTable(std::ostream& out, const std::vector<MatcherResult>& results, size_t pairs) {
  const DepthCheckOptions options;
  out << "depth check: image-0 ends with depth, projected into image 1 (occluded: depth 1 "
      << "differs by >= " << 100 * options.max_relative_depth_difference << "%)\n"
      << std::left << std::setw(8) << "matcher" << std::right << std::setw(10) << "<3px %"
      << std::setw(14) << "matches/pair" << std::setw(10) << "no depth" << std::setw(10)
      << "occluded" << std::setw(9) << "checked" << std::setw(12) << "unverified"
      << "  (per pair)\n";
  const double n = std::max<size_t>(pairs, 1);
  for (const MatcherResult& r : results) {
    const DepthCheck& d = r.depth;
    out << std::left << std::setw(8) << r.name << std::right << std::fixed << std::setprecision(1)
        << std::setw(10) << 100 * d.Share() << std::setw(14) << d.matches / n << std::setw(10)
        << d.no_depth / n << std::setw(10) << d.occluded / n << std::setw(9) << d.checked / n
        << std::setw(12) << d.unverified / n << "\n";
  }
}

void WriteEvaluationTable(std::ostream& out, const PairBenchmark& benchmark,
                          const std::vector<MatcherResult>& results,
                          const std::vector<Estimator>& estimators, int resize, int ransac_runs) {
  const size_t pairs = results.empty() ? 0 : results[0].pairs.size();
  WriteTitle(out, benchmark, pairs, resize, ransac_runs);
  WriteHeader(out, benchmark.thresholds);
  for (const MatcherResult& r : results) {
    for (size_t e = 0; e < estimators.size(); ++e) WriteRow(out, r, estimators[e], r.by[e]);
  }
  if (HasDepth(benchmark)) WriteDepthTable(out, results, pairs);
  for (const MatcherResult& r : results) out << "  " << r.name << ": " << r.description << "\n";
  for (const Estimator& e : estimators) out << "  " << e.name << ": " << e.description << "\n";
}

nlohmann::json EvaluationReportJson(const PairBenchmark& benchmark,
                                    const std::vector<MatcherResult>& results,
                                    const std::vector<Estimator>& estimators, int resize) {
  nlohmann::json report;
  report["benchmark"] = benchmark.name;
  report["mode"] = benchmark.homography ? "homography" : "relative_pose";
  report["resize_longer_side"] = resize;
  report["images"] = benchmark.image_paths;
  report["thresholds"] = benchmark.thresholds;
  report["unit"] = benchmark.unit;
  if (!benchmark.pair_labels.empty()) {
    report["duplicate_pairs_removed"] = benchmark.duplicate_pairs_removed;
  }
  for (const Estimator& e : estimators) {
    report["estimators"].push_back({{"name", e.name}, {"description", e.description}});
  }
  for (const MatcherResult& r : results) {
    report["matchers"].push_back(MatcherJson(benchmark, estimators, r));
  }
  return report;
}

void WriteJsonReport(const std::string& path, const nlohmann::json& report) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write report '" + path + "'");
  out << report.dump(2) << "\n";
  if (!out.flush()) throw std::runtime_error("failed writing report '" + path + "'");
}

}  // namespace loflat
