// What loflat_eval_pairs reports of an evaluation (pair_evaluation.h): the text table of AUCs,
// match counts and timings per matcher and estimator (with the depth check where the benchmark
// has depth maps), and the JSON report with every pair's figures.
#pragma once

#include <iosfwd>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "evaluation/pair_benchmark.h"
#include "evaluation/pair_evaluation.h"

namespace loflat {

// The table: a title line, a row per matcher and estimator, the depth check table (benchmarks
// with depth maps), then each matcher's and estimator's description.
void WriteEvaluationTable(std::ostream& out, const PairBenchmark& benchmark,
                          const std::vector<MatcherResult>& results,
                          const std::vector<Estimator>& estimators, int resize, int ransac_runs);

// The depth check per matcher: the share of the checked matches within 3 px, and per pair the
// matches without depth in image 0, occluded in image 1, checked, and unverifiable.
void WriteDepthTable(std::ostream& out, const std::vector<MatcherResult>& results, size_t pairs);

// The JSON report. The matcher-level keys ("auc_percent", "failures", per-pair "inliers",
// "error", ...) hold the first estimator's figures (opencv unless only magsac ran); "estimators"
// holds each one's. AUCs are in percent; failures (infinite errors) are null.
nlohmann::json EvaluationReportJson(const PairBenchmark& benchmark,
                                    const std::vector<MatcherResult>& results,
                                    const std::vector<Estimator>& estimators, int resize);

// Writes `report` indented by 2 to `path`. Throws std::runtime_error naming the file.
void WriteJsonReport(const std::string& path, const nlohmann::json& report);

}  // namespace loflat
