#include "sfm/reconstruction_report.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "colmap/colmap_database.h"
#include "sfm/report_plots.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Five cameras on an arc of radius 6 around the origin, looking at it.
std::vector<SceneCamera> ArcCameras() {
  std::vector<SceneCamera> cameras;
  for (int i = 0; i < 5; ++i) {
    SceneCamera c;
    c.name = "img_" + std::to_string(i) + ".png";
    c.K << 800, 0, 319.5, 0, 800, 239.5, 0, 0, 1;
    c.width = 640, c.height = 480;
    const double angle = (i - 2) * 0.25;
    const Eigen::Vector3d centre(6 * std::sin(angle), 0.3 * i, -6 * std::cos(angle));
    // Optical axis towards the origin, x roughly horizontal.
    const Eigen::Vector3d z = (-centre).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    const Eigen::Vector3d y = z.cross(x);
    c.R.row(0) = x.transpose();
    c.R.row(1) = y.transpose();
    c.R.row(2) = z.transpose();
    c.t = -c.R * centre;
    cameras.push_back(c);
  }
  return cameras;
}

// The GT cameras `keep` in a world x' = s Q x + u, with 30 points seen by all of them.
ColmapModel SimilarModel(const std::vector<SceneCamera>& gt, const std::vector<int>& keep) {
  const double s = 0.37;
  const Eigen::Matrix3d Q =
      Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.2, 1, -0.4).normalized()).toRotationMatrix();
  const Eigen::Vector3d u(3, -1, 7);
  std::vector<SceneCamera> moved;
  for (const int i : keep) {
    SceneCamera c = gt[i];
    c.R = gt[i].R * Q.transpose();
    c.t = s * gt[i].t - c.R * u;
    moved.push_back(c);
  }
  ColmapModel model = ModelFromSceneCameras(moved);
  std::vector<uint32_t> image_ids;
  for (auto& [id, image] : model.images) {
    image.name = moved[id - 1].name;
    image_ids.push_back(id);
  }
  for (uint64_t p = 1; p <= 30; ++p) {
    const Eigen::Vector3d x_gt(std::sin(p * 1.7), std::cos(p * 0.9), 0.5 * std::sin(p * 2.3));
    ModelPoint3D point;
    point.id = p;
    point.xyz = s * (Q * x_gt) + u;
    point.error = 0.25 + 0.01 * static_cast<double>(p);
    for (const uint32_t id : image_ids) {
      ModelImage& image = model.images[id];
      const Eigen::Vector3d x_cam = image.R() * point.xyz + image.t;
      image.points2D.push_back(ProjectToPixel(model.cameras[image.camera_id], x_cam));
      image.point3D_ids.push_back(p);
      point.track.emplace_back(id, static_cast<uint32_t>(image.points2D.size() - 1));
    }
    model.points[p] = point;
  }
  return model;
}

class ReportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("loflat_report_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    gt_ = ArcCameras();
  }
  void TearDown() override { fs::remove_all(dir_); }

  // A run of `matcher` whose sparse/0 holds a 3-image model and sparse/1 the 4-image one.
  PipelineRun RunWithTwoModels() {
    PipelineRun run;
    run.matcher = "sift";
    run.workspace = (dir_ / "sift").string();
    run.sparse_dir = (dir_ / "sift" / "sparse").string();
    run.log_path = (dir_ / "sift" / "colmap.log").string();
    run.database_images = 5;
    run.verified_pairs = 7;
    run.stages = {{"feature_extractor", 2.5, 0}, {"sift_matcher", 3.25, 0}, {"mapper", 75.0, 0}};
    WriteColmapModelBinary(SimilarModel(gt_, {0, 1, 2}), run.sparse_dir + "/0");
    WriteColmapModelBinary(SimilarModel(gt_, {0, 1, 2, 4}), run.sparse_dir + "/1");
    run.model_dirs = ListModels(run.sparse_dir);
    return run;
  }

  fs::path dir_;
  std::vector<SceneCamera> gt_;
};

TEST_F(ReportTest, MatcherReportScoresTheLargestModel) {
  const PipelineRun run = RunWithTwoModels();
  const MatcherReport m = MakeMatcherReport(run, &gt_);
  EXPECT_EQ(m.model_path, run.sparse_dir + "/1");
  EXPECT_EQ(m.num_models, 2);
  EXPECT_EQ(m.total_images, 5);
  EXPECT_EQ(m.statistics.registered_images, 4);
  EXPECT_EQ(m.statistics.points, 30);
  EXPECT_EQ(m.statistics.observations, 120);
  EXPECT_DOUBLE_EQ(m.statistics.mean_track_length, 4.0);
  EXPECT_DOUBLE_EQ(m.statistics.mean_observations_per_image, 30.0);
  EXPECT_NEAR(m.statistics.mean_reprojection_error, 0.25 + 0.01 * 15.5, 1e-12);
  ASSERT_EQ(m.warnings.size(), 1u);  // two models
  EXPECT_NE(m.warnings[0].find("2 models"), std::string::npos);

  ASSERT_TRUE(m.has_ground_truth);
  const ModelEvaluation& e = m.evaluation;
  EXPECT_EQ(e.registered, 4);
  EXPECT_TRUE(e.aligned);
  EXPECT_NEAR(e.alignment.sim3.s, 1 / 0.37, 1e-6);
  EXPECT_LT(e.median_rotation_error, 1e-6);
  EXPECT_LT(e.median_centre_error, 1e-6);
  EXPECT_TRUE(std::isinf(e.rotation_errors[3]));
  // 10 pairs, 4 of them with the unregistered image 3, the rest exact: AUC = 6/10 everywhere.
  ASSERT_EQ(e.pair_errors.size(), 10u);
  for (const double auc : e.auc) EXPECT_NEAR(auc, 0.6, 1e-6);
}

TEST_F(ReportTest, JsonAndMarkdownCarryTheEvaluationNumbers) {
  ReconstructionReport report;
  report.image_path = "imgs";
  report.workspace = dir_.string();
  report.gt_spec = "strecha:gt";
  report.gt_images = 5;
  report.matchers.push_back(MakeMatcherReport(RunWithTwoModels(), &gt_));
  PipelineRun failed;
  failed.matcher = "loflat";
  failed.workspace = (dir_ / "loflat").string();
  failed.log_path = failed.workspace + "/colmap.log";
  failed.failed_step = "loflat_colmap_match";
  failed.stages = {{"loflat_colmap_match", 1.0, 1}};
  report.matchers.push_back(MakeMatcherReport(failed, &gt_));
  report.plots = {"pose_error_curves.png"};
  WriteReportFiles(report, dir_.string());

  std::ifstream json_file(dir_ / "report.json");
  const json j = json::parse(json_file);
  EXPECT_EQ(j["gt_images"], 5);
  ASSERT_EQ(j["matchers"].size(), 2u);
  const json& sift = j["matchers"][0];
  const MatcherReport& m = report.matchers[0];
  EXPECT_EQ(sift["matcher"], "sift");
  EXPECT_EQ(sift["registered_images"], 4);
  EXPECT_EQ(sift["total_images"], 5);
  EXPECT_EQ(sift["models"], 2);
  EXPECT_EQ(sift["verified_pairs"], 7);
  EXPECT_EQ(sift["points"], 30);
  EXPECT_DOUBLE_EQ(sift["mean_track_length"].get<double>(), 4.0);
  EXPECT_DOUBLE_EQ(sift["mean_reprojection_error"].get<double>(),
                   m.statistics.mean_reprojection_error);
  EXPECT_DOUBLE_EQ(sift["mean_observations_per_image"].get<double>(), 30.0);
  EXPECT_TRUE(sift["failed_step"].is_null());
  ASSERT_EQ(sift["stages"].size(), 3u);
  EXPECT_EQ(sift["stages"][2]["name"], "mapper");
  EXPECT_DOUBLE_EQ(sift["stages"][1]["seconds"].get<double>(), 3.25);
  EXPECT_DOUBLE_EQ(sift["total_seconds"].get<double>(), 80.75);
  const json& g = sift["ground_truth"];
  EXPECT_EQ(g["registered"], 4);
  EXPECT_EQ(g["gt_images"], 5);
  EXPECT_EQ(g["aligned"], true);
  EXPECT_EQ(g["pairs"], 10);
  EXPECT_EQ(g["pairs_with_pose"], 6);
  EXPECT_DOUBLE_EQ(g["median_rotation_error_deg"].get<double>(),
                   m.evaluation.median_rotation_error);
  for (const char* key : {"1", "3", "5", "10", "20"}) {
    EXPECT_NEAR(g["auc"][key].get<double>(), 0.6, 1e-6) << key;
  }
  EXPECT_EQ(g["images"][3]["registered"], false);
  EXPECT_TRUE(g["images"][3]["rotation_error_deg"].is_null());  // infinity -> null
  EXPECT_EQ(g["images"][4]["name"], "img_4.png");

  const json& loflat = j["matchers"][1];
  EXPECT_EQ(loflat["registered_images"], 0);
  EXPECT_EQ(loflat["total_images"], 5);  // no database: the GT's count
  EXPECT_EQ(loflat["failed_step"], "loflat_colmap_match");
  EXPECT_TRUE(loflat["ground_truth"]["median_rotation_error_deg"].is_null());
  EXPECT_EQ(loflat["ground_truth"]["auc"]["5"], 0.0);
  ASSERT_EQ(loflat["warnings"].size(), 1u);

  std::ifstream md_file(dir_ / "report.md");
  const std::string md((std::istreambuf_iterator<char>(md_file)), std::istreambuf_iterator<char>());
  for (const char* expected :
       {"| | sift | loflat |", "| registered / total images | 4 / 5 | 0 / 5 |",
        "| models | 2 | 0 |", "| 3D points | 30 | 0 |", "| mean track length | 4.00 | n/a |",
        "| observations per image | 30.0 | n/a |", "| verified image pairs | 7 | 0 |",
        "| registered GT images | 4 / 5 | 0 / 5 |", "| AUC@1 deg (%) | 60.0 | 0.0 |",
        "| AUC@20 deg (%) | 60.0 | 0.0 |", "| median rotation error (deg) | 0.000 | n/a |",
        "| time: mapper | 1:15 min | - |\n| time: total",
        "| time: loflat_colmap_match | - | 1.0 s (exit 1) |", "| time: total | 1:20 min | 1.0 s |",
        "- loflat: loflat_colmap_match failed",
        "![pose_error_curves.png](pose_error_curves.png)"}) {
    EXPECT_NE(md.find(expected), std::string::npos) << expected << "\n" << md;
  }
  char reprojection[64];
  std::snprintf(reprojection, sizeof(reprojection), "| mean reprojection error (px) | %.3f |",
                m.statistics.mean_reprojection_error);
  EXPECT_NE(md.find(reprojection), std::string::npos) << md;
}

TEST_F(ReportTest, RefinedEntryScoresTheRefinedModelAndKeepsTheUnrefinedOne) {
  PipelineRun run = RunWithTwoModels();
  run.matcher = "loflat";
  MatcherReport unrefined = MakeMatcherReport(run, &gt_);
  // As RefineModel leaves it: the mapper's sparse/1 moved aside, a 5-image model in its place.
  RefinementRun refinement;
  refinement.model_dir = run.sparse_dir + "/1";
  refinement.unrefined_dir = run.sparse_dir + "/1_unrefined";
  fs::rename(refinement.model_dir, refinement.unrefined_dir);
  WriteColmapModelBinary(SimilarModel(gt_, {0, 1, 2, 3, 4}), refinement.model_dir);
  refinement.stages = {
      {"track_refinement", 1.5, 0}, {"point_triangulator", 2.0, 0}, {"bundle_adjuster", 4.0, 0}};
  refinement.tracks.observations = 120;
  refinement.tracks.references = 30;
  refinement.tracks.observations_moved = 77;
  refinement.tracks.mean_shift_px = 0.625;
  refinement.keypoint_rows_rewritten = 4;
  const MatcherReport refined = MakeRefinedReport(unrefined, refinement, &gt_);
  EXPECT_EQ(refined.matcher, "loflat+refine");
  EXPECT_EQ(unrefined.model_path, refinement.unrefined_dir);
  EXPECT_EQ(unrefined.statistics.registered_images, 4);
  EXPECT_EQ(refined.statistics.registered_images, 5);
  EXPECT_EQ(refined.evaluation.registered, 5);
  EXPECT_NEAR(refined.evaluation.auc[0], 1.0, 1e-6);
  ASSERT_EQ(refined.stages.size(), 6u);
  EXPECT_EQ(refined.stages[5].name, "bundle_adjuster");

  ReconstructionReport report;
  report.matchers = {unrefined, refined};
  const json j = json::parse(ReportJson(report));
  EXPECT_FALSE(j["matchers"][0].contains("refinement"));
  const json& r = j["matchers"][1]["refinement"];
  EXPECT_EQ(r["refined_from"], "loflat");
  EXPECT_EQ(r["observations_moved"], 77);
  EXPECT_DOUBLE_EQ(r["mean_shift_px"].get<double>(), 0.625);
  EXPECT_EQ(r["unrefined_model"], refinement.unrefined_dir);
  EXPECT_DOUBLE_EQ(j["matchers"][1]["total_seconds"].get<double>(), 2.5 + 3.25 + 75 + 7.5);
  const std::string md = ReportMarkdown(report);
  EXPECT_NE(md.find("| | loflat | loflat+refine |"), std::string::npos) << md;
  EXPECT_NE(md.find("| time: point_triangulator | - | 2.0 s |"), std::string::npos) << md;
  EXPECT_NE(md.find("moved 77/90 observations"), std::string::npos) << md;
}

// The database the model was mapped from: its cameras, images, keypoints (the points2D) and a
// verified geometry of every pair whose inliers are the shared points.
void WriteDatabaseOf(const ColmapModel& model, const std::string& path) {
  ColmapDatabase db = ColmapDatabase::Open(path, true);
  for (const auto& [id, c] : model.cameras) {
    CameraRow camera;
    camera.camera_id = c.camera_id;
    camera.model_id = c.model_id;
    camera.width = c.width, camera.height = c.height;
    camera.params = c.params;
    db.AddCamera(camera);
  }
  for (const auto& [id, image] : model.images) {
    db.AddImage({id, image.name, image.camera_id});
    Keypoints2D keypoints;
    for (const Eigen::Vector2d& p : image.points2D) {
      keypoints.push_back({static_cast<float>(p.x()), static_cast<float>(p.y())});
    }
    db.WriteKeypoints(id, keypoints);
  }
  for (const auto& [a, image_a] : model.images) {
    for (const auto& [b, image_b] : model.images) {
      if (b <= a) continue;
      TwoViewGeometryRow geometry;
      geometry.config = 2;
      for (uint32_t k = 0; k < image_a.points2D.size(); ++k) geometry.inliers.push_back({k, k});
      db.WriteTwoViewGeometry(a, b, geometry);
    }
  }
}

TEST_F(ReportTest, CamerasTheMatchesContradictAreNamed) {
  PipelineRun run = RunWithTwoModels();
  run.database_path = (dir_ / "database.db").string();
  ColmapModel model = ReadColmapModel(run.sparse_dir + "/1");
  WriteDatabaseOf(model, run.database_path);
  const MatcherReport right = MakeMatcherReport(run, &gt_);
  ASSERT_EQ(right.camera_support.size(), 4u);
  for (const CameraSupport& s : right.camera_support) EXPECT_EQ(s.agreeing_pairs, 3);
  EXPECT_TRUE(right.doubted_cameras.empty());

  // The mapper's model with one camera turned 15 degrees about its centre.
  ModelImage& wrong = model.images.rbegin()->second;
  const Eigen::Vector3d centre = wrong.Centre();
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.26, Eigen::Vector3d::UnitY()) * wrong.R();
  wrong.q = Eigen::Quaterniond(R);
  wrong.t = -R * centre;
  WriteColmapModelBinary(model, run.sparse_dir + "/1");
  const MatcherReport doubted = MakeMatcherReport(run, &gt_);
  EXPECT_EQ(doubted.doubted_cameras, std::vector<std::string>{wrong.name});
  ReconstructionReport report;
  report.matchers = {doubted};
  const json j = json::parse(ReportJson(report));
  EXPECT_EQ(j["matchers"][0]["doubted_cameras"][0], wrong.name);
  EXPECT_EQ(j["matchers"][0]["camera_support"].size(), 4u);
  const std::string md = ReportMarkdown(report);
  EXPECT_NE(md.find("| cameras contradicted by their matches | 1 |"), std::string::npos) << md;
  const size_t named = md.find("contradicted by most of their verified matches: " + wrong.name);
  ASSERT_NE(named, std::string::npos) << md;
  EXPECT_NE(md.find("% of 90 matches in 3 pairs agree)", named), std::string::npos) << md;
}

TEST_F(ReportTest, WithoutGroundTruthThereAreNoGroundTruthFigures) {
  ReconstructionReport report;
  report.matchers.push_back(MakeMatcherReport(RunWithTwoModels(), nullptr));
  EXPECT_FALSE(report.matchers[0].has_ground_truth);
  const json j = json::parse(ReportJson(report));
  EXPECT_FALSE(j["matchers"][0].contains("ground_truth"));
  EXPECT_TRUE(j["ground_truth"].is_null());
  EXPECT_EQ(ReportMarkdown(report).find("AUC@"), std::string::npos);
}

TEST(ReportPlots, RecallCountsFailuresInTheTotal) {
  const std::vector<double> errors = {0.5, 1.0, kInf, 3.0};
  EXPECT_DOUBLE_EQ(RecallAt(errors, 0.4), 0.0);
  EXPECT_DOUBLE_EQ(RecallAt(errors, 1.0), 0.5);
  EXPECT_DOUBLE_EQ(RecallAt(errors, 100.0), 0.75);
  EXPECT_DOUBLE_EQ(RecallAt({}, 1.0), 0.0);
}

bool Near(const cv::Vec3b& pixel, const cv::Scalar& colour, int tolerance) {
  for (int c = 0; c < 3; ++c) {
    if (std::abs(pixel[c] - static_cast<int>(colour[c])) > tolerance) return false;
  }
  return true;
}

TEST(ReportPlots, ErrorCurvesArePlottedWhereTheRecallIs) {
  // Curve 0 recalls everything from 0.5 deg, curve 1 nothing: at 10 deg (the middle of the
  // plot's x range) they lie on the top and bottom edges of the plot rectangle.
  const cv::Mat image =
      DrawErrorCurves({{"all", {0.5, 0.5, 0.5}}, {"none", {kInf, kInf}}}, 20.0, {720, 480});
  ASSERT_EQ(image.size(), cv::Size(720, 480));
  // Plot rectangle: x 60..700, y 30..430.
  EXPECT_TRUE(Near(image.at<cv::Vec3b>(30, 380), PlotColour(0), 60));
  EXPECT_TRUE(Near(image.at<cv::Vec3b>(430, 380), PlotColour(1), 60));
  EXPECT_FALSE(Near(image.at<cv::Vec3b>(230, 380), PlotColour(0), 60));
  EXPECT_THROW(DrawErrorCurves({}, 0.0), std::invalid_argument);
}

TEST_F(ReportTest, TopViewFrameFindsTheVerticalFromTheCameras) {
  // ArcCameras look horizontally with image-down along world +y: the x-z plane.
  const Eigen::Matrix3d frame = TopViewFrame(gt_);
  EXPECT_LT((frame * frame.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_NEAR(std::abs(frame.determinant()), 1.0, 1e-12);
  EXPECT_LT((frame.row(0).transpose() - Eigen::Vector3d::UnitX()).norm(), 0.05);
  EXPECT_LT(std::abs(frame.row(0).dot(frame.row(1))), 1e-12);  // right is horizontal
  EXPECT_GT(frame.row(1).dot(-Eigen::Vector3d::UnitY()), 0.99);
  EXPECT_GT(frame.row(2).dot(Eigen::Vector3d::UnitZ()), 0.99);
  // The same cameras in a world whose z axis points up (x' = W x).
  const Eigen::Matrix3d W =
      Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  std::vector<SceneCamera> z_up = gt_;
  for (SceneCamera& c : z_up) c.R = c.R * W.transpose();
  const Eigen::Matrix3d frame_z = TopViewFrame(z_up);
  EXPECT_GT(frame_z.row(1).dot(Eigen::Vector3d::UnitZ()), 0.99);
  EXPECT_LT((frame_z * W - frame).norm(), 1e-9);  // the same picture
}

TEST_F(ReportTest, TopViewDrawsAlignedCamerasOnlyWithAnAlignment) {
  const ColmapModel model = SimilarModel(gt_, {0, 1, 2, 3, 4});
  const ModelEvaluation aligned = EvaluateModel(model, gt_);
  ASSERT_TRUE(aligned.aligned);
  const cv::Scalar colour = PlotColour(0);
  const auto count_below_header = [&](const cv::Mat& image, const cv::Scalar& c) {
    int count = 0;
    for (int y = 50; y < image.rows; ++y) {
      for (int x = 0; x < image.cols; ++x) count += Near(image.at<cv::Vec3b>(y, x), c, 0);
    }
    return count;
  };
  const cv::Mat with = DrawTopView(gt_, model, aligned, "sift", colour);
  EXPECT_GT(count_below_header(with, colour), 5 * 9);  // five filled dots and strokes
  const std::string png = (dir_ / "top.png").string();
  WritePng(with, png);
  EXPECT_GT(fs::file_size(png), 1000u);
  EXPECT_EQ(cv::imread(png).size(), with.size());

  const ModelEvaluation none = EvaluateModel(ColmapModel{}, gt_);
  const cv::Mat without = DrawTopView(gt_, ColmapModel{}, none, "loflat", colour);
  EXPECT_EQ(count_below_header(without, colour), 0);
  EXPECT_GT(count_below_header(without, cv::Scalar(40, 160, 40)), 5 * 9);  // the GT's green
  EXPECT_THROW(WritePng(with, (dir_ / "no_dir" / "x.png").string()), std::runtime_error);
}

}  // namespace
}  // namespace loflat
