#include "evaluation/evaluation_report.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

namespace loflat {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

PairBenchmark PoseBenchmark() {
  PairBenchmark benchmark;
  benchmark.name = "scene";
  benchmark.image_paths = {"a.jpg", "b.jpg", "c.jpg"};
  benchmark.cameras.resize(3);
  benchmark.pairs = {{0, 1}, {1, 2}};
  benchmark.thresholds = {5, 10, 20};
  benchmark.unit = "deg";
  return benchmark;
}

EstimateResult Estimate(int inliers, double error, double rotation, double translation) {
  EstimateResult r;
  r.inliers = inliers;
  r.error = error;
  r.rotation_error = rotation;
  r.translation_error = translation;
  return r;
}

// Two pairs scored by opencv and magsac; the second pair fails with opencv.
MatcherResult PlantedResult() {
  MatcherResult r;
  r.name = "loflat";
  r.description = "planted figures";
  PairResult p0, p1;
  p0.image0 = 0;
  p0.image1 = 1;
  p0.matches = 100;
  EstimateResult magsac0 = Estimate(60, 1.5, 1.5, 0.5);
  magsac0.refined = true;
  magsac0.refinement_points = 40;
  magsac0.unrefined_error = 3.0;
  p0.estimates = {Estimate(50, 2.0, 1.0, 2.0), magsac0};
  p1.image0 = 1;
  p1.image1 = 2;
  p1.matches = 51;
  EstimateResult magsac1 = Estimate(7, 30, 30, 12);
  magsac1.unrefined_error = kInf;
  p1.estimates = {Estimate(0, kInf, kInf, kInf), magsac1};
  r.pairs = {p0, p1};
  EstimatorSummary opencv, magsac;
  opencv.aucs = {0.1, 0.2, 0.3};
  opencv.failures = 1;
  opencv.seconds_per_pair = 0.004;
  magsac.aucs = {0.25, 0.5, 0.625};
  magsac.unrefined_aucs = {0.125, 0.25, 0.5};
  magsac.refined = 1;
  magsac.seconds_per_pair = 0.0125;
  r.by = {opencv, magsac};
  r.mean_matches = 75.5;
  r.seconds_per_pair = 0.25;
  return r;
}

TEST(EvaluationTableTest, RowsHoldThePercentagesCountsAndTimes) {
  const PairBenchmark benchmark = PoseBenchmark();
  const std::vector<Estimator> estimators = BenchEstimators("both", false);
  std::ostringstream out;
  WriteEvaluationTable(out, benchmark, {PlantedResult()}, estimators, 840, 1);
  const std::string expected =
      "scene: 3 images, 2 pairs, longer side 840 px, AUC of max(R, t) error (deg)\n"
      "matcher estimator      AUC@5   AUC@10   AUC@20  matches/pair  failures   s/pair  est. ms\n"
      "loflat  opencv          10.0     20.0     30.0          75.5         1    0.250      4.0\n"
      "loflat  magsac          25.0     50.0     62.5          75.5         0    0.250     12.5\n"
      "  loflat: planted figures\n"
      "  opencv: " +
      estimators[0].description + "\n  magsac: " + estimators[1].description + "\n";
  EXPECT_EQ(out.str(), expected);
}

TEST(EvaluationTableTest, RansacRunsAndHomographyTitle) {
  PairBenchmark benchmark = PoseBenchmark();
  benchmark.homography = true;
  benchmark.name = "graf";
  benchmark.thresholds = {3, 5, 10};
  MatcherResult r = PlantedResult();
  r.by.resize(1);
  std::ostringstream out;
  WriteEvaluationTable(out, benchmark, {r}, BenchEstimators("opencv", true), 640, 5);
  std::istringstream lines(out.str());
  std::string title, header, row;
  std::getline(lines, title);
  std::getline(lines, header);
  std::getline(lines, row);
  EXPECT_EQ(title,
            "graf: 3 images, 2 pairs, longer side 640 px, AUC of the mean corner error (px), mean "
            "of 5 RANSAC runs");
  EXPECT_EQ(
      header,
      "matcher estimator      AUC@3    AUC@5   AUC@10  matches/pair  failures   s/pair  est. ms");
  EXPECT_EQ(
      row,
      "loflat  ransac          10.0     20.0     30.0          75.5         1    0.250      4.0");
}

// With depth maps the depth table follows, per pair: 30 matches over 2 pairs is 15.0.
TEST(EvaluationTableTest, DepthTableAveragesOverThePairs) {
  PairBenchmark benchmark = PoseBenchmark();
  for (SceneCamera& camera : benchmark.cameras) camera.depth_path = "depth.h5";
  MatcherResult r = PlantedResult();
  r.depth.matches = 30;
  r.depth.no_depth = 4;
  r.depth.occluded = 2;
  r.depth.checked = 24;
  r.depth.unverified = 3;
  r.depth.within = 18;
  std::ostringstream out;
  WriteEvaluationTable(out, benchmark, {r}, BenchEstimators("opencv", false), 840, 1);
  const std::string text = out.str();
  // The table's fixed one-decimal format carries over to the depth table's heading.
  const std::string expected =
      "depth check: image-0 ends with depth, projected into image 1 (occluded: depth 1 differs "
      "by >= 20.0%)\n"
      "matcher     <3px %  matches/pair  no depth  occluded  checked  unverified  (per pair)\n"
      "loflat        75.0          15.0       2.0       1.0     12.0         1.5\n";
  EXPECT_NE(text.find(expected), std::string::npos) << text;
}

TEST(EvaluationReportJsonTest, FieldsHoldThePlantedFigures) {
  const PairBenchmark benchmark = PoseBenchmark();
  const std::vector<Estimator> estimators = BenchEstimators("both", false);
  const nlohmann::json report = EvaluationReportJson(benchmark, {PlantedResult()}, estimators, 840);
  EXPECT_EQ(report["benchmark"], "scene");
  EXPECT_EQ(report["mode"], "relative_pose");
  EXPECT_EQ(report["resize_longer_side"], 840);
  EXPECT_EQ(report["images"].size(), 3u);
  EXPECT_EQ(report["thresholds"], nlohmann::json({5, 10, 20}));
  EXPECT_EQ(report["unit"], "deg");
  EXPECT_FALSE(report.contains("duplicate_pairs_removed"));  // no pair labels
  ASSERT_EQ(report["estimators"].size(), 2u);
  EXPECT_EQ(report["estimators"][1]["name"], "magsac");

  ASSERT_EQ(report["matchers"].size(), 1u);
  const nlohmann::json& m = report["matchers"][0];
  EXPECT_EQ(m["name"], "loflat");
  EXPECT_EQ(m["estimator"], "opencv");
  EXPECT_DOUBLE_EQ(m["auc_percent"]["auc@5"].get<double>(), 10.0);
  EXPECT_DOUBLE_EQ(m["auc_percent"]["auc@20"].get<double>(), 30.0);
  EXPECT_EQ(m["pairs"], 2);
  EXPECT_DOUBLE_EQ(m["mean_matches"].get<double>(), 75.5);
  EXPECT_EQ(m["failures"], 1);
  EXPECT_DOUBLE_EQ(m["seconds_per_pair"].get<double>(), 0.25);
  EXPECT_FALSE(m.contains("depth_check"));
  const nlohmann::json& magsac = m["estimators"]["magsac"];
  EXPECT_DOUBLE_EQ(magsac["auc_percent"]["auc@10"].get<double>(), 50.0);
  EXPECT_EQ(magsac["refined_pairs"], 1);
  EXPECT_DOUBLE_EQ(magsac["unrefined_auc_percent"]["auc@20"].get<double>(), 50.0);
  EXPECT_DOUBLE_EQ(magsac["estimation_seconds_per_pair"].get<double>(), 0.0125);
  EXPECT_FALSE(magsac.contains("run_auc_percent"));
  EXPECT_FALSE(m["estimators"]["opencv"].contains("refined_pairs"));

  ASSERT_EQ(m["per_pair"].size(), 2u);
  const nlohmann::json& p0 = m["per_pair"][0];
  EXPECT_EQ(p0["image0"], 0);
  EXPECT_EQ(p0["image1"], 1);
  EXPECT_EQ(p0["matches"], 100);
  EXPECT_EQ(p0["inliers"], 50);  // the first estimator's
  EXPECT_DOUBLE_EQ(p0["error"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(p0["translation_error"].get<double>(), 2.0);
  EXPECT_FALSE(p0.contains("refined"));
  EXPECT_EQ(p0["estimators"]["magsac"]["refined"], true);
  EXPECT_EQ(p0["estimators"]["magsac"]["refinement_points"], 40);
  EXPECT_DOUBLE_EQ(p0["estimators"]["magsac"]["unrefined_error"].get<double>(), 3.0);
  const nlohmann::json& p1 = m["per_pair"][1];
  EXPECT_TRUE(p1["error"].is_null());  // a failure
  EXPECT_TRUE(p1["rotation_error"].is_null());
  EXPECT_EQ(p1["inliers"], 0);
  EXPECT_DOUBLE_EQ(p1["estimators"]["magsac"]["error"].get<double>(), 30.0);
  EXPECT_TRUE(p1["estimators"]["magsac"]["unrefined_error"].is_null());
}

TEST(EvaluationReportJsonTest, HomographyLabelsRunsAndDepth) {
  PairBenchmark benchmark = PoseBenchmark();
  benchmark.pair_labels = {"s_0.1_0.3#1", "s_0.1_0.3#2"};
  benchmark.duplicate_pairs_removed = 3;
  for (SceneCamera& camera : benchmark.cameras) camera.depth_path = "depth.h5";
  MatcherResult r = PlantedResult();
  r.by[0].run_aucs = {{0.1, 0.2, 0.3}, {0.3, 0.4, 0.5}};
  r.depth.checked = 8;
  r.depth.within = 6;
  r.pairs[1].depth.matches = 51;
  const nlohmann::json report =
      EvaluationReportJson(benchmark, {r}, BenchEstimators("opencv", false), 840);
  EXPECT_EQ(report["duplicate_pairs_removed"], 3);
  const nlohmann::json& m = report["matchers"][0];
  EXPECT_EQ(m["per_pair"][1]["label"], "s_0.1_0.3#2");
  EXPECT_DOUBLE_EQ(m["depth_check"]["share_within_percent"].get<double>(), 75.0);
  EXPECT_DOUBLE_EQ(m["depth_check"]["max_error_px"].get<double>(), 3.0);
  EXPECT_EQ(m["per_pair"][1]["depth_check"]["matches"], 51);
  ASSERT_EQ(m["estimators"]["opencv"]["run_auc_percent"].size(), 2u);
  EXPECT_DOUBLE_EQ(m["estimators"]["opencv"]["run_auc_percent"][1]["auc@10"].get<double>(), 40.0);

  benchmark.homography = true;
  benchmark.pair_labels.clear();
  const nlohmann::json homography =
      EvaluationReportJson(benchmark, {PlantedResult()}, BenchEstimators("opencv", true), 640);
  EXPECT_EQ(homography["mode"], "homography");
  const nlohmann::json& pair = homography["matchers"][0]["per_pair"][0];
  EXPECT_FALSE(pair.contains("rotation_error"));
  EXPECT_FALSE(pair.contains("depth_check"));
  EXPECT_TRUE(pair["estimators"].contains("ransac"));
}

TEST(WriteJsonReportTest, WritesIndentedJsonOrNamesThePath) {
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("loflat_report_" + std::to_string(::getpid()) + ".json"))
                               .string();
  WriteJsonReport(path, nlohmann::json{{"a", 1}});
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(text, "{\n  \"a\": 1\n}\n");
  std::remove(path.c_str());
  try {
    WriteJsonReport("/nonexistent_dir/r.json", nlohmann::json{});
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("'/nonexistent_dir/r.json'"), std::string::npos);
  }
}

}  // namespace
}  // namespace loflat
