// loflat_bench: per-stage timings of the matcher (medians of repeated runs) on the reference
// model and on the inference fast path (float32 and bf16), with analytic multiply-adds, the
// arithmetic rate achieved and its share of this machine's measured peak for the same kind of
// work (a large convolution and a large matrix product, timed at start-up), the per-pair cost
// with cached per-image features (the backbone's and, on the fast path, the coarse tokens after
// the transformer's leading self layers), peak resident memory, the BLAS in use and bf16
// agreement.
#include <dlfcn.h>
#include <link.h>
#include <sys/resource.h>

#include <torch/csrc/autograd/profiler_legacy.h>

#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "common/command_line.h"
#include "inference/cpu_allocator.h"
#include "inference/flops.h"
#include "inference/inference_optimization.h"
#include "inference/measured_peaks.h"
#include "inference/precision_agreement.h"
#include "inference/stage_benchmark.h"
#include "inference/threads.h"
#include "model/io/model_loading.h"
#include "model/loflat_model.h"

namespace loflat {
namespace {

std::vector<std::string> SplitList(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream in(text);
  for (std::string item; std::getline(in, item, ',');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

std::pair<int, int> ParseSize(const std::string& text) {
  int w = 0, h = 0;
  char x = 0, rest = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &w, &x, &h, &rest) != 3 || (x != 'x' && x != 'X') ||
      w < 32 || h < 32 || w > 8192 || h > 8192 || w % 8 || h % 8) {
    throw UsageError("--size must be WxH with multiples of 8 in [32, 8192], got '" + text + "'");
  }
  return {w, h};
}

double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;
}

// ---------------------------------------------------------------------------------------------
// The BLAS that LibTorch's float32 products resolve to.

int CollectLibrary(dl_phdr_info* info, size_t, void* data) {
  const std::string name = info->dlpi_name ? info->dlpi_name : "";
  for (const char* key : {"blas", "atlas", "mkl", "lapack", "dnnl", "gomp", "omp"}) {
    if (name.find(key) != std::string::npos) {
      static_cast<std::vector<std::string>*>(data)->push_back(name);
      break;
    }
  }
  return 0;
}

void ReportBlas() {
  std::vector<std::string> libraries;
  dl_iterate_phdr(CollectLibrary, &libraries);
  std::string provider = "(none)";
  if (void* sgemm = dlsym(RTLD_DEFAULT, "sgemm_")) {
    Dl_info info{};
    if (dladdr(sgemm, &info) && info.dli_fname) provider = info.dli_fname;
  }
  std::printf("BLAS: sgemm_ from %s\n", provider.c_str());
  for (const auto& lib : libraries) std::printf("      loaded %s\n", lib.c_str());
  const bool atlas = provider.find("atlas") != std::string::npos;
  const bool reference = provider.find("/blas/libblas") != std::string::npos ||
                         provider.find("libblas.so") != std::string::npos;
  if (atlas || reference || provider == "(none)") {
    std::printf(
        "WARNING: float32 products use %s BLAS; LibTorch's GEMM is several times slower "
        "than with OpenBLAS (link OpenBLAS first, see CMakeLists.txt)\n",
        atlas ? "ATLAS" : (reference ? "the reference" : "an unknown"));
  }
}

std::string AtenCapability() {
  const std::string config = torch::show_config();
  const std::string key = "CPU capability usage: ";
  const size_t at = config.find(key);
  if (at == std::string::npos) return "unknown";
  return config.substr(at + key.size(), config.find('\n', at) - at - key.size());
}

// ---------------------------------------------------------------------------------------------
// bf16 agreement on a synthetic pair: a smooth random texture and a translated crop of it.

void ReportBf16Agreement(LoflatModel& model, int width, int height, bool trained) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(42);
  const ShiftedPair pair = MakeShiftedTexturePair(width, height);
  ModelConfig& config = model->mutable_config();
  const double threshold = config.matching.threshold;
  // Random weights: every mutual nearest neighbour; trained ones keep their threshold.
  if (!trained) config.matching.threshold = 0.0;
  const auto run = [&](const std::string& path) {
    const InferenceModel fast(*model, PathOptions(path));
    return fast.MatchFeatures(fast.ExtractFeatures(pair.image0), fast.ExtractFeatures(pair.image1),
                              {}, {});
  };
  const MatchOutput f32 = run("fp32");
  for (const std::string path : {"bf16", "bf16all"}) {
    const MatchAgreement agreement = CompareMatches(f32, run(path));
    std::printf(
        "%s vs fp32 (%s, %s, %dx%d shifted pair, threshold %g): %lld of %lld coarse matches "
        "identical (%.1f%%; %s has %lld), median refined-position difference %.3f px\n",
        path.c_str(), config.name.c_str(), trained ? "trained weights" : "random weights", width,
        height, config.matching.threshold, static_cast<long long>(agreement.identical),
        static_cast<long long>(agreement.reference_matches), agreement.IdenticalPercent(),
        path.c_str(), static_cast<long long>(agreement.other_matches),
        agreement.median_refined_difference_px);
  }
  config.matching.threshold = threshold;
}

struct BenchOptions {
  std::string profile_prefix;  // chrome traces of each path when set
  int repeats = 5;
  int fine_matches = 1000;
  std::vector<std::string> paths;
  bool accuracy = true;
  std::string weights;  // trained weights to time and check instead of random ones
};

void BenchConfig(const std::string& name, int width, int height, const BenchOptions& o,
                 const Peaks& peaks) {
  torch::manual_seed(0);
  LoflatModel model =
      o.weights.empty() ? LoflatModel(ModelConfig::Preset(name)) : LoadModel(o.weights, name).model;
  model->eval();
  const StageMacs macs = AnalyticMacs(model->config(), height, width, height, width);
  const torch::Tensor images = torch::rand({2, 1, height, width});
  std::printf(
      "\nconfig %s  |  %dx%d pair  |  %d threads  |  %.3f M parameters  |  median of "
      "%d\n",
      name.c_str(), width, height, torch::get_num_threads(), CountParameters(*model) / 1e6,
      o.repeats);
  std::vector<PathResult> results;
  for (const auto& path : o.paths) {
    std::unique_ptr<torch::autograd::profiler::RecordProfile> profile;
    if (!o.profile_prefix.empty()) {
      profile = std::make_unique<torch::autograd::profiler::RecordProfile>(o.profile_prefix + name +
                                                                           "_" + path + ".json");
    }
    const InferenceOptions options = PathOptions(path);
    if (path == "ref") {
      results.push_back(
          TimePath("reference", model, nullptr, options, images, macs, o.repeats, o.fine_matches));
      continue;
    }
    const InferenceModel fast(*model, options);
    results.push_back(
        TimePath(path, model, &fast, options, images, macs, o.repeats, o.fine_matches));
  }
  std::fputs(FormatStageTable(results, peaks, macs, o.fine_matches).c_str(), stdout);
  if (o.accuracy && peaks.conv.count(torch::kBFloat16))
    ReportBf16Agreement(model, width, height, !o.weights.empty());
  const CachingAllocatorStats cache = CachingCpuAllocatorStats();
  std::printf(
      "peak resident memory so far: %.0f MiB (large blocks: at most %.0f MiB in use, %.0f MiB "
      "held with the cache; cache now %.0f MiB)\n",
      PeakRssMiB(), cache.peak_live_bytes / 1048576.0, cache.peak_held_bytes / 1048576.0,
      cache.cached_bytes / 1048576.0);
}

}  // namespace
}  // namespace loflat

int main(int argc, char** argv) {
  using loflat::OptionSpec;
  loflat::CommandLine cl(
      "loflat_bench", "[options]",
      {OptionSpec{"config", "NAME", "preset to time, or 'all' (default all)"},
       OptionSpec{"size", "WxH[,WxH...]",
                  "input sizes of both images, multiples of 8, or 'all' for 640x480,840x840,"
                  "1600x1200 (default 640x480)"},
       OptionSpec{"threads", "N[,N...]", "intra-op thread counts (default: all cores)"},
       OptionSpec{"repeats", "R", "timed runs per stage after one warm-up (default 5)"},
       OptionSpec{"fine_matches", "M", "matches fed to the fine stage (default 1000)"},
       OptionSpec{"paths", "LIST",
                  "comma-separated among ref (the trainable model), fp32, bf16 (the default "
                  "mixed precision of the fast path) and bf16all (every product in bf16); "
                  "default all four, the bf16 ones only on CPUs with AVX512-BF16"},
       OptionSpec{"no_bf16", "", "never use bf16 (also: LOFLAT_PRECISION=fp32)"},
       OptionSpec{"profile", "PREFIX",
                  "write a chrome trace per path to PREFIX<config>_<path>.json"},
       OptionSpec{"no_accuracy", "", "skip the bf16-vs-fp32 agreement check"},
       OptionSpec{"weights", "FILE",
                  "time and check these trained weights (their preset; --config may only repeat "
                  "it) instead of random ones"},
       OptionSpec{"system_allocator", "",
                  "keep LibTorch's default CPU allocator (a fresh mmap per large tensor)"}});
  return loflat::RunTool("loflat_bench", cl, [&] {
    cl.Parse(argc, argv);
    if (cl.help_requested()) {
      std::cout << cl.Usage();
      return 0;
    }
    if (!cl.positional().empty()) {
      throw loflat::UsageError("unexpected argument " + cl.positional()[0]);
    }
    std::string size_list = cl.Get("size", "640x480");
    if (size_list == "all") size_list = "640x480,840x840,1600x1200";
    std::vector<std::pair<int, int>> sizes;
    for (const auto& s : loflat::SplitList(size_list)) sizes.push_back(loflat::ParseSize(s));
    std::vector<int> threads;
    for (const auto& t : loflat::SplitList(cl.Get("threads", "0"))) {
      const int n = std::atoi(t.c_str());
      if (n < 0 || n > 1024 || (n == 0 && t != "0")) {
        throw loflat::UsageError("--threads takes counts in [1, 1024], got '" + t + "'");
      }
      threads.push_back(n);
    }
    loflat::BenchOptions options;
    options.repeats = cl.GetInt("repeats", 5, 1, 1000);
    options.fine_matches = cl.GetInt("fine_matches", 1000, 1, 1000000);
    options.accuracy = !cl.Has("no_accuracy");
    options.profile_prefix = cl.Get("profile");
    const bool bf16 =
        !cl.Has("no_bf16") && loflat::CpuHasAvx512Bf16() &&
        loflat::ResolvePrecision(loflat::Precision::kAuto) == loflat::Precision::kBFloat16;
    for (const auto& p : loflat::SplitList(cl.Get("paths", "ref,fp32,bf16,bf16all"))) {
      if (p != "ref" && p != "fp32" && p != "bf16" && p != "bf16all") {
        throw loflat::UsageError("--paths takes ref, fp32, bf16 and bf16all, got '" + p + "'");
      }
      if ((p == "bf16" || p == "bf16all") && !bf16) {
        std::printf("bf16 path skipped (no AVX512-BF16, --no_bf16 or LOFLAT_PRECISION=fp32)\n");
        continue;
      }
      options.paths.push_back(p);
    }
    if (!bf16) options.accuracy = false;
    const std::string config = cl.Get("config", "all");
    std::vector<std::string> configs =
        config == "all" ? loflat::ModelConfig::PresetNames() : std::vector<std::string>{config};
    options.weights = cl.Get("weights");
    if (!options.weights.empty()) {
      const std::string own = loflat::LoadModel(options.weights, "").model->config().name;
      if (cl.Has("config") && config != own) {
        throw loflat::UsageError("--config " + config + " differs from the preset of '" +
                                 options.weights + "' (" + own + ")");
      }
      configs = {own};
    }
    for (const auto& name : configs) {
      loflat::ModelConfig::Preset(name);  // validates the name before any work
    }

    if (!cl.Has("system_allocator")) loflat::InstallCachingCpuAllocator();
    loflat::ReportBlas();
    std::printf("CPU: %d cores available, AVX512-BF16 %s, ATen kernels %s\n",
                loflat::AvailableCores(), loflat::CpuHasAvx512Bf16() ? "yes" : "no",
                loflat::AtenCapability().c_str());
    for (const int t : threads) {
      const int n = loflat::ConfigureTorchThreads(t);
      const int reached = loflat::ParallelForThreads(64);
      if (reached < n) {
        std::printf(
            "WARNING: the fused kernels' parallel loops reach %d of %d threads (built "
            "without OpenMP?)\n",
            reached, n);
      }
      const loflat::Peaks peaks = loflat::MeasurePeaks(bf16);
      std::fputs(loflat::FormatPeaks("\nmeasured peaks", n, peaks, bf16).c_str(), stdout);
      for (const auto& [width, height] : sizes) {
        for (const auto& name : configs) {
          loflat::BenchConfig(name, width, height, options, peaks);
        }
      }
      // The shares above are against the start-up peaks; timing them again shows how far the
      // machine's speed moved meanwhile (on a shared virtual machine, by 10% within minutes).
      const loflat::Peaks after = loflat::MeasurePeaks(bf16);
      std::fputs(loflat::FormatPeaks("\npeaks again after the stages", n, after, bf16).c_str(),
                 stdout);
      const double drift = loflat::LargestChange(peaks, after);
      std::printf("the peaks moved by up to %.0f%% during the run%s\n", 100 * drift,
                  drift > 0.05 ? ": the machine's speed changed, compare shares with care" : "");
    }
    return 0;
  });
}
