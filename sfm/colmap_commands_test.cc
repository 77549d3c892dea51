#include "sfm/colmap_commands.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "common/subprocess.h"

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

}  // namespace
}  // namespace loflat
