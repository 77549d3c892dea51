// The fine stage of the bf16 fast path fused per block of matches: window gathering, merge_feat,
// the fine transformer's layers and the heatmap expectation of a few matches run on one thread
// while their rows sit in L2.
//
// Windows never interact: every step of the fine stage reads the two windows of one match only
// (the cross layers pair the same match's windows). Run stage by stage over all matches, each of
// its ~20 steps would write every match's rows (up to 50,000 x 640 floats) to memory and read them
// back; in blocks, the products run at their in-cache rate and nothing is concatenated.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "kernels/layer_output_kernel.h"

namespace loflat {

// One encoder layer's bf16 product filters (ProductWeight), as FastTransformer holds them.
struct WindowLayerWeights {
  bool self = true;
  torch::Tensor w_self;  // [5C, C]: q, k, v and the MLP's x-half, from x (self layers)
  torch::Tensor w_qh;    // [3C, C]: q and the MLP's x-half (cross layers)
  torch::Tensor w_kv;    // [2C, C]: k and v from the source (cross layers)
  LayerOutputWeights out;
};

struct FineStageWeights {
  torch::Tensor merge_window;  // [C, C] bf16: merge_feat's half that multiplies the window rows
  std::vector<WindowLayerWeights> layers;
  int64_t heads = 8;
  double attention_eps = 1e-6;  // LoFTR's linear attention
};

// One image's side of the matches.
struct WindowSource {
  torch::Tensor table;            // [B * Hf * Wf, C] float32 or bf16: the 1/2 map, channels last
  int64_t height = 0, width = 0;  // Hf, Wf
  torch::Tensor b_ids, cell_ids;  // [M] integer: batch element and coarse cell of each match
  int64_t coarse_width = 0;       // cells per coarse row
  torch::Tensor context;          // [M, C] float32: merge_feat's share from the coarse token
};

struct FineStageResult {
  torch::Tensor expectation;           // [M, 3] float32, as FineExpectation
  torch::Tensor features0, features1;  // [M, w * w, C] float32, only when asked for
};

// The windows are `window` x `window` taps `stride` apart around cell * stride (zero outside
// the map, as GatherWindowsUnpadded); x = merge_window(window rows) + context; then the layers,
// then FineExpectation of the two windows' final features. Throws std::invalid_argument for
// inconsistent shapes, dtypes or weights.
FineStageResult FusedFineStage(const WindowSource& source0, const WindowSource& source1,
                               const FineStageWeights& weights, int window, int stride,
                               bool keep_features = false);

// Matches per thread block: a self layer's product and the block's features stay in a core's L2.
constexpr int64_t kFineStageBlockMatches = 8;

}  // namespace loflat
