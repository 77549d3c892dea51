// loflat_bench: per-stage timings of the matcher (medians of repeated runs), parameter count,
// analytic multiply-adds and the arithmetic rate achieved.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include "common/command_line.h"
#include "matcher/flops.h"
#include "matcher/loflat_model.h"
#include "matcher/threads.h"

namespace loflat {
namespace {

struct StageTiming {
  std::string name;
  double macs;
  std::vector<double> ms;
};

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double TimeMs(const std::function<void()>& work) {
  const auto start = std::chrono::steady_clock::now();
  work();
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

// Random coarse pairs for the fine stage, so that its cost is measured at a fixed match count
// whatever the (random) weights would match.
CoarseMatches RandomMatches(int64_t count, int64_t tokens0, int64_t tokens1) {
  CoarseMatches m;
  m.b_ids = torch::zeros({count}, torch::kLong);
  m.i_ids = torch::randint(tokens0, {count}, torch::kLong);
  m.j_ids = torch::randint(tokens1, {count}, torch::kLong);
  m.mconf = torch::zeros({count});
  return m;
}

void BenchConfig(const std::string& name, int width, int height, int repeats, int fine_matches) {
  torch::manual_seed(0);
  LoflatModel model(ModelConfig::Preset(name));
  model->eval();
  torch::NoGradGuard no_grad;
  const ModelConfig& config = model->config();
  const StageMacs macs = AnalyticMacs(config, height, width, height, width);
  const torch::Tensor images = torch::rand({2, 1, height, width});

  std::vector<StageTiming> stages = {
      {"backbone", macs.backbone, {}},
      {"coarse transformer", macs.coarse_transformer, {}},
      {"coarse matching", macs.coarse_matching, {}},
      {"fine stage (" + std::to_string(fine_matches) + " matches)",
       macs.fine_per_match * fine_matches, {}}};
  for (int run = 0; run <= repeats; ++run) {  // run 0 warms up and is not counted
    BackboneFeatures feats;
    CoarseTokens tokens;
    torch::Tensor conf;
    const double t_backbone = TimeMs([&] { feats = model->ExtractFeatures(images); });
    const torch::Tensor c0 = feats.coarse.slice(0, 0, 1), c1 = feats.coarse.slice(0, 1, 2);
    const double t_coarse = TimeMs([&] { tokens = model->TransformCoarse(c0, c1, {}, {}); });
    const double t_match = TimeMs([&] {
      conf = DualSoftmaxConfidence(tokens.f0, tokens.f1, {}, {}, config.matching.temperature);
      ExtractCoarseMatches(conf, tokens.grid0, tokens.grid1, {}, {}, config.matching.threshold,
                           config.matching.border_rm);
    });
    const CoarseMatches matches =
        RandomMatches(fine_matches, tokens.grid0.tokens(), tokens.grid1.tokens());
    MatchOutput out;
    const double t_fine = TimeMs([&] {
      model->RefineFine(feats.fine.slice(0, 0, 1), feats.fine.slice(0, 1, 2), tokens, matches,
                        out);
    });
    if (run == 0) continue;
    for (auto [stage, ms] : {std::pair{0, t_backbone}, {1, t_coarse}, {2, t_match}, {3, t_fine}}) {
      stages[stage].ms.push_back(ms);
    }
  }

  std::printf("\nconfig %s  |  %dx%d pair  |  %d threads  |  %.3f M parameters  |  median of %d\n",
              name.c_str(), width, height, torch::get_num_threads(),
              CountParameters(*model) / 1e6, repeats);
  std::printf("%-30s %10s %10s %10s\n", "stage", "ms", "GMAC", "GFLOP/s");
  double total_ms = 0, total_macs = 0;
  for (const auto& s : stages) {
    const double ms = Median(s.ms);
    total_ms += ms;
    total_macs += s.macs;
    std::printf("%-30s %10.1f %10.2f %10.1f\n", s.name.c_str(), ms, s.macs / 1e9,
                2.0 * s.macs / (ms * 1e6));
  }
  std::printf("%-30s %10.1f %10.2f %10.1f\n", "total", total_ms, total_macs / 1e9,
              2.0 * total_macs / (total_ms * 1e6));
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      "loflat_bench", "[options]",
      {OptionSpec{"config", "NAME", "preset to time, or 'all' (default all)"},
       OptionSpec{"size", "WxH", "input size of both images, multiples of 8 (default 640x480)"},
       OptionSpec{"threads", "N", "intra-op threads (default: all cores)"},
       OptionSpec{"repeats", "R", "timed runs per stage after one warm-up (default 5)"},
       OptionSpec{"fine_matches", "M", "matches fed to the fine stage (default 1000)"}});
  return loflat::RunTool("loflat_bench", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    if (!cl.positional().empty()) throw loflat::UsageError("unexpected argument " + cl.positional()[0]);
    const auto [width, height] = cl.GetSize("size", {640, 480}, 32, 8192, 8);
    const int repeats = cl.GetInt("repeats", 5, 1, 1000);
    const int fine_matches = cl.GetInt("fine_matches", 1000, 1, 1000000);
    loflat::ConfigureTorchThreads(cl.GetInt("threads", 0, 0, 1024));
    const std::string config = cl.Get("config", "all");
    const std::vector<std::string> configs =
        config == "all" ? loflat::ModelConfig::PresetNames() : std::vector<std::string>{config};
    for (const auto& name : configs) {
      loflat::ModelConfig::Preset(name);  // validates the name before any work
    }
    for (const auto& name : configs) {
      loflat::BenchConfig(name, width, height, repeats, fine_matches);
    }
    return 0;
  });
}
