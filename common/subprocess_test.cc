#include "common/subprocess.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <sstream>

namespace loflat {
namespace {

TEST(Subprocess, CapturesOutputAndExitCode) {
  const ProcessResult ok = RunProcess({"sh", "-c", "echo out; echo err >&2; exit 3"});
  EXPECT_EQ(ok.exit_code, 3);
  EXPECT_NE(ok.output.find("out\n"), std::string::npos);
  EXPECT_NE(ok.output.find("err\n"), std::string::npos);
}

TEST(Subprocess, PassesArgumentsWithoutAShell) {
  const ProcessResult result = RunProcess({"printf", "%s|", "a b", "'q'", "$HOME"});
  EXPECT_EQ(result.exit_code, 0);
  EXPECT_EQ(result.output, "a b|'q'|$HOME|");
}

TEST(Subprocess, ReportsSignals) {
  const ProcessResult result = RunProcess({"sh", "-c", "kill -9 $$"});
  EXPECT_EQ(result.exit_code, 128 + 9);
}

TEST(Subprocess, MissingProgramThrowsNamingIt) {
  try {
    RunProcess({"loflat-no-such-program"});
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("loflat-no-such-program"), std::string::npos);
  }
  EXPECT_FALSE(ProgramExists("loflat-no-such-program"));
  EXPECT_TRUE(ProgramExists("sh"));
}

TEST(Subprocess, AppendsToLog) {
  const std::string log = testing::TempDir() + "/subprocess_test.log";
  std::remove(log.c_str());
  RunProcess({"echo", "first"}, log);
  RunProcess({"echo", "second"}, log);
  std::ifstream in(log);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_NE(text.str().find("$ echo first\nfirst\n[exit 0]"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("$ echo second\nsecond\n[exit 0]"), std::string::npos);
}

TEST(Subprocess, CommandStringQuotes) {
  EXPECT_EQ(CommandString({"colmap", "mapper", "--path", "a b", "it's"}),
            "colmap mapper --path 'a b' 'it'\\''s'");
}

}  // namespace
}  // namespace loflat
