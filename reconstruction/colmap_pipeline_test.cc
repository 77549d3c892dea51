#include "reconstruction/colmap_pipeline.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "common/subprocess.h"
#include "reconstruction/colmap_model.h"
#include "reconstruction/model_evaluation.h"
#include "reconstruction/model_statistics.h"
#include "reconstruction/reconstruction_report.h"
#include "reconstruction/report_plots.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

bool Contains(const std::vector<std::string>& argv, const std::string& option,
              const std::string& value) {
  for (size_t i = 0; i + 1 < argv.size(); ++i) {
    if (argv[i] == option && argv[i + 1] == value) return true;
  }
  return false;
}

class PipelineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("loflat_pipeline_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Write(const std::string& relative, const std::string& text, bool executable = false) {
    const fs::path path = dir_ / relative;
    fs::create_directories(path.parent_path());
    std::ofstream(path) << text;
    if (executable) ::chmod(path.c_str(), 0755);
    return path.string();
  }

  fs::path dir_;
};

TEST(ColmapCommands, FeatureExtractionRunsOnTheCpuWithTheCameraOptions) {
  ColmapSettings settings;
  settings.camera_model = "PINHOLE";
  settings.single_camera = true;
  settings.threads = 3;
  const auto argv = FeatureExtractorCommand(settings, "w/db.db", "imgs");
  EXPECT_EQ(argv[0], "colmap");
  EXPECT_EQ(argv[1], "feature_extractor");
  EXPECT_TRUE(Contains(argv, "--database_path", "w/db.db"));
  EXPECT_TRUE(Contains(argv, "--image_path", "imgs"));
  EXPECT_TRUE(Contains(argv, "--SiftExtraction.use_gpu", "0"));
  EXPECT_TRUE(Contains(argv, "--ImageReader.camera_model", "PINHOLE"));
  EXPECT_TRUE(Contains(argv, "--ImageReader.single_camera", "1"));
  EXPECT_TRUE(Contains(argv, "--SiftExtraction.num_threads", "3"));
  settings.single_camera = false;
  EXPECT_TRUE(
      Contains(FeatureExtractorCommand(settings, "d", "i"), "--ImageReader.single_camera", "0"));
}

TEST(ColmapCommands, SiftMatchingFollowsThePairSpec) {
  const ColmapSettings settings;
  for (const char* spec : {"auto", "exhaustive", ""}) {
    const auto argv = SiftMatcherCommand(settings, "db", spec);
    EXPECT_EQ(argv[1], "exhaustive_matcher") << spec;
    EXPECT_TRUE(Contains(argv, "--SiftMatching.use_gpu", "0"));
    EXPECT_TRUE(Contains(argv, "--database_path", "db"));
  }
  auto argv = SiftMatcherCommand(settings, "db", "sequential:4");
  EXPECT_EQ(argv[1], "sequential_matcher");
  EXPECT_TRUE(Contains(argv, "--SequentialMatching.overlap", "4"));
  EXPECT_TRUE(Contains(SiftMatcherCommand(settings, "db", "sequential"),
                       "--SequentialMatching.overlap", "10"));
  argv = SiftMatcherCommand(settings, "db", "file:/x/pairs.txt");
  EXPECT_EQ(argv[1], "matches_importer");
  EXPECT_TRUE(Contains(argv, "--match_list_path", "/x/pairs.txt"));
  EXPECT_TRUE(Contains(argv, "--match_type", "pairs"));
  EXPECT_THROW(SiftMatcherCommand(settings, "db", "retrieval:30"), std::invalid_argument);
  EXPECT_THROW(SiftMatcherCommand(settings, "db", "sequential:0"), std::invalid_argument);
  EXPECT_THROW(SiftMatcherCommand(settings, "db", "sequential:x"), std::invalid_argument);
  EXPECT_THROW(SiftMatcherCommand(settings, "db", "file:"), std::invalid_argument);
}

TEST(ColmapCommands, DenseMapperKeepsTwoViewTracksAndSiftKeepsTheDefaults) {
  ColmapSettings settings;
  settings.threads = 2;
  const auto dense = MapperCommand(settings, MatchKind::kDense, "db", "img", "out");
  const auto sift = MapperCommand(settings, MatchKind::kSift, "db", "img", "out");
  for (const auto* argv : {&dense, &sift}) {
    EXPECT_EQ((*argv)[1], "mapper");
    EXPECT_TRUE(Contains(*argv, "--database_path", "db"));
    EXPECT_TRUE(Contains(*argv, "--image_path", "img"));
    EXPECT_TRUE(Contains(*argv, "--output_path", "out"));
    EXPECT_TRUE(Contains(*argv, "--Mapper.num_threads", "2"));
    EXPECT_TRUE(Contains(*argv, "--Mapper.min_model_size", "3"));
  }
  EXPECT_TRUE(Contains(dense, "--Mapper.tri_ignore_two_view_tracks", "0"));
  EXPECT_TRUE(Contains(dense, "--Mapper.ba_global_max_num_iterations", "100"));
  EXPECT_EQ(std::count(sift.begin(), sift.end(), "--Mapper.tri_ignore_two_view_tracks"), 0);
  EXPECT_EQ(sift.size() + DenseMapperOptions().size(), dense.size());
}

TEST(ColmapCommands, PointTriangulatorKeepsOrClearsTracksWithTheDenseOptions) {
  ColmapSettings settings;
  settings.colmap = "/opt/colmap";
  settings.threads = 3;
  const auto keep =
      PointTriangulatorCommand(settings, MatchKind::kDense, "db", "img", "in", "out", false);
  EXPECT_EQ(keep[0], "/opt/colmap");
  EXPECT_EQ(keep[1], "point_triangulator");
  EXPECT_TRUE(Contains(keep, "--database_path", "db"));
  EXPECT_TRUE(Contains(keep, "--image_path", "img"));
  EXPECT_TRUE(Contains(keep, "--input_path", "in"));
  EXPECT_TRUE(Contains(keep, "--output_path", "out"));
  EXPECT_TRUE(Contains(keep, "--clear_points", "0"));
  EXPECT_TRUE(Contains(keep, "--Mapper.num_threads", "3"));
  // New dense tracks are mostly two-view: the triangulator must not drop them either.
  EXPECT_TRUE(Contains(keep, "--Mapper.tri_ignore_two_view_tracks", "0"));
  const auto clear =
      PointTriangulatorCommand(settings, MatchKind::kSift, "db", "img", "in", "out", true);
  EXPECT_TRUE(Contains(clear, "--clear_points", "1"));
  EXPECT_EQ(std::count(clear.begin(), clear.end(), "--Mapper.tri_ignore_two_view_tracks"), 0);
  EXPECT_EQ(clear.size() + DenseMapperOptions().size(), keep.size());
}

TEST(ColmapCommands, BundleAdjusterRefinesPosesFocalAndDistortionNotThePrincipalPoint) {
  const auto argv = BundleAdjusterCommand(ColmapSettings(), "tri", "ba");
  EXPECT_EQ(argv[0], "colmap");
  EXPECT_EQ(argv[1], "bundle_adjuster");
  EXPECT_TRUE(Contains(argv, "--input_path", "tri"));
  EXPECT_TRUE(Contains(argv, "--output_path", "ba"));
  EXPECT_TRUE(Contains(argv, "--BundleAdjustment.refine_extrinsics", "1"));
  EXPECT_TRUE(Contains(argv, "--BundleAdjustment.refine_focal_length", "1"));
  EXPECT_TRUE(Contains(argv, "--BundleAdjustment.refine_extra_params", "1"));
  EXPECT_TRUE(Contains(argv, "--BundleAdjustment.refine_principal_point", "0"));
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--database_path"), 0);
}

// The real binary accepts every option the builders pass (a typo would abort the step).
TEST(ColmapCommands, ColmapAcceptsTheRefinementOptions) {
  if (!ProgramExists("colmap")) GTEST_SKIP() << "colmap is not on PATH";
  const fs::path dir =
      fs::temp_directory_path() / ("loflat_refine_cmd_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::vector<std::vector<std::string>> commands = {
      PointTriangulatorCommand(ColmapSettings(), MatchKind::kDense, "db", "img", "in", "out", true),
      BundleAdjusterCommand(ColmapSettings(), "in", "out")};
  for (std::vector<std::string> argv : commands) {
    argv.push_back("-h");
    const std::string log = (dir / "help.log").string();
    const ProcessResult result = RunProcess(argv, log);
    std::ifstream in(log);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_EQ(result.exit_code, 0) << argv[1] << ": " << text;
    for (const std::string& arg : argv) {
      if (arg.rfind("--", 0) == 0) {
        EXPECT_NE(text.find(arg + " "), std::string::npos) << arg;
      }
    }
  }
  fs::remove_all(dir);
}

TEST(ColmapCommands, LoflatMatcherGetsOnlyTheGivenOptions) {
  LoflatMatchSettings matcher;
  matcher.tool = "/b/loflat_colmap_match";
  ColmapSettings settings;
  auto argv = LoflatMatchCommand(matcher, settings, "db", "img");
  EXPECT_EQ(argv, (std::vector<std::string>{"/b/loflat_colmap_match", "db", "--image_path", "img",
                                            "--camera_model", "SIMPLE_RADIAL"}));
  matcher.pairs = "sequential:3";
  matcher.weights = "w.safetensors";
  matcher.config = "loflat-s";
  matcher.resize = 320;
  settings.threads = 2;
  settings.single_camera = true;
  argv = LoflatMatchCommand(matcher, settings, "db", "img");
  EXPECT_TRUE(Contains(argv, "--pairs", "sequential:3"));
  EXPECT_TRUE(Contains(argv, "--weights", "w.safetensors"));
  EXPECT_TRUE(Contains(argv, "--config", "loflat-s"));
  EXPECT_TRUE(Contains(argv, "--resize", "320"));
  EXPECT_TRUE(Contains(argv, "--threads", "2"));
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--single_camera"), 1);
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--no_refine"), 0);
  matcher.refine_matches = false;
  argv = LoflatMatchCommand(matcher, settings, "db", "img");
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--no_refine"), 1);
}

TEST(GroundTruthSpec, ParsesTheThreeKindsAndRejectsOthers) {
  const GroundTruthSpec strecha = ParseGroundTruthSpec("strecha:/a/b:c");
  EXPECT_EQ(strecha.kind, "strecha");
  EXPECT_EQ(strecha.path, "/a/b:c");
  EXPECT_EQ(ParseGroundTruthSpec("middlebury:p.txt").kind, "middlebury");
  EXPECT_EQ(ParseGroundTruthSpec("colmap:m").path, "m");
  for (const char* bad : {"strecha", "strecha:", "bundler:x", ":x", ""}) {
    EXPECT_THROW(ParseGroundTruthSpec(bad), std::invalid_argument) << bad;
  }
}

TEST_F(PipelineTest, StrechaGroundTruthRotationsAreOrthonormalisedKeepingCentres) {
  // A rotation written to 6 digits, as Strecha's files are: off by ~1e-6.
  const Eigen::Matrix3d R_exact =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  std::ostringstream text;
  text.precision(6);
  text << "1000 0 320\n0 1000 240\n0 0 1\n0 0 0\n";
  for (int r = 0; r < 3; ++r)
    text << R_exact(r, 0) << " " << R_exact(r, 1) << " " << R_exact(r, 2) << "\n";
  text << "1.5 -2 3\n640 480\n";
  Write("gt/a.png.camera", text.str());
  const auto cameras = LoadGroundTruth(ParseGroundTruthSpec("strecha:" + (dir_ / "gt").string()),
                                       (dir_ / "images").string());
  ASSERT_EQ(cameras.size(), 1u);
  const SceneCamera& c = cameras[0];
  EXPECT_EQ(c.name, "a.png");
  EXPECT_EQ(c.image_path, (dir_ / "images" / "a.png").string());
  EXPECT_LT((c.R * c.R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_NEAR(c.R.determinant(), 1.0, 1e-14);
  EXPECT_LT((c.R - R_exact.transpose()).cwiseAbs().maxCoeff(), 2e-6);
  EXPECT_LT((-(c.R.transpose() * c.t) - Eigen::Vector3d(1.5, -2, 3)).norm(), 1e-12);
}

TEST_F(PipelineTest, GroundTruthErrorsNameTheSource) {
  try {
    LoadGroundTruth({"strecha", (dir_ / "missing").string()}, "img");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("missing' does not exist"), std::string::npos);
  }
  try {
    LoadGroundTruth({"colmap", (dir_ / "nomodel").string()}, "img");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nomodel"), std::string::npos);
  }
}

TEST_F(PipelineTest, GroundTruthWithoutItsImageIsLeftOut) {
  Write("images/a.png", "x");
  Write("images/c.png", "x");
  std::vector<SceneCamera> cameras(3);
  cameras[0].name = "a.png";
  cameras[1].name = "b.png";
  cameras[2].name = "c.png";
  const auto kept = CamerasWithImages(cameras, (dir_ / "images").string());
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].name, "a.png");
  EXPECT_EQ(kept[1].name, "c.png");
  try {
    CamerasWithImages(cameras, (dir_ / "nowhere").string());
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("none of the 3 ground-truth cameras"), std::string::npos);
  }
}

TEST_F(PipelineTest, SiblingToolsAreFoundInTheBuildTreeThenBesideThenOnPath) {
  const std::string self = Write("build/reconstruction/loflat_reconstruct", "", true);
  EXPECT_EQ(FindSiblingTool("no_such_tool_xyz", "plugin", self), "");
  const std::string beside = Write("build/reconstruction/tool_a", "#!/bin/sh\n", true);
  EXPECT_EQ(FindSiblingTool("tool_a", "plugin", self), beside);
  const std::string in_tree = Write("build/plugin/tool_a", "#!/bin/sh\n", true);
  EXPECT_EQ(FindSiblingTool("tool_a", "plugin", self), in_tree);
  Write("build/matcher/not_executable", "", false);
  EXPECT_EQ(FindSiblingTool("not_executable", "matcher", self), "");
  EXPECT_EQ(FindSiblingTool("sh", "plugin", self), "sh");  // PATH
  EXPECT_FALSE(SelfExecutable().empty());
}

TEST_F(PipelineTest, RunStepTimesLogsAndReportsFailures) {
  const std::string log = (dir_ / "step.log").string();
  std::ostringstream progress;
  const StageTime ok =
      RunStep("t", "sleepy", {"sh", "-c", "echo first line; sleep 0.5; echo last line"}, log,
              progress, 0.1);
  EXPECT_EQ(ok.name, "sleepy");
  EXPECT_EQ(ok.exit_code, 0);
  EXPECT_GE(ok.seconds, 0.45);
  EXPECT_NE(progress.str().find("[t] sleepy ..."), std::string::npos);
  EXPECT_NE(progress.str().find("elapsed"), std::string::npos);
  EXPECT_NE(progress.str().find("[t] sleepy done in"), std::string::npos);
  const StageTime failed = RunStep("t", "bad", {"sh", "-c", "echo oops; exit 3"}, log, progress);
  EXPECT_EQ(failed.exit_code, 3);
  EXPECT_NE(progress.str().find("[t] bad failed (exit 3)"), std::string::npos);
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("last line"), std::string::npos);
  EXPECT_NE(text.find("oops"), std::string::npos);
  EXPECT_THROW(RunStep("t", "x", {(dir_ / "nothing").string()}, log, progress), std::runtime_error);
  // Heartbeats of a silent step do not quote the earlier steps' output in the shared log.
  std::ostringstream quiet;
  EXPECT_EQ(RunStep("t", "quiet", {"sh", "-c", "sleep 0.4"}, log, quiet, 0.1).exit_code, 0);
  EXPECT_NE(quiet.str().find("elapsed"), std::string::npos);
  EXPECT_EQ(quiet.str().find("oops"), std::string::npos) << quiet.str();
  EXPECT_EQ(quiet.str().find("[exit"), std::string::npos) << quiet.str();
}

TEST_F(PipelineTest, UnknownMatcherIsRejected) {
  std::ostringstream progress;
  EXPECT_THROW(RunMatcherPipeline("orb", {}, dir_.string(), (dir_ / "w").string(), progress),
               std::invalid_argument);
}

TEST_F(PipelineTest, CountsDatabaseImagesReadOnly) {
  EXPECT_EQ(CountDatabaseImages((dir_ / "none.db").string()), 0);
  const std::string path = (dir_ / "db.db").string();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "CREATE TABLE images (image_id INTEGER PRIMARY KEY, name TEXT);"
                         "INSERT INTO images(name) VALUES ('a'), ('b'), ('c');",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  EXPECT_EQ(CountDatabaseImages(path), 3);
  EXPECT_EQ(CountVerifiedPairs(path), 0);  // no two_view_geometries table
  db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "CREATE TABLE two_view_geometries (pair_id INTEGER, rows INTEGER);"
                         "INSERT INTO two_view_geometries VALUES (1, 40), (2, 0), (3, 15);",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  EXPECT_EQ(CountVerifiedPairs(path), 2);
  Write("bad.db", "");
  EXPECT_THROW(CountDatabaseImages((dir_ / "bad.db").string()), std::runtime_error);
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

namespace loflat {
namespace {

TEST(AutoRefineRadiusTest, FollowsTheMatchingDownscale) {
  ColmapModel model;
  const auto add_camera = [&](uint32_t id, uint64_t w, uint64_t h) {
    ModelCamera camera;
    camera.camera_id = id;
    camera.width = w;
    camera.height = h;
    model.cameras[id] = camera;
  };
  add_camera(1, 3072, 2048);  // Strecha photos matched at 840: s = 3.66, 1.5 s = 5.49
  EXPECT_EQ(AutoRefineRadius(model, 840), 5);
  EXPECT_EQ(AutoRefineRadius(model, 3072), 2);  // matched at full size: 1.5 -> the floor of 2
  add_camera(2, 2048, 6000);                    // the largest side of any camera counts
  EXPECT_EQ(AutoRefineRadius(model, 1000), 9);
  EXPECT_EQ(AutoRefineRadius(model, 100), 16);  // capped
  ColmapModel small;
  small.cameras[1].width = 640;
  small.cameras[1].height = 480;
  EXPECT_EQ(AutoRefineRadius(small, 840), 2);  // upscaled matching
  EXPECT_THROW(AutoRefineRadius(small, 0), std::invalid_argument);
}

}  // namespace
}  // namespace loflat
