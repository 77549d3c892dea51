#include "sfm/tool_discovery.h"

#include <gtest/gtest.h>

#include <sstream>

#include "sfm/pipeline_test_fixture.h"

namespace loflat {
namespace {

TEST_F(PipelineTest, SiblingToolsAreFoundBesideTheExecutableThenOnPath) {
  const std::string self = Write("build/bin/loflat_reconstruct", "", true);
  EXPECT_EQ(FindSiblingTool("no_such_tool_xyz", self), "");
  const std::string beside = Write("build/bin/tool_a", "#!/bin/sh\n", true);
  EXPECT_EQ(FindSiblingTool("tool_a", self), beside);
  Write("build/other/tool_b", "#!/bin/sh\n", true);
  EXPECT_EQ(FindSiblingTool("tool_b", self), "");
  Write("build/bin/not_executable", "", false);
  EXPECT_EQ(FindSiblingTool("not_executable", self), "");
  EXPECT_EQ(FindSiblingTool("sh", self), "sh");  // PATH
  EXPECT_FALSE(SelfExecutable().empty());
}

TEST_F(PipelineTest, ColmapReleaseIsReadFromItsHelp) {
  std::ostringstream log;
  const std::string newer =
      Write("bin/colmap313", "#!/bin/sh\necho 'COLMAP 3.13.0 -- Structure-from-Motion'\n", true);
  std::optional<ColmapRelease> release = DetectColmapRelease(newer, log);
  ASSERT_TRUE(release);
  EXPECT_EQ(release->ToString(), "3.13.0");
  EXPECT_NE(log.str().find("COLMAP 3.13.0 ('" + newer + "')"), std::string::npos) << log.str();

  log.str("");
  const std::string future =
      Write("bin/colmap41", "#!/bin/sh\necho 'COLMAP 4.1.1 -- Structure-from-Motion'\n", true);
  release = DetectColmapRelease(future, log);
  ASSERT_TRUE(release);
  EXPECT_EQ(release->ToString(), "4.1.1");
  EXPECT_NE(log.str().find("newer than 3.13, the newest tested"), std::string::npos) << log.str();

  log.str("");
  EXPECT_FALSE(DetectColmapRelease((dir_ / "bin/none").string(), log));
  EXPECT_NE(log.str().find("version is unknown"), std::string::npos) << log.str();
  EXPECT_NE(log.str().find("option names of COLMAP 3.8"), std::string::npos) << log.str();
}

}  // namespace
}  // namespace loflat
