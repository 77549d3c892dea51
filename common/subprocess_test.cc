#include "common/subprocess.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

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

// True while `pid` runs (a zombie, dead but not yet reaped by its new parent, does not count).
bool Running(pid_t pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string pid_field, name, state;
  return stat >> pid_field >> name >> state && state != "Z" && state != "X";
}

TEST(Subprocess, ChildDiesWithAKilledParent) {
  const std::string pid_file =
      testing::TempDir() + "/subprocess_child_" + std::to_string(::getpid());
  std::remove(pid_file.c_str());
  const pid_t parent = ::fork();
  ASSERT_GE(parent, 0);
  if (parent == 0) {
    RunProcess({"sh", "-c", "echo $$ > '" + pid_file + "'; exec sleep 30"});
    ::_exit(0);
  }
  pid_t child = 0;
  for (int i = 0; i < 200 && child == 0; ++i) {
    ::usleep(20000);
    std::ifstream(pid_file) >> child;
  }
  ASSERT_GT(child, 0) << "the child never started";
  EXPECT_TRUE(Running(child));
  ::kill(parent, SIGKILL);
  ::waitpid(parent, nullptr, 0);
  bool gone = false;
  for (int i = 0; i < 200 && !gone; ++i) {
    gone = !Running(child);
    if (!gone) ::usleep(10000);
  }
  EXPECT_TRUE(gone) << "child " << child << " outlived its killed parent";
  if (!gone) ::kill(child, SIGKILL);
  std::remove(pid_file.c_str());
}

TEST(Subprocess, CommandStringQuotes) {
  EXPECT_EQ(CommandString({"colmap", "mapper", "--path", "a b", "it's"}),
            "colmap mapper --path 'a b' 'it'\\''s'");
}

}  // namespace
}  // namespace loflat
