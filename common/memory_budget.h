// Peak memory of matching one image pair, estimated from the pair's coarse grid before any
// work, and the budget it is held to (--max_memory_mb in the tools that match images).
#pragma once

#include <cstdint>
#include <functional>
#include <string>

namespace loflat {

// What the estimate needs to know of a model (ModelConfig's widths, its weights' size) and of
// how the pair is matched.
struct PairMemoryModel {
  int initial_dim = 128;  // backbone stem channels, 1/2 resolution
  int fine_dim = 128;     // backbone stage channels at 1/2, 1/4 and 1/8 resolution
  int mid_dim = 196;
  int coarse_dim = 256;
  int64_t weight_bytes = 0;  // the parameters (float32)
  // Streamed coarse matching (the fast path) never holds the L x S dual-softmax; the reference
  // path holds the similarity, both softmaxes and their product, L x S float32 each.
  bool streamed_matching = true;
  int threads = 1;
  // Images may be matched turned by 90 degrees (a turn search): EstimatePairPeakBytes takes the
  // common grid square, spanning both orientations.
  bool any_quarter_turn = false;
};

// The widths of a model config (model/model_config.h's ModelConfig; a template so that common/
// needs no LibTorch), with its weights' size and how pairs are matched.
template <typename Config>
PairMemoryModel MemoryModelOf(const Config& config, int64_t weight_bytes, bool streamed_matching,
                              int threads) {
  PairMemoryModel model;
  model.initial_dim = config.backbone.initial_dim;
  model.fine_dim = config.backbone.block_dims[0];
  model.mid_dim = config.backbone.block_dims[1];
  model.coarse_dim = config.backbone.block_dims[2];
  model.weight_bytes = weight_bytes;
  model.streamed_matching = streamed_matching;
  model.threads = threads;
  return model;
}

// Conservative peak resident bytes of matching one pair whose images are zero-padded to a
// common coarse grid of grid_height x grid_width cells (1/8 of the model input): a fixed part
// (runtime, weights and their inference copy), per image and grid cell the backbone's live maps
// at 1/2, 1/4 and 1/8 resolution and the transformer's token buffers, and the coarse matching
// (per-thread slabs when streamed, four L x S matrices when not). Monotonic in both sides.
int64_t EstimatePairPeakBytes(const PairMemoryModel& model, int64_t grid_height,
                              int64_t grid_width);

// Bytes one image's cached features hold at a grid of grid_height x grid_width cells: the
// model input, the 1/2 and 1/8 maps and the coarse tokens (what a feature cache keeps).
int64_t EstimateFeatureBytes(const PairMemoryModel& model, int64_t grid_height, int64_t grid_width);

// The largest multiple of 8 in [32, requested] whose `bytes_at(resize)` is within `budget`
// (bytes_at must not decrease with the resize), or 0 if none is.
int LargestFittingResize(const std::function<int64_t(int)>& bytes_at, int requested,
                         int64_t budget);

// MemTotal of /proc/meminfo in bytes; 0 if it cannot be read.
int64_t PhysicalMemoryBytes();

// The default budget: 75% of the physical memory (4 GiB if that is unknown).
int64_t DefaultMemoryBudgetBytes();

// "1.9 GiB" / "310 MiB": bytes for messages.
std::string FormatBytes(int64_t bytes);

}  // namespace loflat
