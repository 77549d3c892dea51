// Dual-softmax coarse matching without the [L, S] confidence matrix: each thread computes the
// similarity of its own row slabs (a few MB, cache-resident) and reduces them at once to row and
// column log-sum-exps and to the few entries whose row softmax exceeds the threshold, so that big
// images (1600x1200: 30000^2 entries, 3.6 GB in float32) match in bounded memory and the
// similarity is never read back from memory. Those candidates decide the matches exactly: an
// entry with P = softmax_row * softmax_col above the threshold has both factors above it, and so
// has every entry that beats it in its row or column. Thresholds below kMinCandidateThreshold
// (unbounded candidates) take a second pass over recomputed slabs instead. Padded tokens are left
// out before the products. Gives the matches of DualSoftmaxConfidence + ExtractCoarseMatches up to
// float32 rounding.
#pragma once

#include <torch/torch.h>

#include "model/coarse_matching.h"

namespace loflat {

// Below this threshold the candidates of one row could number up to 1 / threshold.
constexpr double kMinCandidateThreshold = 0.01;

struct StreamedMatchingOptions {
  // Similarity entries per slab (rows * S), one slab per thread at a time: small enough to stay
  // in cache while it is reduced, large enough that its product runs near the whole matrix's
  // speed.
  int64_t block_elements = int64_t{1} << 20;
  // ... but at least this many rows, since products of thin slabs (wide images) run slower.
  int64_t min_slab_rows = 64;
  // Similarity products from bf16 inputs with float32 accumulation and output (GemmNTBf16); the
  // reductions stay float32. Needs AVX512-BF16 to be fast.
  bool bf16_similarity = false;
};

// f0 [B, L, C], f1 [B, S, C] (float32 or bf16; bf16 tokens enter the bf16 similarity as they
// are, others are rounded to it), masks [B, L] / [B, S] bool or undefined. log P[i, j] =
// 2 sim - lse_rows(sim)_i - lse_cols(sim)_j with sim = <f0_i, f1_j> / (C * temperature), which is
// log(softmax over i * softmax over j). Same selection as ExtractCoarseMatches: above threshold,
// off the border, mutual maximum, first column of a row; mconf = P[b, i, j].
CoarseMatches StreamedCoarseMatches(const torch::Tensor& f0, const torch::Tensor& f1,
                                    const torch::Tensor& mask0, const torch::Tensor& mask1,
                                    GridSize grid0, GridSize grid1,
                                    const CoarseMatchingConfig& config,
                                    const StreamedMatchingOptions& options = {});

}  // namespace loflat
