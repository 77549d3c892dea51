#include "inference/stage_benchmark.h"

#include <torch/csrc/autograd/profiler_legacy.h>

#include <cstdarg>
#include <cstdio>

#include "common/statistics.h"

namespace loflat {
namespace {

// printf into a string.
std::string Format(const char* format, ...) __attribute__((format(printf, 1, 2)));
std::string Format(const char* format, ...) {
  va_list args;
  va_start(args, format);
  va_list copy;
  va_copy(copy, args);
  const int n = std::vsnprintf(nullptr, 0, format, copy);
  va_end(copy);
  std::string text(n > 0 ? n : 0, '\0');
  if (n > 0) std::vsnprintf(text.data(), n + 1, format, args);
  va_end(args);
  return text;
}

// The per-run milliseconds of each stage, before their medians.
struct StageTimes {
  std::vector<double> backbone, image_tokens, coarse, matching, fine;
};

// One run of every stage on `images`, appended to `times` when `record`.
void RunStages(LoflatModel& model, const InferenceModel* fast, const torch::Tensor& images,
               bool skip_matching, int fine_matches, bool record, StageTimes* times) {
  const ModelConfig& config = model->config();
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
  if (!record) return;
  times->backbone.push_back(tb);
  times->image_tokens.push_back(ti);
  times->coarse.push_back(ti + tc);
  times->matching.push_back(tm);
  times->fine.push_back(tf);
}

}  // namespace

bool ReferenceMatchingSkipped(int64_t cells) {
  return 4.0 * 4.0 * static_cast<double>(cells) * cells > kReferenceMatchingLimitBytes;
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

PathResult PathPrecisions(const std::string& path, const InferenceModel* fast,
                          const InferenceOptions& options) {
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
  return result;
}

CoarseMatches RandomMatches(int64_t count, int64_t tokens0, int64_t tokens1) {
  CoarseMatches m;
  m.b_ids = torch::zeros({count}, torch::kLong);
  m.i_ids = torch::randint(tokens0, {count}, torch::kLong);
  m.j_ids = torch::randint(tokens1, {count}, torch::kLong);
  m.mconf = torch::zeros({count});
  return m;
}

PathResult TimePath(const std::string& path, LoflatModel& model, const InferenceModel* fast,
                    const InferenceOptions& options, const torch::Tensor& images,
                    const StageMacs& macs, int repeats, int fine_matches) {
  torch::NoGradGuard no_grad;
  PathResult result = PathPrecisions(path, fast, options);
  const int64_t cells = (images.size(2) / 8) * (images.size(3) / 8);
  const bool skip_matching = !fast && ReferenceMatchingSkipped(cells);
  StageTimes times;
  for (int run = 0; run <= repeats; ++run) {  // run 0 warms up and is not counted
    RunStages(model, fast, images, skip_matching, fine_matches, run > 0, &times);
  }
  result.backbone = {Median(times.backbone), macs.backbone};
  result.transformer = {Median(times.coarse), macs.coarse_transformer};
  result.image_tokens_ms = Median(times.image_tokens);
  result.matching = {Median(times.matching), macs.coarse_matching, skip_matching};
  result.fine = {Median(times.fine), macs.fine_per_match * fine_matches};
  return result;
}

WorkPart PartOfKind(const Peaks& peaks, torch::ScalarType dtype, bool conv, double macs) {
  return WorkPart{
      macs, (conv ? peaks.conv : peaks.matmul).at(dtype),
      std::string(dtype == torch::kBFloat16 ? "bf16 " : "fp32 ") + (conv ? "conv" : "matmul")};
}

StageParts PartsOf(const PathResult& r, const Peaks& peaks, const StageMacs& macs,
                   int fine_matches) {
  const auto f32 = torch::kFloat32;
  StageParts parts;
  const bool bf16_backbone = r.backbone_dtype == torch::kBFloat16;
  const double backbone_f32 =
      bf16_backbone ? macs.backbone_stem + (r.float32_fine_head ? macs.backbone_fine_head : 0) : 0;
  parts.backbone = {PartOfKind(peaks, r.backbone_dtype, true, macs.backbone - backbone_f32),
                    PartOfKind(peaks, f32, true, backbone_f32)};
  const bool bf16_coarse = r.transformer_dtype == torch::kBFloat16;
  const double coarse_att = bf16_coarse ? macs.coarse_attention : 0;
  const double coarse_dw = bf16_coarse ? macs.coarse_dwconv : 0;
  parts.transformer = {PartOfKind(peaks, r.transformer_dtype, false,
                                  macs.coarse_transformer - coarse_att - coarse_dw),
                       PartOfKind(peaks, r.coarse_attention_dtype, false, coarse_att),
                       PartOfKind(peaks, f32, true, coarse_dw)};
  parts.matching = {PartOfKind(peaks, r.matching_dtype, false, macs.coarse_matching)};
  const double fine_att =
      r.fine_dtype == torch::kBFloat16 ? macs.fine_attention_per_match * fine_matches : 0;
  parts.fine = {PartOfKind(peaks, r.fine_dtype, false, r.fine.macs - fine_att),
                PartOfKind(peaks, f32, false, fine_att)};
  return parts;
}

StageShare ShareOfPeaks(const StageResult& stage, const std::vector<WorkPart>& parts) {
  StageShare share;
  share.gflops = 2.0 * stage.macs / (stage.ms * 1e6);
  double peak_ms = 0;
  for (const WorkPart& p : parts) {
    peak_ms += 2.0 * p.macs / (p.peak * 1e6);
    if (&p != &parts.front() && p.macs > 0 && p.kind != parts.front().kind) share.mixed = true;
  }
  share.share_percent = 100.0 * peak_ms / stage.ms;
  share.main_alone_percent = 100.0 * share.gflops / parts.front().peak;
  return share;
}

std::string FormatStageRow(const std::string& stage, const std::string& path, const StageResult& s,
                           const std::vector<WorkPart>& parts) {
  if (s.skipped) {
    return Format("%-26s %-10s %10s %9.2f   (skipped: the full matrix needs > %.0f GiB)\n",
                  stage.c_str(), path.c_str(), "-", s.macs / 1e9,
                  kReferenceMatchingLimitBytes / (1ull << 30));
  }
  const StageShare share = ShareOfPeaks(s, parts);
  const std::string& main = parts.front().kind;
  std::string row =
      Format("%-26s %-10s %10.1f %9.2f %9.1f %6.0f%% of %s", stage.c_str(), path.c_str(), s.ms,
             s.macs / 1e9, share.gflops, share.share_percent, main.c_str());
  if (share.mixed) {
    for (const WorkPart& p : parts) {
      if (&p != &parts.front() && p.macs > 0 && p.kind != main) {
        row += Format(", %s for %.2f GMAC", p.kind.c_str(), p.macs / 1e9);
      }
    }
    row += Format(" (%.0f%% of %s alone)", share.main_alone_percent, main.c_str());
  }
  return row + "\n";
}

SfmSplit SplitForSfm(const PathResult& r) {
  SfmSplit split;
  split.backbone_per_image_ms = r.backbone.ms / 2;
  split.per_image_ms = (r.backbone.ms + r.image_tokens_ms) / 2;
  split.per_pair_ms = r.transformer.ms - r.image_tokens_ms + r.matching.ms + r.fine.ms;
  split.full_pair_ms = 2 * split.per_image_ms + split.per_pair_ms;
  return split;
}

std::string FormatStageTable(const std::vector<PathResult>& results, const Peaks& peaks,
                             const StageMacs& macs, int fine_matches) {
  std::string table = Format("%-26s %-10s %10s %9s %9s %s\n", "stage", "path", "ms", "GMAC",
                             "GFLOP/s", "share of the measured peaks of its kinds of work");
  const std::string fine = "fine (" + std::to_string(fine_matches) + " matches)";
  for (const auto& r : results) {
    const StageParts parts = PartsOf(r, peaks, macs, fine_matches);
    table += FormatStageRow("backbone (2 images)", r.path, r.backbone, parts.backbone);
    table += FormatStageRow("coarse transformer", r.path, r.transformer, parts.transformer);
    table += FormatStageRow("coarse matching", r.path, r.matching, parts.matching);
    table += FormatStageRow(fine, r.path, r.fine, parts.fine);
  }
  table += Format("\n%-10s %22s %22s %26s %18s\n", "path", "per image: backbone ms",
                  "per image: all ms", "per pair, cached feats ms", "full pair ms");
  for (const auto& r : results) {
    const SfmSplit split = SplitForSfm(r);
    table += Format("%-10s %22.1f %22.1f %26.1f %18.1f%s\n", r.path.c_str(),
                    split.backbone_per_image_ms, split.per_image_ms, split.per_pair_ms,
                    split.full_pair_ms, r.matching.skipped ? "  (without matching)" : "");
  }
  return table;
}

}  // namespace loflat
