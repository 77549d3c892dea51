#include "sfm/tool_discovery.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace loflat
