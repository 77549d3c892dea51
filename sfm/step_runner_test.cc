#include "sfm/step_runner.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <sstream>

#include "sfm/pipeline_test_fixture.h"

namespace loflat {
namespace {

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

}  // namespace
}  // namespace loflat
