// Both matching networks behind one interface: the model's own forward and the fast path give
// the same matches, with and without per-image tokens; the modules' typed weights are the
// parameters their names say.
#include "inference/matching_network.h"

#include <gtest/gtest.h>

#include "inference/inference_optimization.h"

namespace loflat {
namespace {

// A smooth random texture and the same shifted by (8, 4) px.
std::pair<torch::Tensor, torch::Tensor> ShiftedPair() {
  torch::manual_seed(3);
  const torch::Tensor base =
      torch::nn::functional::avg_pool2d(torch::rand({1, 1, 204, 240}),
                                        torch::nn::functional::AvgPool2dFuncOptions(3).stride(1))
          .clamp(0, 1);
  return {base.slice(2, 0, 192).slice(3, 0, 224).contiguous(),
          base.slice(2, 4, 196).slice(3, 8, 232).contiguous()};
}

LoflatModel SmallModel() {
  torch::manual_seed(11);
  ModelConfig config = ModelConfig::Preset("loflat-s");
  config.matching.threshold = 0.0;  // random weights: keep every mutual nearest neighbour
  LoflatModel model(config);
  model->eval();
  return model;
}

TEST(MatchingNetwork, ReferenceAndFastPathAgreeThroughTheInterface) {
  LoflatModel model = SmallModel();
  InferenceOptions fp32;
  fp32.precision = Precision::kFloat32;
  const ReferenceNetwork reference(model);
  const InferenceModel fast(*model, fp32);
  const auto [image0, image1] = ShiftedPair();
  for (const MatchingNetwork* network : {static_cast<const MatchingNetwork*>(&reference),
                                         static_cast<const MatchingNetwork*>(&fast)}) {
    EXPECT_EQ(network->ImageTokens(network->ExtractFeatures(image0).coarse).defined(),
              network == &fast);
  }
  const BackboneFeatures r0 = reference.ExtractFeatures(image0);
  const BackboneFeatures r1 = reference.ExtractFeatures(image1);
  const BackboneFeatures f0 = fast.ExtractFeatures(image0);
  const BackboneFeatures f1 = fast.ExtractFeatures(image1);
  EXPECT_TRUE(torch::allclose(f0.coarse, r0.coarse, 1e-4, 1e-4));
  const MatchOutput expected = reference.MatchPair(r0, r1, {}, {}, {}, {});
  const MatchOutput from_features = fast.MatchPair(f0, f1, {}, {}, {}, {});
  const MatchOutput from_tokens =
      fast.MatchPair(f0, f1, {}, {}, fast.ImageTokens(f0.coarse), fast.ImageTokens(f1.coarse));
  ASSERT_GT(expected.coarse.size(), 50);
  for (const MatchOutput* out : {&from_features, &from_tokens}) {
    ASSERT_EQ(out->coarse.size(), expected.coarse.size());
    EXPECT_TRUE(torch::equal(out->coarse.i_ids, expected.coarse.i_ids));
    EXPECT_TRUE(torch::equal(out->coarse.j_ids, expected.coarse.j_ids));
    EXPECT_LT((out->mkpts1_f - expected.mkpts1_f).abs().max().item<double>(), 1e-2);
    EXPECT_TRUE(torch::equal(out->mkpts0_f, expected.mkpts0_c));
  }
}

TEST(MatchingNetwork, TypedWeightsAreTheNamedParameters) {
  LoflatModel model = SmallModel();
  const auto params = model->named_parameters();
  const auto same = [&](const torch::Tensor& typed, const std::string& name) {
    const torch::Tensor* named = params.find(name);
    ASSERT_NE(named, nullptr) << name;
    EXPECT_EQ(typed.data_ptr(), named->data_ptr()) << name;
  };
  const std::vector<EncoderLayerWeights> layers = model->coarse_transformer().LayerWeights();
  ASSERT_EQ(layers.size(), model->config().coarse.layers.size());
  for (size_t i = 0; i < layers.size(); ++i) {
    const std::string p = "loftr_coarse.layers." + std::to_string(i) + ".";
    same(layers[i].q, p + "q_proj.weight");
    same(layers[i].mlp1, p + "mlp.0.weight");
    same(layers[i].mlp2, p + "mlp.2.weight");
    same(layers[i].norm2_bias, p + "norm2.bias");
    same(layers[i].focused_scale, p + "attention.scale");
    same(layers[i].dwc_weight, p + "attention.dwc.weight");
  }
  EXPECT_FALSE(model->fine_transformer().LayerWeights()[0].focused_scale.defined());
  const FinePreprocessWeights pre = model->fine_preprocess().Weights();
  same(pre.down_weight, "fine_preprocess.down_proj.weight");
  same(pre.merge_bias, "fine_preprocess.merge_feat.bias");
  const ResNetFpnLayers backbone = model->backbone().Layers();
  same(backbone.stem.conv->weight, "backbone.conv1.weight");
  same(backbone.stem.norm->weight, "backbone.bn1.weight");
  same(backbone.stages[1][0].downsample.conv->weight, "backbone.layer2.0.downsample.0.weight");
  EXPECT_EQ(backbone.stages[0][0].downsample.conv == nullptr,
            params.find("backbone.layer1.0.downsample.0.weight") == nullptr);
  same(backbone.layer2_merge_a.norm->bias, "backbone.layer2_outconv2.1.bias");
  same(backbone.layer1_merge_b.conv->weight, "backbone.layer1_outconv2.3.weight");
  EXPECT_EQ(backbone.layer1_merge_b.norm, nullptr);
}

}  // namespace
}  // namespace loflat
