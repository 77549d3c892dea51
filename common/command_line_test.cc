#include "common/command_line.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

CommandLine Make() {
  return CommandLine("tool", "A B [options]",
                     {OptionSpec{"resize", "N", "resize"}, OptionSpec{"ratio", "R", "a ratio"},
                      OptionSpec{"overwrite", "", "a flag"},
                      OptionSpec{"database", "PATH", "db", {"database_path"}}});
}

void Parse(CommandLine& cl, std::vector<const char*> args) {
  args.insert(args.begin(), "tool");
  cl.Parse(static_cast<int>(args.size()), args.data());
}

TEST(CommandLine, ValuesFlagsAliasesAndPositionals) {
  CommandLine cl = Make();
  Parse(cl, {"a.png", "--resize", "640", "--ratio=0.5", "--overwrite", "b.png", "--database_path",
             "x.db"});
  EXPECT_EQ(cl.positional(), (std::vector<std::string>{"a.png", "b.png"}));
  EXPECT_EQ(cl.GetInt("resize", 0, 0, 1000), 640);
  EXPECT_DOUBLE_EQ(cl.GetDouble("ratio", 0, 0, 1), 0.5);
  EXPECT_TRUE(cl.Has("overwrite"));
  EXPECT_EQ(cl.Get("database"), "x.db");
  EXPECT_EQ(cl.GetInt("missing", 7, 0, 10), 7);
}

TEST(CommandLine, RefusesNonsense) {
  for (const std::vector<const char*>& args :
       {std::vector<const char*>{"--bogus", "1"}, {"--resize"}, {"--overwrite=yes"}}) {
    CommandLine cl = Make();
    EXPECT_THROW(Parse(cl, args), UsageError) << args[0];
  }
  CommandLine cl = Make();
  Parse(cl, {"--resize", "64O", "--ratio", "2"});
  EXPECT_THROW(cl.GetInt("resize", 0, 0, 1000), UsageError);
  EXPECT_THROW(cl.GetDouble("ratio", 0, 0, 1), UsageError);
  CommandLine nan_cl = Make();
  Parse(nan_cl, {"--ratio", "nan"});
  EXPECT_THROW(nan_cl.GetDouble("ratio", 0, 0, 1), UsageError);
}

TEST(CommandLine, RunToolMapsErrorsToExitCodes) {
  const CommandLine cl = Make();
  EXPECT_EQ(RunTool("tool", cl, [] { return 0; }), 0);
  EXPECT_EQ(RunTool("tool", cl, []() -> int { throw UsageError("bad"); }), 2);
  EXPECT_EQ(RunTool("tool", cl, []() -> int { throw std::runtime_error("broken"); }), 1);
}

}  // namespace
}  // namespace loflat
