// A checkpoint converted by scripts/convert_loftr_ckpt.py loads strictly into the `loftr` preset
// with the right values and runs. Driven by tests/converter_roundtrip.sh, which sets
// LOFLAT_CONVERTED_WEIGHTS and LOFLAT_CONVERTED_SUMS.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>

#include "inference/pair_matcher.h"
#include "model/io/model_loading.h"
#include "synthetic/homography_pair.h"
#include "synthetic/procedural_texture.h"

namespace loflat {
namespace {

TEST(ConvertedCheckpoint, LoadsStrictlyWithTheSourceValues) {
  const char* weights = std::getenv("LOFLAT_CONVERTED_WEIGHTS");
  const char* sums = std::getenv("LOFLAT_CONVERTED_SUMS");
  if (weights == nullptr || sums == nullptr) GTEST_SKIP() << "run by converter_roundtrip.sh";

  LoadedModel loaded = LoadModel(weights, "");  // the preset comes from the file's metadata
  EXPECT_EQ(loaded.model->config().name, "loftr");
  EXPECT_TRUE(loaded.report.missing.empty());
  EXPECT_TRUE(loaded.report.unexpected.empty());
  EXPECT_EQ(loaded.report.loaded.size(), 211u);

  // Per-tensor sums written by the fake-checkpoint generator from the original tensors.
  const auto tensors = NamedTensors(*loaded.model);
  std::ifstream in(sums);
  std::string name;
  double expected = 0;
  int checked = 0;
  while (in >> name >> expected) {
    ASSERT_EQ(tensors.count(name), 1u) << name;
    const double actual = tensors.at(name).to(torch::kFloat64).sum().item<double>();
    EXPECT_NEAR(actual, expected, 1e-6 * (1.0 + std::abs(expected))) << name;
    ++checked;
  }
  EXPECT_EQ(checked, 211);

  // And the loaded model runs on a real-looking pair.
  std::mt19937 rng(5);
  HomographySampling mild;
  mild.max_rotation_deg = 10;
  const HomographyPair pair =
      MakeHomographyPair(ProceduralTexture({360, 270}, 5), {240, 176}, mild, rng);
  PairMatcherOptions options;
  options.resize_longer_side = 0;
  PairMatcher matcher(loaded.model, options);
  EXPECT_NO_THROW(matcher.Match(pair.image0, pair.image1));
}

TEST(ConvertedCheckpoint, RefusedByAnotherPreset) {
  const char* weights = std::getenv("LOFLAT_CONVERTED_WEIGHTS");
  if (weights == nullptr) GTEST_SKIP() << "run by converter_roundtrip.sh";
  EXPECT_THROW(LoadModel(weights, "loflat-s"), WeightsMismatchError);
  // LoFLAT: only the focused-attention tensors are new; refused strictly, accepted when allowed.
  EXPECT_THROW(LoadModel(weights, "loflat"), WeightsMismatchError);
  WeightsLoadOptions allow;
  allow.allow_missing = true;
  EXPECT_EQ(LoadModel(weights, "loflat", allow).report.missing.size(), 24u);
}

}  // namespace
}  // namespace loflat
