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

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <torch/csrc/autograd/profiler_legacy.h>

#include "common/command_line.h"
#include "matcher/cpu_allocator.h"
#include "matcher/flops.h"
#include "matcher/inference_optimization.h"
#include "matcher/loflat_model.h"
#include "matcher/matrix_product.h"
#include "matcher/model_loading.h"
#include "matcher/threads.h"

namespace loflat {
namespace {

namespace F = torch::nn::functional;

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
// Measured peaks: the best of a few runs of a large 3x3 convolution (channels-last, as the fast
// path runs) and of a large square matrix product.

struct Peaks {
  std::map<torch::ScalarType, double> conv, matmul;  // GFLOP/s
};

double BestGflops(const std::function<void()>& work, double flops, int runs) {
  work();
  double best_ms = 1e30;
  for (int i = 0; i < runs; ++i) best_ms = std::min(best_ms, TimeMs(work));
  return flops / (best_ms * 1e6);
}

Peaks MeasurePeaks(bool bf16) {
  torch::NoGradGuard no_grad;
  Peaks peaks;
  std::vector<torch::ScalarType> types = {torch::kFloat32};
  if (bf16) types.push_back(torch::kBFloat16);
  for (const auto type : types) {
    const auto cl = torch::MemoryFormat::ChannelsLast;
    const torch::Tensor x = torch::randn({1, 256, 120, 160}).to(type).contiguous(cl);
    const torch::Tensor w = (torch::randn({256, 256, 3, 3}) * 0.02).to(type).contiguous(cl);
    const double conv_flops = 2.0 * 256 * 256 * 9 * 120 * 160;
    peaks.conv[type] = BestGflops([&] { torch::conv2d(x, w, {}, 1, 1); }, conv_flops, 3);
    // The matrix peak is the fastest of the ways the fast path multiplies matrices, each
    // measured for both dtypes so that each peak is the strictest: torch::mm (OpenBLAS in
    // float32, oneDNN in bf16), the same product as a 1x1 oneDNN convolution over a
    // channels-last image of the rows (float32 products run that way: matrix_product.h), and
    // oneDNN's gemm with float32 results (the bf16 products' row blocks and the similarity).
    const int64_t n = 2048;
    const double flops = 2.0 * n * n * n;
    const torch::Tensor a = torch::randn({n, n}).to(type), b = torch::randn({n, n}).to(type);
    const double mm = BestGflops([&] { torch::mm(a, b); }, flops, 3);
    const torch::Tensor rows = a.view({1, n, 1, n}).permute({0, 3, 1, 2});
    const torch::Tensor filters = b.t().contiguous().view({n, n, 1, 1});
    const double conv1x1 = BestGflops([&] { torch::conv2d(rows, filters); }, flops, 3);
    torch::Tensor c = torch::empty({n, n});
    const double gemm = BestGflops(
        [&] {
          if (type == torch::kBFloat16) {
            GemmNTBf16(static_cast<const uint16_t*>(a.data_ptr()),
                       static_cast<const uint16_t*>(b.data_ptr()), n, n, n, c.data_ptr<float>());
          } else {
            GemmNT(a.data_ptr<float>(), b.data_ptr<float>(), n, n, n, c.data_ptr<float>());
          }
        },
        flops, 3);
    peaks.matmul[type] = std::max({mm, conv1x1, gemm});
  }
  return peaks;
}

void PrintPeaks(const char* title, int threads, const Peaks& peaks, bool bf16) {
  std::printf("%s, %d threads (GFLOP/s): conv fp32 %.1f, matmul fp32 %.1f", title, threads,
              peaks.conv.at(torch::kFloat32), peaks.matmul.at(torch::kFloat32));
  if (bf16) {
    std::printf(", conv bf16 %.1f, matmul bf16 %.1f", peaks.conv.at(torch::kBFloat16),
                peaks.matmul.at(torch::kBFloat16));
  }
  std::printf("\n");
}

// The largest relative difference between two measurements of the same peaks.
double LargestChange(const Peaks& a, const Peaks& b) {
  double largest = 0;
  const auto compare = [&](const std::map<torch::ScalarType, double>& x,
                           const std::map<torch::ScalarType, double>& y) {
    for (const auto& [type, gflops] : x) {
      largest = std::max(largest, std::abs(y.at(type) - gflops) / gflops);
    }
  };
  compare(a.conv, b.conv);
  compare(a.matmul, b.matmul);
  return largest;
}

// ---------------------------------------------------------------------------------------------
// Stage timings.

struct StageResult {
  double ms = 0;
  double macs = 0;
  bool skipped = false;
};

struct PathResult {
  std::string path;
  // Arithmetic of each stage, for the peak it is compared with.
  torch::ScalarType backbone_dtype = torch::kFloat32, transformer_dtype = torch::kFloat32,
                    matching_dtype = torch::kFloat32, fine_dtype = torch::kFloat32;
  bool float32_fine_head = false;  // the bf16 path's backbone head stayed float32
  // The coarse attention sums: bf16 dot products in FusedFocusedAttentionBf16, else float32.
  torch::ScalarType coarse_attention_dtype = torch::kFloat32;
  StageResult backbone, transformer, matching, fine;
  // Fast path: the part of `transformer` that depends on one image only (its leading self
  // layers, InferenceModel::ImageTokens), computed once per image in SfM; both images.
  double image_tokens_ms = 0;
};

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

// The reference dual softmax materialises about four [L, S] float matrices.
constexpr double kReferenceMatchingLimitBytes = 6.0 * (1ull << 30);

PathResult TimePath(const std::string& path, LoflatModel& model, const InferenceModel* fast,
                    const InferenceOptions& options, const torch::Tensor& images,
                    const StageMacs& macs, int repeats, int fine_matches) {
  torch::NoGradGuard no_grad;
  const ModelConfig& config = model->config();
  PathResult result;
  result.path = path;
  if (fast && fast->precision() == Precision::kBFloat16) {
    result.backbone_dtype = torch::kBFloat16;  // but the stem, and the fine head if so set
    result.float32_fine_head = options.float32_fine_head;
    if (options.bf16_coarse_transformer) result.transformer_dtype = torch::kBFloat16;
    // Both images here have one grid, where the fused kernel runs.
    if (fast->coarse_attention_in_bf16()) result.coarse_attention_dtype = torch::kBFloat16;
    if (options.bf16_fine_stage) result.fine_dtype = torch::kBFloat16;
    if (options.bf16_matching) result.matching_dtype = torch::kBFloat16;
  }
  const int64_t cells = (images.size(2) / 8) * (images.size(3) / 8);
  const bool skip_matching =
      !fast && 4.0 * 4.0 * static_cast<double>(cells) * cells > kReferenceMatchingLimitBytes;
  std::vector<double> t_backbone, t_image_tokens, t_coarse, t_match, t_fine;
  for (int run = 0; run <= repeats; ++run) {  // run 0 warms up and is not counted
    BackboneFeatures feats;
    CoarseTokens tokens;
    const double tb = TimeMs([&] {
      RECORD_USER_SCOPE("stage_backbone");
      feats = fast ? fast->ExtractFeatures(images) : model->ExtractFeatures(images);
    });
    const torch::Tensor c0 = feats.coarse.slice(0, 0, 1), c1 = feats.coarse.slice(0, 1, 2);
    torch::Tensor image_tokens0, image_tokens1;
    const double ti = !fast ? 0.0 : TimeMs([&] {
      RECORD_USER_SCOPE("stage_image_tokens");
      image_tokens0 = fast->ImageTokens(c0);
      image_tokens1 = fast->ImageTokens(c1);
    });
    const GridSize grid{c0.size(2), c0.size(3)};
    const double tc = TimeMs([&] {
      RECORD_USER_SCOPE("stage_coarse_transformer");
      tokens = fast ? fast->TransformImageTokens(image_tokens0, image_tokens1, {}, {}, grid, grid)
                    : model->TransformCoarse(c0, c1, {}, {});
    });
    double tm = 0;
    if (!skip_matching) {
      tm = TimeMs([&] {
        RECORD_USER_SCOPE("stage_matching");
        if (fast) {
          fast->MatchCoarse(tokens);
        } else {
          const torch::Tensor conf =
              DualSoftmaxConfidence(tokens.f0, tokens.f1, {}, {}, config.matching.temperature);
          ExtractCoarseMatches(conf, tokens.grid0, tokens.grid1, {}, {}, config.matching.threshold,
                               config.matching.border_rm);
        }
      });
    }
    const CoarseMatches matches =
        RandomMatches(fine_matches, tokens.grid0.tokens(), tokens.grid1.tokens());
    MatchOutput out;
    const torch::Tensor fine0 = feats.fine.slice(0, 0, 1), fine1 = feats.fine.slice(0, 1, 2);
    const double tf = TimeMs([&] {
      RECORD_USER_SCOPE("stage_fine");
      if (fast) {
        fast->RefineFine(fine0, fine1, tokens, matches, out);
      } else {
        model->RefineFine(fine0, fine1, tokens, matches, out);
      }
    });
    if (run == 0) continue;
    t_backbone.push_back(tb);
    t_image_tokens.push_back(ti);
    t_coarse.push_back(ti + tc);
    t_match.push_back(tm);
    t_fine.push_back(tf);
  }
  result.backbone = {Median(t_backbone), macs.backbone};
  result.transformer = {Median(t_coarse), macs.coarse_transformer};
  result.image_tokens_ms = Median(t_image_tokens);
  result.matching = {Median(t_match), macs.coarse_matching, skip_matching};
  result.fine = {Median(t_fine), macs.fine_per_match * fine_matches};
  return result;
}

// A stage's work of one kind (dtype and conv or matmul) and that kind's measured peak.
struct Part {
  double macs;
  double peak;  // GFLOP/s
  std::string kind;
};

// The share of the peak is that of the stage's mix: the time its work would take with each kind
// at its own peak, over the time measured; with more than one kind the share of the main kind's
// peak alone follows.
void PrintRow(const std::string& stage, const std::string& path, const StageResult& s,
              const std::vector<Part>& parts) {
  if (s.skipped) {
    std::printf("%-26s %-10s %10s %9.2f   (skipped: the full matrix needs > %.0f GiB)\n",
                stage.c_str(), path.c_str(), "-", s.macs / 1e9,
                kReferenceMatchingLimitBytes / (1ull << 30));
    return;
  }
  const double gflops = 2.0 * s.macs / (s.ms * 1e6);
  double peak_ms = 0;
  std::string others;
  for (const Part& p : parts) {
    peak_ms += 2.0 * p.macs / (p.peak * 1e6);
    if (&p != &parts.front() && p.macs > 0 && p.kind != parts.front().kind) {
      char text[96];
      std::snprintf(text, sizeof text, ", %s for %.2f GMAC", p.kind.c_str(), p.macs / 1e9);
      others += text;
    }
  }
  std::printf("%-26s %-10s %10.1f %9.2f %9.1f %6.0f%% of %s", stage.c_str(), path.c_str(), s.ms,
              s.macs / 1e9, gflops, 100.0 * peak_ms / s.ms, parts.front().kind.c_str());
  if (!others.empty()) {
    std::printf("%s (%.0f%% of %s alone)", others.c_str(), 100.0 * gflops / parts.front().peak,
                parts.front().kind.c_str());
  }
  std::printf("\n");
}

void PrintResults(const std::vector<PathResult>& results, const Peaks& peaks, const StageMacs& macs,
                  int fine_matches) {
  std::printf("%-26s %-10s %10s %9s %9s %s\n", "stage", "path", "ms", "GMAC", "GFLOP/s",
              "share of the measured peaks of its kinds of work");
  const std::string fine = "fine (" + std::to_string(fine_matches) + " matches)";
  const auto kind = [&](torch::ScalarType t, bool conv, double part_macs) {
    return Part{
        part_macs, (conv ? peaks.conv : peaks.matmul).at(t),
        std::string(t == torch::kBFloat16 ? "bf16 " : "fp32 ") + (conv ? "conv" : "matmul")};
  };
  const auto f32 = torch::kFloat32;
  for (const auto& r : results) {
    // The parts that a bf16 stage computes in float32 (flops.h).
    const bool bf16_backbone = r.backbone_dtype == torch::kBFloat16;
    const double backbone_f32 =
        bf16_backbone ? macs.backbone_stem + (r.float32_fine_head ? macs.backbone_fine_head : 0)
                      : 0;
    PrintRow("backbone (2 images)", r.path, r.backbone,
             {kind(r.backbone_dtype, true, macs.backbone - backbone_f32),
              kind(f32, true, backbone_f32)});
    const bool bf16_coarse = r.transformer_dtype == torch::kBFloat16;
    const double coarse_att = bf16_coarse ? macs.coarse_attention : 0;
    const double coarse_dw = bf16_coarse ? macs.coarse_dwconv : 0;
    PrintRow("coarse transformer", r.path, r.transformer,
             {kind(r.transformer_dtype, false, macs.coarse_transformer - coarse_att - coarse_dw),
              kind(r.coarse_attention_dtype, false, coarse_att), kind(f32, true, coarse_dw)});
    PrintRow("coarse matching", r.path, r.matching,
             {kind(r.matching_dtype, false, macs.coarse_matching)});
    const double fine_att =
        r.fine_dtype == torch::kBFloat16 ? macs.fine_attention_per_match * fine_matches : 0;
    PrintRow(fine, r.path, r.fine,
             {kind(r.fine_dtype, false, r.fine.macs - fine_att), kind(f32, false, fine_att)});
  }
  // SfM's split: what each image needs once (the backbone and, on the fast path, the coarse
  // transformer's leading self layers) and what each pair needs.
  std::printf("\n%-10s %22s %22s %26s %18s\n", "path", "per image: backbone ms",
              "per image: all ms", "per pair, cached feats ms", "full pair ms");
  for (const auto& r : results) {
    const double per_image = (r.backbone.ms + r.image_tokens_ms) / 2;
    const double per_pair = r.transformer.ms - r.image_tokens_ms + r.matching.ms + r.fine.ms;
    std::printf("%-10s %22.1f %22.1f %26.1f %18.1f%s\n", r.path.c_str(), r.backbone.ms / 2,
                per_image, per_pair, 2 * per_image + per_pair,
                r.matching.skipped ? "  (without matching)" : "");
  }
}

InferenceOptions PathOptions(const std::string& path) {
  InferenceOptions options;
  options.precision =
      path == "bf16" || path == "bf16all" ? Precision::kBFloat16 : Precision::kFloat32;
  if (path == "bf16all") {  // every product in bf16 but the stem
    options.bf16_coarse_transformer = true;
    options.float32_fine_head = false;
  }
  return options;
}

// ---------------------------------------------------------------------------------------------
// bf16 agreement on a synthetic pair: a smooth random texture and a translated crop of it.

void ReportBf16Agreement(LoflatModel& model, int width, int height, bool trained) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(42);
  const int64_t shift_x = 21, shift_y = 13;
  // Value noise of two octaves (cells of 4 and 16 pixels), smooth enough for a random network.
  const auto octave = [&](int cell) {
    const torch::Tensor noise =
        torch::rand({1, 1, (height + 32) / cell + 1, (width + 32) / cell + 1});
    return F::interpolate(noise, F::InterpolateFuncOptions()
                                     .size(std::vector<int64_t>{height + 32, width + 32})
                                     .mode(torch::kBicubic)
                                     .align_corners(false));
  };
  const torch::Tensor texture = (0.5 * octave(4) + 0.5 * octave(16)).clamp(0, 1);
  const torch::Tensor i0 = texture.slice(2, 0, height).slice(3, 0, width).contiguous();
  const torch::Tensor i1 =
      texture.slice(2, shift_y, shift_y + height).slice(3, shift_x, shift_x + width).contiguous();
  ModelConfig& config = model->mutable_config();
  const double threshold = config.matching.threshold;
  // Random weights: every mutual nearest neighbour; trained ones keep their threshold.
  if (!trained) config.matching.threshold = 0.0;
  const auto run = [&](const std::string& path) {
    const InferenceModel fast(*model, PathOptions(path));
    return fast.MatchFeatures(fast.ExtractFeatures(i0), fast.ExtractFeatures(i1), {}, {});
  };
  const MatchOutput f32 = run("fp32");
  for (const std::string path : {"bf16", "bf16all"}) {
    const MatchOutput bf16 = run(path);
    std::map<int64_t, int64_t> ref;
    for (int64_t k = 0; k < f32.coarse.size(); ++k) ref[f32.coarse.i_ids[k].item<int64_t>()] = k;
    int64_t same = 0;
    std::vector<double> diffs;
    for (int64_t k = 0; k < bf16.coarse.size(); ++k) {
      const auto it = ref.find(bf16.coarse.i_ids[k].item<int64_t>());
      if (it == ref.end() ||
          f32.coarse.j_ids[it->second].item<int64_t>() != bf16.coarse.j_ids[k].item<int64_t>()) {
        continue;
      }
      ++same;
      diffs.push_back((bf16.mkpts1_f[k] - f32.mkpts1_f[it->second]).norm().item<double>());
    }
    const double median = diffs.empty() ? 0.0 : Median(diffs);
    std::printf(
        "%s vs fp32 (%s, %s, %dx%d shifted pair, threshold %g): %lld of %lld coarse matches "
        "identical (%.1f%%; %s has %lld), median refined-position difference %.3f px\n",
        path.c_str(), config.name.c_str(), trained ? "trained weights" : "random weights", width,
        height, config.matching.threshold, static_cast<long long>(same),
        static_cast<long long>(f32.coarse.size()),
        f32.coarse.size() ? 100.0 * same / f32.coarse.size() : 0.0, path.c_str(),
        static_cast<long long>(bf16.coarse.size()), median);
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
  PrintResults(results, peaks, macs, o.fine_matches);
  if (o.accuracy && peaks.conv.count(torch::kBFloat16))
    ReportBf16Agreement(model, width, height, !o.weights.empty());
  std::printf("peak resident memory so far: %.0f MiB (allocator cache now %.0f MiB)\n",
              PeakRssMiB(), CachingCpuAllocatorStats().cached_bytes / 1048576.0);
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
      loflat::PrintPeaks("\nmeasured peaks", n, peaks, bf16);
      for (const auto& [width, height] : sizes) {
        for (const auto& name : configs) {
          loflat::BenchConfig(name, width, height, options, peaks);
        }
      }
      // The shares above are against the start-up peaks; timing them again shows how far the
      // machine's speed moved meanwhile (on a shared virtual machine, by 10% within minutes).
      const loflat::Peaks after = loflat::MeasurePeaks(bf16);
      loflat::PrintPeaks("\npeaks again after the stages", n, after, bf16);
      const double drift = loflat::LargestChange(peaks, after);
      std::printf("the peaks moved by up to %.0f%% during the run%s\n", 100 * drift,
                  drift > 0.05 ? ": the machine's speed changed, compare shares with care" : "");
    }
    return 0;
  });
}
