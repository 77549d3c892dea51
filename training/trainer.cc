#include "training/trainer.h"

#include <ATen/autocast_mode.h>
#include <torch/torch.h>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "inference/cpu_allocator.h"
#include "inference/op_profile.h"
#include "model/io/weights_io.h"
#include "model/loflat_model.h"
#include "training/confidence_separation.h"
#include "training/homography_dataset.h"
#include "training/losses.h"
#include "training/scene_dataset.h"
#include "training/supervision.h"

namespace loflat {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::atomic<bool> g_stop_requested{false};
void RequestStop(int) {
  g_stop_requested = true;
}

constexpr uint64_t kValidationSeed = 0x5eed0fa1;
constexpr double kCoarsePercent = 0.3;
constexpr int64_t kPadMin = 200;

struct Batch {
  torch::Tensor image0, image1;  // [B, 1, H, W]
  std::vector<std::unique_ptr<PairGeometry>> geometry;
};

// Where the pairs of a batch come from: synthetic scenes of each kind with their shares,
// decided per element by (seed, element index) alone, and homographic pairs for the rest.
struct DataSources {
  const HomographyDataset* homography = nullptr;
  std::vector<std::pair<const SceneDataset*, double>> scenes;
};

// Uniform [0, 1) from (seed, index) by SplitMix64, independent of every other generator.
double ElementUniform(uint64_t seed, uint64_t index) {
  uint64_t z = seed * 0x9e3779b97f4a7c15ull + index + 0x632be59bd9b4e019ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) / 9007199254740992.0;
}

torch::Tensor ToTensor(const cv::Mat& grey) {
  cv::Mat f;
  grey.convertTo(f, CV_32F, 1.0 / 255.0);
  return torch::from_blob(f.data, {1, 1, f.rows, f.cols}, torch::kFloat32).clone();
}

Batch MakeBatch(const DataSources& data, uint64_t seed, uint64_t first, int count) {
  Batch batch;
  std::vector<torch::Tensor> i0, i1;
  for (int b = 0; b < count; ++b) {
    const uint64_t index = first + b;
    const SceneDataset* scene = nullptr;
    if (!data.scenes.empty()) {
      const double u = ElementUniform(seed, index);
      double cumulative = 0;
      for (const auto& [dataset, fraction] : data.scenes) {
        cumulative += fraction;
        if (u < cumulative) {
          scene = dataset;
          break;
        }
      }
    }
    if (scene != nullptr) {
      const SceneSample s = scene->Sample(seed, index);
      i0.push_back(ToTensor(s.image0));
      i1.push_back(ToTensor(s.image1));
      batch.geometry.push_back(std::make_unique<DepthGeometry>(GeometryOf(s)));
      continue;
    }
    const HomographySample s = data.homography->Sample(seed, index);
    i0.push_back(ToTensor(s.image0));
    i1.push_back(ToTensor(s.image1));
    batch.geometry.push_back(
        std::make_unique<HomographyGeometry>(s.H_0to1, s.image0.size(), s.image1.size()));
  }
  batch.image0 = torch::cat(i0);
  batch.image1 = torch::cat(i1);
  return batch;
}

std::vector<const PairGeometry*> GeometryPointers(const Batch& batch) {
  std::vector<const PairGeometry*> out;
  for (const auto& g : batch.geometry) out.push_back(g.get());
  return out;
}

struct StepLosses {
  torch::Tensor total, coarse, fine;
  int64_t n_gt = 0, n_pred = 0;
};

// bf16 autocast for the scope's LibTorch ops (CPU), restored on exit.
class ScopedBf16Autocast {
 public:
  explicit ScopedBf16Autocast(bool enabled) : enabled_(enabled) {
    if (!enabled_) return;
    at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
    at::autocast::set_cpu_enabled(true);
  }
  ~ScopedBf16Autocast() {
    if (!enabled_) return;
    at::autocast::set_cpu_enabled(false);
    at::autocast::clear_cache();
  }
  ScopedBf16Autocast(const ScopedBf16Autocast&) = delete;
  ScopedBf16Autocast& operator=(const ScopedBf16Autocast&) = delete;

 private:
  bool enabled_;
};

StepLosses ForwardLosses(LoflatModel& model, const Batch& batch, bool bf16) {
  const ModelConfig& config = model->config();
  constexpr int kStride = ModelConfig::kCoarseStride;
  const int64_t b = batch.image0.size(0);
  // bf16 (when asked) for the backbone, the coarse transformer and the fine transformer, where
  // nearly all the work is; the dual-softmax, the losses and the fine expectation stay fp32,
  // since the confidence must resolve values near 0 and 1 and the expectation sub-pixel offsets
  // (the fine layers' residual sums and LayerNorms are fp32, so their outputs are too).
  BackboneFeatures both;
  CoarseTokens tokens;
  {
    const ScopedBf16Autocast autocast(bf16);
    both = model->ExtractFeatures(torch::cat({batch.image0, batch.image1}));
    tokens = model->TransformCoarse(both.coarse.slice(0, 0, b), both.coarse.slice(0, b), {}, {});
  }
  both.fine = both.fine.to(torch::kFloat32);
  tokens.f0 = tokens.f0.to(torch::kFloat32);
  tokens.f1 = tokens.f1.to(torch::kFloat32);
  const torch::Tensor conf =
      DualSoftmaxConfidence(tokens.f0, tokens.f1, {}, {}, config.matching.temperature);
  const CoarseMatches predicted =
      ExtractCoarseMatches(conf.detach(), tokens.grid0, tokens.grid1, {}, {},
                           config.matching.threshold, config.matching.border_rm);
  const CoarseSupervision sup =
      BuildCoarseSupervision(GeometryPointers(batch), tokens.grid0, tokens.grid1, kStride);
  const CoarseMatches fine_matches =
      TrainingFineMatches(predicted, sup.matches, b, tokens.grid0.tokens(), tokens.grid1.tokens(),
                          kCoarsePercent, kPadMin);
  MatchOutput out;
  {
    const ScopedBf16Autocast autocast(bf16);
    model->RefineFine(both.fine.slice(0, 0, b), both.fine.slice(0, b), tokens, fine_matches, out);
  }
  out.expec_f = out.expec_f.to(torch::kFloat32);
  const double radius_px = (config.fine.window / 2) * ModelConfig::kFineStride;
  const torch::Tensor targets = FineTargets(sup, fine_matches, tokens.grid1, kStride, radius_px);

  StepLosses losses;
  losses.coarse = CoarseFocalLoss(conf, sup.conf_gt, {}, {});
  losses.fine = FineLoss(out.expec_f, targets);
  losses.total = losses.coarse + losses.fine;
  losses.n_gt = sup.matches.size();
  losses.n_pred = predicted.size();
  return losses;
}

struct Validation {
  double precision = 0, recall = 0, f1 = 0, epe_px = 0;
  int64_t predicted = 0;
  // How the coarse confidence separates right from wrong matches: the chance that a right
  // match has the higher confidence of a (right, wrong) pair (ROC AUC), and the precision of
  // the matches with confidence >= 0.5.
  double confidence_auroc = 0, confident_precision = 0;
  int64_t confident = 0;
};

// Coarse precision/recall (a prediction is correct when its refined image-1 point lies within
// 3 px of the true one) and the median refined end-point error of matches within 8 px.
Validation Validate(LoflatModel& model, const DataSources& data, int pairs, int batch_size) {
  torch::NoGradGuard no_grad;
  model->eval();
  int64_t correct = 0, predicted = 0, truth = 0;
  std::vector<double> errors;
  std::vector<std::pair<double, bool>> scored;  // (confidence, right)
  for (int first = 0; first < pairs; first += batch_size) {
    const Batch batch =
        MakeBatch(data, kValidationSeed, first, std::min(batch_size, pairs - first));
    const MatchOutput out = model->forward(batch.image0, batch.image1);
    const GridSize g0{batch.image0.size(2) / 8, batch.image0.size(3) / 8};
    const GridSize g1{batch.image1.size(2) / 8, batch.image1.size(3) / 8};
    truth += BuildCoarseSupervision(GeometryPointers(batch), g0, g1, 8).matches.size();
    for (int64_t m = 0; m < out.coarse.size(); ++m) {
      const int64_t b = out.coarse.b_ids[m].item<int64_t>();
      const torch::Tensor p0 = out.mkpts0_f[m].to(torch::kFloat64).view({1, 2});
      const torch::Tensor expected = batch.geometry[b]->Warp0To1(p0);
      const double err =
          (expected - out.mkpts1_f[m].to(torch::kFloat64).view({1, 2})).norm().item<double>();
      ++predicted;
      const bool right = std::isfinite(err) && err < 3.0;
      if (right) ++correct;
      scored.emplace_back(out.coarse.mconf[m].item<double>(), right);
      if (std::isfinite(err) && err < 8.0) errors.push_back(err);
    }
  }
  model->train();
  Validation v;
  v.predicted = predicted;
  v.precision = predicted > 0 ? static_cast<double>(correct) / predicted : 0.0;
  v.recall = truth > 0 ? static_cast<double>(correct) / truth : 0.0;
  v.f1 = v.precision + v.recall > 0 ? 2 * v.precision * v.recall / (v.precision + v.recall) : 0.0;
  v.confidence_auroc = RocAuc(scored);
  int64_t confident_right = 0;
  for (const auto& [confidence, right] : scored) {
    if (confidence < 0.5) continue;
    ++v.confident;
    confident_right += right;
  }
  v.confident_precision = v.confident > 0 ? static_cast<double>(confident_right) / v.confident : 0;
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    v.epe_px = errors[errors.size() / 2];
  }
  return v;
}

// A validation set: its name, its pairs and the CSV it is logged to.
struct ValidationSource {
  std::string name;
  DataSources data;
  std::string log_file;
};

struct RunState {
  int64_t step = 0;
  double elapsed_seconds = 0;
  double best_f1 = -1;
};

void SaveCheckpoint(const TrainerOptions& o, LoflatModel& model, torch::optim::AdamW& optimizer,
                    const RunState& state) {
  const fs::path dir = fs::path(o.run_dir) / "checkpoint";
  const fs::path tmp = fs::path(o.run_dir) / "checkpoint.tmp";
  const fs::path old = fs::path(o.run_dir) / "checkpoint.old";
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  SaveWeights(*model, (tmp / "model.safetensors").string(),
              {{"config", o.config}, {"step", std::to_string(state.step)}});
  torch::save(optimizer, (tmp / "optimizer.pt").string());
  nlohmann::json j = {{"step", state.step},       {"elapsed_seconds", state.elapsed_seconds},
                      {"best_f1", state.best_f1}, {"config", o.config},
                      {"seed", o.seed},           {"batch", o.batch},
                      {"width", o.size.width},    {"height", o.size.height}};
  std::ofstream(tmp / "state.json") << j.dump(2) << '\n';
  // Swap in the new checkpoint; at every moment one complete checkpoint exists on disk.
  fs::remove_all(old);
  if (fs::exists(dir)) fs::rename(dir, old);
  fs::rename(tmp, dir);
  fs::remove_all(old);
  fs::copy_file(dir / "model.safetensors", fs::path(o.run_dir) / "last.safetensors",
                fs::copy_options::overwrite_existing);
}

bool LoadCheckpoint(const TrainerOptions& o, LoflatModel& model, torch::optim::AdamW& optimizer,
                    RunState& state) {
  fs::path dir = fs::path(o.run_dir) / "checkpoint";
  if (!fs::exists(dir / "state.json") && fs::exists(fs::path(o.run_dir) / "checkpoint.old")) {
    dir = fs::path(o.run_dir) / "checkpoint.old";  // interrupted while swapping
  }
  if (!fs::exists(dir / "state.json")) return false;
  nlohmann::json j;
  std::ifstream(dir / "state.json") >> j;
  if (j.at("config").get<std::string>() != o.config || j.at("batch").get<int>() != o.batch ||
      j.at("width").get<int>() != o.size.width || j.at("height").get<int>() != o.size.height ||
      j.at("seed").get<uint64_t>() != o.seed) {
    throw std::runtime_error("checkpoint in '" + dir.string() +
                             "' was made with another config, batch, size or seed (" + j.dump() +
                             "); use a new --run_dir, or --init to start from its weights");
  }
  LoadWeights(*model, (dir / "model.safetensors").string());
  torch::load(optimizer, (dir / "optimizer.pt").string());
  state.step = j.at("step").get<int64_t>();
  state.elapsed_seconds = j.at("elapsed_seconds").get<double>();
  state.best_f1 = j.at("best_f1").get<double>();
  return true;
}

std::string FormatDuration(double seconds) {
  std::ostringstream s;
  const auto total = static_cast<int64_t>(seconds);
  s << total / 3600 << "h" << std::setw(2) << std::setfill('0') << (total / 60) % 60 << "m";
  return s.str();
}

// One optimisation step at `step` of the schedule: its batch, learning rate and seed depend on
// the step alone, which is what makes resumption exact.
// Wall time of a step's phases, ms.
struct StepTimes {
  double data = 0, forward = 0, backward = 0, update = 0;
  double total() const { return data + forward + backward + update; }
  StepTimes& operator+=(const StepTimes& o) {
    data += o.data;
    forward += o.forward;
    backward += o.backward;
    update += o.update;
    return *this;
  }
};

struct StepResult {
  StepLosses losses;
  double lr = 0;
  double grad_norm = 0;
  StepTimes ms;
};

StepResult TrainStep(const TrainerOptions& o, LoflatModel& model, torch::optim::AdamW& optimizer,
                     const DataSources& data, int64_t step) {
  using Ms = std::chrono::duration<double, std::milli>;
  StepResult r;
  torch::manual_seed(o.seed * 1000003ull + static_cast<uint64_t>(step));
  r.lr = LearningRate(o, step);
  for (auto& group : optimizer.param_groups()) {
    static_cast<torch::optim::AdamWOptions&>(group.options()).lr(r.lr);
  }
  const auto t0 = Clock::now();
  const Batch batch = MakeBatch(data, o.seed, static_cast<uint64_t>(step) * o.batch, o.batch);
  const auto t1 = Clock::now();
  optimizer.zero_grad();
  r.losses = ForwardLosses(model, batch, o.bf16);
  const auto t2 = Clock::now();
  r.losses.total.backward();
  const auto t3 = Clock::now();
  r.grad_norm = torch::nn::utils::clip_grad_norm_(model->parameters(), o.clip_norm);
  optimizer.step();
  const auto t4 = Clock::now();
  r.ms = {Ms(t1 - t0).count(), Ms(t2 - t1).count(), Ms(t3 - t2).count(), Ms(t4 - t3).count()};
  return r;
}

// Steps that change nothing on disk: per-phase wall times, then the operators of all steps
// but the first (which pays for first-touch allocations).
void ProfileSteps(const TrainerOptions& o, LoflatModel& model, torch::optim::AdamW& optimizer,
                  const DataSources& data, int64_t first_step) {
  using Ms = std::chrono::duration<double, std::milli>;
  StepTimes sum;
  std::unique_ptr<OpProfile> profile;
  const auto profiled_start = Clock::now();
  auto profiled_from = profiled_start;
  for (int i = 0; i < o.profile_steps; ++i) {
    if (i == 1) {
      profile = std::make_unique<OpProfile>(o.profile_shapes);
      profiled_from = Clock::now();
    }
    const StepResult p = TrainStep(o, model, optimizer, data, first_step + i);
    std::cerr << std::fixed << std::setprecision(0) << "profile step " << i + 1 << '/'
              << o.profile_steps << ": data " << p.ms.data << " ms, forward " << p.ms.forward
              << " ms, backward " << p.ms.backward << " ms, clip+AdamW " << p.ms.update << " ms\n";
    if (i == 0 && o.profile_steps > 1) continue;
    sum += p.ms;
  }
  const int counted = std::max(1, o.profile_steps - 1);
  const double step_ms = sum.total() / counted;
  std::cout << std::fixed << std::setprecision(1) << "training step, " << o.config << ", batch "
            << o.batch << ", " << o.size.width << 'x' << o.size.height
            << (o.bf16 ? ", bf16 autocast" : ", fp32") << ", " << torch::get_num_threads()
            << " threads, mean of " << counted << " steps: " << step_ms << " ms ("
            << 1000.0 / step_ms << " it/s, " << 1000.0 * o.batch / step_ms << " pairs/s)\n  data "
            << sum.data / counted << " ms, forward " << sum.forward / counted << " ms, backward "
            << sum.backward / counted << " ms, clip+AdamW " << sum.update / counted << " ms\n";
  const CachingAllocatorStats cache = CachingCpuAllocatorStats();
  std::cout << "  large CPU blocks since start: " << cache.hits << " reused, " << cache.misses
            << " new; " << (cache.cached_bytes >> 20) << " MiB cached, " << (cache.live_bytes >> 20)
            << " MiB live\n";
  if (profile) {
    const double wall_ms = Ms(Clock::now() - profiled_from).count();
    std::cout << "operators over " << counted << " steps (" << std::setprecision(0) << wall_ms
              << " ms of wall time):\n";
    PrintOpTable(std::cout, profile->Finish(), 40, wall_ms);
  }
}

// The datasets a run trains and validates on; the sources point into the datasets it owns.
struct RunData {
  std::unique_ptr<HomographyDataset> train, validation;
  std::vector<std::unique_ptr<SceneDataset>> scene_sets;
  DataSources train_data;
  std::vector<ValidationSource> sources;  // homographies first
};

// Synthetic scenes only where asked for (each loads the photographs again). Validation pairs of
// rooms, object rings and planes are always their hard cases, courtyards' the defaults, so that
// every run is validated on the same pairs.
RunData LoadRunData(const TrainerOptions& o) {
  RunData d;
  const HomographyDatasetOptions data_options =
      o.hard_cases ? HardTrainingDataOptions(o.size) : DefaultTrainingDataOptions(o.size);
  d.train = std::make_unique<HomographyDataset>(o.data_dir, DataSplit::kTrain, data_options);
  d.validation = std::make_unique<HomographyDataset>(o.data_dir, DataSplit::kValidation,
                                                     DefaultTrainingDataOptions(o.size));
  std::cerr << "loflat_train: " << d.train->source_count() << " training and "
            << d.validation->source_count() << " validation photographs from " << o.data_dir
            << '\n';
  d.train_data = {d.train.get(), {}};
  d.sources = {{"homography", {d.validation.get(), {}}, "log.csv"}};
  double mixed = 0;
  for (const SceneKind kind : kSceneKinds) {
    double fraction = 0;
    for (const auto& [k, f] : o.scene_mix) fraction += k == kind ? f : 0.0;
    if (fraction <= 0 && !o.validate_only) continue;
    if (fraction > 0) {
      // Courtyards keep their defaults unless --hard_cases; the other kinds exist for them.
      const bool hard = o.hard_cases || kind != SceneKind::kCourtyard;
      d.scene_sets.push_back(std::make_unique<SceneDataset>(
          o.data_dir, DataSplit::kTrain,
          hard ? HardSceneDataOptions(kind, o.size) : DefaultSceneDataOptions(o.size)));
      d.train_data.scenes.emplace_back(d.scene_sets.back().get(), fraction);
      mixed += fraction;
    }
    const SceneDatasetOptions validation_options = kind == SceneKind::kCourtyard
                                                       ? DefaultSceneDataOptions(o.size)
                                                       : HardSceneDataOptions(kind, o.size);
    d.scene_sets.push_back(
        std::make_unique<SceneDataset>(o.data_dir, DataSplit::kValidation, validation_options));
    const std::string name = SceneKindName(kind);
    d.sources.push_back({name,
                         {d.validation.get(), {{d.scene_sets.back().get(), 1.0}}},
                         kind == SceneKind::kCourtyard ? "scene_val.csv" : name + "_val.csv"});
  }
  if (mixed > 1 + 1e-9) throw std::runtime_error("the scene shares of the mix sum to more than 1");
  if (mixed > 0) {
    std::cerr << "loflat_train: scene pairs for a fraction " << mixed << " of the batch elements ("
              << (o.hard_cases ? "hard cases" : "defaults") << ")\n";
  }
  return d;
}

// --validate_only: every source's figures and their mean F1 on stdout.
void PrintValidation(const TrainerOptions& o, LoflatModel& model,
                     const std::vector<ValidationSource>& sources) {
  double f1_sum = 0;
  for (const ValidationSource& source : sources) {
    const Validation v = Validate(model, source.data, o.validation_pairs, o.batch);
    f1_sum += v.f1;
    std::cout << std::fixed << std::setprecision(3) << source.name << ": P " << v.precision << " R "
              << v.recall << " F1 " << v.f1 << " EPE " << v.epe_px << " px (" << v.predicted
              << " matches in " << o.validation_pairs << " pairs); confidence: ROC AUC "
              << v.confidence_auroc << ", precision " << v.confident_precision << " of the "
              << v.confident << " >= 0.5\n";
  }
  std::cout << "mean F1 " << f1_sum / sources.size() << '\n';
}

// Every source's validation at state.step, in source order. The scene kinds' figures go to their
// own CSV files (the homographic ones go with the step's row of log.csv); the weights of the
// highest mean F1 so far are kept as best.safetensors.
std::vector<Validation> ValidateAndKeepBest(const TrainerOptions& o, LoflatModel& model,
                                            const std::vector<ValidationSource>& sources,
                                            RunState& state) {
  std::vector<Validation> results;
  double f1_sum = 0;
  for (size_t i = 0; i < sources.size(); ++i) {
    results.push_back(Validate(model, sources[i].data, o.validation_pairs, o.batch));
    const Validation& v = results.back();
    f1_sum += v.f1;
    if (i == 0) continue;
    const fs::path scene_log_path = fs::path(o.run_dir) / sources[i].log_file;
    const bool new_scene_log = !fs::exists(scene_log_path);
    std::ofstream scene_log(scene_log_path, std::ios::app);
    if (new_scene_log) scene_log << "step,val_precision,val_recall,val_f1,val_epe_px\n";
    scene_log << state.step << ',' << v.precision << ',' << v.recall << ',' << v.f1 << ','
              << v.epe_px << '\n';
  }
  const double mean_f1 = f1_sum / sources.size();
  if (mean_f1 > state.best_f1) {
    state.best_f1 = mean_f1;
    SaveWeights(*model, (fs::path(o.run_dir) / "best.safetensors").string(),
                {{"config", o.config},
                 {"step", std::to_string(state.step)},
                 {"val_f1", std::to_string(mean_f1)}});
  }
  return results;
}

// log.csv, appended to; its header when it is new.
std::ofstream OpenLog(const TrainerOptions& o) {
  const fs::path log_path = fs::path(o.run_dir) / "log.csv";
  const bool new_log = !fs::exists(log_path);
  std::ofstream log(log_path, std::ios::app);
  if (new_log) {
    log << "step,elapsed_s,lr,loss,loss_coarse,loss_fine,n_gt,n_pred,grad_norm,val_precision,"
           "val_recall,val_f1,val_epe_px\n";
  }
  return log;
}

void LogStep(std::ofstream& log, int64_t step, double elapsed_seconds, const StepResult& r,
             const Validation* v) {
  const StepLosses& losses = r.losses;
  log << step << ',' << elapsed_seconds << ',' << r.lr << ',' << losses.total.item<double>() << ','
      << losses.coarse.item<double>() << ',' << losses.fine.item<double>() << ',' << losses.n_gt
      << ',' << losses.n_pred << ',' << r.grad_norm;
  if (v != nullptr) {
    log << ',' << v->precision << ',' << v->recall << ',' << v->f1 << ',' << v->epe_px;
  } else {
    log << ",,,,";
  }
  log << '\n' << std::flush;
}

// "step 40/1600 | 0.218 it/s (0.874 pairs/s) | loss ... | lr ... | ETA ..." and, after a
// validation, every source's figures.
void PrintProgress(const TrainerOptions& o, int64_t step, int64_t last_step, double rate,
                   const StepResult& r, const std::vector<ValidationSource>& sources,
                   const std::vector<Validation>& validation) {
  const StepLosses& losses = r.losses;
  std::cerr << "step " << step << '/' << last_step << " | " << std::fixed << std::setprecision(3)
            << rate << " it/s (" << rate * o.batch << " pairs/s) | loss "
            << losses.total.item<double>() << " (c " << losses.coarse.item<double>() << ", f "
            << losses.fine.item<double>() << ") | lr " << std::scientific << std::setprecision(2)
            << r.lr << std::fixed << " | ETA " << FormatDuration((last_step - step) / rate);
  for (size_t i = 0; i < validation.size(); ++i) {
    const Validation& v = validation[i];
    std::cerr << std::setprecision(3) << (i == 0 ? " | val" : " | " + sources[i].name) << " P "
              << v.precision << " R " << v.recall << " F1 " << v.f1 << " EPE " << v.epe_px << " px";
  }
  std::cerr << '\n';
}

// A fresh model of the preset, resumed from the run's checkpoint or initialised from
// --init weights (tensors new to the preset allowed).
void StartModel(const TrainerOptions& o, LoflatModel& model, torch::optim::AdamW& optimizer,
                RunState& state) {
  if (LoadCheckpoint(o, model, optimizer, state)) {
    std::cerr << "loflat_train: resumed " << o.run_dir << " at step " << state.step << '\n';
  } else if (!o.init_weights.empty()) {
    WeightsLoadOptions allow;
    allow.allow_missing = true;
    const WeightsLoadReport r = LoadWeights(*model, o.init_weights, allow);
    std::cerr << "loflat_train: initialised from " << o.init_weights << ": " << r.Summary() << '\n';
  }
}

}  // namespace

double LearningRate(const TrainerOptions& o, int64_t step) {
  if (step < o.warmup_steps) return o.lr * (0.1 + 0.9 * static_cast<double>(step) / o.warmup_steps);
  const double span = std::max<double>(1.0, static_cast<double>(o.total_steps - o.warmup_steps));
  const double t = std::min(1.0, (step - o.warmup_steps) / span);
  return o.lr * (0.05 + 0.95 * 0.5 * (1.0 + std::cos(M_PI * t)));
}

void Train(const TrainerOptions& o) {
  if (o.profile_steps <= 0 && !o.validate_only) fs::create_directories(o.run_dir);
  const RunData data = LoadRunData(o);
  torch::manual_seed(o.seed);
  LoflatModel model(ModelConfig::Preset(o.config));
  model->train();
  torch::optim::AdamW optimizer(model->parameters(),
                                torch::optim::AdamWOptions(o.lr).weight_decay(o.weight_decay));
  RunState state;
  StartModel(o, model, optimizer, state);
  if (o.profile_steps > 0) return ProfileSteps(o, model, optimizer, data.train_data, state.step);
  if (o.validate_only) return PrintValidation(o, model, data.sources);

  std::ofstream log = OpenLog(o);
  std::signal(SIGINT, RequestStop);
  std::signal(SIGTERM, RequestStop);
  const int64_t last_step = o.max_steps >= 0 ? o.max_steps : o.total_steps;
  const auto run_start = Clock::now();
  auto last_checkpoint = Clock::now();
  double window_seconds = 0;
  int window_steps = 0;
  const double elapsed_at_start = state.elapsed_seconds;
  while (state.step < last_step && !g_stop_requested) {
    const StepResult r = TrainStep(o, model, optimizer, data.train_data, state.step);
    ++state.step;
    const double step_seconds = r.ms.total() / 1000.0;
    state.elapsed_seconds += step_seconds;
    window_seconds += step_seconds;
    ++window_steps;

    const bool validate = state.step % o.validate_every == 0 || state.step == last_step;
    const std::vector<Validation> validation =
        validate ? ValidateAndKeepBest(o, model, data.sources, state) : std::vector<Validation>();
    LogStep(log, state.step, state.elapsed_seconds, r, validate ? &validation[0] : nullptr);
    if (state.step % o.log_every == 0 || validate) {
      PrintProgress(o, state.step, last_step, window_steps / window_seconds, r, data.sources,
                    validation);
      window_seconds = 0;
      window_steps = 0;
    }
    if (std::chrono::duration<double>(Clock::now() - last_checkpoint).count() >
        o.checkpoint_minutes * 60.0) {
      SaveCheckpoint(o, model, optimizer, state);
      last_checkpoint = Clock::now();
    }
    const double run_minutes =
        std::chrono::duration<double>(Clock::now() - run_start).count() / 60.0;
    if (o.max_minutes > 0 && run_minutes > o.max_minutes) break;
  }
  SaveCheckpoint(o, model, optimizer, state);
  std::cerr << "loflat_train: stopped at step " << state.step << " after "
            << FormatDuration(state.elapsed_seconds - elapsed_at_start) << " (total "
            << FormatDuration(state.elapsed_seconds) << "); checkpoint in " << o.run_dir
            << "/checkpoint\n";
}

}  // namespace loflat
