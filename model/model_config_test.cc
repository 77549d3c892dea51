// Presets: parameter counts, checkpoint key layout and multiply-add budgets.
#include "model/model_config.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "inference/flops.h"
#include "model/io/weights_io.h"
#include "model/loflat_model.h"
#include "tests/shared_data.h"

namespace loflat {
namespace {

TEST(ModelConfig, PresetsAndUnknownNames) {
  for (const auto& name : ModelConfig::PresetNames()) {
    EXPECT_EQ(ModelConfig::Preset(name).name, name);
  }
  try {
    ModelConfig::Preset("loflat-xl");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("loflat-s"), std::string::npos) << e.what();
  }
  ModelConfig bad = ModelConfig::Preset("loflat");
  bad.coarse.nhead = 7;
  EXPECT_THROW(bad.Validate(), std::invalid_argument);
  bad = ModelConfig::Preset("loflat");
  bad.fine.window = 4;
  EXPECT_THROW(bad.Validate(), std::invalid_argument);
}

TEST(ModelConfig, ParameterCountsOfTheReference) {
  // 11,561,456 learnable parameters in LoFTR-DS (LOFLAT_SPEC 1.11); LoFLAT adds 1,088 per
  // coarse layer (scale 256 + DWConv 800 + bias 32).
  LoflatModel loftr(ModelConfig::Preset("loftr"));
  LoflatModel loflat(ModelConfig::Preset("loflat"));
  EXPECT_EQ(CountParameters(*loftr), 11561456);
  EXPECT_EQ(CountParameters(*loflat), 11561456 + 8 * 1088);
}

TEST(ModelConfig, LoftrTensorNamesAndShapesEqualTheOfficialCheckpoint) {
  const auto tsv = testing::SharedPath("docs/outdoor_ds_state_dict_keys.tsv");
  if (tsv.empty()) GTEST_SKIP() << "../shared/docs is not available";
  std::ifstream in(tsv);
  std::map<std::string, std::string> expected;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::string name, shape;
    std::getline(fields, name, '\t');
    std::getline(fields, shape, '\t');
    shape.erase(std::remove(shape.begin(), shape.end(), ' '), shape.end());
    expected[name] = shape;
  }
  ASSERT_EQ(expected.size(), 211u);
  LoflatModel model(ModelConfig::Preset("loftr"));
  std::map<std::string, std::string> actual;
  for (const auto& [name, tensor] : NamedTensors(*model)) {
    std::ostringstream s;
    s << tensor.sizes();
    std::string shape = s.str();
    shape.erase(std::remove(shape.begin(), shape.end(), ' '), shape.end());
    actual[name] = shape;
  }
  EXPECT_EQ(actual, expected);
}

TEST(Flops, AgreeWithTheSpecificationTable) {
  // LOFLAT_SPEC section 5: ~297 GMAC backbone, ~51.6 GMAC linear coarse transformer (+~0.49
  // DWConv), ~18.5 GMAC per 1000 fine matches, for a 640x480 pair.
  const StageMacs loftr = AnalyticMacs(ModelConfig::Preset("loftr"), 480, 640, 480, 640);
  const StageMacs loflat = AnalyticMacs(ModelConfig::Preset("loflat"), 480, 640, 480, 640);
  EXPECT_NEAR(loftr.backbone / 1e9, 297, 297 * 0.01);
  EXPECT_NEAR(loftr.coarse_transformer / 1e9, 51.6, 51.6 * 0.01);
  EXPECT_NEAR((loflat.coarse_transformer - loftr.coarse_transformer) / 1e9, 0.49, 0.01);
  EXPECT_NEAR(loftr.fine_per_match * 1000 / 1e9, 18.5, 18.5 * 0.01);
  // 840x840: ~682 GMAC backbone.
  EXPECT_NEAR(AnalyticMacs(ModelConfig::Preset("loftr"), 840, 840, 840, 840).backbone / 1e9, 682,
              682 * 0.01);
}

TEST(Flops, Float32PartsOfTheBf16PathAreCountedWithinTheirStages) {
  const ModelConfig config = ModelConfig::Preset("loflat");
  const StageMacs macs = AnalyticMacs(config, 480, 640, 480, 640);
  const double n2 = 240.0 * 320.0, n8 = 60.0 * 80.0;
  const auto& d = config.backbone.block_dims;
  // Two images each: the 7x7 stem, the 1/2-resolution head (1x1 d0->d1, 3x3 d1->d1, 3x3 d1->d0).
  EXPECT_DOUBLE_EQ(macs.backbone_stem, 2 * n2 * 49 * config.backbone.initial_dim);
  EXPECT_DOUBLE_EQ(macs.backbone_fine_head,
                   2 * n2 * (d[0] * d[1] + 9.0 * d[1] * d[1] + 9.0 * d[1] * d[0]));
  // Per layer and image: k^T v over its sources and q (K V) over its queries, d x head_dim each.
  const TransformerConfig& c = config.coarse;
  const double layers = static_cast<double>(c.layers.size());
  EXPECT_DOUBLE_EQ(macs.coarse_attention, layers * 2 * 2 * n8 * c.d_model * c.head_dim());
  EXPECT_DOUBLE_EQ(macs.coarse_dwconv,
                   layers * 2 * n8 * c.d_model * c.dwconv_kernel * c.dwconv_kernel);
  const TransformerConfig& f = config.fine.transformer;
  const double taps = static_cast<double>(config.fine.window) * config.fine.window;
  EXPECT_DOUBLE_EQ(macs.fine_attention_per_match,
                   static_cast<double>(f.layers.size()) * 2 * 2 * taps * f.d_model * f.head_dim());
  EXPECT_LT(macs.backbone_stem + macs.backbone_fine_head, macs.backbone);
  EXPECT_LT(macs.coarse_attention + macs.coarse_dwconv, macs.coarse_transformer);
  EXPECT_LT(macs.fine_attention_per_match, macs.fine_per_match);
}

TEST(Flops, SmallPresetIsAtMostAQuarterOfLoflat) {
  const StageMacs loflat = AnalyticMacs(ModelConfig::Preset("loflat"), 480, 640, 480, 640);
  const StageMacs small = AnalyticMacs(ModelConfig::Preset("loflat-s"), 480, 640, 480, 640);
  for (const double matches : {0.0, 1000.0, 5000.0}) {
    EXPECT_LE(small.Total(matches), 0.25 * loflat.Total(matches)) << matches << " matches";
  }
}

TEST(Flops, BackboneCountEqualsWeightsTimesOutputPixels) {
  // Independent count from the instantiated modules: each convolution costs
  // weight.numel() MACs per output pixel; its output resolution follows from its name.
  for (const auto& name : ModelConfig::PresetNames()) {
    const ModelConfig config = ModelConfig::Preset(name);
    ResNetFpn backbone(config.backbone);
    const double n2 = 240.0 * 320.0, n4 = n2 / 4, n8 = n2 / 16;
    double macs = 0;
    for (const auto& item : backbone->named_parameters()) {
      const std::string& param_name = item.key();
      const torch::Tensor& p = item.value();
      if (p.dim() != 4) continue;
      double pixels = n2;
      if (param_name.rfind("layer2.", 0) == 0 || param_name.rfind("layer2_", 0) == 0) pixels = n4;
      if (param_name.rfind("layer3", 0) == 0) pixels = n8;
      macs += p.numel() * pixels;
    }
    EXPECT_NEAR(BackboneMacs(config.backbone, 480, 640), macs, 1.0) << name;
  }
}

}  // namespace
}  // namespace loflat
