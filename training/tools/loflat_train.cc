// loflat_train: trains a LoFLAT preset on homographic pairs of photographs, with checkpoints
// that resume exactly.
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "common/command_line.h"
#include "inference/cpu_allocator.h"
#include "inference/threads.h"
#include "model/model_config.h"
#include "training/trainer.h"

namespace {

// "room:0.2,plane:0.1" -> the kinds and their shares; throws UsageError naming a bad entry.
std::vector<std::pair<loflat::SceneKind, double>> ParseMix(const std::string& text) {
  std::vector<std::pair<loflat::SceneKind, double>> mix;
  std::stringstream entries(text);
  std::string entry;
  double total = 0;
  while (std::getline(entries, entry, ',')) {
    const size_t colon = entry.find(':');
    try {
      if (colon == std::string::npos) throw std::invalid_argument("no ':'");
      size_t used = 0;
      const double share = std::stod(entry.substr(colon + 1), &used);
      if (used != entry.size() - colon - 1 || !(share >= 0 && share <= 1))
        throw std::invalid_argument("share not in [0, 1]");
      mix.emplace_back(loflat::ParseSceneKind(entry.substr(0, colon)), share);
      total += share;
    } catch (const std::exception& e) {
      throw loflat::UsageError("--mix entry '" + entry + "': " + e.what() +
                               " (expected KIND:SHARE, KIND one of courtyard, room, objects, "
                               "plane)");
    }
  }
  if (mix.empty()) throw loflat::UsageError("--mix is empty");
  if (total > 1 + 1e-9) throw loflat::UsageError("--mix shares sum to more than 1");
  return mix;
}

}  // namespace

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      "loflat_train", "--data DIR --run_dir DIR [options]",
      {OptionSpec{"data", "DIR",
                  "photographs for homographic pairs (e.g. ../shared/data/textures)"},
       OptionSpec{"run_dir", "DIR", "checkpoints, log.csv, best/last weights; resumed if present"},
       OptionSpec{"config", "NAME", "preset: loflat-s (default), loflat, loftr, loftr-s"},
       OptionSpec{"init", "WEIGHTS",
                  "start from these weights (tensors new to the preset allowed)"},
       OptionSpec{"size", "WxH", "training image size, multiples of 8 (default 320x240)"},
       OptionSpec{"batch", "N", "pairs per step (default 4)"},
       OptionSpec{"lr", "LR", "peak learning rate (default 4e-4)"},
       OptionSpec{"warmup", "STEPS", "linear warm-up steps (default 1000)"},
       OptionSpec{"total_steps", "N", "length of the cosine schedule (default 300000)"},
       OptionSpec{"max_steps", "N", "stop at this step (default: total_steps)"},
       OptionSpec{"max_minutes", "M", "stop this run after M minutes of wall time"},
       OptionSpec{"checkpoint_minutes", "M", "checkpoint interval (default 5)"},
       OptionSpec{"validate_every", "N", "validation interval in steps (default 500)"},
       OptionSpec{"validation_pairs", "N", "fixed validation pairs (default 48)"},
       OptionSpec{"seed", "N", "data and initialisation seed (default 66)"},
       OptionSpec{"threads", "N", "intra-op threads (default: all cores)"},
       OptionSpec{"bf16", "", "bf16 autocast for the forward pass"},
       OptionSpec{"blas_threads", "N",
                  "OpenBLAS threads (default 1: its spinning threads stall LibTorch's)"},
       OptionSpec{"scene_fraction", "F", "share of pairs from synthetic courtyards (default 0)"},
       OptionSpec{"mix", "KIND:F,...",
                  "shares of synthetic scene kinds: courtyard, room, objects, plane (the rest "
                  "homographic); replaces --scene_fraction"},
       OptionSpec{"hard_cases", "",
                  "in every source: rotations up to 180 degrees, relighting, exposure, vignetting"},
       OptionSpec{"validate_only", "",
                  "validate the --init weights (or the run's checkpoint) on every source and stop"},
       OptionSpec{"profile_steps", "N",
                  "time N steps from the loaded state (phases and operators); writes nothing"},
       OptionSpec{"profile_shapes", "", "with --profile_steps: operators by input shapes too"},
       OptionSpec{"cache_gb", "G",
                  "free CPU memory the caching allocator keeps for reuse (default 8)"},
       OptionSpec{"system_allocator", "",
                  "keep LibTorch's default CPU allocator (a fresh mmap per large tensor)"}});
  return loflat::RunTool("loflat_train", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    if (!cl.positional().empty())
      throw loflat::UsageError("unexpected argument " + cl.positional()[0]);
    if (!cl.Has("data") || !cl.Has("run_dir"))
      throw loflat::UsageError("--data and --run_dir are required");
    loflat::TrainerOptions o;
    o.data_dir = cl.Get("data");
    o.run_dir = cl.Get("run_dir");
    o.config = cl.Get("config", o.config);
    loflat::ModelConfig::Preset(o.config);  // validates the name
    o.init_weights = cl.Get("init");
    const auto [width, height] = cl.GetSize("size", {o.size.width, o.size.height}, 64, 2048, 8);
    o.size = {width, height};
    o.batch = cl.GetInt("batch", o.batch, 1, 256);
    o.lr = cl.GetDouble("lr", o.lr, 1e-7, 1.0);
    o.warmup_steps = cl.GetInt("warmup", o.warmup_steps, 1, 10000000);
    o.total_steps = cl.GetInt("total_steps", static_cast<int>(o.total_steps), 1, 100000000);
    o.max_steps = cl.GetInt("max_steps", -1, 1, 100000000);
    o.max_minutes = cl.GetDouble("max_minutes", -1, 0.01, 1e6);
    o.checkpoint_minutes = cl.GetDouble("checkpoint_minutes", o.checkpoint_minutes, 0.01, 1e4);
    o.validate_every = cl.GetInt("validate_every", o.validate_every, 1, 100000000);
    o.validation_pairs = cl.GetInt("validation_pairs", o.validation_pairs, 1, 100000);
    o.seed = static_cast<uint64_t>(cl.GetInt("seed", 66, 0, 2147483647));
    o.bf16 = cl.Has("bf16");
    if (cl.Has("mix") && cl.Has("scene_fraction"))
      throw loflat::UsageError("give --mix or --scene_fraction, not both");
    if (cl.Has("scene_fraction")) {
      o.scene_mix = {
          {loflat::SceneKind::kCourtyard, cl.GetDouble("scene_fraction", 0.0, 0.0, 1.0)}};
    }
    if (cl.Has("mix")) o.scene_mix = ParseMix(cl.Get("mix"));
    o.hard_cases = cl.Has("hard_cases");
    o.validate_only = cl.Has("validate_only");
    o.profile_steps = cl.GetInt("profile_steps", 0, 1, 10000);
    o.profile_shapes = cl.Has("profile_shapes");
    loflat::ConfigureTorchThreads(cl.GetInt("threads", 0, 0, 1024));
    if (!loflat::ConfigureBlasThreads(cl.GetInt("blas_threads", 1, 1, 1024))) {
      std::cerr << "loflat_train: the BLAS is not OpenBLAS; --blas_threads has no effect\n";
    }
    // Each step allocates the same large activations and gradients again; reusing them saves
    // the page faults of fresh mmaps (cpu_allocator.h).
    // The cap must hold a whole step's working set: at 2 GiB the largest blocks (the 1/2-
    // resolution activations) were given back and faulted in again every step.
    const double cache_gb = cl.GetDouble("cache_gb", 8.0, 0.0, 1024.0);
    if (!cl.Has("system_allocator")) {
      loflat::InstallCachingCpuAllocator(static_cast<int64_t>(cache_gb * (int64_t{1} << 30)));
    }
    loflat::Train(o);
    return 0;
  });
}
