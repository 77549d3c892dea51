#include "sfm/colmap_commands.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include <algorithm>
#include <cstdlib>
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

TEST(ColmapCommands, ShortDenseTracksKeepTwoViewTracksAndTheOthersKeepTheDefaults) {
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
  EXPECT_EQ(sift.size() + DenseMapperOptions(MatchKind::kDense).size(), dense.size());
  // Anchored tracks are long: COLMAP's own options, as for SIFT.
  const auto anchored = MapperCommand(settings, MatchKind::kAnchoredDense, "db", "img", "out");
  EXPECT_EQ(anchored, sift);
  EXPECT_TRUE(DenseMapperOptions(MatchKind::kSift).empty());
}

TEST(ColmapCommands, MatchKindFollowsTheMatcherAndItsOrders) {
  LoflatMatchSettings loflat;
  EXPECT_EQ(MatchKindOf("sift", loflat), MatchKind::kSift);
  EXPECT_EQ(MatchKindOf("loflat", loflat), MatchKind::kAnchoredDense);  // the default
  loflat.bidirectional = false;
  EXPECT_EQ(MatchKindOf("loflat", loflat), MatchKind::kDense);
  EXPECT_EQ(MatchKindOf("sift", loflat), MatchKind::kSift);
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
  EXPECT_EQ(clear.size() + DenseMapperOptions(MatchKind::kDense).size(), keep.size());
}

TEST(ColmapCommands, ImageDeleterTakesTheModelAndTheNames) {
  ColmapSettings settings;
  settings.colmap = "/opt/colmap";
  EXPECT_EQ(ImageDeleterCommand(settings, "in", "out", "names.txt"),
            (std::vector<std::string>{"/opt/colmap", "image_deleter", "--input_path", "in",
                                      "--output_path", "out", "--image_names_path", "names.txt"}));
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
  EXPECT_EQ(argv,
            (std::vector<std::string>{"/b/loflat_colmap_match", "db", "--image_path", "img",
                                      "--camera_model", "SIMPLE_RADIAL", "--anchor_stride", "2"}));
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
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--no_turn_search"), 0);
  matcher.refine_matches = false;
  matcher.turn_search = false;
  matcher.bidirectional = false;
  matcher.anchor_stride = 1;
  argv = LoflatMatchCommand(matcher, settings, "db", "img");
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--no_refine"), 1);
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--no_turn_search"), 1);
  EXPECT_EQ(std::count(argv.begin(), argv.end(), "--no_bidirectional"), 1);
  EXPECT_TRUE(Contains(argv, "--anchor_stride", "1"));
}

TEST(ColmapCommands, OptionNamesFollowTheRelease) {
  struct Case {
    std::optional<ColmapRelease> release;
    const char* extraction_gpu;
    const char* matching_threads;
    const char* refine_poses;
  };
  const Case cases[] = {
      {std::nullopt, "--SiftExtraction.use_gpu", "--SiftMatching.num_threads",
       "--BundleAdjustment.refine_extrinsics"},
      {ColmapRelease{3, 8, -1}, "--SiftExtraction.use_gpu", "--SiftMatching.num_threads",
       "--BundleAdjustment.refine_extrinsics"},
      {ColmapRelease{3, 11, 1}, "--SiftExtraction.use_gpu", "--SiftMatching.num_threads",
       "--BundleAdjustment.refine_extrinsics"},
      {ColmapRelease{3, 12, 6}, "--SiftExtraction.use_gpu", "--SiftMatching.num_threads",
       "--BundleAdjustment.refine_rig_from_world"},
      {ColmapRelease{3, 13, 0}, "--FeatureExtraction.use_gpu", "--FeatureMatching.num_threads",
       "--BundleAdjustment.refine_rig_from_world"},
      {ColmapRelease{4, 1, 1}, "--FeatureExtraction.use_gpu", "--FeatureMatching.num_threads",
       "--BundleAdjustment.refine_rig_from_world"},
  };
  for (const Case& c : cases) {
    const std::string which = c.release ? c.release->ToString() : "unknown";
    ColmapSettings settings;
    settings.release = c.release;
    settings.threads = 2;
    const ColmapOptionNames names = OptionNamesFor(c.release);
    EXPECT_EQ(names.extraction_use_gpu, c.extraction_gpu) << which;
    EXPECT_EQ(names.matching_num_threads, c.matching_threads) << which;
    EXPECT_EQ(names.refine_poses, c.refine_poses) << which;
    const bool renamed = std::string(c.extraction_gpu) == "--FeatureExtraction.use_gpu";
    const auto extract = FeatureExtractorCommand(settings, "db", "img");
    EXPECT_TRUE(Contains(extract, c.extraction_gpu, "0")) << which;
    EXPECT_TRUE(Contains(
        extract, renamed ? "--FeatureExtraction.num_threads" : "--SiftExtraction.num_threads", "2"))
        << which;
    for (const char* spec : {"exhaustive", "sequential:3", "file:p.txt"}) {
      const auto match = SiftMatcherCommand(settings, "db", spec);
      EXPECT_TRUE(
          Contains(match, renamed ? "--FeatureMatching.use_gpu" : "--SiftMatching.use_gpu", "0"))
          << which << " " << spec;
      EXPECT_TRUE(Contains(match, c.matching_threads, "2")) << which << " " << spec;
      EXPECT_EQ(std::count(match.begin(), match.end(),
                           renamed ? "--SiftMatching.use_gpu" : "--FeatureMatching.use_gpu"),
                0)
          << which;
    }
    EXPECT_TRUE(Contains(BundleAdjusterCommand(settings, "in", "out"), c.refine_poses, "1"))
        << which;
  }
}

TEST(ColmapCommands, LoflatMatcherCreatesTheDatabaseOfTheDriversColmap) {
  const LoflatMatchSettings matcher;
  ColmapSettings settings;
  const auto version = [&](std::optional<ColmapRelease> release) {
    settings.release = release;
    const auto argv = LoflatMatchCommand(matcher, settings, "db", "img");
    const auto it = std::find(argv.begin(), argv.end(), "--colmap_version");
    return it == argv.end() || it + 1 == argv.end() ? std::string("none") : *(it + 1);
  };
  EXPECT_EQ(version(std::nullopt), "none");
  EXPECT_EQ(version(ColmapRelease{3, 8, -1}), "3.8");
  EXPECT_EQ(version(ColmapRelease{3, 12, 6}), "3.12.6");
  EXPECT_EQ(version(ColmapRelease{4, 1, 1}), "3.13");  // newest supported schema
  EXPECT_EQ(version(ColmapRelease{3, 7, -1}), "none");
}

// Every option the builders pass is one that the COLMAP binary they are for knows: the installed
// colmap, and the newer one that LOFLAT_COLMAP_NEW names (scripts/build_colmap.sh).
TEST(ColmapCommands, EveryOptionIsKnownToTheColmapItIsFor) {
  std::vector<std::string> binaries;
  if (ProgramExists("colmap")) binaries.push_back("colmap");
  const char* newer = std::getenv("LOFLAT_COLMAP_NEW");
  if (newer != nullptr && *newer != 0) binaries.push_back(newer);
  if (binaries.empty()) GTEST_SKIP() << "no colmap on PATH and LOFLAT_COLMAP_NEW is not set";
  const fs::path dir =
      fs::temp_directory_path() / ("loflat_all_cmds_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  for (const std::string& binary : binaries) {
    ColmapSettings settings;
    settings.colmap = binary;
    std::string why;
    settings.release = QueryColmapRelease(binary, &why);
    ASSERT_TRUE(settings.release) << binary << ": " << why;
    settings.threads = 2;
    const std::vector<std::vector<std::string>> commands = {
        FeatureExtractorCommand(settings, "db", "img"),
        SiftMatcherCommand(settings, "db", "exhaustive"),
        SiftMatcherCommand(settings, "db", "sequential:3"),
        SiftMatcherCommand(settings, "db", "file:p.txt"),
        MapperCommand(settings, MatchKind::kDense, "db", "img", "out"),
        MapperCommand(settings, MatchKind::kAnchoredDense, "db", "img", "out"),
        PointTriangulatorCommand(settings, MatchKind::kDense, "db", "img", "in", "out", true),
        PointTriangulatorCommand(settings, MatchKind::kAnchoredDense, "db", "img", "in", "out",
                                 true),
        BundleAdjusterCommand(settings, "in", "out"),
        ImageDeleterCommand(settings, "in", "out", "names.txt")};
    for (std::vector<std::string> argv : commands) {
      argv.push_back("-h");
      const std::string log = (dir / "help.log").string();
      fs::remove(log);
      const ProcessResult result = RunProcess(argv, log);
      std::ifstream in(log);
      const std::string text((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
      const std::string which = binary + " " + settings.release->ToString() + " " + argv[1];
      EXPECT_EQ(result.exit_code, 0) << which << ": " << text;
      for (const std::string& arg : argv) {
        if (arg.rfind("--", 0) == 0)
          EXPECT_NE(text.find(arg + " "), std::string::npos) << which << arg;
      }
    }
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace loflat
