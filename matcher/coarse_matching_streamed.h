// Dual-softmax coarse matching without the [L, S] confidence matrix: the similarity is computed in
// row blocks and reduced to row and column log-sum-exps and maxima of log P, so that big images
// (1600x1200: 30000^2 entries, 3.6 GB in float32) match in bounded memory. Two vectorised passes
// over each block (dual_softmax_kernel.h) after its product; padded tokens are left out before
// the product. Gives the matches of DualSoftmaxConfidence + ExtractCoarseMatches up to float32
// rounding.
#pragma once

#include <torch/torch.h>

#include "matcher/coarse_matching.h"

namespace loflat {

struct StreamedMatchingOptions {
  // Similarity entries per block (rows * S); bounds the working memory at a few times this.
  int64_t block_elements = int64_t{16} << 20;
  // Similarity blocks are kept between the passes while L * S * 4 bytes stays below this; larger
  // problems recompute them (two products instead of one).
  int64_t cache_bytes = int64_t{512} << 20;
  // Similarity products from bf16 inputs with float32 accumulation and output
  // (ProductBf16ToFloat32); the reductions stay float32. Needs AVX512-BF16 to be fast.
  bool bf16_similarity = false;
};

// f0 [B, L, C], f1 [B, S, C] (float), masks [B, L] / [B, S] bool or undefined. log P[i, j] =
// 2 sim - lse_rows(sim)_i - lse_cols(sim)_j with sim = <f0_i, f1_j> / (C * temperature), which is
// log(softmax over i * softmax over j). Same selection as ExtractCoarseMatches: above threshold,
// off the border, mutual maximum, first column of a row; mconf = P[b, i, j].
CoarseMatches StreamedCoarseMatches(const torch::Tensor& f0, const torch::Tensor& f1,
                                    const torch::Tensor& mask0, const torch::Tensor& mask1,
                                    GridSize grid0, GridSize grid1,
                                    const CoarseMatchingConfig& config,
                                    const StreamedMatchingOptions& options = {});

}  // namespace loflat
