// The training loop on a tiny synthetic data folder: it runs, logs, checkpoints, and a resumed
// run ends with exactly the weights of an uninterrupted one.
#include "training/trainer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "model/io/weights_io.h"
#include "model/loflat_model.h"
#include "synthetic/procedural_texture.h"
#include "training/homography_dataset.h"
#include "training/test_folders.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;

fs::path MakeDataFolder() {
  return MakeTextureFolder(40, {160, 120},
                           [](int i) { return "sub/tex_" + std::to_string(i) + ".png"; });
}

TrainerOptions TinyRun(const fs::path& data, const fs::path& run, int64_t max_steps) {
  TrainerOptions o;
  o.data_dir = data.string();
  o.run_dir = run.string();
  o.config = "loflat-s";
  o.size = {96, 64};
  o.batch = 1;
  o.warmup_steps = 2;
  o.total_steps = 10;
  o.max_steps = max_steps;
  o.validate_every = 1000;
  o.validation_pairs = 2;
  return o;
}

std::map<std::string, torch::Tensor> WeightsOf(const fs::path& file) {
  LoflatModel model(ModelConfig::Preset("loflat-s"));
  LoadWeights(*model, file.string());
  std::map<std::string, torch::Tensor> out;
  for (const auto& [name, t] : NamedTensors(*model)) out.emplace(name, t.clone());
  return out;
}

int CountLines(const fs::path& file) {
  std::ifstream in(file);
  int lines = 0;
  for (std::string line; std::getline(in, line);) ++lines;
  return lines;
}

TEST(Trainer, ResumedRunEqualsUninterruptedRun) {
  const fs::path data = MakeDataFolder();
  const fs::path straight = TestDir("straight");
  const fs::path resumed = TestDir("resumed");
  fs::remove_all(straight);
  fs::remove_all(resumed);

  Train(TinyRun(data, straight, 4));
  Train(TinyRun(data, resumed, 2));
  ASSERT_TRUE(fs::exists(resumed / "checkpoint" / "state.json"));
  Train(TinyRun(data, resumed, 4));

  EXPECT_EQ(CountLines(straight / "log.csv"), 1 + 4);
  EXPECT_EQ(CountLines(resumed / "log.csv"), 1 + 4);
  EXPECT_TRUE(fs::exists(straight / "best.safetensors"));
  const auto a = WeightsOf(straight / "last.safetensors");
  const auto b = WeightsOf(resumed / "last.safetensors");
  ASSERT_EQ(a.size(), b.size());
  double max_diff = 0;
  for (const auto& [name, t] : a) {
    max_diff = std::max(
        max_diff,
        (t.to(torch::kFloat64) - b.at(name).to(torch::kFloat64)).abs().max().item<double>());
  }
  EXPECT_LT(max_diff, 1e-6);
  // Training moved the weights away from the initialisation.
  torch::manual_seed(66);
  LoflatModel init(ModelConfig::Preset("loflat-s"));
  EXPECT_FALSE(torch::allclose(NamedTensors(*init).at("loftr_coarse.layers.0.q_proj.weight"),
                               a.at("loftr_coarse.layers.0.q_proj.weight")));

  // A checkpoint made with other settings is refused, not silently mixed.
  TrainerOptions other = TinyRun(data, resumed, 6);
  other.batch = 2;
  EXPECT_THROW(Train(other), std::runtime_error);
  for (const auto& dir : {data, straight, resumed}) fs::remove_all(dir);
}

TEST(Trainer, ProfileStepsReportPhasesAndOperatorsAndWriteNothing) {
  const fs::path data = MakeDataFolder();
  const fs::path run = TestDir("profile");
  fs::remove_all(run);
  TrainerOptions o = TinyRun(data, run, 4);
  o.profile_steps = 2;
  o.bf16 = true;
  o.scene_mix = {{SceneKind::kCourtyard, 0.5}};
  testing::internal::CaptureStdout();
  Train(o);
  const std::string out = testing::internal::GetCapturedStdout();
  EXPECT_NE(out.find("training step, loflat-s, batch 1, 96x64, bf16 autocast"), std::string::npos)
      << out;
  EXPECT_NE(out.find("backward"), std::string::npos);
  EXPECT_NE(out.find("aten::convolution_backward"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(run));
  fs::remove_all(data);
}

TEST(Trainer, LearningRateSchedule) {
  TrainerOptions o;
  o.lr = 1e-3;
  o.warmup_steps = 100;
  o.total_steps = 1100;
  EXPECT_NEAR(LearningRate(o, 0), 1e-4, 1e-12);
  EXPECT_NEAR(LearningRate(o, 50), 5.5e-4, 1e-12);
  EXPECT_NEAR(LearningRate(o, 100), 1e-3, 1e-12);
  EXPECT_NEAR(LearningRate(o, 600), 1e-3 * (0.05 + 0.95 * 0.5), 1e-12);
  EXPECT_NEAR(LearningRate(o, 1100), 5e-5, 1e-12);
  EXPECT_NEAR(LearningRate(o, 5000), 5e-5, 1e-12);
}

TEST(HomographyDataset, SamplesArePureFunctionsOfSeedAndIndex) {
  const fs::path data = MakeDataFolder();
  const HomographyDataset train(data.string(), DataSplit::kTrain,
                                DefaultTrainingDataOptions({96, 64}));
  const HomographyDataset val(data.string(), DataSplit::kValidation,
                              DefaultTrainingDataOptions({96, 64}));
  EXPECT_GE(val.source_count(), 1u);
  EXPECT_GE(train.source_count(), 30u);
  const HomographySample a = train.Sample(1, 7), b = train.Sample(1, 7), c = train.Sample(1, 8);
  EXPECT_EQ(cv::norm(a.image0, b.image0, cv::NORM_L1), 0.0);
  EXPECT_EQ(cv::norm(a.image1, b.image1, cv::NORM_L1), 0.0);
  EXPECT_GT(cv::norm(a.image0, c.image0, cv::NORM_L1), 0.0);
  EXPECT_EQ(a.image0.size(), cv::Size(96, 64));
  EXPECT_THROW(HomographyDataset((data / "missing").string(), DataSplit::kTrain,
                                 DefaultTrainingDataOptions({96, 64})),
               std::runtime_error);
  fs::remove_all(data);
}

}  // namespace
}  // namespace loflat
