#include "inference/stage_benchmark.h"

#include <gtest/gtest.h>

#include <sstream>

namespace loflat {
namespace {

Peaks PlantedPeaks() {
  Peaks peaks;
  peaks.conv[torch::kFloat32] = 1000;
  peaks.matmul[torch::kFloat32] = 500;
  peaks.conv[torch::kBFloat16] = 4000;
  peaks.matmul[torch::kBFloat16] = 2000;
  return peaks;
}

StageMacs PlantedMacs() {
  StageMacs macs;
  macs.backbone = 10e9;
  macs.backbone_stem = 0.5e9;
  macs.backbone_fine_head = 3e9;
  macs.coarse_transformer = 6e9;
  macs.coarse_attention = 1e9;
  macs.coarse_dwconv = 0.2e9;
  macs.coarse_matching = 2e9;
  macs.fine_per_match = 1e6;
  macs.fine_attention_per_match = 0.25e6;
  return macs;
}

TEST(StageBenchmarkTest, ReferenceMatchingSkipsAboveSixGiBOfMatrices) {
  // Four [L, L] float matrices: 16 L^2 bytes against 6 GiB, so L = 20066 is the largest kept.
  EXPECT_FALSE(ReferenceMatchingSkipped(80 * 60));  // 640x480
  EXPECT_FALSE(ReferenceMatchingSkipped(20066));
  EXPECT_TRUE(ReferenceMatchingSkipped(20067));
  EXPECT_TRUE(ReferenceMatchingSkipped(200 * 150));  // 1600x1200
}

TEST(StageBenchmarkTest, PathOptionsAndReferencePrecisions) {
  EXPECT_EQ(PathOptions("fp32").precision, Precision::kFloat32);
  EXPECT_EQ(PathOptions("ref").precision, Precision::kFloat32);
  EXPECT_EQ(PathOptions("bf16").precision, Precision::kBFloat16);
  EXPECT_TRUE(PathOptions("bf16").float32_fine_head);
  EXPECT_EQ(PathOptions("bf16all").precision, Precision::kBFloat16);
  EXPECT_FALSE(PathOptions("bf16all").float32_fine_head);
  EXPECT_TRUE(PathOptions("bf16all").bf16_coarse_transformer);
  const PathResult reference = PathPrecisions("reference", nullptr, PathOptions("bf16"));
  EXPECT_EQ(reference.path, "reference");
  for (const auto dtype :
       {reference.backbone_dtype, reference.transformer_dtype, reference.matching_dtype,
        reference.fine_dtype, reference.coarse_attention_dtype}) {
    EXPECT_EQ(dtype, torch::kFloat32);
  }
}

TEST(StageBenchmarkTest, RandomMatchesStayWithinTheGrids) {
  const CoarseMatches m = RandomMatches(500, 7, 3);
  ASSERT_EQ(m.size(), 500);
  EXPECT_EQ(m.b_ids.abs().sum().item<int64_t>(), 0);
  EXPECT_GE(m.i_ids.min().item<int64_t>(), 0);
  EXPECT_LT(m.i_ids.max().item<int64_t>(), 7);
  EXPECT_LT(m.j_ids.max().item<int64_t>(), 3);
  EXPECT_EQ(m.mconf.size(0), 500);
}

TEST(StageBenchmarkTest, PartsOfABf16PathSetTheFloat32WorkApart) {
  PathResult r;
  r.backbone_dtype = r.transformer_dtype = r.matching_dtype = r.fine_dtype = torch::kBFloat16;
  r.coarse_attention_dtype = torch::kFloat32;
  r.float32_fine_head = true;
  r.fine.macs = 1000 * 1e6;
  const StageParts parts = PartsOf(r, PlantedPeaks(), PlantedMacs(), 1000);
  ASSERT_EQ(parts.backbone.size(), 2u);
  EXPECT_EQ(parts.backbone[0].kind, "bf16 conv");
  EXPECT_DOUBLE_EQ(parts.backbone[0].macs, 10e9 - 0.5e9 - 3e9);
  EXPECT_DOUBLE_EQ(parts.backbone[0].peak, 4000);
  EXPECT_EQ(parts.backbone[1].kind, "fp32 conv");
  EXPECT_DOUBLE_EQ(parts.backbone[1].macs, 3.5e9);
  ASSERT_EQ(parts.transformer.size(), 3u);
  EXPECT_EQ(parts.transformer[0].kind, "bf16 matmul");
  EXPECT_DOUBLE_EQ(parts.transformer[0].macs, 6e9 - 1e9 - 0.2e9);
  EXPECT_EQ(parts.transformer[1].kind, "fp32 matmul");  // the attention sums
  EXPECT_DOUBLE_EQ(parts.transformer[1].macs, 1e9);
  EXPECT_DOUBLE_EQ(parts.transformer[1].peak, 500);
  EXPECT_EQ(parts.transformer[2].kind, "fp32 conv");  // the depth-wise convolutions
  EXPECT_DOUBLE_EQ(parts.transformer[2].macs, 0.2e9);
  ASSERT_EQ(parts.matching.size(), 1u);
  EXPECT_EQ(parts.matching[0].kind, "bf16 matmul");
  EXPECT_DOUBLE_EQ(parts.matching[0].macs, 2e9);
  ASSERT_EQ(parts.fine.size(), 2u);
  EXPECT_DOUBLE_EQ(parts.fine[0].macs, 1e9 - 0.25e9);
  EXPECT_DOUBLE_EQ(parts.fine[1].macs, 0.25e9);

  r.float32_fine_head = false;  // bf16all: only the stem stays float32
  EXPECT_DOUBLE_EQ(PartsOf(r, PlantedPeaks(), PlantedMacs(), 1000).backbone[1].macs, 0.5e9);
}

TEST(StageBenchmarkTest, PartsOfAFloat32PathAreAllMain) {
  PathResult r;
  r.fine.macs = 1e9;
  const StageParts parts = PartsOf(r, PlantedPeaks(), PlantedMacs(), 1000);
  EXPECT_EQ(parts.backbone[0].kind, "fp32 conv");
  EXPECT_DOUBLE_EQ(parts.backbone[0].macs, 10e9);
  EXPECT_DOUBLE_EQ(parts.backbone[1].macs, 0.0);
  EXPECT_DOUBLE_EQ(parts.transformer[0].macs, 6e9);
  EXPECT_DOUBLE_EQ(parts.transformer[1].macs + parts.transformer[2].macs, 0.0);
  EXPECT_DOUBLE_EQ(parts.fine[1].macs, 0.0);
}

// 5 GMAC in 10 ms is 1000 GFLOP/s. At their peaks the parts would take 2 * 4e9 / 2000e6 = 4 ms
// and 2 * 1e9 / 500e6 = 4 ms: 8 of the 10 ms, 80%; the main kind's peak alone is 2000, 50%.
TEST(StageBenchmarkTest, ShareOfPeaksIsTheMixsTimeAtPeakOverTheTime) {
  const StageResult stage{10.0, 5e9, false};
  const std::vector<WorkPart> parts = {{4e9, 2000, "bf16 matmul"}, {1e9, 500, "fp32 matmul"}};
  const StageShare share = ShareOfPeaks(stage, parts);
  EXPECT_DOUBLE_EQ(share.gflops, 1000);
  EXPECT_DOUBLE_EQ(share.share_percent, 80);
  EXPECT_DOUBLE_EQ(share.main_alone_percent, 50);
  EXPECT_TRUE(share.mixed);
  EXPECT_EQ(FormatStageRow("coarse transformer", "bf16", stage, parts),
            "coarse transformer         bf16             10.0      5.00    1000.0     80% of bf16 "
            "matmul, fp32 matmul for 1.00 GMAC (50% of bf16 matmul alone)\n");
  // A part with no work, or of the main kind, is no mix.
  const std::vector<WorkPart> single = {{5e9, 2000, "fp32 conv"}, {0, 500, "fp32 matmul"}};
  EXPECT_FALSE(ShareOfPeaks(stage, single).mixed);
  EXPECT_DOUBLE_EQ(ShareOfPeaks(stage, single).share_percent, 50);
  EXPECT_EQ(FormatStageRow("backbone (2 images)", "fp32", stage, single),
            "backbone (2 images)        fp32             10.0      5.00    1000.0     50% of fp32 "
            "conv\n");
}

TEST(StageBenchmarkTest, SkippedStageRowNamesTheLimit) {
  const StageResult skipped{0, 12.5e9, true};
  EXPECT_EQ(FormatStageRow("coarse matching", "reference", skipped, {{12.5e9, 500, "fp32 matmul"}}),
            "coarse matching            reference           -     12.50   (skipped: the full "
            "matrix needs > 6 GiB)\n");
}

// Backbone 20 ms for two images, 4 ms of image tokens within the 10 ms transformer, matching 3,
// fine 5: per image 10 (backbone) and 12 (all), per pair 10 - 4 + 3 + 5 = 14, a full pair 38.
TEST(StageBenchmarkTest, SfmSplitSeparatesPerImageFromPerPairWork) {
  PathResult r;
  r.path = "fp32";
  r.backbone.ms = 20;
  r.image_tokens_ms = 4;
  r.transformer.ms = 10;
  r.matching.ms = 3;
  r.fine.ms = 5;
  const SfmSplit split = SplitForSfm(r);
  EXPECT_DOUBLE_EQ(split.backbone_per_image_ms, 10);
  EXPECT_DOUBLE_EQ(split.per_image_ms, 12);
  EXPECT_DOUBLE_EQ(split.per_pair_ms, 14);
  EXPECT_DOUBLE_EQ(split.full_pair_ms, 38);

  r.backbone.macs = 10e9;
  r.transformer.macs = 6e9;
  r.matching.macs = 2e9;
  r.fine.macs = 1e9;
  const std::string table = FormatStageTable({r}, PlantedPeaks(), PlantedMacs(), 1000);
  std::istringstream in(table);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  ASSERT_EQ(lines.size(), 8u) << table;
  EXPECT_EQ(lines[0],
            "stage                      path               ms      GMAC   GFLOP/s share of the "
            "measured peaks of its kinds of work");
  // 10 GMAC in 20 ms: 1000 GFLOP/s, the fp32 conv peak: 100%.
  EXPECT_EQ(lines[1],
            "backbone (2 images)        fp32             20.0     10.00    1000.0    100% of fp32 "
            "conv");
  EXPECT_EQ(lines[4].substr(0, 26), "fine (1000 matches)       ");
  EXPECT_EQ(lines[5], "");
  EXPECT_EQ(lines[6],
            "path       per image: backbone ms      per image: all ms  per pair, cached feats ms "
            "      full pair ms");
  EXPECT_EQ(lines[7],
            "fp32                         10.0                   12.0                       14.0 "
            "              38.0");
}

}  // namespace
}  // namespace loflat
