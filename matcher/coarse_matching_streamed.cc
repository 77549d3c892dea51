#include "matcher/coarse_matching_streamed.h"

#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "matcher/bf16_conversion.h"
#include "matcher/dual_softmax_kernel.h"
#include "matcher/matrix_product.h"

namespace loflat {
namespace {

constexpr float kNegInf = -std::numeric_limits<float>::infinity();

// Rows per thread below which a block is not split.
constexpr int64_t kGrainRows = 16;

// Row blocks [begin, end) of one batch element.
struct Block {
  int64_t begin, end;
};

// The similarity of f0 [L, C] and f1 [S, C] in row blocks, kept between the passes when it fits.
// In float32 each block is a Product (matrix_product.h) with f1 as the filters: oneDNN's 1x1
// convolution ran it 1.9x faster than OpenBLAS's sgemm here (34 vs 64 ms for 4800 x 4800 x 256);
// on the bf16 path a ProductBf16ToFloat32 of the rounded features.
class SimilarityBlocks {
 public:
  SimilarityBlocks(const torch::Tensor& f0, const torch::Tensor& f1,
                   const StreamedMatchingOptions& options)
      : bf16_(options.bf16_similarity),
        f0_(bf16_ ? f0.to(torch::kBFloat16).contiguous() : f0),
        f1_(bf16_ ? f1.to(torch::kBFloat16).contiguous() : ProductWeight(f1, torch::kFloat32)) {
    const int64_t rows = f0_.size(0), cols = f1_.size(0);
    const int64_t step = std::max<int64_t>(1, options.block_elements / std::max<int64_t>(cols, 1));
    for (int64_t r = 0; r < rows; r += step) blocks_.push_back({r, std::min(rows, r + step)});
    cache_ = rows * cols * 4 <= options.cache_bytes;
    if (cache_) cached_.resize(blocks_.size());
  }

  const std::vector<Block>& blocks() const { return blocks_; }

  // Contiguous [end - begin, S] float block `index`.
  torch::Tensor Get(size_t index) {
    if (cache_ && cached_[index].defined()) return cached_[index];
    const Block& b = blocks_[index];
    const torch::Tensor rows = f0_.slice(0, b.begin, b.end);
    torch::Tensor sim = bf16_ ? ProductBf16ToFloat32(rows, f1_) : Product(rows, f1_).contiguous();
    if (cache_) cached_[index] = sim;
    return sim;
  }

 private:
  bool bf16_;
  torch::Tensor f0_, f1_;  // bf16 rows, or f0 as it is and f1 as float32 Product filters
  std::vector<Block> blocks_;
  bool cache_ = false;
  std::vector<torch::Tensor> cached_;
};

// Per-thread rows of `count` floats, filled with `value`.
torch::Tensor PerThread(int64_t count, float value) {
  return torch::full({at::get_num_threads(), count}, value);
}

// Runs body(thread, begin, end) over the rows of `block` on the intra-op threads.
template <typename Body>
void ForRows(const Block& block, const Body& body) {
  at::parallel_for(0, block.end - block.begin, kGrainRows,
                   [&](int64_t begin, int64_t end) { body(at::get_thread_num(), begin, end); });
}

// Rows and columns of one batch element that take part: padded tokens have -inf similarity to
// everything, so they add nothing to any log-sum-exp, are never a maximum and never match;
// leaving them out gives the same matches.
struct Compacted {
  torch::Tensor f;      // [n, C]
  torch::Tensor index;  // [n] original token of each row, or undefined when nothing is padded
};

Compacted Compact(const torch::Tensor& f, const torch::Tensor& mask) {
  if (!mask.defined() || mask.all().item<bool>()) return {f, {}};
  const torch::Tensor index = torch::nonzero(mask).view(-1);
  return {f.index_select(0, index), index};
}

// The matches of one batch element, in original token indices, rows ascending.
// Pass 1 over the blocks: the log-sum-exp of every row and, online, of every column.
struct DualLse {
  torch::Tensor rows, cols;  // [rows], [cols]
};

DualLse LogSumExps(SimilarityBlocks& sims, int64_t rows, int64_t cols, torch::Tensor& scratch) {
  RECORD_FUNCTION("loflat::DualSoftmaxLse", std::vector<c10::IValue>());
  const auto& blocks = sims.blocks();
  const int64_t threads = scratch.size(0);
  DualLse lse{torch::empty({rows}), torch::empty({cols})};
  torch::Tensor col_max = PerThread(cols, kNegInf), col_sum = PerThread(cols, 0.0f);
  const auto state = [&](int64_t t) {
    return ColumnLseState{col_max[t].data_ptr<float>(), col_sum[t].data_ptr<float>()};
  };
  for (size_t k = 0; k < blocks.size(); ++k) {
    const torch::Tensor sim = sims.Get(k);
    ForRows(blocks[k], [&](int64_t t, int64_t begin, int64_t end) {
      AccumulateDualLse(sim.data_ptr<float>() + begin * cols, end - begin, cols,
                        lse.rows.data_ptr<float>() + blocks[k].begin + begin, state(t),
                        scratch[t].data_ptr<float>());
    });
  }
  for (int64_t t = 1; t < threads; ++t) MergeColumnLse(state(t), cols, state(0));
  FinishColumnLse(state(0), cols, lse.cols.data_ptr<float>());
  return lse;
}

// Pass 2: the row maxima of log P with their first columns, and the column maxima.
struct LogConfidenceExtrema {
  torch::Tensor row_max, row_arg, col_max;  // [rows], [rows] long, [cols]
};

LogConfidenceExtrema Extrema(SimilarityBlocks& sims, const DualLse& lse, int64_t rows, int64_t cols,
                             torch::Tensor& scratch) {
  RECORD_FUNCTION("loflat::DualSoftmaxMaxima", std::vector<c10::IValue>());
  const auto& blocks = sims.blocks();
  const int64_t threads = scratch.size(0);
  LogConfidenceExtrema out{torch::empty({rows}), torch::empty({rows}, torch::kLong),
                           torch::Tensor()};
  torch::Tensor col_max = PerThread(cols, kNegInf);
  for (size_t k = 0; k < blocks.size(); ++k) {
    const torch::Tensor sim = sims.Get(k);
    const int64_t first = blocks[k].begin;
    ForRows(blocks[k], [&](int64_t t, int64_t begin, int64_t end) {
      LogConfidenceMaxima(sim.data_ptr<float>() + begin * cols, end - begin, cols,
                          lse.rows.data_ptr<float>() + first + begin, lse.cols.data_ptr<float>(),
                          out.row_max.data_ptr<float>() + first + begin,
                          out.row_arg.data_ptr<int64_t>() + first + begin,
                          col_max[t].data_ptr<float>(), scratch[t].data_ptr<float>());
    });
  }
  for (int64_t t = 1; t < threads; ++t) {
    MergeColumnMax(col_max[t].data_ptr<float>(), cols, col_max[0].data_ptr<float>());
  }
  out.col_max = col_max[0];
  return out;
}

// Mutual maxima above the threshold among allowed cells. A row whose maximum is tied keeps its
// first column, as the full-matrix extraction does, unless only a later one of the tied columns
// is a column maximum (float ties of both kinds at once: not seen in practice).
void ExtractMutual(const LogConfidenceExtrema& e, const Compacted& c0, const Compacted& c1,
                   const torch::Tensor& allowed0, const torch::Tensor& allowed1, double threshold,
                   std::vector<int64_t>& i_out, std::vector<int64_t>& j_out,
                   std::vector<float>& conf_out) {
  const auto* rmax = e.row_max.data_ptr<float>();
  const auto* rarg = e.row_arg.data_ptr<int64_t>();
  const auto* cbest = e.col_max.data_ptr<float>();
  const auto* ok0 = allowed0.data_ptr<bool>();
  const auto* ok1 = allowed1.data_ptr<bool>();
  const auto* index0 = c0.index.defined() ? c0.index.data_ptr<int64_t>() : nullptr;
  const auto* index1 = c1.index.defined() ? c1.index.data_ptr<int64_t>() : nullptr;
  for (int64_t r = 0; r < e.row_max.size(0); ++r) {
    const int64_t j = rarg[r];
    if (j < 0 || !(rmax[r] == cbest[j])) continue;
    const int64_t i0 = index0 ? index0[r] : r, j0 = index1 ? index1[j] : j;
    if (!ok0[i0] || !ok1[j0]) continue;
    const float p = std::exp(rmax[r]);
    if (!(p > threshold)) continue;
    i_out.push_back(i0);
    j_out.push_back(j0);
    conf_out.push_back(p);
  }
}

void MatchElement(const Compacted& c0, const Compacted& c1, const torch::Tensor& allowed0,
                  const torch::Tensor& allowed1, const CoarseMatchingConfig& config,
                  const StreamedMatchingOptions& options, std::vector<int64_t>& i_out,
                  std::vector<int64_t>& j_out, std::vector<float>& conf_out) {
  const int64_t rows = c0.f.size(0), cols = c1.f.size(0);
  if (rows == 0 || cols == 0) return;
  SimilarityBlocks sims(c0.f, c1.f, options);
  torch::Tensor scratch = torch::empty({at::get_num_threads(), 2 * cols});
  const DualLse lse = LogSumExps(sims, rows, cols, scratch);
  const LogConfidenceExtrema extrema = Extrema(sims, lse, rows, cols, scratch);
  ExtractMutual(extrema, c0, c1, allowed0, allowed1, config.threshold, i_out, j_out, conf_out);
}

torch::Tensor LongTensor(const std::vector<int64_t>& v) {
  return torch::tensor(v, torch::kLong).view(-1);
}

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
  const torch::Tensor f0 = (ToFloat32(f0_in) * scale).contiguous();
  const torch::Tensor f1 = ToFloat32(f1_in).contiguous();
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
  allowed0 = allowed0.contiguous();
  allowed1 = allowed1.contiguous();

  std::vector<int64_t> b_ids, i_ids, j_ids;
  std::vector<float> mconf;
  for (int64_t b = 0; b < batch; ++b) {
    const Compacted c0 = Compact(f0[b], masked ? mask0[b].to(torch::kBool) : torch::Tensor());
    const Compacted c1 = Compact(f1[b], masked ? mask1[b].to(torch::kBool) : torch::Tensor());
    MatchElement(c0, c1, allowed0[b], allowed1[b], config, options, i_ids, j_ids, mconf);
    b_ids.resize(i_ids.size(), b);
  }
  CoarseMatches matches;
  matches.b_ids = LongTensor(b_ids);
  matches.i_ids = LongTensor(i_ids);
  matches.j_ids = LongTensor(j_ids);
  matches.mconf = torch::tensor(mconf, torch::kFloat32).view(-1);
  return matches;
}

}  // namespace loflat
