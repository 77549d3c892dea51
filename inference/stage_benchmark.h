// loflat_bench's per-stage measurement of the matcher on one pair: median milliseconds of the
// backbone, coarse transformer, coarse matching and fine stage on the reference model or the
// fast path, each set against the measured peaks (measured_peaks.h) of the kinds of work it
// does, and the report table of those shares and of SfM's per-image / per-pair split.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "inference/flops.h"
#include "inference/inference_optimization.h"
#include "inference/measured_peaks.h"
#include "model/loflat_model.h"

namespace loflat {

// The reference dual softmax materialises about four [L, S] float matrices; above this its
// coarse matching is skipped.
constexpr double kReferenceMatchingLimitBytes = 6.0 * (1ull << 30);

// Whether the reference path skips coarse matching for a pair of `cells` coarse cells each.
bool ReferenceMatchingSkipped(int64_t cells);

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

// The inference options of a path name: "fp32", "bf16" (the default mixed precision) or
// "bf16all" (every product in bf16 but the stem); "ref" times the reference model.
InferenceOptions PathOptions(const std::string& path);

// A result named `path` with the dtypes each stage computes in: float32 on the reference path
// (`fast` null) and on a float32 fast path, else as `options` and `fast` set them.
PathResult PathPrecisions(const std::string& path, const InferenceModel* fast,
                          const InferenceOptions& options);

// Random coarse pairs for the fine stage, so that its cost is measured at a fixed match count
// whatever the (random) weights would match.
CoarseMatches RandomMatches(int64_t count, int64_t tokens0, int64_t tokens1);

// Times each stage `repeats` times after one warm-up run on `images` ([2, 1, H, W]) and keeps
// the medians; the fine stage gets `fine_matches` random matches. `fast` null times the
// reference model.
PathResult TimePath(const std::string& path, LoflatModel& model, const InferenceModel* fast,
                    const InferenceOptions& options, const torch::Tensor& images,
                    const StageMacs& macs, int repeats, int fine_matches);

// A stage's work of one kind (dtype and conv or matmul) and that kind's measured peak.
struct WorkPart {
  double macs = 0;
  double peak = 0;  // GFLOP/s
  std::string kind;
};

// The parts of one kind, e.g. {macs, peaks.conv[kBFloat16], "bf16 conv"}.
WorkPart PartOfKind(const Peaks& peaks, torch::ScalarType dtype, bool conv, double macs);

// The parts of each stage of a path: what a bf16 stage computes in float32 (flops.h) is set
// against the float32 peaks. The first part is the stage's main kind.
struct StageParts {
  std::vector<WorkPart> backbone, transformer, matching, fine;
};
StageParts PartsOf(const PathResult& result, const Peaks& peaks, const StageMacs& macs,
                   int fine_matches);

// A stage's rate and its share of the peaks: the time its work would take with each kind at its
// own peak, over the time measured.
struct StageShare {
  double gflops = 0;
  double share_percent = 0;       // of the mix of its kinds' peaks
  double main_alone_percent = 0;  // of the main kind's peak alone
  bool mixed = false;             // other kinds than the main one do some of the work
};
StageShare ShareOfPeaks(const StageResult& stage, const std::vector<WorkPart>& parts);

// One table row ("stage path ms GMAC GFLOP/s share% of kind[, other kind for x GMAC (y% of
// kind alone)]"), or the skipped note, with the newline.
std::string FormatStageRow(const std::string& stage, const std::string& path,
                           const StageResult& result, const std::vector<WorkPart>& parts);

// SfM's split: what each image needs once (the backbone and, on the fast path, the coarse
// transformer's leading self layers) and what each pair needs with cached features.
struct SfmSplit {
  double backbone_per_image_ms = 0, per_image_ms = 0, per_pair_ms = 0, full_pair_ms = 0;
};
SfmSplit SplitForSfm(const PathResult& result);

// The stage table of all paths followed by the SfM split table.
std::string FormatStageTable(const std::vector<PathResult>& results, const Peaks& peaks,
                             const StageMacs& macs, int fine_matches);

}  // namespace loflat
