#include "matcher/coarse_matching_streamed.h"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <vector>

namespace loflat {
namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();

// Row blocks [begin, end) of one batch element.
struct Block {
  int64_t begin, end;
};

class SimilarityBlocks {
 public:
  SimilarityBlocks(torch::Tensor f0, torch::Tensor f1, torch::Tensor valid0, torch::Tensor valid1,
                   const StreamedMatchingOptions& options)
      : f0_(std::move(f0)),
        f1t_(f1.t().contiguous()),
        valid0_(std::move(valid0)),
        valid1_(std::move(valid1)) {
    const int64_t rows = f0_.size(0), cols = f1t_.size(1);
    const int64_t step = std::max<int64_t>(1, options.block_elements / std::max<int64_t>(cols, 1));
    for (int64_t r = 0; r < rows; r += step) blocks_.push_back({r, std::min(rows, r + step)});
    cache_ = rows * cols * 4 <= options.cache_bytes;
    if (cache_) cached_.resize(blocks_.size());
  }

  const std::vector<Block>& blocks() const { return blocks_; }

  // sim of block `index`, with -inf where either token is padded.
  torch::Tensor Get(size_t index) {
    if (cache_ && cached_[index].defined()) return cached_[index];
    const Block& b = blocks_[index];
    torch::Tensor sim = torch::matmul(f0_.slice(0, b.begin, b.end), f1t_);
    if (valid0_.defined()) {
      const torch::Tensor invalid = valid0_.slice(0, b.begin, b.end)
                                        .unsqueeze(1)
                                        .logical_and(valid1_.unsqueeze(0))
                                        .logical_not_();
      sim.masked_fill_(invalid, kNegInf);
    }
    if (cache_) cached_[index] = sim;
    return sim;
  }

 private:
  torch::Tensor f0_, f1t_, valid0_, valid1_;
  std::vector<Block> blocks_;
  bool cache_ = false;
  std::vector<torch::Tensor> cached_;
};

}  // namespace

CoarseMatches StreamedCoarseMatches(const torch::Tensor& f0_in, const torch::Tensor& f1_in,
                                    const torch::Tensor& mask0, const torch::Tensor& mask1,
                                    GridSize grid0, GridSize grid1,
                                    const CoarseMatchingConfig& config,
                                    const StreamedMatchingOptions& options) {
  torch::NoGradGuard no_grad;
  if (f0_in.dim() != 3 || f1_in.dim() != 3 || f0_in.size(0) != f1_in.size(0) ||
      f0_in.size(2) != f1_in.size(2) || f0_in.size(1) != grid0.tokens() ||
      f1_in.size(1) != grid1.tokens()) {
    throw std::invalid_argument("StreamedCoarseMatches: expected f0 [B,L,C], f1 [B,S,C] on grids");
  }
  const bool masked = mask0.defined() && mask1.defined();
  const int64_t batch = f0_in.size(0);
  const double scale = 1.0 / (static_cast<double>(f0_in.size(2)) * config.temperature);
  const torch::Tensor f0 = f0_in.to(torch::kFloat32) * scale;
  const torch::Tensor f1 = f1_in.to(torch::kFloat32);
  torch::Tensor allowed0 =
      masked ? mask0.to(torch::kBool) : torch::ones({batch, f0.size(1)}, torch::kBool);
  torch::Tensor allowed1 =
      masked ? mask1.to(torch::kBool) : torch::ones({batch, f1.size(1)}, torch::kBool);
  if (config.border_rm > 0) {
    allowed0 = allowed0 &
               BorderAllowedCells(masked ? mask0 : torch::Tensor(), grid0, batch, config.border_rm);
    allowed1 = allowed1 &
               BorderAllowedCells(masked ? mask1 : torch::Tensor(), grid1, batch, config.border_rm);
  }

  std::vector<torch::Tensor> b_ids, i_ids, j_ids, mconf;
  for (int64_t b = 0; b < batch; ++b) {
    SimilarityBlocks sims(f0[b], f1[b], masked ? mask0[b].to(torch::kBool) : torch::Tensor(),
                          masked ? mask1[b].to(torch::kBool) : torch::Tensor(), options);
    const auto& blocks = sims.blocks();
    const int64_t rows = f0.size(1), cols = f1.size(1);

    // Pass 1: log-sum-exp of every row (complete within a block) and of every column (merged
    // across blocks). Fully padded rows and columns stay at -inf.
    torch::Tensor row_lse = torch::empty({rows});
    torch::Tensor col_lse = torch::full({cols}, kNegInf);
    for (size_t k = 0; k < blocks.size(); ++k) {
      const torch::Tensor sim = sims.Get(k);
      row_lse.slice(0, blocks[k].begin, blocks[k].end).copy_(torch::logsumexp(sim, 1));
      col_lse = torch::logaddexp(col_lse, torch::logsumexp(sim, 0));
    }
    // -inf lse only where every entry is padded; 0 keeps those entries at -inf below.
    const torch::Tensor row_off =
        torch::where(torch::isinf(row_lse), torch::zeros_like(row_lse), row_lse);
    const torch::Tensor col_off =
        torch::where(torch::isinf(col_lse), torch::zeros_like(col_lse), col_lse).unsqueeze(0);
    const auto log_conf = [&](size_t k) {
      return (sims.Get(k) * 2.0)
          .sub_(row_off.slice(0, blocks[k].begin, blocks[k].end).unsqueeze(1))
          .sub_(col_off);
    };

    // Pass 2: row and column maxima of log P.
    torch::Tensor row_max = torch::empty({rows});
    torch::Tensor col_max = torch::full({cols}, kNegInf);
    for (size_t k = 0; k < blocks.size(); ++k) {
      const torch::Tensor t = log_conf(k);
      row_max.slice(0, blocks[k].begin, blocks[k].end).copy_(t.amax(1));
      col_max = torch::maximum(col_max, t.amax(0));
    }

    // Pass 3: mutual maxima among allowed cells; the first such column of each row.
    const torch::Tensor allowed_cols = allowed1[b].unsqueeze(0);
    for (size_t k = 0; k < blocks.size(); ++k) {
      const Block& blk = blocks[k];
      const torch::Tensor t = log_conf(k);
      const torch::Tensor candidate =
          t.eq(row_max.slice(0, blk.begin, blk.end).unsqueeze(1))
              .logical_and_(t.eq(col_max.unsqueeze(0)))
              .logical_and_(allowed_cols)
              .logical_and_(allowed0[b].slice(0, blk.begin, blk.end).unsqueeze(1));
      const auto [any, first] = candidate.max(1);
      const torch::Tensor rows_hit = torch::nonzero(any).view(-1);
      if (rows_hit.numel() == 0) continue;
      const torch::Tensor j = first.index_select(0, rows_hit);
      // Equal log P means equal P, so thresholding after picking the first column selects what
      // thresholding before would.
      const torch::Tensor p = t.index({rows_hit, j}).exp();
      const torch::Tensor keep = torch::nonzero(p > config.threshold).view(-1);
      i_ids.push_back(rows_hit.index_select(0, keep) + blk.begin);
      j_ids.push_back(j.index_select(0, keep));
      mconf.push_back(p.index_select(0, keep));
      b_ids.push_back(torch::full({keep.numel()}, b, torch::kLong));
    }
  }
  CoarseMatches matches;
  const auto join = [](const std::vector<torch::Tensor>& parts, torch::ScalarType type) {
    return parts.empty() ? torch::empty({0}, type) : torch::cat(parts);
  };
  matches.b_ids = join(b_ids, torch::kLong);
  matches.i_ids = join(i_ids, torch::kLong);
  matches.j_ids = join(j_ids, torch::kLong);
  matches.mconf = join(mconf, torch::kFloat32);
  return matches;
}

}  // namespace loflat
