// Coarse matching: dual-softmax confidence, threshold, border removal, mutual nearest neighbour.
#pragma once

#include <torch/torch.h>

#include "model/attention.h"
#include "model/model_config.h"

namespace loflat {

struct CoarseMatches {
  torch::Tensor b_ids;  // [M] int64 batch index
  torch::Tensor i_ids;  // [M] int64 token of image 0
  torch::Tensor j_ids;  // [M] int64 token of image 1
  torch::Tensor mconf;  // [M] float confidence P[b, i, j]
  int64_t size() const { return b_ids.defined() ? b_ids.size(0) : 0; }
};

// P = softmax_i(sim) * softmax_j(sim) with sim = <f0_i, f1_j> / (C * temperature) (the two
// 1/sqrt(C) feature scalings of the reference folded into one); pairs with a padded token get
// sim = -1e9 and P = 0. f0 [B, L, C], f1 [B, S, C], masks [B, L] / [B, S] or undefined.
// Returns [B, L, S].
torch::Tensor DualSoftmaxConfidence(const torch::Tensor& f0, const torch::Tensor& f1,
                                    const torch::Tensor& mask0, const torch::Tensor& mask1,
                                    double temperature);

// Cells allowed after border removal: bd cells off every side of the valid extent of each grid
// (valid height = the longest valid column, valid width = the longest valid row, per batch
// element). mask [B, H*W] or undefined; returns bool [B, H*W].
torch::Tensor BorderAllowedCells(const torch::Tensor& mask, GridSize grid, int64_t batch, int bd);

// Entries of conf [B, L, S] above threshold, off the border, and mutual nearest neighbours
// (equal to the maximum of their row and of their column); for a row with several survivors the
// first column wins.
CoarseMatches ExtractCoarseMatches(const torch::Tensor& conf, GridSize grid0, GridSize grid1,
                                   const torch::Tensor& mask0, const torch::Tensor& mask1,
                                   double threshold, int border_rm);

// Top-left corner of cell `ids` of a grid in model-input pixels: (x, y) * stride, [M, 2] float.
torch::Tensor CellToPixel(const torch::Tensor& ids, GridSize grid, int stride);

}  // namespace loflat
