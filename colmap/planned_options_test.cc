#include "colmap/planned_options.h"

#include <gtest/gtest.h>

namespace loflat {
namespace {

TEST(PlannedOptions, RecordedOptionsApplyExactly) {
  LoflatSourceOptions source;
  source.weights = "/models/w 1.safetensors";
  source.config = "loflat-s";
  source.resize_longer_side = 512;
  source.threshold = 0.1 + 0.2;  // not exactly 0.3: the text must round-trip
  source.bidirectional = true;
  source.refine_matches = false;
  ColmapMatchOptions matching;
  matching.pairs = "retrieval:7";
  matching.cell_px = 1.0 / 3.0;
  matching.verify = VerifyMode::kColmap;
  matching.verification.max_error_px = 2.5;
  matching.verification.min_num_inliers = 33;
  matching.batch_pairs = 5;
  matching.overwrite = true;
  matching.threads = 3;
  const OptionRecord record = RecordOptions(source, matching);

  LoflatSourceOptions source2;
  source2.cache_bytes = 123;  // not recorded: kept
  ColmapMatchOptions matching2;
  matching2.colmap = "/opt/colmap";  // not recorded: kept
  ApplyRecordedOptions(record, "plan.txt", &source2, &matching2);
  EXPECT_EQ(source2.weights, source.weights);
  EXPECT_EQ(source2.config, source.config);
  EXPECT_EQ(source2.resize_longer_side, 512);
  EXPECT_EQ(source2.threshold, source.threshold);
  EXPECT_TRUE(source2.bidirectional);
  EXPECT_FALSE(source2.refine_matches);
  EXPECT_EQ(source2.cache_bytes, 123);
  EXPECT_EQ(matching2.pairs, "retrieval:7");
  EXPECT_EQ(matching2.cell_px, 1.0 / 3.0);
  EXPECT_EQ(matching2.verify, VerifyMode::kColmap);
  EXPECT_EQ(matching2.verification.max_error_px, 2.5);
  EXPECT_EQ(matching2.verification.min_num_inliers, 33);
  EXPECT_EQ(matching2.batch_pairs, 5);
  EXPECT_TRUE(matching2.overwrite);
  EXPECT_EQ(matching2.threads, 3);
  EXPECT_EQ(matching2.colmap, "/opt/colmap");
  EXPECT_EQ(RecordOptions(source2, matching2), record);
}

TEST(PlannedOptions, BadRecordsAreRefusedNamingThePlan) {
  OptionRecord record = RecordOptions({}, {});
  record["resize"] = "84O";
  LoflatSourceOptions source;
  ColmapMatchOptions matching;
  try {
    ApplyRecordedOptions(record, "dir/plan.txt", &source, &matching);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("dir/plan.txt"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("resize"), std::string::npos);
  }
  record = RecordOptions({}, {});
  record.erase("verify");
  EXPECT_THROW(ApplyRecordedOptions(record, "p", &source, &matching), std::runtime_error);
}

TEST(PlannedOptions, OnlyGivenOptionsThatDifferAreRefused) {
  const OptionRecord plan = RecordOptions({}, {});
  LoflatSourceOptions asked_source;
  asked_source.resize_longer_side = 640;
  const OptionRecord asked = RecordOptions(asked_source, {});
  EXPECT_NO_THROW(CheckAgainstPlan(plan, asked, {}, "p"));         // not given: the plan's
  EXPECT_NO_THROW(CheckAgainstPlan(plan, plan, {"resize"}, "p"));  // given, equal
  try {
    CheckAgainstPlan(plan, asked, {"resize"}, "p");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--resize 640 differs from the plan's 840"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace loflat
