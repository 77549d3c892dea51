#include "common/progress.h"

#include <gtest/gtest.h>

#include <sstream>

namespace loflat {
namespace {

TEST(Progress, FormatsDurations) {
  EXPECT_EQ(ProgressLine::FormatDuration(0), "0:00");
  EXPECT_EQ(ProgressLine::FormatDuration(65.4), "1:05");
  EXPECT_EQ(ProgressLine::FormatDuration(3723), "1:02:03");
  EXPECT_EQ(ProgressLine::FormatDuration(1.0 / 0.0), "?");
}

TEST(Progress, RendersRateAndEta) {
  std::ostringstream out;
  const ProgressLine progress("matching", 100, "pairs", out);
  // 20 pairs in 10 s: 2 pairs/s, 80 left -> 40 s.
  EXPECT_EQ(progress.Render(20, 0, 10.0, "512 matches/pair"),
            "matching  20/100 pairs  2.00 pairs/s  ETA 0:40  512 matches/pair");
  // Skipped pairs count towards the total but not the rate: 30 left at 1 pair/s.
  EXPECT_EQ(progress.Render(10, 60, 10.0, ""),
            "matching  70/100 pairs (60 from an earlier run)  1.00 pairs/s  ETA 0:30");
  EXPECT_EQ(progress.Render(0, 0, 0.0, ""), "matching  0/100 pairs  0.00 pairs/s  ETA ?");
}

TEST(Progress, NonTerminalOutputIsThrottledAndFinished) {
  std::ostringstream out;
  ProgressLine progress("extract", 3, "images", out, /*log_interval_s=*/3600.0);
  progress.Update(1);
  progress.Update(2);  // within the interval: not printed
  progress.Update(3);
  progress.Finish("done");
  const std::string text = out.str();
  EXPECT_NE(text.find("extract  1/3 images"), std::string::npos) << text;
  EXPECT_EQ(text.find("extract  2/3 images"), std::string::npos) << text;
  EXPECT_NE(text.find("extract  3/3 images"), std::string::npos) << text;
  EXPECT_NE(text.find("done"), std::string::npos);
}

}  // namespace
}  // namespace loflat
