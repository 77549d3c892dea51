#include "sfm/reconstruction_pipeline.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "common/subprocess.h"
#include "sfm/colmap_model.h"
#include "sfm/ground_truth_spec.h"
#include "sfm/model_evaluation.h"
#include "sfm/model_statistics.h"
#include "sfm/pipeline_test_fixture.h"
#include "sfm/reconstruction_report.h"
#include "sfm/report_plots.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

TEST_F(PipelineTest, UnknownMatcherIsRejected) {
  std::ostringstream progress;
  EXPECT_THROW(RunMatcherPipeline("orb", {}, dir_.string(), (dir_ / "w").string(), progress),
               std::invalid_argument);
}

// The real colmap binary on blank images: no features, no model. It must be reported as a
// run without a model (0 registered), not thrown.
TEST_F(PipelineTest, NoModelIsReportedAsZeroRegistered) {
  if (!ProgramExists("colmap")) GTEST_SKIP() << "colmap is not on PATH";
  fs::create_directories(dir_ / "images");
  for (const char* name : {"a.png", "b.png", "c.png"}) {
    cv::imwrite((dir_ / "images" / name).string(),
                cv::Mat(120, 160, CV_8UC3, cv::Scalar(90, 90, 90)));
  }
  PipelineSettings settings;
  settings.colmap.threads = 1;
  std::ostringstream progress;
  const PipelineRun run = RunMatcherPipeline("sift", settings, (dir_ / "images").string(),
                                             (dir_ / "w" / "sift").string(), progress);
  EXPECT_TRUE(run.failed_step.empty()) << progress.str();
  EXPECT_EQ(run.database_images, 3);
  EXPECT_TRUE(run.model_dirs.empty());
  ASSERT_EQ(run.stages.size(), 3u);
  EXPECT_EQ(run.stages[0].name, "feature_extractor");
  EXPECT_EQ(run.stages[2].name, "mapper");
  EXPECT_TRUE(fs::is_regular_file(run.log_path));

  std::vector<SceneCamera> gt(3);
  for (int i = 0; i < 3; ++i) gt[i].name = std::string(1, static_cast<char>('a' + i)) + ".png";
  const MatcherReport report = MakeMatcherReport(run, &gt);
  EXPECT_EQ(report.statistics.registered_images, 0);
  EXPECT_EQ(report.total_images, 3);
  EXPECT_EQ(report.num_models, 0);
  ASSERT_EQ(report.warnings.size(), 1u);
  EXPECT_NE(report.warnings[0].find("no model"), std::string::npos);
  EXPECT_EQ(report.evaluation.registered, 0);
  for (const double auc : report.evaluation.auc) EXPECT_EQ(auc, 0.0);
}

#ifdef LOFLAT_RENDER_SCENE
// COLMAP's SIFT pipeline on 4 rendered views with known cameras: every image registers, and the
// report, its JSON and its pictures agree with an independent evaluation of the written model.
TEST_F(PipelineTest, SiftPipelineOnRenderedSceneRegistersEveryImage) {
  if (!ProgramExists("colmap")) GTEST_SKIP() << "colmap is not on PATH";
  if (!ProgramExists(LOFLAT_RENDER_SCENE)) GTEST_SKIP() << "loflat_render_scene is not built";
  const fs::path scene = dir_ / "scene";
  const ProcessResult rendered = RunProcess(
      {LOFLAT_RENDER_SCENE, scene.string(), "--views", "4", "--size", "640x480", "--seed", "0"});
  ASSERT_EQ(rendered.exit_code, 0) << rendered.output;

  PipelineSettings settings;
  settings.colmap.threads = 2;
  settings.colmap.single_camera = true;
  settings.heartbeat_s = 30;
  std::ostringstream progress;
  const PipelineRun run = RunMatcherPipeline("sift", settings, (scene / "images").string(),
                                             (dir_ / "w" / "sift").string(), progress);
  ASSERT_TRUE(run.failed_step.empty()) << progress.str();
  EXPECT_EQ(run.mapper_exit_code, 0);
  EXPECT_EQ(run.database_images, 4);
  EXPECT_GE(run.verified_pairs, 3);  // a connected view graph
  EXPECT_LE(run.verified_pairs, 6);
  ASSERT_FALSE(run.model_dirs.empty()) << progress.str();

  const std::vector<SceneCamera> gt = LoadGroundTruth(
      ParseGroundTruthSpec("strecha:" + (scene / "gt").string()), (scene / "images").string());
  const MatcherReport report = MakeMatcherReport(run, &gt);
  EXPECT_EQ(report.statistics.registered_images, 4);
  EXPECT_EQ(report.total_images, 4);
  EXPECT_TRUE(report.warnings.empty() || run.model_dirs.size() > 1);

  // Independent: read the model again and evaluate it here.
  std::string chosen;
  const ColmapModel model = ReadLargestModel(run.sparse_dir, &chosen);
  EXPECT_EQ(report.model_path, chosen);
  const ModelStatistics stats = ComputeStatistics(model);
  EXPECT_EQ(report.statistics.points, stats.points);
  EXPECT_GT(stats.points, 500);
  EXPECT_LT(stats.mean_reprojection_error, 1.0);
  const ModelEvaluation evaluation = EvaluateModel(model, gt);
  EXPECT_EQ(evaluation.registered, 4);
  EXPECT_LT(evaluation.median_rotation_error, 1.0);
  EXPECT_GT(evaluation.auc[2], 0.5);  // AUC@5
  ASSERT_EQ(report.evaluation.auc.size(), evaluation.auc.size());
  for (size_t k = 0; k < evaluation.auc.size(); ++k) {
    EXPECT_DOUBLE_EQ(report.evaluation.auc[k], evaluation.auc[k]);
  }

  const cv::Mat top = DrawTopView(gt, report.model, report.evaluation, "sift", PlotColour(1));
  const std::string png = (dir_ / "top.png").string();
  WritePng(top, png);
  EXPECT_GT(fs::file_size(png), 1000u);
  const cv::Mat back = cv::imread(png);
  ASSERT_FALSE(back.empty());
  EXPECT_EQ(back.size(), top.size());
}
#endif

}  // namespace
}  // namespace loflat
