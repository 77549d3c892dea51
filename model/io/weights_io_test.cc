#include "model/io/weights_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "model/io/safetensors.h"
#include "model/loflat_model.h"

namespace loflat {
namespace {

struct TinyImpl : torch::nn::Module {
  explicit TinyImpl(int out, bool extra = false) {
    fc = register_module("fc", torch::nn::Linear(3, out));
    bn = register_module("bn", torch::nn::BatchNorm1d(out));
    if (extra) gain = register_parameter("gain", torch::full({2}, 7.0));
  }
  torch::nn::Linear fc{nullptr};
  torch::nn::BatchNorm1d bn{nullptr};
  torch::Tensor gain;
};

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("loflat_weights_" + name)).string();
}

bool SameTensors(torch::nn::Module& a, torch::nn::Module& b, double tol = 0) {
  const auto ta = NamedTensors(a), tb = NamedTensors(b);
  if (ta.size() != tb.size()) return false;
  for (const auto& [name, t] : ta) {
    if (!tb.count(name) || t.sizes() != tb.at(name).sizes()) return false;
    if (!torch::allclose(t.to(torch::kFloat64), tb.at(name).to(torch::kFloat64), tol, tol)) {
      return false;
    }
  }
  return true;
}

TEST(Weights, SaveLoadRoundTripOfAFullModel) {
  torch::manual_seed(1);
  LoflatModel a(ModelConfig::Preset("loflat-s"));
  torch::manual_seed(2);
  LoflatModel b(ModelConfig::Preset("loflat-s"));
  ASSERT_FALSE(SameTensors(*a, *b));
  const std::string path = TempPath("roundtrip.safetensors");
  SaveWeights(*a, path, {{"config", "loflat-s"}});
  const WeightsLoadReport report = LoadWeights(*b, path);
  EXPECT_TRUE(SameTensors(*a, *b));
  EXPECT_EQ(report.loaded.size(), NamedTensors(*a).size());
  EXPECT_EQ(report.metadata.at("config"), "loflat-s");
  EXPECT_EQ(report.metadata.at("format"), "loflat-weights");
  EXPECT_EQ(ReadWeightsMetadata(path).at("format_version"), "1");
  std::filesystem::remove(path);
}

TEST(Weights, HalfPrecisionFileKeepsValuesToFp16Accuracy) {
  torch::manual_seed(3);
  TinyImpl a(4), b(4);
  const std::string path = TempPath("fp16.safetensors");
  SaveWeights(a, path, {}, torch::kFloat16);
  const TensorFile file = ReadSafetensors(path);
  EXPECT_EQ(file.tensors.at("fc.weight").scalar_type(), torch::kFloat16);
  EXPECT_EQ(file.tensors.at("bn.num_batches_tracked").scalar_type(), torch::kInt64);
  LoadWeights(b, path);
  EXPECT_EQ(b.fc->weight.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(SameTensors(a, b, 1e-3));
  std::filesystem::remove(path);
}

TEST(Weights, RefusesWrongShapesAndCopiesNothing) {
  TinyImpl small(4), big(5);
  const torch::Tensor before = big.fc->bias.clone();
  try {
    LoadNamedTensors(big, NamedTensors(small));
    FAIL() << "shape mismatch must be refused";
  } catch (const WeightsMismatchError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("fc.weight: file [4, 3] vs model [5, 3]"), std::string::npos) << what;
    EXPECT_NE(what.find("bn.running_var"), std::string::npos);
  }
  EXPECT_TRUE(torch::equal(big.fc->bias, before));
  WeightsLoadOptions lenient;
  lenient.allow_missing = lenient.allow_unexpected = true;
  EXPECT_THROW(LoadNamedTensors(big, NamedTensors(small), lenient), WeightsMismatchError);
}

TEST(Weights, MissingTensorsRefusedUnlessAllowed) {
  TinyImpl plain(4), extended(4, /*extra=*/true);
  EXPECT_THROW(LoadNamedTensors(extended, NamedTensors(plain)), WeightsMismatchError);
  WeightsLoadOptions allow;
  allow.allow_missing = true;
  const WeightsLoadReport report = LoadNamedTensors(extended, NamedTensors(plain), allow);
  EXPECT_EQ(report.missing, std::vector<std::string>{"gain"});
  EXPECT_TRUE(torch::equal(extended.fc->weight, plain.fc->weight));
  EXPECT_TRUE(torch::equal(extended.gain, torch::full({2}, 7.0)));  // keeps its initial value
  // The other way round the file has a tensor the model lacks.
  EXPECT_THROW(LoadNamedTensors(plain, NamedTensors(extended)), WeightsMismatchError);
  WeightsLoadOptions ignore;
  ignore.allow_unexpected = true;
  EXPECT_EQ(LoadNamedTensors(plain, NamedTensors(extended), ignore).unexpected,
            std::vector<std::string>{"gain"});
}

TEST(Weights, LoftrTensorsInitialiseLoflatWithOnlyTheNewAttentionTensorsMissing) {
  LoflatModel loftr(ModelConfig::Preset("loftr"));
  LoflatModel loflat(ModelConfig::Preset("loflat"));
  EXPECT_THROW(LoadNamedTensors(*loflat, NamedTensors(*loftr)), WeightsMismatchError);
  WeightsLoadOptions allow;
  allow.allow_missing = true;
  const WeightsLoadReport report = LoadNamedTensors(*loflat, NamedTensors(*loftr), allow);
  ASSERT_EQ(report.missing.size(), 8u * 3u);
  for (const auto& name : report.missing) {
    EXPECT_NE(name.find("loftr_coarse.layers."), std::string::npos) << name;
    EXPECT_NE(name.find(".attention."), std::string::npos) << name;
  }
}

TEST(Weights, CorruptOrForeignFilesAreRefusedWithTheirName) {
  const std::string garbage = TempPath("garbage.safetensors");
  std::ofstream(garbage, std::ios::binary) << "definitely not a tensor file, but long enough";
  TinyImpl model(4);
  try {
    LoadWeights(model, garbage);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(garbage), std::string::npos) << e.what();
  }
  // A valid file cut short.
  const std::string good = TempPath("good.safetensors"), cut = TempPath("cut.safetensors");
  SaveWeights(model, good, {});
  const auto size = std::filesystem::file_size(good);
  std::filesystem::copy_file(good, cut, std::filesystem::copy_options::overwrite_existing);
  std::filesystem::resize_file(cut, size - 5);
  EXPECT_THROW(LoadWeights(model, cut), std::runtime_error);
  // A safetensors file that is not ours.
  const std::string foreign = TempPath("foreign.safetensors");
  WriteSafetensors(foreign, TensorFile{{{"x", torch::ones({2})}}, {{"format", "pt"}}});
  EXPECT_THROW(ReadWeightsMetadata(foreign), std::runtime_error);
  EXPECT_THROW(LoadWeights(model, TempPath("does_not_exist.safetensors")), std::runtime_error);
  for (const auto& p : {garbage, good, cut, foreign}) std::filesystem::remove(p);
}

}  // namespace
}  // namespace loflat
