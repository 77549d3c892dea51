#include "sfm/reconstruction_run.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <sstream>

#include "common/subprocess.h"
#include "sfm/pipeline_test_fixture.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

std::string ReadText(const fs::path& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

std::string MessageOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no exception)";
}

class ReconstructionRunTest : public PipelineTest {
 protected:
  // A stand-in for colmap that records its subcommands in calls.txt and exits with
  // `feature_exit` for feature_extractor, 0 otherwise (the mapper leaves no model).
  std::string FakeColmap(int feature_exit) {
    return Write("bin/colmap",
                 "#!/bin/sh\necho \"$1\" >> " + (dir_ / "calls.txt").string() +
                     "\nif [ \"$1\" = feature_extractor ]; then exit " +
                     std::to_string(feature_exit) + "; fi\nexit 0\n",
                 true);
  }
  ReconstructionRequest SiftRequest(int feature_exit) {
    ReconstructionRequest request;
    Write("images/a.png", "x");
    request.image_path = (dir_ / "images").string();
    request.workspace = (dir_ / "w").string();
    request.matchers = {"sift"};
    request.pipeline.colmap.colmap = FakeColmap(feature_exit);
    request.pipeline.heartbeat_s = 30;
    return request;
  }
};

TEST_F(ReconstructionRunTest, ToolsAreTheGivenOnesOrFoundBesideTheExecutable) {
  const std::string self = Write("bin/loflat_reconstruct", "", true);
  const std::string beside = Write("bin/loflat_colmap_match", "#!/bin/sh\n", true);
  EXPECT_EQ(ResolveTool(std::nullopt, "match_tool", "loflat_colmap_match", self), beside);
  EXPECT_EQ(ResolveTool(std::string("/bin/sh"), "match_tool", "loflat_colmap_match", self),
            "/bin/sh");
  EXPECT_EQ(MessageOf([&] { ResolveTool((dir_ / "nothing").string(), "match_tool", "x", self); }),
            "--match_tool '" + (dir_ / "nothing").string() + "' is not an executable");
  EXPECT_EQ(MessageOf([&] { ResolveTool(std::nullopt, "render_tool", "no_such_tool_xyz", self); }),
            "no_such_tool_xyz not found next to loflat_reconstruct or on PATH; build it or pass "
            "--render_tool PATH");
}

TEST_F(ReconstructionRunTest, PreparationNamesWhatIsMissing) {
  ReconstructionRequest request = SiftRequest(0);
  GivenTools tools;
  EXPECT_NO_THROW(PrepareReconstruction(request, tools));
  EXPECT_TRUE(request.pipeline.loflat.tool == LoflatMatchSettings().tool);  // sift only

  request.image_path = (dir_ / "none").string();
  EXPECT_EQ(MessageOf([&] { PrepareReconstruction(request, tools); }),
            "image folder '" + (dir_ / "none").string() + "' does not exist");

  request = SiftRequest(0);
  request.matchers = {"loflat", "sift"};
  tools.match_tool = "/bin/true";
  request.pipeline.loflat.weights = (dir_ / "w.safetensors").string();
  EXPECT_EQ(MessageOf([&] { PrepareReconstruction(request, tools); }),
            "weights file '" + (dir_ / "w.safetensors").string() + "' does not exist");
  request.pipeline.loflat.weights.clear();
  PrepareReconstruction(request, tools);
  EXPECT_EQ(request.pipeline.loflat.tool, "/bin/true");

  request.pipeline.colmap.colmap = (dir_ / "no_colmap").string();
  EXPECT_NE(MessageOf([&] { PrepareReconstruction(request, tools); }).find("colmap not found"),
            std::string::npos);
}

TEST_F(ReconstructionRunTest, SummaryGivesRegistrationPointsAndAucs) {
  MatcherReport m;
  m.matcher = "loflat";
  m.statistics.registered_images = 3;
  m.total_images = 4;
  m.statistics.points = 100;
  EXPECT_EQ(MatcherSummary(m), "loflat: 3/4 images registered, 100 points");
  m.has_ground_truth = true;
  m.evaluation.auc = {0.1234, 0.5};
  m.evaluation.auc_thresholds = {1, 5};
  EXPECT_EQ(MatcherSummary(m), "loflat: 3/4 images registered, 100 points, AUC@1 12.3 AUC@5 50.0");
}

TEST_F(ReconstructionRunTest, RunWithoutModelWritesTheReportAndSucceeds) {
  std::ostringstream progress, out;
  EXPECT_EQ(RunReconstruction(SiftRequest(0), progress, out), 0) << progress.str();
  EXPECT_EQ(ReadText(dir_ / "calls.txt"), "feature_extractor\nexhaustive_matcher\nmapper\n");
  EXPECT_EQ(out.str().rfind("report: " + (dir_ / "w" / "report.md").string() + " (", 0), 0u)
      << out.str();
  EXPECT_NE(out.str().find("\nsift: 0/0 images registered, 0 points\n"), std::string::npos)
      << out.str();
  EXPECT_NE(progress.str().find("loflat_reconstruct: warning: sift: the mapper produced no model"),
            std::string::npos)
      << progress.str();
  EXPECT_TRUE(fs::is_regular_file(dir_ / "w" / "report.json"));
  EXPECT_TRUE(fs::is_regular_file(dir_ / "w" / "report.md"));
  EXPECT_FALSE(fs::exists(dir_ / "w" / "pose_error_curves.png"));  // no ground truth
}

TEST_F(ReconstructionRunTest, FailedStepIsReportedWithExitCodeOne) {
  std::ostringstream progress, out;
  EXPECT_EQ(RunReconstruction(SiftRequest(3), progress, out), 1);
  EXPECT_EQ(ReadText(dir_ / "calls.txt"), "feature_extractor\n");  // the run stops there
  EXPECT_NE(progress.str().find("loflat_reconstruct: error: sift: feature_extractor failed; see " +
                                (dir_ / "w" / "sift").string() + "/colmap.log"),
            std::string::npos)
      << progress.str();
  EXPECT_TRUE(fs::is_regular_file(dir_ / "w" / "report.md"));
}

// --slurm: the request as loflat_reconstruct --slurm 3 --threads 2 --pairs retrieval:5 --resize
// 640 --no_match_refinement --single_camera --sbatch_options '--partition=cpu --time=1:00:00'
// makes it.
ReconstructionRequest SlurmRequest(const fs::path& dir, const std::string& script) {
  ReconstructionRequest request;
  request.image_path = (dir / "photos").string();
  request.workspace = (dir / "w").string();
  request.matchers = {"loflat"};
  request.pipeline.colmap.colmap = "/opt/colmap/bin/colmap";
  request.pipeline.colmap.threads = 2;
  request.pipeline.colmap.single_camera = true;
  request.pipeline.loflat.tool = "/build/bin/loflat_colmap_match";
  request.pipeline.loflat.pairs = "retrieval:5";
  request.pipeline.loflat.resize = 640;
  request.pipeline.loflat.refine_matches = false;
  request.slurm.shards = 3;
  request.slurm.cpus = 2;
  request.slurm.sbatch_options = {"--partition=cpu", "--time=1:00:00"};
  request.slurm.submit_script = script;
  return request;
}

TEST_F(ReconstructionRunTest, SlurmCommandNamesTheWorkspaceAndTheLocalMatchOptions) {
  const std::vector<std::string> argv =
      SlurmSubmitCommand(SlurmRequest(dir_, "/src/scripts/slurm/submit_matching.sh"));
  const std::string w = (dir_ / "w" / "loflat").string();
  const std::vector<std::string> expected = {"/src/scripts/slurm/submit_matching.sh",
                                             "--database",
                                             w + "/database.db",
                                             "--image_path",
                                             (dir_ / "photos").string(),
                                             "--shard_dir",
                                             w + "/shards",
                                             "--shards",
                                             "3",
                                             "--cpus",
                                             "2",
                                             "--merge_mem_mb",
                                             "4096",
                                             "--mapper",
                                             "auto",
                                             "--sparse_dir",
                                             w + "/sparse",
                                             "--tool",
                                             "/build/bin/loflat_colmap_match",
                                             "--colmap",
                                             "/opt/colmap/bin/colmap",
                                             "--sbatch_option",
                                             "--partition=cpu",
                                             "--sbatch_option",
                                             "--time=1:00:00",
                                             "--"};
  ASSERT_GT(argv.size(), expected.size());
  EXPECT_EQ(std::vector<std::string>(argv.begin(), argv.begin() + expected.size()), expected);
  // After "--": what a local run passes to loflat_colmap_match, less its database, images and
  // threads (the jobs' --cpus set those).
  const std::vector<std::string> match(argv.begin() + expected.size(), argv.end());
  const std::vector<std::string> local_options = {
      "--camera_model", "SIMPLE_RADIAL", "--single_camera", "--pairs",         "retrieval:5",
      "--resize",       "640",           "--no_refine",     "--anchor_stride", "2"};
  EXPECT_EQ(match, local_options);
}

TEST_F(ReconstructionRunTest, SlurmSubmissionPrintsTheJobIdsAndItsExitCode) {
  // A stand-in for submit_matching.sh: records its arguments, prints the job lines.
  const std::string script =
      Write("bin/submit.sh",
            "#!/bin/sh\nprintf '%s\\n' \"$@\" > " + (dir_ / "args.txt").string() +
                "\necho 'planning 3 shard(s)' >&2\necho 'shards 41'\necho 'merge 42'\n"
                "echo 'mapper 43'\nexit ${FAKE_EXIT:-0}\n",
            true);
  std::ostringstream progress, out;
  const ReconstructionRequest request = SlurmRequest(dir_, script);
  EXPECT_EQ(SubmitToSlurm(request, progress, out), 0) << progress.str();
  EXPECT_EQ(out.str(), "shards 41\nmerge 42\nmapper 43\n");
  EXPECT_NE(progress.str().find("planning 3 shard(s)"), std::string::npos) << progress.str();
  const std::vector<std::string> argv = SlurmSubmitCommand(request);
  std::string expected_args;
  for (size_t i = 1; i < argv.size(); ++i) expected_args += argv[i] + "\n";
  EXPECT_EQ(ReadText(dir_ / "args.txt"), expected_args);
  EXPECT_TRUE(fs::is_regular_file(dir_ / "w" / "loflat" / "slurm_submit.log"));
}

TEST_F(ReconstructionRunTest, SlurmSubmitScriptIsFoundFromABuildFolder) {
  const std::string script = Write("src/scripts/slurm/submit_matching.sh", "#!/bin/sh\n", true);
  EXPECT_EQ(FindSlurmSubmitScript((dir_ / "src" / "build" / "bin" / "loflat_reconstruct").string()),
            script);
  EXPECT_EQ(FindSlurmSubmitScript((dir_ / "elsewhere" / "bin" / "x").string()),
            ProgramExists("loflat_slurm_submit") ? "loflat_slurm_submit" : "");
}

}  // namespace
}  // namespace loflat
